"""DAgger's corrections to a policy: ridge fits of the planner's labels on the policy's own
states (``scripts/planner_labels.py``), added to its PD targets, and folded into its ONNX file.

A label is an offset in units of the planner's sampling noise σ on the sampled coordinates, so a
fit's PD-target correction is ``gain × fit(obs) × σ``. Every fit is affine in the (optionally
clipped) standardised observation: ``export_corrected`` writes the policy's graph with each
fit's map added after its action clip, so the add-on runs the corrected policy as any other
policy file.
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
    """``predict(obs) = clip((obs - mean) / scale) @ weight + bias``: labels [N, coordinates].
    ``z_clip`` > 0 bounds each standardised input to ±z_clip, so inputs far outside the labelled
    states (another skeleton's clips) cannot drive the correction without bound."""

    mean: np.ndarray
    scale: np.ndarray
    weight: np.ndarray
    bias: np.ndarray
    z_clip: float = 0.0

    def standardised(self, obs: np.ndarray) -> np.ndarray:
        z = (np.asarray(obs, dtype=np.float64) - self.mean) / self.scale
        return np.clip(z, -self.z_clip, self.z_clip) if self.z_clip > 0 else z

    def predict(self, obs: np.ndarray) -> np.ndarray:
        return self.standardised(obs) @ self.weight + self.bias


def ridge_fit(x: np.ndarray, y: np.ndarray, lam: float = RIDGE_LAMBDA,
              z_clip: float = 0.0) -> LinearFit:
    """Ridge regression on standardised inputs, λ per state (so it does not scale with N)."""
    x = np.asarray(x, dtype=np.float64)
    mean, scale, ym = x.mean(0), x.std(0) + 1e-6, y.mean(0)
    z = (x - mean) / scale
    w = np.linalg.solve(z.T @ z + lam * len(z) * np.eye(z.shape[1]), z.T @ (y - ym))
    return LinearFit(mean, scale, w, ym, z_clip)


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


def parse_correction(spec: str, z_clip: float = 0.0) -> tuple[float, LinearFit]:
    """``DIR:GAIN`` -> (gain, the ridge fit of DIR's labels, seeds averaged)."""
    folder, _, gain = spec.rpartition(":")
    if not folder:
        raise SystemExit(f"--correct {spec!r}: expected FOLDER:GAIN")
    obs, labels = stacked(label_parts(Path(folder)))
    return float(gain), ridge_fit(obs, labels.mean(1), z_clip=z_clip)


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


def correction_terms(fits: list, sigma: np.ndarray, action_scale: float) -> list:
    """Per fit (mean, scale, W [obs, nu], c [nu]) in the policy's action units: ``gain × fit ×
    σ / action_scale`` is ``clip((obs - mean) / scale) @ W + c`` (the standardised form keeps
    float32 exact where a near-constant input's raw-unit weight would be huge)."""
    sampled = sigma > 0
    terms = []
    for gain, fit in fits:
        w = np.zeros((fit.mean.shape[0], sigma.shape[0]))
        c = np.zeros(sigma.shape[0])
        w[:, sampled] = gain * fit.weight * sigma[sampled] / action_scale
        c[sampled] = gain * fit.bias * sigma[sampled] / action_scale
        terms.append((fit.mean, fit.scale, w, c))
    return terms


def _term_nodes(i: int, z_clip: float) -> list:
    from onnx import helper

    n = f"correction{i}_"
    nodes = [helper.make_node("Sub", [INPUT_NAME, n + "mean"], [n + "centred"]),
             helper.make_node("Div", [n + "centred", n + "scale"], [n + "z"])]
    if z_clip > 0:
        nodes.append(helper.make_node("Clip", [n + "z", n + "lo", n + "hi"], [n + "zc"]))
    return nodes + [helper.make_node("MatMul", [n + ("zc" if z_clip > 0 else "z"), n + "w"],
                                     [n + "lin"]),
                    helper.make_node("Add", [n + "lin", n + "c"], [n + "out"])]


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
    terms = correction_terms(fits, sigma, spec.action_scale)
    if terms[0][2].shape != (spec.obs_dim, spec.action_dim):
        raise CheckpointError(f"the labels' correction is {terms[0][2].shape}, the policy "
                              f"takes {spec.obs_dim} observations to {spec.action_dim} actions")
    graph = model.graph
    for node in graph.node:
        node.output[:] = ["actions_uncorrected" if o == OUTPUT_NAME else o for o in node.output]
    total = "actions_uncorrected"
    for i, ((_, fit), term) in enumerate(zip(fits, terms)):
        values = dict(zip(("mean", "scale", "w", "c"), term))
        if fit.z_clip > 0:
            values.update(lo=np.float32(-fit.z_clip), hi=np.float32(fit.z_clip))
        graph.initializer.extend(numpy_helper.from_array(np.asarray(v, dtype=np.float32),
                                                         f"correction{i}_{k}")
                                 for k, v in values.items())
        graph.node.extend(_term_nodes(i, fit.z_clip))
        last = i == len(fits) - 1
        graph.node.append(helper.make_node("Add", [total, f"correction{i}_out"],
                                           [OUTPUT_NAME if last else f"actions_plus{i}"]))
        total = f"actions_plus{i}"
    gains = ", ".join(f"{g:g}" for g, _ in fits)
    clip = f", inputs clipped at ±{fits[0][1].z_clip:g} sd" if fits[0][1].z_clip > 0 else ""
    spec = PolicySpec(**{**spec.__dict__, "notes": f"{spec.notes}; plus {len(fits)} ridge "
                         f"fits of planner labels (gains {gains}{clip}) on its own states"})
    del model.metadata_props[:]
    helper.set_model_props(model, {**meta, METADATA_KEY: spec.to_json()})
    onnx.checker.check_model(model, full_check=True)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    obs32 = np.asarray(obs_batch, dtype=np.float32)
    base = open_onnx_session(Path(policy_file), CheckpointError, "policy")[0].run(
        [OUTPUT_NAME], {INPUT_NAME: obs32})[0]
    expected = base + sum(fit.standardised(obs32) @ w + c
                          for (_, fit), (_, _, w, c) in zip(fits, terms))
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
