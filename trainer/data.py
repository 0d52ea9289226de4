"""Mocap for training: BVH folders retargeted once onto the default humanoid, cached as .npz.

A cache holds every clip on the default humanoid's skeleton at 30 fps: ``names`` [C] (str),
``lengths`` [C], ``root_pos_m`` [F, 3] and ``local_quat_wxyz`` [F, J, 4] (float32, clips end to
end), with the humanoid hash it was made for. It is read with ``allow_pickle=False``.
The train/validation split groups Bandai-Namco names by content and style.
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


def _bvh_files(folder: Path) -> list[Path]:
    if not folder.is_dir():
        raise DataError(f"data folder {folder} does not exist")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".bvh")
    if not files:
        raise DataError(f"data folder {folder} holds no .bvh files")
    return files


def retarget_folder(folder: str | Path, rig: str = "auto", min_frames: int = 31,
                    progress: Callable | None = None) -> ClipSet:
    """Every BVH in ``folder`` on the default humanoid at 30 fps; unreadable or unmappable
    clips are skipped with the reason. Raises :class:`DataError` if none is usable."""
    from blender_addon.core.bvh import BvhError
    from blender_addon.core.clip import load_bvh_clip
    from blender_addon.core.defaults import default_humanoid
    from blender_addon.core.keyframes import KeyframeError
    from blender_addon.core.rig_names import RigMappingError

    target = default_humanoid().skeleton
    files = _bvh_files(Path(folder))
    names, roots, rots, skipped = [], [], [], []
    for path in (progress(files) if progress else files):
        try:
            clip = load_bvh_clip(path, rig=rig).clip.on_skeleton(target).resampled(CONTROL_FPS)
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


def read_split(path: str | Path) -> dict:
    try:
        raw = json.loads(Path(path).read_text())
        return {"validation": list(raw["validation"]), "training": list(raw["training"])}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise DataError(f"split file {path} is unreadable (expected JSON with 'validation' and "
                        f"'training' lists): {exc}") from exc


def training_clips(clips: ClipSet, names=(), split: str = "") -> ClipSet:
    """The clips named (all if none), minus the split's validation clips."""
    chosen = list(names) or list(clips.names)
    if split:
        held_out = set(read_split(split)["validation"])
        chosen = [n for n in chosen if n not in held_out]
    if not chosen:
        raise DataError("no training clip left after the split's validation clips were removed")
    return clips.select(chosen)
