"""DAgger's corrections to a policy: ridge fits of the planner's labels on the policy's own
states (``scripts/planner_labels.py``), added to its PD targets, and folded into its ONNX file.

A label is an offset in units of the planner's sampling noise σ on the sampled coordinates, so a
fit's PD-target correction is ``gain × fit(obs) × σ``. Every fit is affine in the observation,
and so is their sum: ``export_corrected`` writes the policy's graph with that one affine map
added after its action clip, so the add-on runs the corrected policy as any other policy file.
numpy only; onnx is imported by the export alone.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from blender_addon.core.contract import INPUT_NAME, METADATA_KEY, OUTPUT_NAME, PolicySpec

RIDGE_LAMBDA = 10.0  # best on held-out clips of every label folder measured (training log)
PARITY_TOL = 1e-4  # ONNX Runtime (float32) against the float64 correction, in action units


@dataclass(frozen=True)
class LinearFit:
    """``predict(obs) = ((obs - mean) / scale) @ weight + bias``: labels [N, coordinates]."""

    mean: np.ndarray
    scale: np.ndarray
    weight: np.ndarray
    bias: np.ndarray

    def predict(self, obs: np.ndarray) -> np.ndarray:
        return ((np.asarray(obs, dtype=np.float64) - self.mean) / self.scale) @ self.weight \
            + self.bias

    def affine(self) -> tuple[np.ndarray, np.ndarray]:
        """(A [obs, coordinates], c): ``predict(obs) == obs @ A + c``."""
        a = self.weight / self.scale[:, None]
        return a, self.bias - self.mean @ a


def ridge_fit(x: np.ndarray, y: np.ndarray, lam: float = RIDGE_LAMBDA) -> LinearFit:
    """Ridge regression on standardised inputs, λ per state (so it does not scale with N)."""
    x = np.asarray(x, dtype=np.float64)
    mean, scale, ym = x.mean(0), x.std(0) + 1e-6, y.mean(0)
    z = (x - mean) / scale
    w = np.linalg.solve(z.T @ z + lam * len(z) * np.eye(z.shape[1]), z.T @ (y - ym))
    return LinearFit(mean, scale, w, ym)


def label_parts(folder: Path) -> list:
    """The folder's per-clip label files that hold any state; none at all is an error."""
    parts = [np.load(f) for f in sorted(Path(folder).glob("*.npz"))]
    parts = [p for p in parts if len(p["t_s"])]
    if not parts:
        raise SystemExit(f"{folder}: no labels")
    return parts


def stacked(parts) -> tuple[np.ndarray, np.ndarray]:
    """The observations [states, obs] and labels [states, seeds, coordinates] of ``parts``."""
    return (np.concatenate([p["obs"] for p in parts]).astype(np.float64),
            np.concatenate([p["labels"] for p in parts]))


def parse_correction(spec: str) -> tuple[float, LinearFit]:
    """``DIR:GAIN`` -> (gain, the ridge fit of DIR's labels, seeds averaged)."""
    folder, _, gain = spec.rpartition(":")
    if not folder:
        raise SystemExit(f"--correct {spec!r}: expected FOLDER:GAIN")
    obs, labels = stacked(label_parts(Path(folder)))
    return float(gain), ridge_fit(obs, labels.mean(1))


class CorrectedPolicy:
    """A policy whose PD targets get each fit × its gain × σ added on the sampled coordinates:
    a round of DAgger's loop."""

    def __init__(self, inner, fits: list, sigma: np.ndarray):
        self.inner, self.fits, self.sigma, self.sampled = inner, fits, sigma, sigma > 0

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def act(self, obs: np.ndarray, base_ctrl: np.ndarray) -> np.ndarray:
        out = np.array(self.inner.act(obs, base_ctrl), dtype=np.float64)
        for gain, fit in self.fits:
            out[:, self.sampled] += gain * fit.predict(obs) * self.sigma[self.sampled]
        return out


