"""trainer/correction.py and correction_export.py: DAgger's corrections, on a policy and folded
into its ONNX file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from blender_addon.core.contract import PolicyError
from blender_addon.core.defaults import default_humanoid
from blender_addon.core.observation import OBS_DIM
from blender_addon.core.planner import PlannerConfig, sampling_noise_rad
from blender_addon.core.request import load_policy
from trainer.correction import (
    CorrectedPolicy,
    CorrectionFit,
    distil_targets,
    load_fit,
    parse_correction,
    ridge_fit,
    save_fit,
)
from trainer.correction_export import export_corrected, output_layers
from trainer.errors import CheckpointError

BASE = Path(__file__).resolve().parent.parent / "trainer" / "labels" / "base_policy.onnx"
SIGMA = sampling_noise_rad(default_humanoid(), PlannerConfig())
SAMPLED = int((SIGMA > 0).sum())


def _planted(rng, n=400, dim=OBS_DIM):
    x = rng.normal(size=(n, dim)) * rng.uniform(0.1, 3.0, dim) + rng.normal(size=dim)
    w = np.zeros((dim, SAMPLED))
    w[:5] = rng.normal(size=(5, SAMPLED))
    return x, x @ w + 0.3


def _mlp(rng, obs, hidden=16):
    mean, scale = obs.mean(0), obs.std(0) + 1e-6
    layers = ((rng.normal(size=(OBS_DIM, hidden)) * 0.1, rng.normal(size=hidden) * 0.1),
              (rng.normal(size=(hidden, SAMPLED)) * 0.3, rng.normal(size=SAMPLED) * 0.1))
    return CorrectionFit(mean, scale, layers, obs[:8].astype(np.float32))


def test_a_ridge_fit_recovers_a_planted_map_and_a_clip_bounds_far_inputs():
    rng = np.random.default_rng(0)
    x, y = _planted(rng)
    fit = ridge_fit(x, y, lam=1e-6)
    np.testing.assert_allclose(fit.predict(x), y, atol=1e-4)
    assert fit.kind == "ridge"
    shrunk = ridge_fit(x, y, lam=10.0).predict(x)  # λ per state shrinks towards the mean label
    assert np.std(shrunk) < 0.5 * np.std(fit.predict(x))
    clipped = ridge_fit(x, y, lam=1e-6, z_clip=2.0)
    far = x[:3] + 50 * x.std(0)  # every input 50 sd out: the clipped fit sees it at +2 sd
    at_edge = clipped.mean + 2.0 * clipped.scale
    np.testing.assert_allclose(clipped.predict(far), clipped.predict(at_edge[None].repeat(3, 0)))
    assert np.abs(fit.predict(far)).max() > 10 * np.abs(clipped.predict(far)).max()


def test_an_mlp_fit_applies_elu_between_its_layers_and_survives_a_save(tmp_path):
    rng = np.random.default_rng(3)
    obs = rng.normal(size=(20, OBS_DIM))
    fit = _mlp(rng, obs)
    (w0, b0), (w1, b1) = fit.layers
    h = ((obs - fit.mean) / fit.scale) @ w0 + b0
    np.testing.assert_allclose(fit.predict(obs), np.where(h > 0, h, np.exp(h) - 1) @ w1 + b1)
    save_fit(fit, tmp_path / "fit.npz")
    gain, loaded = parse_correction(f"{tmp_path / 'fit.npz'}:2.5", z_clip=3.0)
    assert gain == 2.5 and loaded.z_clip == 3.0 and loaded.kind == "MLP 16"
    np.testing.assert_allclose(load_fit(tmp_path / "fit.npz").predict(obs), fit.predict(obs),
                               rtol=1e-5, atol=1e-5)  # weights stored in float32


def test_a_corrected_policy_adds_each_fit_times_its_gain_on_the_sampled_joints():
    class Zero:
        observation = "tracking"

        def act(self, obs, base_ctrl):
            return np.zeros_like(base_ctrl)

    def constant(value):
        return CorrectionFit(np.zeros(OBS_DIM), np.ones(OBS_DIM),
                             ((np.zeros((OBS_DIM, SAMPLED)), np.full(SAMPLED, value)),),
                             np.zeros((1, OBS_DIM), np.float32))

    policy = CorrectedPolicy(Zero(), [(2.0, constant(1.0)), (0.5, constant(-1.0))], SIGMA)
    out = policy.act(np.zeros((3, OBS_DIM)), np.zeros((3, len(SIGMA))))
    np.testing.assert_allclose(out, np.broadcast_to(1.5 * SIGMA, out.shape))
    assert policy.observation == "tracking"  # the rest is the inner policy's
    (w, b), = output_layers(constant(1.0), 2.0, SIGMA, 0.5)
    np.testing.assert_allclose(b, 4.0 * SIGMA)  # in action units: PD targets / action_scale
    assert not w.any()


@pytest.mark.parametrize("z_clip", [0.0, 3.0])
def test_the_exported_file_runs_as_the_corrected_policy_through_the_add_ons_loader(tmp_path,
                                                                                   z_clip):
    rng = np.random.default_rng(1)
    bundled = load_policy(str(BASE))
    obs = rng.normal(size=(64, OBS_DIM)) * 0.5
    ridge = ridge_fit(obs, rng.normal(size=(64, SAMPLED)) * 0.2, z_clip=z_clip)
    mlp = _mlp(rng, obs)
    fits = [(3.0, ridge), (1.0, CorrectionFit(mlp.mean, mlp.scale, mlp.layers, mlp.probe_obs,
                                              z_clip))]
    obs[:8] *= 20  # far outside the fitted states: where the clip acts
    out = tmp_path / "corrected.onnx"
    done = export_corrected(BASE, fits, SIGMA, out, obs)
    assert done["parity_max_abs"] < 1e-4 and done["correction_rms"] > 1e-3
    exported = load_policy(str(out))  # the add-on's own checks pass: spec, names, sizes
    assert "(ridge × 3, MLP 16 × 1" in exported.spec.notes
    assert ("clipped at ±3 sd" in exported.spec.notes) == (z_clip > 0)
    base = rng.normal(size=(64, len(SIGMA))) * 0.1
    expected = CorrectedPolicy(bundled, fits, SIGMA).act(obs, base)
    np.testing.assert_allclose(exported.act(obs, base), expected, atol=1e-4)
    assert np.abs(exported.act(obs, base) - bundled.act(obs, base)).max() > 1e-2
    assert exported.velocity_lead_s == bundled.velocity_lead_s
    assert exported.reference == bundled.reference
    again = export_corrected(out, fits[:1], SIGMA, tmp_path / "twice.onnx", obs)  # new names
    np.testing.assert_allclose(load_policy(again["path"]).act(obs, base),
                               CorrectedPolicy(bundled, fits + fits[:1], SIGMA).act(obs, base),
                               atol=2e-4)


def test_a_correction_of_another_size_or_a_file_without_a_spec_is_refused(tmp_path):
    obs = np.random.default_rng(2).normal(size=(32, OBS_DIM - 1))
    fits = [(1.0, ridge_fit(obs, obs[:, :SAMPLED]))]
    with pytest.raises(CheckpointError, match="takes 598 observations"):
        export_corrected(BASE, fits, SIGMA, tmp_path / "x.onnx", obs)
    assert not (tmp_path / "x.onnx").exists()
    import onnx

    bare = onnx.load(str(BASE))
    del bare.metadata_props[:]
    onnx.save(bare, str(tmp_path / "bare.onnx"))
    with pytest.raises(CheckpointError, match="no policy spec"):
        export_corrected(tmp_path / "bare.onnx", fits, SIGMA, tmp_path / "y.onnx", obs)
    with pytest.raises(PolicyError):  # what the add-on would say of the bare file
        load_policy(str(tmp_path / "bare.onnx"))


@pytest.mark.parametrize("spec, message", [("round1", "expected FOLDER:GAIN"),
                                           ("round1:ten", "GAIN a number"),
                                           ("missing_fit.npz:2", "no fit file missing_fit.npz")])
def test_a_bad_correction_spec_names_the_problem(spec, message):
    with pytest.raises(SystemExit, match=message):
        parse_correction(spec)


def test_distil_targets_are_the_whole_stack_on_every_folders_states(tmp_path):
    rng = np.random.default_rng(3)
    folders = []
    for r in range(2):
        folder = tmp_path / f"round{r}"
        folder.mkdir()
        np.savez(folder / "clip.npz", t_s=np.arange(5) * 0.1,
                 obs=rng.normal(size=(5, OBS_DIM)).astype(np.float32),
                 labels=rng.normal(size=(5, 2, 3)), policy_fall_s=np.float64(-1.0))
        folders.append(folder)
    fits = [(2.0, _mlp(rng, rng.normal(size=(50, OBS_DIM)))), (0.5, _mlp(rng, rng.normal(
        size=(50, OBS_DIM))))]
    obs, target = distil_targets(folders, fits)
    assert obs.shape == (10, OBS_DIM)
    np.testing.assert_allclose(target, 2.0 * fits[0][1].predict(obs)
                               + 0.5 * fits[1][1].predict(obs))
    with pytest.raises(SystemExit, match="--distil needs the stack"):
        distil_targets(folders, [])
