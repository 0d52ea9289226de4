"""Parsing of the push options shared by the CLI and the batch script (no bpy)."""

from __future__ import annotations

from .core.errors import UserError
from .core.sim import Push

PUSH_HELP = ("TIME_S:BODY:DX,DY,DZ:NEWTONS[:DURATION_S], e.g. 2.0:Chest:1,0,0:250:0.2 "
             "(world axes of the canonical frame: +Z up, +X the character's initial facing)")


def parse_push(spec: str) -> Push:
    parts = spec.split(":")
    if len(parts) not in (4, 5):
        raise UserError(f"push {spec!r}: expected {PUSH_HELP}")
    try:
        start = float(parts[0])
        direction = tuple(float(x) for x in parts[2].split(","))
        magnitude = float(parts[3])
        duration = float(parts[4]) if len(parts) == 5 else 0.2
    except ValueError:
        raise UserError(f"push {spec!r}: numbers expected; format {PUSH_HELP}") from None
    if len(direction) != 3:
        raise UserError(f"push {spec!r}: direction needs 3 components")
    if start < 0 or duration <= 0 or magnitude < 0:
        raise UserError(f"push {spec!r}: start and strength must be ≥ 0 and duration > 0")
    push = Push(parts[1], start, duration, direction, magnitude)  # type: ignore[arg-type]
    push.force_n()  # validates the direction
    return push
