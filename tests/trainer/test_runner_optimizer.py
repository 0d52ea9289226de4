"""The trainer's Adam is rsl_rl's (same parameters and settings) in torch's multi-tensor form,
step for step the same arithmetic as the per-tensor loop torch picks on the CPU."""

from __future__ import annotations

import torch

from trainer.runner import multi_tensor_adam


def _params(seed: int) -> list[torch.nn.Parameter]:
    g = torch.Generator().manual_seed(seed)
    return [torch.nn.Parameter(torch.randn(shape, generator=g))
            for shape in ((64, 33), (64,), (7, 64), (7,))]


def test_multi_tensor_adam_steps_exactly_as_the_per_tensor_adam():
    loop_params, multi_params = _params(0), _params(0)
    loop = torch.optim.Adam(loop_params, lr=3e-3, betas=(0.8, 0.95), eps=1e-6, foreach=False)
    multi = multi_tensor_adam(torch.optim.Adam(multi_params, lr=3e-3, betas=(0.8, 0.95),
                                               eps=1e-6, foreach=False))
    assert multi.param_groups[0]["foreach"] is True
    g = torch.Generator().manual_seed(1)
    for _ in range(6):
        grads = [torch.randn(p.shape, generator=g) for p in loop_params]
        for params, opt in ((loop_params, loop), (multi_params, multi)):
            for p, grad in zip(params, grads):
                p.grad = grad.clone()
            opt.step()
    for a, b in zip(loop_params, multi_params):
        assert torch.equal(a, b)
    assert not torch.equal(loop_params[0], _params(0)[0])  # the steps moved the parameters


def test_the_trainer_optimises_every_actor_and_critic_parameter(tmp_path):
    from trainer_helpers import train_tiny

    trainer, _ = train_tiny(tmp_path / "run", 1)
    opt = trainer.alg.optimizer
    held = {id(p) for group in opt.param_groups for p in group["params"]}
    wanted = {id(p) for m in (trainer.alg.actor, trainer.alg.critic) for p in m.parameters()}
    assert held == wanted
    assert all(group["foreach"] for group in opt.param_groups)
    assert opt.state  # it stepped
