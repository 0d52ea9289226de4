"""The add-on's policy file is what trainer/labels/shipped_policy.args makes of the base policy."""

from __future__ import annotations

import importlib.util
import shlex
from pathlib import Path

import numpy as np

from blender_addon.core.contract import INPUT_NAME, OUTPUT_NAME, open_onnx_session
from blender_addon.core.defaults import DEFAULT_POLICY_FILE
from trainer.correction import parse_correction

ROOT = Path(__file__).resolve().parent.parent
ARGS = ROOT / "trainer" / "labels" / "shipped_policy.args"


def _script():
    spec = importlib.util.spec_from_file_location("planner_labels",
                                                  ROOT / "scripts" / "planner_labels.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(path: Path, obs: np.ndarray) -> np.ndarray:
    return open_onnx_session(path, RuntimeError, "policy")[0].run(
        [OUTPUT_NAME], {INPUT_NAME: obs.astype(np.float32)})[0]


def test_the_shipped_policy_is_the_base_policy_with_the_listed_corrections(tmp_path, capsys):
    args = shlex.split(ARGS.read_text(), comments=True)
    out = tmp_path / "policy.onnx"
    assert _script().main(["--export", str(out), *args]) == 0
    assert "ONNX parity" in capsys.readouterr().out
    corrections = [a for prev, a in zip(args, args[1:]) if prev == "--correct"]
    obs = np.concatenate([parse_correction(c)[1].probe_obs for c in corrections])
    shipped = _run(DEFAULT_POLICY_FILE, obs)
    np.testing.assert_allclose(shipped, _run(out, obs), atol=1e-5)  # BLAS may differ in ulps
    base = _run(ROOT / "trainer" / "labels" / "base_policy.onnx", obs)
    assert np.abs(shipped - base).max() > 0.1  # the corrections are in the shipped file
