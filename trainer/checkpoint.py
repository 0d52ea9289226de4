"""Checkpoints as plain tensors, dicts, lists and numbers: they load with
``torch.load(path, weights_only=True)``, so opening one never runs pickled code.

Contents: ``format``, ``iteration`` (completed PPO iterations), ``config`` (the TrainConfig as a
dict), ``actor`` / ``critic`` / ``optimizer`` state dicts (the normalisers are buffers of the
models), ``learning_rate``, ``rng`` (torch's state), ``env`` (the environment's episodes, numpy
random state and failure statistics) and ``history`` (one dict of figures per iteration).
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from .errors import CheckpointError

FORMAT = "physics_inbetween.trainer/1"
REQUIRED = ("iteration", "config", "actor", "critic", "optimizer", "rng", "env")


def save_checkpoint(path: str | Path, state: dict) -> Path:
    """Write atomically (temp file + rename), so an interrupted save leaves the old file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save({"format": FORMAT, **state}, tmp)
    os.replace(tmp, path)
    return path


def load_checkpoint(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        state = torch.load(path, weights_only=True, map_location="cpu")
    except Exception as exc:  # torch raises UnpicklingError, RuntimeError, EOFError, ...
        first = " ".join(str(exc).split())[:160]
        raise CheckpointError(f"checkpoint {path} is corrupt or not a trainer checkpoint "
                              f"({type(exc).__name__}: {first})") from exc
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {path} is not a Physics In-between trainer checkpoint "
                              f"(expected format {FORMAT!r})")
    missing = [k for k in REQUIRED if k not in state]
    if missing:
        raise CheckpointError(f"checkpoint {path} lacks {', '.join(missing)}")
    return state
