"""Shared helpers of the trainer tests: configs derived from tiny.toml, CLI runs."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "trainer" / "configs"
BANDAI = ROOT / "tests" / "data" / "bandai"
WALK = BANDAI / "dataset-2_walk_normal_001.bvh"


def tiny_config(path: Path, **sections) -> Path:
    """tiny.toml with ``sections`` ({"env": {...}, ...}) merged in, written to ``path``."""
    from trainer.config import config_from_dict, config_to_toml

    raw = tomllib.loads((CONFIGS / "tiny.toml").read_text())
    for name, values in sections.items():
        raw.setdefault(name, {}).update(values)
    cfg = config_from_dict(raw, CONFIGS)
    path.write_text(config_to_toml(cfg))
    return path


def run_cli(*args: str, timeout: float = 300, env: dict | None = None
            ) -> subprocess.CompletedProcess:
    """``python -m trainer ARGS`` in a subprocess from the repository root (``env``: variables
    to set, None to unset)."""
    full_env = {**os.environ, "PYTHONPATH": str(ROOT), **(env or {})}
    full_env = {k: v for k, v in full_env.items() if v is not None}
    return subprocess.run([sys.executable, "-m", "trainer", *args], cwd=ROOT, env=full_env,
                          capture_output=True, text=True, timeout=timeout)


def train_tiny(run_dir: Path, iterations: int, **sections):
    """Train the tiny config in-process; returns (trainer, history). No TensorBoard."""
    from trainer.config import load_config
    from trainer.runner import Trainer, make_env

    run_dir.mkdir(parents=True, exist_ok=True)
    sections.setdefault("run", {}).setdefault("tensorboard", False)
    cfg = load_config(tiny_config(run_dir / "tiny.toml", **sections))
    env = make_env(cfg)
    trainer = Trainer(env, cfg, run_dir, quiet=True)
    history = trainer.learn(iterations)
    env.close()
    return trainer, history
