"""Config files (typos rejected, shipped configs load), the clip cache and the data split."""

from __future__ import annotations

import json
import shutil
from collections import Counter

import numpy as np
import pytest
from fixture_paths import CMU_FBX
from trainer_helpers import BANDAI, CONFIGS, ROOT, WALK, run_cli, tiny_config

from blender_addon.core.clip import load_bvh_clip
from trainer.config import config_to_toml, load_config
from trainer.data import load_cache, make_split, retarget_folder, save_cache
from trainer.errors import ConfigError, DataError


def test_config_typo_names_the_key_and_the_known_ones(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text("[env]\nnum_env = 8\n")
    with pytest.raises(ConfigError, match=r"unknown key env\.num_env; known keys of \[env\]: "
                                          r"data, .*num_envs"):
        load_config(path)


def test_config_unknown_table_and_wrong_type_are_rejected(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[envs]\nnum_envs = 8\n")
    with pytest.raises(ConfigError, match=r"unknown table \[envs\]; known tables: env, policy"):
        load_config(path)
    path.write_text('[ppo]\nlearning_rate = "fast"\n')
    with pytest.raises(ConfigError, match="ppo.learning_rate: expected a number"):
        load_config(path)
    path.write_text('[env]\naction_mode = "relative"\n')
    with pytest.raises(ConfigError, match="accepted: residual, absolute"):
        load_config(path)


def test_shipped_configs_load_with_their_documented_choices():
    default = load_config(CONFIGS / "default.toml")
    assert default.env.key_interval_s == (1.0, 1.0) and default.env.pushes
    assert default.env.observation == "keys" and default.ppo.schedule == "fixed"
    assert load_config(CONFIGS / "tracking.toml").env.observation == "tracking"
    tiny = load_config(CONFIGS / "tiny.toml")
    assert tiny.env.data == str(WALK) and not tiny.env.pushes


def test_paths_in_a_config_are_relative_to_its_file_unless_absolute(tmp_path):
    (tmp_path / "sub").mkdir()
    path = tmp_path / "sub" / "c.toml"
    path.write_text('[env]\ndata = "../d.npz"\nsplit = "s.json"\n'
                    f'kinematic_model = "{tmp_path / "abs.onnx"}"\n')
    env = load_config(path).env
    assert env.data == str(tmp_path / "d.npz") and env.split == str(tmp_path / "sub" / "s.json")
    assert env.kinematic_model == str(tmp_path / "abs.onnx")
    path.write_text('[env]\nkinematic_model = "m.onnx"\n')
    env = load_config(path).env
    assert env.kinematic_model == str(tmp_path / "sub" / "m.onnx") and env.split == ""


def test_config_survives_a_round_trip_through_toml(tmp_path):
    cfg = load_config(tiny_config(tmp_path / "a.toml", env={"key_interval_s": [0.5, 2.0]}))
    (tmp_path / "b.toml").write_text(config_to_toml(cfg))
    assert load_config(tmp_path / "b.toml") == cfg


def test_cli_config_typo_exits_2_with_one_line(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text("[run]\nsed = 3\n")
    r = run_cli("train", "--config", str(path), "--out", str(tmp_path / "run"))
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "unknown key run.sed" in r.stderr


def test_prepare_caches_real_clips_and_reports_skipped_ones(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    for name in ("dataset-2_walk_normal_001.bvh", "dataset-2_run_normal_001.bvh"):
        shutil.copy(BANDAI / name, data / name)
    (data / "broken.bvh").write_text("HIERARCHY\nROOT Hips\n{\n")
    clips = retarget_folder(data, "auto")
    assert clips.names == ("dataset-2_run_normal_001", "dataset-2_walk_normal_001")
    assert clips.skipped[0][0] == "broken.bvh" and "BvhError" in clips.skipped[0][1]
    save_cache(clips, tmp_path / "c.npz")
    back = load_cache(tmp_path / "c.npz")
    assert back.names == clips.names
    for a, b in zip(back.local_quat_wxyz, clips.local_quat_wxyz):
        assert a.shape == b.shape and np.max(np.abs(a - b)) < 1e-6  # float32 storage
    with np.load(tmp_path / "c.npz", allow_pickle=False) as z:  # no pickled objects inside
        assert z["names"].dtype.kind == "U"


def test_prepare_drops_a_leading_bind_pose(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    shutil.copy(CMU_FBX, data / CMU_FBX.name)
    clips = retarget_folder(data, "auto")
    # the file's 120 fps from its second frame, at 30 fps: one frame fewer than from its first
    full = load_bvh_clip(CMU_FBX).clip
    assert full.fps == 120.0 and full.bind_pose_frames() == 1
    assert len(clips.root_pos_m[0]) == int(np.floor((full.num_frames - 2) / 4 + 1e-6)) + 1


def test_prepare_cli_reports_an_empty_data_folder(tmp_path):
    (tmp_path / "empty").mkdir()
    r = run_cli("prepare", str(tmp_path / "empty"), "--out", str(tmp_path / "c.npz"))
    assert r.returncode == 2 and "holds no .bvh files" in r.stderr
    assert not (tmp_path / "c.npz").exists()


def test_prepare_cli_reports_an_unmappable_rig(tmp_path):
    text = WALK.read_text()
    import re

    names = sorted(set(re.findall(r"(?:ROOT|JOINT) (\S+)", text)), key=len, reverse=True)
    for i, n in enumerate(names):  # every bone renamed: nothing identifies head, hands, feet
        text = re.sub(rf"\b{re.escape(n)}\b", f"bone{i:02d}", text)
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "odd.bvh").write_text(text)
    r = run_cli("prepare", str(tmp_path / "data"), "--out", str(tmp_path / "c.npz"))
    assert r.returncode == 2
    assert "no usable clip" in r.stderr and "RigMappingError" in r.stderr


def test_split_puts_every_fifth_take_of_each_content_and_style_in_validation():
    names = [f"dataset-2_walk_normal_{i:03d}" for i in range(1, 11)]
    names += [f"dataset-2_run_happy_{i:03d}" for i in (3, 1, 2, 7, 5, 9)]
    split = make_split(names + ["other_clip"])
    assert split["validation"] == ["dataset-2_run_happy_007", "dataset-2_walk_normal_005",
                                   "dataset-2_walk_normal_010"]
    assert "other_clip" in split["training"]
    assert make_split(list(reversed(names))) == make_split(names)


def test_shipped_split_has_every_content_and_style_on_both_sides():
    split = json.loads((ROOT / "trainer" / "splits" / "bandai_split.json").read_text())
    val, train = set(split["validation"]), set(split["training"])
    assert not val & train and len(val) + len(train) == 962

    def groups(names):
        return Counter(n.rsplit("_", 1)[0] for n in names)

    assert set(groups(val)) == set(groups(train)) and len(groups(train)) == 28


def test_missing_cache_is_a_data_error(tmp_path):
    from trainer.data import load_clips

    with pytest.raises(DataError, match="does not exist"):
        load_clips(tmp_path / "nope.npz")


def test_each_kept_checkpoints_config_rebuilds_the_models_and_ppo_it_was_trained_with():
    # a checkpoint's toml must name what it trained with: a later change of the trainer's
    # defaults must not change (or break) a resumed run
    from trainer.checkpoint import load_checkpoint

    checkpoints = ROOT / "trainer" / "checkpoints"
    kept = sorted(checkpoints.glob("*_it*.pt"))
    assert kept
    for pt in kept:
        stored = load_checkpoint(pt)["config"]
        cfg = load_config(checkpoints / (pt.name.rsplit("_it", 1)[0] + ".toml"))
        for section, names in (("ppo", ("num_steps_per_env", "num_learning_epochs",
                                        "num_mini_batches")),
                               ("policy", ("encoder_dims", "latent_dim", "decoder_dims",
                                           "critic_dims")),
                               ("env", ("num_envs", "observation", "reference"))):
            for name in names:
                want = stored[section][name]
                got = getattr(getattr(cfg, section), name)
                same = (tuple(got) == tuple(want) if isinstance(want, (list, tuple))
                        else got == want)
                assert same, f"{pt.name}: {section}.{name} {got} != {want}"
