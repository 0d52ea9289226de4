"""Mocap for training: BVH folders retargeted once onto the default humanoid, cached as .npz.

A cache holds every clip on the default humanoid's skeleton at 30 fps: ``names`` [C] (str),
``lengths`` [C], ``root_pos_m`` [F, 3] and ``local_quat_wxyz`` [F, J, 4] (float32, clips end to
end), with the humanoid hash it was made for. It is read with ``allow_pickle=False``.
The train/validation split groups Bandai-Namco names by content and style; the style split
(``make_style_split``) holds out whole styles and whole (content, style) groups.
No torch here.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import DataError

CONTROL_FPS = 30
BANDAI_NAME = re.compile(r"^dataset-\d+_(?P<content>.+)_(?P<style>[^_]+)_(?P<take>\d+)$")
VALIDATION_EVERY = 5  # every 5th take id of each content+style goes to validation
# The style split (trainer/splits/style_split.json): whole styles no model trains on, and how
# many whole (content, style) groups of each remaining style go to validation, per dataset.
HELDOUT_STYLES = {"dataset-2": ("elderly", "masculine"), "dataset-1": ("old", "proud")}
VALIDATION_GROUPS_PER_STYLE = {"dataset-2": 1, "dataset-1": 2}


@dataclass(frozen=True)
class ClipSet:
    """Clips on the default humanoid at 30 fps. ``root_pos_m[i]`` [T_i, 3]; ``local_quat_wxyz[i]``
    [T_i, J, 4]."""

    names: tuple[str, ...]
    root_pos_m: tuple[np.ndarray, ...]
    local_quat_wxyz: tuple[np.ndarray, ...]
    skipped: tuple[tuple[str, str], ...] = ()

    def __len__(self) -> int:
        return len(self.names)

    def select(self, names) -> ClipSet:
        names = list(names)
        index = {n: i for i, n in enumerate(self.names)}
        missing = [n for n in names if n not in index]
        if missing:
            raise DataError(f"clips not in the data: {', '.join(missing[:5])}"
                            f"{' ...' if len(missing) > 5 else ''}; the data has "
                            f"{len(self.names)} clips, e.g. {', '.join(self.names[:3])}")
        ids = [index[n] for n in names]
        return ClipSet(tuple(names), tuple(self.root_pos_m[i] for i in ids),
                       tuple(self.local_quat_wxyz[i] for i in ids), self.skipped)

    def total_frames(self) -> int:
        return int(sum(len(r) for r in self.root_pos_m))


def _bvh_files(folder: Path, recursive: bool = False) -> list[Path]:
    if not folder.is_dir():
        raise DataError(f"data folder {folder} does not exist")
    found = folder.rglob("*") if recursive else folder.iterdir()
    files = sorted(p for p in found if p.suffix.lower() == ".bvh" and p.is_file())
    if not files:
        raise DataError(f"data folder {folder} holds no .bvh files")
    return files


def retarget_folder(folder: str | Path, rig: str = "auto", min_frames: int = 31,
                    progress: Callable | None = None, recursive: bool = False) -> ClipSet:
    """Every BVH in ``folder`` (and its subfolders if ``recursive``) on the default humanoid at
    30 fps, without a leading exported bind pose (``Motion.bind_pose_frames``: CMU's
    FBX exports start with the T-pose); unreadable or unmappable clips are skipped with the
    reason. Raises :class:`DataError` if none is usable."""
    from blender_addon.core.bvh import BvhError
    from blender_addon.core.clip import load_bvh_clip
    from blender_addon.core.defaults import default_humanoid
    from blender_addon.core.keyframes import KeyframeError
    from blender_addon.core.motion import without_bind_pose
    from blender_addon.core.rig_names import RigMappingError

    target = default_humanoid().skeleton
    files = _bvh_files(Path(folder), recursive)
    names, roots, rots, skipped = [], [], [], []
    for path in (progress(files) if progress else files):
        try:
            clip = without_bind_pose(load_bvh_clip(path, rig=rig).clip)
            clip = clip.on_skeleton(target).resampled(CONTROL_FPS)
        except (BvhError, RigMappingError, KeyframeError, ValueError, OSError) as exc:
            skipped.append((path.name, f"{type(exc).__name__}: {' '.join(str(exc).split())}"))
            continue
        if clip.num_frames < min_frames:
            skipped.append((path.name, f"too short: {clip.num_frames} frames at 30 fps, "
                                       f"need {min_frames}"))
            continue
        names.append(path.stem)
        roots.append(clip.root_pos_m)
        rots.append(clip.local_quat_wxyz)
    if not names:
        why = "; ".join(f"{n}: {r}" for n, r in skipped[:3])
        raise DataError(f"no usable clip in {folder} ({len(skipped)} skipped): {why}")
    return ClipSet(tuple(names), tuple(roots), tuple(rots), tuple(skipped))


def concat(sets) -> ClipSet:
    """Several clip sets as one (names must stay unique)."""
    sets = list(sets)
    names = tuple(n for c in sets for n in c.names)
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise DataError(f"clip names occur in more than one source: {', '.join(dup[:5])}")
    return ClipSet(names, tuple(r for c in sets for r in c.root_pos_m),
                   tuple(q for c in sets for q in c.local_quat_wxyz),
                   tuple(s for c in sets for s in c.skipped))


def retarget_folders(folders, rig: str = "auto", progress: Callable | None = None) -> ClipSet:
    """``retarget_folder`` of each folder, end to end (e.g. Bandai-Namco datasets 1 and 2)."""
    return concat(retarget_folder(f, rig, progress=progress) for f in folders)


def save_cache(clips: ClipSet, path: str | Path) -> None:
    from blender_addon.core.defaults import default_humanoid

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        path, names=np.array(clips.names, dtype=str),
        lengths=np.array([len(r) for r in clips.root_pos_m], dtype=np.int64),
        root_pos_m=np.concatenate(clips.root_pos_m).astype(np.float32),
        local_quat_wxyz=np.concatenate(clips.local_quat_wxyz).astype(np.float32),
        humanoid_hash=np.array(default_humanoid().model_hash), fps=np.array(CONTROL_FPS))


def load_cache(path: str | Path) -> ClipSet:
    from blender_addon.core.defaults import default_humanoid

    try:
        with np.load(path, allow_pickle=False) as z:
            names = [str(n) for n in z["names"]]
            lengths = z["lengths"]
            root = z["root_pos_m"].astype(np.float64)
            rot = z["local_quat_wxyz"].astype(np.float64)
            made_for = str(z["humanoid_hash"])
    except (OSError, ValueError, KeyError) as exc:
        raise DataError(f"{path} is not a clip cache written by `trainer prepare`: {exc}") from exc
    if made_for != default_humanoid().model_hash:
        raise DataError(f"cache {path} was made for humanoid {made_for}, this build simulates "
                        f"{default_humanoid().model_hash}; run `trainer prepare` again")
    cuts = np.cumsum(lengths)[:-1]
    return ClipSet(tuple(names), tuple(np.split(root, cuts)), tuple(np.split(rot, cuts)))


def load_clips(source: str | Path, rig: str = "auto", progress: Callable | None = None
               ) -> ClipSet:
    """A cache (.npz), a folder of BVH files, or one BVH file."""
    source = Path(source)
    if source.suffix == ".npz":
        if not source.is_file():
            raise DataError(f"clip cache {source} does not exist (make it with `trainer "
                            "prepare DATA_DIR --out CACHE`)")
        return load_cache(source)
    if source.suffix.lower() == ".bvh":
        if not source.is_file():
            raise DataError(f"BVH file {source} does not exist")
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            (Path(tmp) / source.name).symlink_to(source.resolve())
            return retarget_folder(tmp, rig)
    return retarget_folder(source, rig, progress=progress)


def load_cmu(source: str | Path, progress: Callable | None = None) -> ClipSet:
    """The cross-dataset test set: a cache (.npz), or every BVH in a folder and its subfolders
    (any rig the core maps, e.g. ../shared/data/cmu: 131_01, 131_02 and bvh-from-fbx/*)."""
    source = Path(source)
    if source.suffix == ".npz":
        return load_clips(source)
    return retarget_folder(source, "auto", progress=progress, recursive=True)


# -- train / validation split ----------------------------------------------------------------
def make_split(names) -> dict:
    """Deterministic split by take id within each content+style: the takes of a group sorted
    by id, every 5th (positions 4, 9, ...) to validation. Names that do not parse as
    Bandai-Namco names go to training."""
    groups: dict[tuple[str, str], list[tuple[int, str]]] = {}
    training = []
    for n in sorted(set(names)):
        m = BANDAI_NAME.match(n)
        if m is None:
            training.append(n)
            continue
        groups.setdefault((m["content"], m["style"]), []).append((int(m["take"]), n))
    validation = []
    for members in groups.values():
        for i, (_, n) in enumerate(sorted(members)):
            (validation if i % VALIDATION_EVERY == VALIDATION_EVERY - 1 else training).append(n)
    return {"rule": f"Bandai-Namco names grouped by content and style, takes sorted by id, "
                    f"every {VALIDATION_EVERY}th take to validation",
            "validation": sorted(validation), "training": sorted(training)}


def make_style_split(names, cmu_names=(), cmu_source: str = "") -> dict:
    """A split that measures generalisation, from Bandai-Namco names: whole styles held out
    (``HELDOUT_STYLES`` of each dataset: every take of every content) as "heldout_styles";
    of each remaining style of a dataset, ``VALIDATION_GROUPS_PER_STYLE`` whole (content,
    style) groups as "validation", the contents rotated over the styles (styles sorted, style
    i takes contents i·k .. i·k + k - 1 modulo the contents every remaining style has, sorted),
    so each content is represented; everything else "training". ``cmu_names``: a separate
    cross-dataset set "cmu". Names that do not parse as Bandai-Namco names go to training."""
    parsed, training = {}, []
    for n in sorted(set(names)):
        m = BANDAI_NAME.match(n)
        if m is None:
            training.append(n)
        else:
            parsed[n] = (n.split("_", 1)[0], m["content"], m["style"])
    heldout, validation, groups = [], [], []
    for ds in sorted({d for d, _, _ in parsed.values()}):
        mine = {n: g for n, g in parsed.items() if g[0] == ds}
        out_styles = set(HELDOUT_STYLES.get(ds, ()))
        styles = sorted({st for _, _, st in mine.values()} - out_styles)
        per_style = {st: {c for _, c, s2 in mine.values() if s2 == st} for st in styles}
        common = sorted(set.intersection(*per_style.values())) if styles else []
        k = VALIDATION_GROUPS_PER_STYLE.get(ds, 1)
        chosen = {(common[(i * k + j) % len(common)], st) for i, st in enumerate(styles)
                  for j in range(k)} if common else set()
        groups += sorted([ds, c, st] for c, st in chosen)
        for n, (_, c, st) in mine.items():
            if st in out_styles:
                heldout.append(n)
            elif (c, st) in chosen:
                validation.append(n)
            else:
                training.append(n)
    rule = ("whole styles held out: " + "; ".join(f"{ds} {', '.join(st)}" for ds, st in
                                                  sorted(HELDOUT_STYLES.items()))
            + " (every take of every content) -> heldout_styles. Of each remaining style, "
            + "; ".join(f"{ds}: {k} whole (content, style) group{'s' if k > 1 else ''}"
                        for ds, k in sorted(VALIDATION_GROUPS_PER_STYLE.items()))
            + " -> validation, contents rotated over the styles (styles sorted, style i takes "
              "contents i*k .. i*k+k-1 modulo the sorted contents every remaining style of "
              "that dataset has). Everything else -> training. cmu: a separate cross-dataset "
              "test set (every CMU BVH the core's loader maps).")
    out = {"rule": rule, "counts": {}, "validation_groups": groups,
           "training": sorted(training), "validation": sorted(validation),
           "heldout_styles": sorted(heldout), "cmu": sorted(cmu_names)}
    if cmu_source:
        out["cmu_source"] = cmu_source
    out["counts"] = {k: len(out[k]) for k in SPLIT_SETS}
    return out


SPLIT_SETS = ("training", "validation", "heldout_styles", "cmu")


def read_split(path: str | Path) -> dict:
    """A split file's sets: "validation" and "training" always, "heldout_styles" and "cmu"
    where the file has them (the style split)."""
    try:
        raw = json.loads(Path(path).read_text())
        out = {"validation": list(raw["validation"]), "training": list(raw["training"])}
        out |= {k: list(raw[k]) for k in ("heldout_styles", "cmu") if k in raw}
        return out
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise DataError(f"split file {path} is unreadable (expected JSON with 'validation' and "
                        f"'training' lists): {exc}") from exc


def held_out_names(split: dict) -> set[str]:
    """Every clip a model must not train on: all sets of the split but "training"."""
    return {n for k, v in split.items() if k != "training" and isinstance(v, list) for n in v}


def split_set(path: str | Path, which: str) -> list[str]:
    """The clip names of one set of a split file."""
    split = read_split(path)
    if which not in split:
        raise DataError(f"split file {path} has no {which!r} set (it has "
                        f"{', '.join(sorted(split))})")
    return split[which]


def training_clips(clips: ClipSet, names=(), split: str = "") -> ClipSet:
    """The clips named (all if none), minus the split's held-out clips (validation and, in a
    style split, the held-out styles and the CMU set)."""
    chosen = list(names) or list(clips.names)
    if split:
        held_out = held_out_names(read_split(split))
        chosen = [n for n in chosen if n not in held_out]
    if not chosen:
        raise DataError("no training clip left after the split's validation clips were removed")
    return clips.select(chosen)
