"""Rig-mapping tables for the panel and mapping presets as files; no bpy.

A preset file is JSON: ``{"format": "physics_inbetween.rig_mapping", "version": 1, "name": ...,
"bones": {canonical joint: bone name}}``, so a studio maps its rig once and loads it on every
character. Loading checks the joint names; bones the armature lacks are reported, not fatal
(the panel highlights them).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..core.rig_names import PRESETS, RigMappingError, auto_map, detect_preset
from ..core.skeleton import JOINT_NAMES

PRESET_FORMAT = "physics_inbetween.rig_mapping"
PRESET_VERSION = 1


@dataclass(frozen=True)
class Detection:
    preset: str
    """A preset name, "auto" (found by the automatic mapper) or "partial"."""
    bones: dict[str, str]
    missing: tuple[str, ...]


def detect(names: Sequence[str], parents: Sequence[int], rig: str = "auto",
           shape: tuple[np.ndarray, np.ndarray] | None = None) -> Detection:
    """The mapping a bake would use, or as much of it as can be found (never raises for an
    incomplete rig: ``missing`` lists the canonical joints without a bone); ``shape``: the
    rest pose's joint and chain-end positions (``core.rig_shape``), for bones names miss."""
    if rig != "auto":
        if rig not in PRESETS:
            raise RigMappingError(f"unknown rig preset {rig!r}; known: auto, {', '.join(PRESETS)}")
        bones = {j: b for j, b in PRESETS[rig].items() if b in names}
        preset = rig
    else:
        preset = detect_preset(names)
        if preset is not None:
            bones = dict(PRESETS[preset])
        else:  # the automatic mapper, or the preset that names the most bones if it does more
            bones, preset = auto_map(names, list(parents), check=False, shape=shape), "auto"
            present = set(names)
            for name, table in PRESETS.items():
                found = {j: b for j, b in table.items() if b in present}
                if len(found) > len(bones):
                    bones, preset = found, name
    missing = tuple(j for j in JOINT_NAMES if j not in bones)
    return Detection(preset if not missing else "partial", bones, missing)


def preset_to_json(name: str, bones: dict[str, str]) -> str:
    ordered = {j: bones[j] for j in JOINT_NAMES if j in bones}
    return json.dumps({"format": PRESET_FORMAT, "version": PRESET_VERSION, "name": name,
                       "bones": ordered}, indent=1)


def preset_from_json(text: str, source: str = "preset") -> tuple[str, dict[str, str]]:
    """(name, bones) from a preset file's text; raises ``RigMappingError`` saying what is wrong."""
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as exc:
        raise RigMappingError(f"{source} is not JSON: {exc}") from None
    if not isinstance(raw, dict) or raw.get("format") != PRESET_FORMAT:
        raise RigMappingError(f"{source} is not a Physics In-between rig mapping "
                              f"(expected \"format\": \"{PRESET_FORMAT}\")")
    if raw.get("version") != PRESET_VERSION:
        raise RigMappingError(f"{source}: mapping version {raw.get('version')!r}, this build "
                              f"reads {PRESET_VERSION}")
    bones = raw.get("bones")
    if not isinstance(bones, dict) or not all(isinstance(v, str) for v in bones.values()):
        raise RigMappingError(f"{source}: \"bones\" must map joint names to bone names")
    unknown = sorted(set(bones) - set(JOINT_NAMES))
    if unknown:
        raise RigMappingError(f"{source}: unknown joints {', '.join(unknown)}; joints are "
                              f"{', '.join(JOINT_NAMES)}")
    return str(raw.get("name", "")), dict(bones)


def absent_bones(bones: dict[str, str], names: Sequence[str]) -> list[str]:
    present = set(names)
    return [j for j in JOINT_NAMES if bones.get(j) and bones[j] not in present]
