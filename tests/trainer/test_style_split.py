"""The style split: whole styles and whole (content, style) groups held out, the CMU
clips a set of their own, and every user of a split leaving all held-out clips out of training."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest
from fixture_paths import DATA

from trainer.cli import main
from trainer.data import (
    BANDAI_NAME,
    HELDOUT_STYLES,
    held_out_names,
    load_clips,
    make_style_split,
    read_split,
    training_clips,
)

ROOT = Path(__file__).resolve().parents[2]
STYLE_SPLIT = ROOT / "trainer" / "splits" / "style_split.json"
SHARED = ROOT.parent / "shared" / "data"


def _group(name: str) -> tuple[str, str, str]:
    m = BANDAI_NAME.match(name)
    return name.split("_", 1)[0], m["content"], m["style"]


def _names(n_takes=3):
    return [f"dataset-2_{c}_{s}_{t:03d}" for c in ("run", "walk", "walk-turn-left")
            for s in ("active", "elderly", "masculine", "normal") for t in range(1, n_takes + 1)]


def test_style_split_holds_out_whole_styles_and_whole_groups():
    split = make_style_split(_names() + ["other_clip"], ["131_01"])
    held = set(split["heldout_styles"])
    assert held == {n for n in _names() if _group(n)[2] in ("elderly", "masculine")}
    val = split["validation"]
    # one whole group per remaining style, contents rotated: active -> run, normal -> walk
    assert sorted({_group(n) for n in val}) == [("dataset-2", "run", "active"),
                                               ("dataset-2", "walk", "normal")]
    assert Counter(_group(n) for n in val) == {g: 3 for g in {_group(n) for n in val}}
    assert "other_clip" in split["training"] and split["cmu"] == ["131_01"]
    sets = [set(split[k]) for k in ("training", "validation", "heldout_styles", "cmu")]
    assert sum(map(len, sets)) == len(set().union(*sets))  # disjoint
    assert make_style_split(list(reversed(_names()))) == make_style_split(_names())


def test_committed_style_split_is_disjoint_and_holds_out_whole_styles_and_groups():
    split = json.loads(STYLE_SPLIT.read_text())
    train, val, held = (set(split[k]) for k in ("training", "validation", "heldout_styles"))
    assert not (train & val or train & held or val & held)
    assert len(train) + len(val) + len(held) == 962 + 97
    assert split["counts"] == {k: len(split[k]) for k in split["counts"]}
    for ds, styles in HELDOUT_STYLES.items():  # every take of a held-out style is held out
        assert {n for n in train | val if n.startswith(ds) and _group(n)[2] in styles} == set()
        assert {_group(n)[2] for n in held if n.startswith(ds)} == set(styles)
    val_groups, train_groups = {_group(n) for n in val}, {_group(n) for n in train}
    assert not val_groups & train_groups  # whole groups, no take on both sides
    assert {c for d, c, _ in val_groups if d == "dataset-2"} == {
        "run", "walk", "walk-turn-left", "walk-turn-right"}  # every ds-2 content
    assert set(split["cmu"]) == {"131_01", "131_02", "07_01_cmu", "08_02_cmu", "09_11_cmu"}


@pytest.mark.skipif(not (SHARED / "bandai-namco-ds2").is_dir(), reason="no shared data")
def test_committed_style_split_is_what_the_split_command_writes(tmp_path):
    out = tmp_path / "style_split.json"
    assert main(["split", str(SHARED / "bandai-namco-ds2"), str(SHARED / "bandai-namco-ds1"),
                 "--by-style", "--cmu", str(SHARED / "cmu"), "--out", str(out)]) == 0
    made, committed = json.loads(out.read_text()), json.loads(STYLE_SPLIT.read_text())
    for key in ("training", "validation", "heldout_styles", "cmu", "rule", "counts"):
        assert made[key] == committed[key], key


def test_training_clips_leave_out_every_held_out_set(tmp_path):
    clips = load_clips(DATA / "bandai")
    names = list(clips.names)
    split = make_style_split(names)
    path = tmp_path / "split.json"
    path.write_text(json.dumps(split))
    kept = set(training_clips(clips, split=str(path)).names)
    assert kept == set(split["training"]) and not kept & held_out_names(read_split(path))
    assert {n for n in names if "elderly" in n} <= set(split["heldout_styles"])


def _fixture_style_split(tmp_path) -> Path:
    names = sorted(p.stem for p in (DATA / "bandai").glob("*.bvh"))
    path = tmp_path / "style_split.json"
    path.write_text(json.dumps(make_style_split(names, ["131_01", "07_01_cmu"])))
    return path


def test_kinematic_evaluate_reports_each_set_and_the_cmu_clips_on_their_own(tmp_path):
    split = _fixture_style_split(tmp_path)
    tiny = DATA / "kinematic" / "tiny_kinematic.onnx"
    assert main(["kinematic", "evaluate", "--model", str(tiny), "--data", str(DATA / "bandai"),
                 "--split", str(split), "--set", "heldout_styles", "validation",
                 "--cmu", str(DATA / "cmu"), "--out", str(tmp_path), "--train-log", "",
                 "--results-md", ""]) == 0
    res = json.loads((tmp_path / "metrics.json").read_text())["kinematic"]
    assert list(res["sets"]) == ["heldout_styles", "validation", "cmu"]
    assert res["sets"]["heldout_styles"]["clips"] == 3  # the three elderly walks
    assert res["sets"]["validation"]["clips"] == 1  # run_normal_001 (68 frames, >= 2 s)
    assert res["sets"]["cmu"]["clips"] == 2
    for ev in res["sets"].values():
        assert {"mpjpe_cm", "L2P", "L2Q", "skate_mm_per_frame", "jerk_m_per_s3"} <= set(
            ev["methods"]["model"])
        assert ev["methods"]["truth"]["jerk_m_per_s3"] > 0
    assert set(res["gates_issue_13"]) == set(res["sets"])


def test_physics_evaluate_takes_the_set_and_reports_the_cmu_clips_separately(tmp_path):
    split = _fixture_style_split(tmp_path)
    out = tmp_path / "ev"
    assert main(["evaluate", "--policy", "baseline", "--data", str(DATA / "bandai"), "--split",
                 str(split), "--set", "heldout_styles", "--max-clips", "1", "--cmu",
                 str(DATA / "cmu"), "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["split_set"] == "heldout_styles"
    assert "elderly" in m["policy"]["per_clip"][0]["clip"]
    assert m["cmu"]["policy"]["aggregate"]["clips"] == 1
    assert m["cmu"]["policy"]["per_clip"][0]["clip"] == "131_01"  # the one >= 3 s


def test_a_model_trained_on_dataset_1_too_says_so_in_its_licence_note():
    from trainer.kinematic.export import LICENCE_NOTE, licence_note

    assert licence_note(["dataset-2_walk_normal_001"]) == LICENCE_NOTE
    assert "Datasets 1 and 2" in licence_note(["dataset-2_walk_normal_001",
                                               "dataset-1_bow_normal_001"])


def test_the_fixture_clips_are_tagged_by_the_style_split_in_their_readme():
    split = json.loads(STYLE_SPLIT.read_text())
    tag = {"training": "training", "heldout_styles": "**held-out style**"}
    rows = [line.split("|") for line in (DATA / "bandai" / "README.md").read_text().splitlines()
            if line.startswith("| `dataset-")]
    fixtures = sorted(p.stem for p in (DATA / "bandai").glob("*.bvh"))
    assert sorted(r[1].strip().strip("`")[:-4] for r in rows) == fixtures
    for r in rows:
        name = r[1].strip().strip("`")[:-4]
        (where,) = [k for k in ("training", "validation", "heldout_styles") if name in split[k]]
        assert r[4].strip() == tag[where], name
    assert sum("elderly" in n for n in split["heldout_styles"] if n in fixtures) == 3
