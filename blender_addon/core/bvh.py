"""Read, write and pose BVH motion files with NumPy only (no bpy, torch or scipy).

Invariant: a ``BvhMotion`` keeps the file's numbers as they are (``channel_values`` in degrees
and file units, file axes); every derived quantity (quaternions, forward kinematics, up axis,
unit scale) is computed from them on demand. Rotations are intrinsic in each joint's own channel
order ("ZXY" means ``R = Rz @ Rx @ Ry``); quaternions are w, x, y, z. Joints are stored in file
(depth-first) order, so a parent always comes before its children. Malformed files raise
``BvhError`` with ``path:line: what``.
"""

from __future__ import annotations

import copy
import itertools
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import rotations as rot
from .errors import UserError

CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CHANNEL_BY_UPPER = {c.upper(): c for c in CHANNEL_NAMES}
_AXIS = {"X": 0, "Y": 1, "Z": 2}
_FRAMES_RE = re.compile(r"^\s*frames\s*:\s*(\S*)\s*$", re.IGNORECASE)
_FRAME_TIME_RE = re.compile(r"^\s*frame\s+time\s*:\s*(\S*)\s*$", re.IGNORECASE)


class BvhError(UserError):
    """A malformed BVH file; the message is ``f"{path}:{line}: {what}"`` (line is 1-based)."""

    def __init__(self, path: str, line: int | None, what: str):
        self.path, self.line, self.what = str(path), line, what
        super().__init__(f"{path}:{line}: {what}" if line is not None else f"{path}: {what}")


@dataclass(eq=False)
class BvhJoint:
    name: str
    parent: int  # index into the joint list, -1 for the root
    offset: np.ndarray  # [3] rest offset from the parent, file units
    channels: tuple[str, ...] = ()  # e.g. ("Xposition", ..., "Zrotation", "Xrotation", ...)
    end_site: np.ndarray | None = None  # [3] offset of an End Site child, None if none


