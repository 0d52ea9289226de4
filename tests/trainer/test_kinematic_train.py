"""The kinematic trainer: the net starts as slerp, its pose maths match the core's, training
lowers the loss, the ONNX export matches torch, the training windows match the runner's."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import onnx
import pytest
import torch
from fixture_paths import BANDAI_10S, BANDAI_WALK

from blender_addon.core.clip import load_bvh_clip
from blender_addon.core.defaults import default_humanoid
from blender_addon.core.keyframes import keys_every
from blender_addon.core.kinematic_model import (
    FEATURE_DIM,
    KEYS_INPUT,
    OUTPUT_NAMES,
    TAU_INPUT,
    KinematicSpec,
    compose,
    key_windows,
)
from blender_addon.core.kinematics import forward_kinematics
from trainer.data import ClipSet
from trainer.kinematic.config import ModelConfig, TrainConfig
from trainer.kinematic.export import export_net, parity
from trainer.kinematic.net import KinematicNet
from trainer.kinematic.net import compose as torch_compose
from trainer.kinematic.net import forward_kinematics as torch_fk
from trainer.kinematic.train import run_train, to_torch
from trainer.kinematic.windows import MIRROR_JOINTS, WindowSampler, mirror

torch.set_num_threads(1)
SKELETON = default_humanoid().skeleton


def _clips(*paths) -> ClipSet:
    clips = [load_bvh_clip(p).clip.on_skeleton(SKELETON).resampled(30) for p in paths]
    return ClipSet(tuple(c.name for c in clips), tuple(c.root_pos_m for c in clips),
                   tuple(c.local_quat_wxyz for c in clips))


@pytest.fixture(scope="module")
def walk():
    return _clips(BANDAI_WALK)


def _net(hidden=32, scale=0.05, seed=0) -> KinematicNet:
    torch.manual_seed(seed)
    net = KinematicNet(ModelConfig(hidden=hidden, layers=2), torch.zeros(FEATURE_DIM),
                       torch.ones(FEATURE_DIM))
    torch.nn.init.normal_(net.head.weight, std=scale)
    return net.eval()


def test_untrained_net_is_exactly_the_keys_interpolation(walk):
    net = KinematicNet(ModelConfig(hidden=16, layers=1), torch.zeros(FEATURE_DIM),
                       torch.ones(FEATURE_DIM))
    b = to_torch(WindowSampler(walk, SKELETON).sample(np.random.default_rng(0), 8, 30, (15, 60)))
    rot, root, _ = net(b["features"], b["tau"])
    assert torch.count_nonzero(rot) == 0 and torch.count_nonzero(root) == 0


def test_torch_pose_maths_match_the_cores_numpy_compose_and_forward_kinematics():
    rng = np.random.default_rng(3)
    base_root = rng.normal(size=(5, 3))
    base_rot = rng.normal(size=(5, 21, 4))
    base_rot /= np.linalg.norm(base_rot, axis=-1, keepdims=True)
    root_res, rot_res = rng.normal(size=(5, 3)) * 0.1, rng.normal(size=(5, 21, 3)) * 0.5
    root_np, rot_np = compose(base_root, base_rot, np.zeros(5), root_res, rot_res)
    _, pos_np = forward_kinematics(SKELETON, root_np, rot_np)
    t = lambda a: torch.from_numpy(a)  # noqa: E731
    root_t, rot_t = torch_compose(t(base_root), t(base_rot), t(root_res), t(rot_res))
    pos_t = torch_fk(t(SKELETON.offsets_m), root_t, rot_t)
    sign = np.sign(np.sum(rot_t.numpy() * rot_np, axis=-1, keepdims=True))
    assert np.abs(rot_t.numpy() * sign - rot_np).max() < 1e-9
    assert np.abs(pos_t.numpy() - pos_np).max() < 1e-9


def test_training_windows_have_the_runners_features_for_keys_every_second(walk):
    clip = load_bvh_clip(BANDAI_WALK).clip.on_skeleton(SKELETON)
    keys = keys_every(clip, 1.0)
    want, _, _ = key_windows(keys)
    k0 = np.arange(keys.num_frames - 1) * 30
    space = np.stack([np.where(k0 > 0, 30, 0), np.where(k0 + 60 <= clip.num_frames - 1, 30, 0)],
                     axis=1)
    got = WindowSampler(walk, SKELETON).batch(np.zeros_like(k0), k0, 30, space).features
    assert got.shape == want.shape == (keys.num_frames - 1, FEATURE_DIM)
    assert np.abs(got - want).max() < 1e-5


def test_mirroring_reflects_the_joint_positions_and_swaps_left_and_right(walk):
    root, rot = walk.root_pos_m[0][:40], walk.local_quat_wxyz[0][:40]
    _, pos = forward_kinematics(SKELETON, root, rot)
    _, pos_m = forward_kinematics(SKELETON, *mirror(root, rot))
    want = pos[:, MIRROR_JOINTS] * [1.0, -1.0, 1.0]
    assert np.abs(pos_m - want).max() < 1e-4  # the skeleton is symmetric to a few µm
    assert np.abs(pos_m - pos).max() > 0.05  # and the walk itself is not


def test_a_short_run_on_one_fixture_clip_lowers_the_loss_well_below_slerps(walk, tmp_path):
    cfg = TrainConfig(out=str(tmp_path), steps=80, batch=32, lr=3e-3, warmup=10, eval_every=40,
                      threads=1)
    log = run_train(cfg, ModelConfig(hidden=64, layers=2), log=lambda *_: None,
                    clips=(walk, walk))
    first, last = log["history"][0], log["history"][-1]
    assert first["step"] == 0 and last["step"] == 80
    assert last["val"]["total"] < 0.7 * first["val"]["total"]
    assert last["val"]["pos"] < first["val"]["pos"]
    assert (tmp_path / "model.pt").is_file()


def test_export_passes_the_checker_keeps_the_names_and_matches_torch_on_real_gaps(tmp_path):
    clips = _clips(BANDAI_10S)
    net = _net()
    spec = KinematicSpec.for_skeleton(SKELETON)
    path = export_net(net, spec, tmp_path / "k.onnx")
    model = onnx.load(str(path))
    onnx.checker.check_model(model)
    assert [i.name for i in model.graph.input] == [KEYS_INPUT, TAU_INPUT]
    assert [o.name for o in model.graph.output] == list(OUTPUT_NAMES)
    b = WindowSampler(clips, SKELETON).sample(np.random.default_rng(1), 64, 45, (15, 60))
    assert parity(net, path, b.features, b.tau) <= 1e-4
    # the net is not trivially zero: the parity above compared real outputs
    with torch.no_grad():
        rot, _, _ = net(torch.from_numpy(b.features), torch.from_numpy(b.tau).float())
    assert float(rot.abs().max()) > 1e-2


class _Stop(Exception):
    pass


def _stop_at(step):
    def log(line):
        if isinstance(line, str) and line.startswith("{") and f'"step": {step},' in line:
            raise _Stop
    return log


def test_a_run_resumed_from_its_checkpoint_ends_with_the_uninterrupted_runs_weights(walk,
                                                                                   tmp_path):
    cfg = TrainConfig(out=str(tmp_path / "full"), steps=30, batch=16, lr=3e-3, warmup=5,
                      eval_every=15, checkpoint_every=10, threads=1)
    model_cfg = ModelConfig(hidden=32, layers=2)
    full = run_train(cfg, model_cfg, log=lambda *_: None, clips=(walk, walk))
    part = replace(cfg, out=str(tmp_path / "part"))
    with pytest.raises(_Stop):  # interrupted at step 15: its last checkpoint is step 10's
        run_train(part, model_cfg, log=_stop_at(15), clips=(walk, walk))
    resumed = run_train(part, model_cfg, log=lambda *_: None, clips=(walk, walk),
                        resume=tmp_path / "part" / "last.pt")
    assert resumed["resumed_at_step"] == 10
    a = torch.load(tmp_path / "full" / "model.pt", weights_only=True)["state_dict"]
    b = torch.load(tmp_path / "part" / "model.pt", weights_only=True)["state_dict"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert [r["step"] for r in resumed["history"]] == [r["step"] for r in full["history"]]
    assert resumed["history"][-1]["val"] == full["history"][-1]["val"]
    assert float(a["head.weight"].abs().max()) > 0  # it trained: the head left zero


def test_clearance_loss_is_the_gap_peak_height_error_of_each_foot_joint(walk):
    """Untrained, the net is the keys' interpolation, whose swing feet stay low: the clearance
    term is the mean |highest point over the gap| error of the foot joints, counted in the
    total with its weight."""
    from trainer.kinematic.train import losses
    from trainer.kinematic.windows import CONTACT_IDX

    batch = WindowSampler(walk, SKELETON).sample(np.random.default_rng(1), 16, 30, (15, 60))
    b = to_torch(batch)
    net = KinematicNet(ModelConfig(hidden=16, layers=1), torch.zeros(FEATURE_DIM),
                       torch.ones(FEATURE_DIM))
    offsets = torch.from_numpy(SKELETON.offsets_m).float()
    planted = torch.zeros(len(CONTACT_IDX))
    with torch.no_grad():
        on = losses(net, b, offsets, planted, TrainConfig(w_clearance=2.0))
        off = losses(net, b, offsets, planted, TrainConfig(w_clearance=0.0))
    n, f = batch.base_root.shape[:2]
    _, pos = forward_kinematics(SKELETON, batch.base_root.reshape(-1, 3),
                                batch.base_rot.reshape(n * f, -1, 4))
    peak = pos.reshape(n, f, -1, 3)[:, :, CONTACT_IDX, 2].max(axis=1)
    want = np.abs(peak - batch.gt_pos[:, :, CONTACT_IDX, 2].max(axis=1)).mean()
    assert float(on["clearance"]) == pytest.approx(want, abs=1e-4)
    assert want > 0.01  # slerp's swing feet are centimetres too low
    assert "clearance" not in off
    assert float(on["total"] - off["total"]) == pytest.approx(2.0 * want, abs=2e-4)
