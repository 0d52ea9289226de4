"""Fold DAgger's corrections (``trainer.correction``) into a policy's ONNX graph, after its
action clip, so the add-on runs the corrected policy as any other policy file."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from blender_addon.core.contract import (
    INPUT_NAME,
    METADATA_KEY,
    OUTPUT_NAME,
    PolicySpec,
    open_onnx_session,
)

from .correction import correction_pd
from .errors import CheckpointError

PARITY_TOL = 1e-4  # ONNX Runtime (float32) against the float64 correction, in action units


def output_layers(fit, gain: float, sigma: np.ndarray, action_scale: float) -> list:
    """The fit's layers with its last one mapped to the policy's actions: ``gain × σ /
    action_scale`` on the sampled coordinates, zero on the rest."""
    sampled = sigma > 0
    w_last, b_last = fit.layers[-1]
    w = np.zeros((w_last.shape[0], sigma.shape[0]))
    b = np.zeros(sigma.shape[0])
    w[:, sampled] = gain * w_last * sigma[sampled] / action_scale
    b[sampled] = gain * b_last * sigma[sampled] / action_scale
    return [*fit.layers[:-1], (w, b)]


def _term(i: int, fit, layers: list) -> tuple[list, dict]:
    """(nodes, initializers) of one fit: input -> ``correction{i}_out``."""
    from onnx import helper

    n = f"correction{i}_"
    values = {"mean": fit.mean, "scale": fit.scale}
    nodes = [helper.make_node("Sub", [INPUT_NAME, n + "mean"], [n + "centred"]),
             helper.make_node("Div", [n + "centred", n + "scale"], [n + "h"])]
    h = n + "h"
    if fit.z_clip > 0:
        values.update(lo=np.float32(-fit.z_clip), hi=np.float32(fit.z_clip))
        nodes.append(helper.make_node("Clip", [h, n + "lo", n + "hi"], [n + "hc"]))
        h = n + "hc"
    for k, (w, b) in enumerate(layers):
        values.update({f"w{k}": w, f"b{k}": b})
        last = k == len(layers) - 1
        nodes += [helper.make_node("MatMul", [h, f"{n}w{k}"], [f"{n}m{k}"]),
                  helper.make_node("Add", [f"{n}m{k}", f"{n}b{k}"],
                                   [n + "out" if last else f"{n}a{k}"])]
        if not last:
            nodes.append(helper.make_node("Elu", [f"{n}a{k}"], [f"{n}e{k}"]))
            h = f"{n}e{k}"
    return nodes, {n + k: v for k, v in values.items()}


def _corrected_model(policy_file: Path, fits: list, sigma: np.ndarray):
    import onnx
    from onnx import helper, numpy_helper

    model = onnx.load(str(policy_file))
    meta = {p.key: p.value for p in model.metadata_props}
    if METADATA_KEY not in meta:
        raise CheckpointError(f"{policy_file} has no policy spec in its metadata")
    spec = PolicySpec.from_json(meta[METADATA_KEY])
    layered = [output_layers(fit, gain, sigma, spec.action_scale) for gain, fit in fits]
    for (_, fit), layers in zip(fits, layered):
        if (fit.mean.shape[0], layers[-1][0].shape[1]) != (spec.obs_dim, spec.action_dim):
            raise CheckpointError(f"a correction maps {fit.mean.shape[0]} observations to "
                                  f"{layers[-1][0].shape[1]} actions, the policy takes "
                                  f"{spec.obs_dim} observations to {spec.action_dim} actions")
    graph = model.graph
    taken = {o for node in graph.node for o in node.output}
    first = next(k for k in range(len(taken) + 1) if f"correction{k}_out" not in taken)
    total = f"actions_before{first}"  # a corrected file can be corrected again: fresh names
    for node in graph.node:
        node.output[:] = [total if o == OUTPUT_NAME else o for o in node.output]
    for i, ((_, fit), layers) in enumerate(zip(fits, layered), start=first):
        nodes, values = _term(i, fit, layers)
        graph.initializer.extend(numpy_helper.from_array(np.asarray(v, dtype=np.float32), k)
                                 for k, v in values.items())
        out = OUTPUT_NAME if i == first + len(fits) - 1 else f"actions_plus{i}"
        graph.node.extend([*nodes, helper.make_node("Add", [total, f"correction{i}_out"], [out])])
        total = out
    kinds = ", ".join(f"{fit.kind} × {g:g}" for g, fit in fits)
    clip = f", inputs clipped at ±{fits[0][1].z_clip:g} sd" if fits[0][1].z_clip > 0 else ""
    spec = PolicySpec(**{**spec.__dict__, "notes": f"{spec.notes}; plus fits of planner labels "
                         f"on its own states ({kinds}{clip})"})
    del model.metadata_props[:]
    helper.set_model_props(model, {**meta, METADATA_KEY: spec.to_json()})
    onnx.checker.check_model(model, full_check=True)
    return model, spec


def export_corrected(policy_file: Path, fits: list, sigma: np.ndarray, out: Path,
                     obs_batch: np.ndarray) -> dict:
    """Write ``out``: ``policy_file``'s graph plus each ``(gain, fit)``'s correction, its spec's
    notes saying so. ONNX Runtime must reproduce the uncorrected file plus the float64
    correction on ``obs_batch`` within ``PARITY_TOL`` before anything is written."""
    import onnx

    model, spec = _corrected_model(Path(policy_file), fits, sigma)
    obs32 = np.asarray(obs_batch, dtype=np.float32)
    base = open_onnx_session(Path(policy_file), CheckpointError, "policy")[0].run(
        [OUTPUT_NAME], {INPUT_NAME: obs32})[0]
    expected = base + correction_pd(fits, sigma, obs32) / spec.action_scale
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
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
