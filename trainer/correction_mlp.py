"""A small MLP fit of DAgger's labels (``trainer.correction``): with a thousand labels or more
it explains more of them on held-out clips than the ridge map (training log)."""

from __future__ import annotations

import numpy as np
import torch

from .correction import CorrectionFit, probe_states, standardiser


def fit_mlp(x: np.ndarray, y: np.ndarray, hidden: int = 64, epochs: int = 200,
            weight_decay: float = 0.1, input_dropout: float = 0.2, seed: int = 0,
            batch: int = 64) -> CorrectionFit:
    """standardise -> dropout (training only) -> Linear(hidden) -> ELU -> Linear, AdamW, MSE;
    deterministic per seed on one thread."""
    mean, scale = standardiser(x)
    z = torch.tensor((np.asarray(x, dtype=np.float64) - mean) / scale, dtype=torch.float32)
    target = torch.tensor(y, dtype=torch.float32)
    torch.manual_seed(seed)
    net = torch.nn.Sequential(torch.nn.Dropout(input_dropout), torch.nn.Linear(z.shape[1], hidden),
                              torch.nn.ELU(), torch.nn.Linear(hidden, target.shape[1]))
    opt = torch.optim.AdamW(net.parameters(), 1e-3, weight_decay=weight_decay)
    for _ in range(epochs):
        perm = torch.randperm(len(z))
        for i in range(0, len(z), batch):
            b = perm[i:i + batch]
            opt.zero_grad()
            torch.mean((net(z[b]) - target[b]) ** 2).backward()
            opt.step()
    layers = tuple((lin.weight.detach().double().numpy().T.copy(),
                    lin.bias.detach().double().numpy().copy()) for lin in (net[1], net[3]))
    return CorrectionFit(mean, scale, layers, probe_states(x))


def distil_mlp(x: np.ndarray, y: np.ndarray, seed: int = 0) -> CorrectionFit:
    """One network for a stack of fits (``correction.distil_targets``): the targets are exact,
    so no dropout and little decay, and twice the width and epochs of a label fit (training
    log: R² 0.98 on 5,062 states of six rounds, and the stack's validation falls)."""
    return fit_mlp(x, y, hidden=128, epochs=400, weight_decay=0.01, input_dropout=0.0,
                   seed=seed)
