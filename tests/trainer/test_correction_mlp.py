"""trainer/correction_mlp.py: the MLP fit of DAgger's labels, and the script's --fit-mlp."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from blender_addon.core.observation import OBS_DIM
from trainer.correction import parse_correction, ridge_fit
from trainer.correction_mlp import fit_mlp

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "planner_labels.py"


def _script():
    spec = importlib.util.spec_from_file_location("planner_labels", SCRIPT)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    return script


def _nonlinear(rng, n, dim=OBS_DIM):
    x = rng.normal(size=(n, dim))
    y = np.stack([np.abs(x[:, 0]) - 0.8, np.maximum(x[:, 1] * x[:, 2], 0.0) - 0.4], axis=1)
    return x, y


def test_the_mlp_learns_what_a_ridge_map_cannot_and_is_fixed_per_seed():
    rng = np.random.default_rng(0)
    x, y = _nonlinear(rng, 1500, dim=12)
    test_x, test_y = _nonlinear(rng, 300, dim=12)
    fit = fit_mlp(x, y, epochs=60, input_dropout=0.0, weight_decay=0.01)
    mlp_err = np.mean((fit.predict(test_x) - test_y) ** 2)
    ridge_err = np.mean((ridge_fit(x, y).predict(test_x) - test_y) ** 2)
    assert mlp_err < 0.6 * ridge_err and fit.kind == "MLP 64"
    again = fit_mlp(x[:200], y[:200], epochs=3)
    np.testing.assert_array_equal(again.predict(test_x), fit_mlp(x[:200], y[:200],
                                                                  epochs=3).predict(test_x))
    other = fit_mlp(x[:200], y[:200], epochs=3, seed=1)
    assert not np.allclose(other.predict(test_x), again.predict(test_x))


def test_fit_mlp_writes_a_fit_that_correct_loads(tmp_path, capsys):
    rng = np.random.default_rng(1)
    labels = tmp_path / "round"
    labels.mkdir()
    for clip in range(3):
        x, y = _nonlinear(rng, 40)
        np.savez(labels / f"clip{clip}.npz", t_s=np.arange(40) * 0.1, obs=x.astype(np.float32),
                 labels=np.stack([y, y + 0.01], axis=1), policy_fall_s=np.float64(4.2))
    script = _script()
    out = tmp_path / "fit.npz"
    assert script.main(["--fit-mlp", str(labels), "--out", str(out)]) == 0
    assert "an MLP fit of 120 states" in capsys.readouterr().out
    gain, fit = parse_correction(f"{out}:2")
    assert gain == 2.0 and fit.kind == "MLP 64" and fit.probe_obs.shape == (64, OBS_DIM)
    assert np.all(np.isfinite(fit.predict(x)))


def test_fit_mlp_of_two_folders_equals_the_fit_of_one_folder_holding_their_files(tmp_path):
    rng = np.random.default_rng(3)
    for name in ("a", "b", "both"):
        (tmp_path / name).mkdir()
    for clip in range(3):
        x, y = _nonlinear(rng, 30)
        for name in ("a" if clip != 1 else "b", "both"):
            np.savez(tmp_path / name / f"clip{clip}.npz", t_s=np.arange(30) * 0.1,
                     obs=x.astype(np.float32), labels=np.stack([y, y - 0.01], axis=1))
    script = _script()
    two, one = tmp_path / "two.npz", tmp_path / "one.npz"
    assert script.main(["--fit-mlp", str(tmp_path / "b"), str(tmp_path / "a"),
                        "--out", str(two)]) == 0
    assert script.main(["--fit-mlp", str(tmp_path / "both"), "--out", str(one)]) == 0
    x, _ = _nonlinear(rng, 20)
    np.testing.assert_array_equal(parse_correction(f"{two}:1")[1].predict(x),
                                  parse_correction(f"{one}:1")[1].predict(x))


def test_distil_fits_one_network_to_a_stack_of_fits_on_the_folders_states(tmp_path, capsys):
    rng = np.random.default_rng(2)
    folders = []
    for r in range(2):
        folder = tmp_path / f"round{r}"
        folder.mkdir()
        for clip in range(2):
            x, y = _nonlinear(rng, 150, dim=OBS_DIM)
            np.savez(folder / f"clip{clip}.npz", t_s=np.arange(150) * 0.1,
                     obs=x.astype(np.float32), labels=np.stack([y, y], axis=1),
                     policy_fall_s=np.float64(-1.0))
        folders.append(str(folder))
    script = _script()
    out = tmp_path / "one.npz"
    argv = ["--distil", *folders, "--correct", f"{folders[0]}:2", "--correct",
            f"{folders[1]}:0.5", "--out", str(out)]
    assert script.main(argv) == 0
    assert "2 fits distilled on 600 states of 2 folders" in capsys.readouterr().out
    stack = [parse_correction(f"{folders[0]}:2"), parse_correction(f"{folders[1]}:0.5")]
    x = rng.normal(size=(300, OBS_DIM))
    want = sum(g * f.predict(x) for g, f in stack)
    got = parse_correction(f"{out}:1")[1].predict(x)
    # the stack is two ridge maps: one network reproduces them off the states it saw too
    assert np.mean((got - want) ** 2) < 0.1 * np.mean((want - want.mean(0)) ** 2)
