"""DAgger's corrections to a policy: fits of the planner's labels on the policy's own states
(``scripts/planner_labels.py``), added to its PD targets.

A label is an offset in units of the planner's sampling noise σ on the sampled coordinates, so a
fit's PD-target correction is ``gain × fit(obs) × σ``. A fit is a ridge map (fitted here) or a
small MLP (``trainer.correction_mlp``, torch), both on the standardised observation, saved as
npz; ``trainer.correction_export`` folds them into the policy's ONNX file. numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

RIDGE_LAMBDA = 10.0  # best on held-out clips of the first label folders measured (training log)


@dataclass(frozen=True)
class CorrectionFit:
    """A map from the observation to labels [N, coordinates]: the observation standardised
    (``clip((obs - mean) / scale)``), then ``layers`` ((weight, bias) pairs, ELU between them).
    One layer is a ridge fit, two a small MLP. ``z_clip`` > 0 bounds each standardised input to
    ±z_clip, so inputs far outside the labelled states (another skeleton's clips) cannot drive
    the correction without bound. ``probe_obs``: a few of the states it was fitted on."""

    mean: np.ndarray
    scale: np.ndarray
    layers: tuple
    probe_obs: np.ndarray
    z_clip: float = 0.0

    def standardised(self, obs: np.ndarray) -> np.ndarray:
        z = (np.asarray(obs, dtype=np.float64) - self.mean) / self.scale
        return np.clip(z, -self.z_clip, self.z_clip) if self.z_clip > 0 else z

    def predict(self, obs: np.ndarray) -> np.ndarray:
        h = self.standardised(obs)
        for i, (w, b) in enumerate(self.layers):
            h = h @ w + b
            if i < len(self.layers) - 1:
                h = np.where(h > 0, h, np.expm1(np.minimum(h, 0)))  # ELU
        return h

    @property
    def kind(self) -> str:
        return "ridge" if len(self.layers) == 1 else f"MLP {self.layers[0][0].shape[1]}"


def save_fit(fit: CorrectionFit, path: Path) -> None:
    arrays = {f"{k}{i}": v.astype(np.float32)  # an MLP's weights were trained in float32
              for i, pair in enumerate(fit.layers) for k, v in zip("wb", pair)}
    np.savez_compressed(path, mean=fit.mean, scale=fit.scale, probe_obs=fit.probe_obs,
                        **arrays)


def load_fit(path: Path, z_clip: float = 0.0) -> CorrectionFit:
    with np.load(path) as f:
        n = sum(1 for k in f.files if k.startswith("w"))
        layers = tuple((f[f"w{i}"].astype(np.float64), f[f"b{i}"].astype(np.float64))
                       for i in range(n))
        return CorrectionFit(f["mean"], f["scale"], layers, f["probe_obs"], z_clip)


def probe_states(x: np.ndarray, n: int = 64) -> np.ndarray:
    return x[np.linspace(0, len(x) - 1, min(n, len(x))).astype(int)].astype(np.float32)


def standardiser(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=np.float64)
    return x.mean(0), x.std(0) + 1e-6


def ridge_fit(x: np.ndarray, y: np.ndarray, lam: float = RIDGE_LAMBDA,
              z_clip: float = 0.0) -> CorrectionFit:
    """Ridge regression on standardised inputs, λ per state (so it does not scale with N)."""
    mean, scale = standardiser(x)
    ym = y.mean(0)
    z = (np.asarray(x, dtype=np.float64) - mean) / scale
    w = np.linalg.solve(z.T @ z + lam * len(z) * np.eye(z.shape[1]), z.T @ (y - ym))
    return CorrectionFit(mean, scale, ((w, ym),), probe_states(x), z_clip)


def label_parts(*folders: Path) -> list:
    """The folders' per-clip label files that hold any state, in the order of their names (so
    a fit of several folders equals the fit of one folder holding all their files); none at all
    is an error."""
    files = sorted((f for folder in folders for f in Path(folder).glob("*.npz")),
                   key=lambda f: f.name)
    parts = [np.load(f) for f in files]
    parts = [p for p in parts if len(p["t_s"])]
    if not parts:
        raise SystemExit(f"{', '.join(map(str, folders))}: no labels")
    return parts


def stacked(parts) -> tuple[np.ndarray, np.ndarray]:
    """The observations [states, obs] and labels [states, seeds, coordinates] of ``parts``."""
    return (np.concatenate([p["obs"] for p in parts]).astype(np.float64),
            np.concatenate([p["labels"] for p in parts]))


def distil_targets(folders: list, fits: list) -> tuple[np.ndarray, np.ndarray]:
    """The states of every folder and the stacked correction there, ``Σ gain × fit(obs)`` in
    label units: what one network must reproduce to replace the stack (each added fit makes the
    exported graph longer and its float32 parity worse)."""
    if not fits:
        raise SystemExit("--distil needs the stack to distil: one --correct FIT:GAIN or more")
    obs = np.concatenate([stacked(label_parts(Path(f)))[0] for f in folders])
    return obs, sum(gain * fit.predict(obs) for gain, fit in fits)


def parse_correction(spec: str, z_clip: float = 0.0) -> tuple[float, CorrectionFit]:
    """``DIR:GAIN`` -> (gain, the ridge fit of DIR's labels, seeds averaged); ``FIT.npz:GAIN``
    -> (gain, that saved fit)."""
    where, _, gain_text = spec.rpartition(":")
    try:
        gain = float(gain_text)
    except ValueError:
        gain = float("nan")
    if not where or not np.isfinite(gain):
        raise SystemExit(f"--correct {spec!r}: expected FOLDER:GAIN or FIT.npz:GAIN, GAIN a "
                         f"number")
    if where.endswith(".npz"):
        if not Path(where).is_file():
            raise SystemExit(f"--correct {spec!r}: no fit file {where}")
        return gain, load_fit(Path(where), z_clip)
    obs, labels = stacked(label_parts(Path(where)))
    return gain, ridge_fit(obs, labels.mean(1), z_clip=z_clip)


def correction_pd(fits: list, sigma: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """[N, nu] rad: the sum of ``gain × fit(obs) × σ`` on the sampled coordinates, 0 elsewhere."""
    sampled = sigma > 0
    out = np.zeros((len(obs), len(sigma)))
    for gain, fit in fits:
        out[:, sampled] += gain * fit.predict(obs) * sigma[sampled]
    return out


class CorrectedPolicy:
    """A policy whose PD targets get each fit × its gain × σ added on the sampled coordinates:
    a round of DAgger's loop."""

    def __init__(self, inner, fits: list, sigma: np.ndarray):
        self.inner, self.fits, self.sigma = inner, fits, sigma

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def act(self, obs: np.ndarray, base_ctrl: np.ndarray) -> np.ndarray:
        return (np.asarray(self.inner.act(obs, base_ctrl), dtype=np.float64)
                + correction_pd(self.fits, self.sigma, obs))
