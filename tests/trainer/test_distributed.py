"""Two local processes (torchrun, gloo on the CPU) train together and write one checkpoint."""

from __future__ import annotations

import os
import subprocess
import sys

import torch
from trainer_helpers import ROOT, tiny_config


def test_two_process_torchrun_trains_and_writes_one_checkpoint(tmp_path):
    cfg = tiny_config(tmp_path / "tiny.toml", env={"num_envs": 8, "threads": 1},
                      run={"tensorboard": False, "save_interval": 100})
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "trainer", "train", "--config", str(cfg), "--out", str(out),
           "--iterations", "2", "--quiet"]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=400)
    assert r.returncode == 0, r.stderr[-3000:]
    files = sorted(p.name for p in out.glob("*.pt"))
    assert files == ["last.pt", "model_2.pt"]  # rank 0 only; no per-rank copies
    state = torch.load(out / "last.pt", weights_only=True)
    assert state["iteration"] == 2
    # rsl_rl's gradient all-reduce kept both processes' models identical
    assert state["distributed"] == {"world_size": 2, "param_spread": 0.0}
    # the batch of every iteration counts both processes' characters
    assert all(row["steps"] == 2 * 8 * 32 for row in state["history"])
