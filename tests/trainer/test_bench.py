"""``trainer bench``: the training loop's rate beside the physics-only rate, in one run."""

from __future__ import annotations

import json

from trainer_helpers import run_cli


def _bench(spincount: str | None) -> dict:
    out = run_cli("bench", "--json", "--iterations", "1", "--num-envs", "4",
                  env={"GOMP_SPINCOUNT": spincount})
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout)


def test_bench_reports_the_loop_beside_physics_with_the_openmp_spin_it_ran_under():
    figures = _bench(None)
    assert figures["num_envs"] == 4
    # the full loop is the same collection plus the update
    assert 0 < figures["full_loop_steps_per_s"] < figures["collection_steps_per_s"]
    assert 0 < figures["full_loop_over_physics"] < 1
    # the CLI shortens libgomp's spin unless the user chose one
    assert figures["gomp_spincount"] == "10000"
    assert _bench("300000")["gomp_spincount"] == "300000"
