"""Training curves read back from a real run's TensorBoard log."""

from __future__ import annotations

import json

import numpy as np
import pytest
from trainer_helpers import run_cli, train_tiny


@pytest.fixture(scope="module")
def logged_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("curves_run")
    _, history = train_tiny(run_dir, 3, run={"tensorboard": True})
    return run_dir, history


def test_curves_hold_the_logged_figures_against_environment_steps(logged_run, tmp_path):
    from trainer.curves import write_curves

    run_dir, history = logged_run
    png = write_curves({"tiny": run_dir}, tmp_path / "curves.png")
    assert png.stat().st_size > 10_000
    data = json.loads(png.with_suffix(".json").read_text())["tiny"]
    falls = data["Inbetween/fall_rate"]
    per_iteration = 16 * 32  # tiny.toml: 16 characters x 32 steps per iteration
    assert falls["steps"] == [r["iteration"] * per_iteration for r in history]
    np.testing.assert_allclose(falls["values"], [r["fall_rate"] for r in history], rtol=1e-6)
    assert np.all(np.diff(falls["hours"]) >= 0)


def test_curves_cli_names_a_folder_that_is_not_a_run(tmp_path):
    out = run_cli("curves", f"x={tmp_path}", "--out", str(tmp_path / "c.png"))
    assert out.returncode == 2
    assert "not a run folder" in out.stderr
    assert not (tmp_path / "c.png").exists()
