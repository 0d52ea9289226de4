"""Mutated real BVH files through the command line end in a clean error or a valid result: no
traceback, no partial output (``scripts/fuzz_bvh.py`` runs 10,000)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("fuzz_bvh", ROOT / "scripts" / "fuzz_bvh.py")
fuzz_bvh = importlib.util.module_from_spec(spec)
spec.loader.exec_module(fuzz_bvh)


def test_two_hundred_mutated_files_end_cleanly(capsys):
    outcomes = fuzz_bvh.fuzz(200, seed=1)
    assert outcomes["crash"] == 0 and outcomes["partial"] == 0, capsys.readouterr().out
    assert outcomes["error"] > 50 and outcomes["ok"] > 0  # both kinds of case were made


def test_the_fuzzer_sees_a_crash_when_the_reader_has_one(monkeypatch, tmp_path):
    """The harness can fail: a reader bug (an IndexError on some input) is a crash."""
    import blender_addon.core.clip as clip

    def broken(path):
        raise IndexError("list index out of range")

    monkeypatch.setattr(clip, "read_bvh", broken)
    outcome = fuzz_bvh.run_case(fuzz_bvh.short_clip().encode(), tmp_path)
    assert outcome.startswith("crash") and "IndexError" in outcome