@dataclass(eq=False)
class BvhMotion:
    joints: list[BvhJoint]
    frame_time_s: float
    channel_values: np.ndarray  # [F, total_channels] float64: degrees and file units
    source: str = ""  # the path it was read from, for messages
    _starts: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        self.channel_values = np.asarray(self.channel_values, dtype=np.float64)
        counts = [len(j.channels) for j in self.joints]
        self._starts = np.concatenate([[0], np.cumsum(counts)]).astype(int)
        if self.channel_values.ndim != 2 or self.channel_values.shape[1] != self._starts[-1]:
            raise ValueError(f"channel_values has shape {self.channel_values.shape}, expected "
                             f"[F, {self._starts[-1]}] for these joints")
        if any(not -1 <= j.parent < i for i, j in enumerate(self.joints)) or \
                any(j.parent < 0 for j in self.joints[1:]):
            raise ValueError("joints must be in depth-first order with one root at index 0")

    @property
    def num_frames(self) -> int:
        return self.channel_values.shape[0]

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time_s

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def parents(self) -> np.ndarray:
        """Shape [J] int: parent index per joint, -1 for the root."""
        return np.array([j.parent for j in self.joints], dtype=int)

    @property
    def offsets(self) -> np.ndarray:
        """Shape [J, 3]: rest offsets, file units."""
        return np.array([j.offset for j in self.joints], dtype=np.float64).reshape(-1, 3)

    def channel_slice(self, j: int) -> slice:
        """The columns of ``channel_values`` holding joint j's channels."""
        return slice(int(self._starts[j]), int(self._starts[j + 1]))

    def _columns(self, j: int, kind: str) -> tuple[list[int], str]:
        """Columns and axes ("ZXY") of joint j's channels of one kind ("position"/"rotation")."""
        start = self._starts[j]
        cols = [(start + k, c[0]) for k, c in enumerate(self.joints[j].channels) if c[1:] == kind]
        return [c for c, _ in cols], "".join(a for _, a in cols)

    def rotation_order(self, j: int) -> str | None:
        """Axes of joint j's rotation channels in file order, e.g. "ZXY"; None if it has none."""
        return self._columns(j, "rotation")[1] or None

    def local_rotations_quat_wxyz(self) -> np.ndarray:
        """Shape [F, J, 4]: each joint's rotation relative to its parent (identity if none)."""
        out = rot.quat_identity((self.num_frames, len(self.joints)))
        for j in range(len(self.joints)):
            cols, order = self._columns(j, "rotation")
            for col, axis in zip(cols, order, strict=True):  # intrinsic: multiply on the right
                rotvec_rad = np.zeros((self.num_frames, 3))
                rotvec_rad[:, _AXIS[axis]] = np.deg2rad(self.channel_values[:, col])
                out[:, j] = rot.quat_mul(out[:, j], rot.quat_from_axis_angle(rotvec_rad))
        return out

    def local_translations(self) -> np.ndarray:
        """Shape [F, J, 3], file units: offsets, position channels replacing their component."""
        out = np.broadcast_to(self.offsets, (self.num_frames, len(self.joints), 3)).copy()
        for j in range(len(self.joints)):
            cols, axes = self._columns(j, "position")
            for col, axis in zip(cols, axes, strict=True):
                out[:, j, _AXIS[axis]] = self.channel_values[:, col]
        return out

    def global_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics in file axes/units: (rot_quat_wxyz [F, J, 4], pos [F, J, 3])."""
        rot_l, pos_l = self.local_rotations_quat_wxyz(), self.local_translations()
        rot_g, pos_g = np.empty_like(rot_l), np.empty_like(pos_l)
        for j, p in enumerate(self.parents):
            if p < 0:
                rot_g[:, j], pos_g[:, j] = rot_l[:, j], pos_l[:, j]
            else:
                rot_g[:, j] = rot.quat_mul(rot_g[:, p], rot_l[:, j])
                pos_g[:, j] = pos_g[:, p] + rot.quat_rotate(rot_g[:, p], pos_l[:, j])
        return rot_g, pos_g

    def with_local_rotations(self, rot_quat_wxyz: np.ndarray,
                             root_translation: np.ndarray | None = None,
                             frame_time_s: float | None = None,
                             translation_joint: int = 0) -> BvhMotion:
        """A new motion on the same skeleton and channel layout from local rotations.

        ``rot_quat_wxyz`` [F, J, 4] becomes Euler angles in each joint's own order (degrees,
        unwrapped over time). ``root_translation`` [F, 3] (file units) fills the position
        channels of ``translation_joint`` (joint 0 by default; Bandai-Namco keeps it on Hips).
        Other position channels are kept as they are if F is unchanged, else repeated from
        this motion's first frame.
        """
        quat = np.asarray(rot_quat_wxyz, dtype=np.float64)
        if quat.ndim != 3 or quat.shape[1:] != (len(self.joints), 4):
            raise ValueError(f"rot_quat_wxyz has shape {quat.shape}, "
                             f"expected [F, {len(self.joints)}, 4]")
        n = quat.shape[0]
        values = self.channel_values if n == self.num_frames else self.channel_values[:1]
        values = np.broadcast_to(values, (n, values.shape[1])).copy()
        for j in range(len(self.joints)):
            cols, order = self._columns(j, "rotation")
            if not cols:
                continue
            if len(order) == 3 and set(order) == set("XYZ"):
                angles_rad = rot.euler_from_quat(quat[:, j], order)
            elif len(order) == 1:  # the twist about the single axis
                angles_rad = 2.0 * np.arctan2(quat[:, j, 1 + _AXIS[order]], quat[:, j, 0])[:, None]
            else:
                raise ValueError(f"joint {self.joints[j].name!r}: cannot express rotations in "
                                 f"channel order {order!r}")
            values[:, cols] = np.rad2deg(np.unwrap(angles_rad, axis=0))
        if root_translation is not None:
            cols, axes = self._columns(translation_joint, "position")
            if not cols:
                raise ValueError(f"joint {self.joints[translation_joint].name!r} has no "
                                 "position channels for root_translation")
            trans = np.asarray(root_translation, dtype=np.float64).reshape(n, 3)
            values[:, cols] = trans[:, [_AXIS[a] for a in axes]]
        return BvhMotion(copy.deepcopy(self.joints),
                         self.frame_time_s if frame_time_s is None else float(frame_time_s),
                         values, self.source)

    def copy(self) -> BvhMotion:
        """A deep copy: joints (with their arrays) and channel values."""
        return copy.deepcopy(self)


class _Tokens:
    """The hierarchy as a stream of (token, 1-based line) pairs."""

    def __init__(self, lines: list[str], source: str):
        self.items = [(t, n) for n, ln in enumerate(lines, 1) for t in ln.split()]
        self.i, self.source = 0, source
        self.last_line, self.end_what = len(lines), "file ends"

    def next(self, expecting: str) -> tuple[str, int]:
        if self.i >= len(self.items):
            raise BvhError(self.source, self.last_line,
                           f"{self.end_what} while expecting {expecting}")
        self.i += 1
        return self.items[self.i - 1]

    def rest_of_line(self, line: int) -> list[str]:
        out = []
        while self.i < len(self.items) and self.items[self.i][1] == line:
            out.append(self.items[self.i][0])
            self.i += 1
        return out

    def expect(self, word: str, after: str) -> int:
        tok, line = self.next(f"{word!r} {after}")
        if tok.upper() != word.upper():
            raise BvhError(self.source, line, f"expected {word!r} {after}, got {tok!r}")
        return line

    def floats(self, count: int, what: str) -> np.ndarray:
        return np.array([_finite_float(*self.next(what), self.source, what) for _ in range(count)])


def _finite_float(tok: str, line: int, source: str, what: str) -> float:
    try:
        value = float(tok)
    except ValueError:
        raise BvhError(source, line, f"{what}: {tok!r} is not a number") from None
    if not np.isfinite(value):
        raise BvhError(source, line, f"{what}: {tok!r} is not a finite number")
    return value


def _parse_joint(ts: _Tokens, joints: list[BvhJoint], parent: int, line: int) -> None:
    """Parse one ROOT/JOINT block; its keyword (on ``line``) is already consumed."""
    words = ts.rest_of_line(line)
    has_brace = bool(words) and words[-1] == "{"
    name = " ".join(words[:-1] if has_brace else words)
    if not name:
        raise BvhError(ts.source, line, "joint without a name")
    if not has_brace:
        ts.expect("{", f"after joint {name!r}")
    index = len(joints)
    joint = BvhJoint(name, parent, np.zeros(3))
    joints.append(joint)
    seen_offset = False
    while True:
        tok, line = ts.next(f"'}}' closing joint {name!r}")
        word = tok.upper()
        if word == "OFFSET":
            joint.offset, seen_offset = ts.floats(3, f"OFFSET of {name!r}"), True
        elif word == "CHANNELS":
            count = ts.next("the channel count")[0]
            names = ts.rest_of_line(line)
            if not count.isdigit() or len(names) != int(count):
                raise BvhError(ts.source, line, f"CHANNELS {count} of {name!r} is followed by "
                               f"{len(names)} channel names")
            bad = [c for c in names if c.upper() not in _CHANNEL_BY_UPPER]
            if bad:
                raise BvhError(ts.source, line, f"unknown channel {bad[0]!r} of {name!r}; "
                               f"known: {', '.join(CHANNEL_NAMES)}")
            joint.channels = tuple(_CHANNEL_BY_UPPER[c.upper()] for c in names)
        elif word == "JOINT":
            _parse_joint(ts, joints, index, line)
        elif word == "END":
            ts.expect("Site", "after 'End'")
            ts.expect("{", "after 'End Site'")
            ts.expect("OFFSET", f"in the End Site of {name!r}")
            joint.end_site = ts.floats(3, f"End Site OFFSET of {name!r}")
            ts.expect("}", f"closing the End Site of {name!r}")
        elif tok == "}":
            break
        else:
            raise BvhError(ts.source, line, f"unexpected {tok!r} in joint {name!r}")
    if not seen_offset:
        raise BvhError(ts.source, line, f"joint {name!r} has no OFFSET")


def parse_bvh(text: str, source: str = "<string>") -> BvhMotion:
    """Parse BVH text (any line endings and whitespace); ``source`` names it in errors."""
    lines = text.splitlines()
    motion_at = next((n for n, ln in enumerate(lines) if ln.strip().upper() == "MOTION"), None)
    ts = _Tokens(lines if motion_at is None else lines[:motion_at], source)
    if motion_at is not None:
        ts.last_line, ts.end_what = motion_at + 1, "MOTION reached"
    ts.expect("HIERARCHY", "at the start of the file")
    joints: list[BvhJoint] = []
    _parse_joint(ts, joints, -1, ts.expect("ROOT", "after HIERARCHY"))
    if ts.i < len(ts.items):
        tok, line = ts.items[ts.i]
        raise BvhError(source, line, f"expected MOTION after the hierarchy, got {tok!r}")
    if motion_at is None:
        raise BvhError(source, len(lines), "file ends without a MOTION section")

    rest = [(n, ln) for n, ln in enumerate(lines[motion_at + 1:], motion_at + 2) if ln.strip()]
    header = []
    for regex, what in ((_FRAMES_RE, "'Frames: N'"), (_FRAME_TIME_RE, "'Frame Time: seconds'")):
        n, ln = rest[len(header)] if len(header) < len(rest) else (len(lines), "end of file")
        if not (match := regex.match(ln)):
            raise BvhError(source, n, f"expected {what}, got {ln.strip()!r}")
        header.append((n, match.group(1)))
    (frames_line, frames_tok), (time_line, time_tok) = header
    if not re.fullmatch(r"\+?\d+", frames_tok) or int(frames_tok) == 0:
        raise BvhError(source, frames_line,
                       f"Frames must be a positive integer, got {frames_tok!r}")
    frame_time_s = _finite_float(time_tok, time_line, source, "Frame Time")
    if frame_time_s <= 0.0:
        raise BvhError(source, time_line, f"Frame Time must be positive, got {time_tok!r}")
    num_frames = int(frames_tok)
    channel_names = [f"{j.name}.{c}" for j in joints for c in j.channels]
    values = _parse_frames(rest[2:], num_frames, channel_names, source, len(lines))
    return BvhMotion(joints, frame_time_s, values, source)


def _parse_frames(rows: list[tuple[int, str]], num_frames: int, channel_names: list[str],
                  source: str, last_line: int) -> np.ndarray:
    """Frame lines [(line, text)] -> [F, C] float64, in bulk; errors name the offending line."""
    width = len(channel_names)
    split = [ln.split() for _, ln in rows]
    for (n, _), toks in zip(rows, split, strict=True):
        if len(toks) != width:  # cheap check; the loop body runs only on the bad line
            raise BvhError(source, n, f"frame line has {len(toks)} values, expected {width}")
    if len(rows) < num_frames:
        raise BvhError(source, last_line, f"file ends after {len(rows)} of the {num_frames} "
                       "frames declared by 'Frames:'")
    if len(rows) > num_frames:
        raise BvhError(source, rows[num_frames][0],
                       f"more frame lines than the {num_frames} declared by 'Frames:'")
    try:
        values = np.array(list(itertools.chain.from_iterable(split)), dtype=np.float64)
    except ValueError:
        values = None
    if values is None or not np.isfinite(values).all():  # slow path: name the culprit
        values = np.array([[_finite_float(tok, n, source, channel)
                            for tok, channel in zip(toks, channel_names, strict=True)]
                           for (n, _), toks in zip(rows, split, strict=True)])
    return values.reshape(num_frames, width)


def read_bvh(path: str | Path) -> BvhMotion:
    """Read a BVH file (UTF-8, undecodable bytes replaced)."""
    text = Path(path).read_text(encoding="utf-8", errors="replace")
    return parse_bvh(text, source=str(path))


def write_bvh(motion: BvhMotion, path: str | Path, precision: int = 6) -> None:
    """Write ``motion`` as a tab-indented BVH file, values with ``precision`` decimals."""
    Path(path).write_text(bvh_text(motion, precision), encoding="utf-8")


def bvh_text(motion: BvhMotion, precision: int = 6) -> str:
    """``motion`` as the text of a tab-indented BVH file."""
    children = {j: np.flatnonzero(motion.parents == j) for j in range(len(motion.joints))}
    out, order = ["HIERARCHY"], []

    def fmt(values: np.ndarray) -> str:
        return " ".join(f"{v:.{precision}f}" for v in values)

    def emit(j: int, depth: int) -> None:
        ind, joint = "\t" * depth, motion.joints[j]
        order.append(j)
        out.append(f"{ind}{'ROOT' if joint.parent < 0 else 'JOINT'} {joint.name}")
        out.extend([f"{ind}{{", f"{ind}\tOFFSET {fmt(joint.offset)}"])
        if joint.channels:
            out.append(f"{ind}\tCHANNELS {len(joint.channels)} {' '.join(joint.channels)}")
        for c in children[j]:
            emit(int(c), depth + 1)
        if joint.end_site is not None:
            out.extend([f"{ind}\tEnd Site", f"{ind}\t{{",
                        f"{ind}\t\tOFFSET {fmt(joint.end_site)}", f"{ind}\t}}"])
        out.append(f"{ind}}}")

    emit(0, 0)
    if order != list(range(len(motion.joints))):
        raise ValueError("joints are not in depth-first order; cannot write them as stored")
    out += ["MOTION", f"Frames:\t{motion.num_frames}", f"Frame Time:\t{motion.frame_time_s:.7f}"]
    row_fmt = " ".join([f"%.{precision}f"] * motion.channel_values.shape[1])
    out.extend(row_fmt % tuple(row) for row in motion.channel_values)
    return "\n".join(out) + "\n"


def _posed_extent(motion: BvhMotion, max_frames: int = 16) -> np.ndarray:
    """Shape [3]: the posed skeleton's extent per file axis (joints and end sites, file units).

    The median over up to ``max_frames`` frames spread over the clip. A chain of single-child
    joints above the first branching joint is left out: such a top joint (Bandai-Namco's
    ``joint_Root``) stays at the origin while the body walks away.
    """
    frames = np.unique(np.linspace(0, motion.num_frames - 1, max_frames).round().astype(int))
    sub = BvhMotion(motion.joints, motion.frame_time_s, motion.channel_values[frames])
    rot_g, pos_g = sub.global_transforms()
    parents = motion.parents
    top = 0
    while np.count_nonzero(parents == top) == 1 and motion.joints[top].end_site is None:
        top = int(np.flatnonzero(parents == top)[0])
    keep = np.arange(top, len(motion.joints))  # depth-first order: top's subtree follows it
    ends = [j for j in keep if motion.joints[j].end_site is not None]
    tips = np.array([motion.joints[j].end_site for j in ends]).reshape(-1, 3)
    tip_pos = pos_g[:, ends] + rot.quat_rotate(rot_g[:, ends], tips)
    points = np.concatenate([pos_g[:, keep], tip_pos], axis=1)  # [K, P, 3]
    return np.median(points.max(axis=1) - points.min(axis=1), axis=0)


def detect_up_axis(motion: BvhMotion) -> str:
    """The file axis ("X", "Y" or "Z") along which the posed skeleton is longest.

    Uses frames spread over the whole clip (median), not the rest pose (which may be a lying
    pose) nor only the first frame (which may be a T-pose, as wide as it is tall).
    """
    return "XYZ"[int(np.argmax(_posed_extent(motion)))]


# Posed extent of a walking adult's joints and end sites (not the stature: no head top, toes
# touch the floor). CMU 131: 24.2 units x 0.05644 m = 1.37 m; Bandai-Namco: 1.25-1.34 m.
TYPICAL_POSED_HEIGHT_M = 1.4


def detect_unit_scale_m(motion: BvhMotion) -> float:
    """Metres per file unit, from the posed height H along the up axis (with end sites).

    H in 100–230 → 0.01 (cm); 1.0–2.3 → 1.0 (m); 40–90 → 0.0254 (inches); otherwise
    ``TYPICAL_POSED_HEIGHT_M / H`` (CMU cgspeed: ≈ 0.058, the true CMU unit being 0.0564).
    """
    height = float(_posed_extent(motion).max())  # the extent along detect_up_axis
    for low, high, scale in ((100.0, 230.0, 0.01), (1.0, 2.3, 1.0), (40.0, 90.0, 0.0254)):
        if low <= height <= high:
            return scale
    return TYPICAL_POSED_HEIGHT_M / height if height > 0 else 1.0