def correction_affine(fits: list, sigma: np.ndarray, action_scale: float):
    """(mean, scale, W [obs, nu], c [nu]) in the policy's action units: the sum of
    ``gain × fit × σ`` is ``((obs - mean) / scale) @ W + c``, standardised by the first fit's
    statistics so that float32 keeps it (raw-unit weights of near-constant inputs are huge)."""
    sampled = sigma > 0
    a_sum = c_sum = 0.0
    for gain, fit in fits:
        a, c = fit.affine()
        a_sum, c_sum = a_sum + gain * a, c_sum + gain * c
    mean, scale = fits[0][1].mean, fits[0][1].scale
    w_full = np.zeros((mean.shape[0], sigma.shape[0]))
    c_full = np.zeros(sigma.shape[0])
    w_full[:, sampled] = scale[:, None] * a_sum * sigma[sampled] / action_scale
    c_full[sampled] = (c_sum + mean @ a_sum) * sigma[sampled] / action_scale
    return mean, scale, w_full, c_full


def export_corrected(policy_file: Path, fits: list, sigma: np.ndarray, out: Path,
                     obs_batch: np.ndarray) -> dict:
    """Write ``out``: ``policy_file``'s graph with the fits' affine correction added to its
    actions, its spec's notes saying so. ONNX Runtime must reproduce the uncorrected file plus
    the float64 correction on ``obs_batch`` within ``PARITY_TOL`` before anything is written."""
    import onnx
    from onnx import helper, numpy_helper

    from blender_addon.core.contract import open_onnx_session

    from .errors import CheckpointError

    model = onnx.load(str(policy_file))
    meta = {p.key: p.value for p in model.metadata_props}
    if METADATA_KEY not in meta:
        raise CheckpointError(f"{policy_file} has no policy spec in its metadata")
    spec = PolicySpec.from_json(meta[METADATA_KEY])
    mean, scale, w, c = correction_affine(fits, sigma, spec.action_scale)
    if w.shape != (spec.obs_dim, spec.action_dim):
        raise CheckpointError(f"the labels' correction is {w.shape}, the policy takes "
                              f"{spec.obs_dim} observations to {spec.action_dim} actions")
    graph = model.graph
    for node in graph.node:
        node.output[:] = ["actions_uncorrected" if o == OUTPUT_NAME else o for o in node.output]
    graph.initializer.extend([numpy_helper.from_array(v.astype(np.float32), f"correction_{n}")
                              for n, v in (("mean", mean), ("scale", scale), ("w", w), ("c", c))])
    graph.node.extend([
        helper.make_node("Sub", [INPUT_NAME, "correction_mean"], ["correction_centred"]),
        helper.make_node("Div", ["correction_centred", "correction_scale"], ["correction_z"]),
        helper.make_node("MatMul", ["correction_z", "correction_w"], ["correction_lin"]),
        helper.make_node("Add", ["correction_lin", "correction_c"], ["correction"]),
        helper.make_node("Add", ["actions_uncorrected", "correction"], [OUTPUT_NAME])])
    gains = ", ".join(f"{g:g}" for g, _ in fits)
    spec = PolicySpec(**{**spec.__dict__, "notes": f"{spec.notes}; plus {len(fits)} ridge "
                         f"fits of planner labels (gains {gains}) on its own states"})
    del model.metadata_props[:]
    helper.set_model_props(model, {**meta, METADATA_KEY: spec.to_json()})
    onnx.checker.check_model(model, full_check=True)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    obs32 = np.asarray(obs_batch, dtype=np.float32)
    base = open_onnx_session(Path(policy_file), CheckpointError, "policy")[0].run(
        [OUTPUT_NAME], {INPUT_NAME: obs32})[0]
    expected = base + ((obs32.astype(np.float64) - mean) / scale) @ w + c
    with tempfile.TemporaryDirectory(dir=out.parent) as tmp:
        final = Path(tmp) / "policy.onnx"
        onnx.save(model, str(final))
        got = open_onnx_session(final, CheckpointError, "policy")[0].run(
            [OUTPUT_NAME], {INPUT_NAME: obs32})[0]
        parity = float(np.max(np.abs(got - expected)))
        if not parity <= PARITY_TOL:
            raise RuntimeError(f"the corrected graph differs from the correction by "
                               f"{parity:.3g} (> {PARITY_TOL}); nothing was written")
        os.replace(final, out)
    return {"path": str(out), "spec": spec, "parity_max_abs": parity,
            "correction_rms": float(np.sqrt(np.mean((expected - base) ** 2)))}
