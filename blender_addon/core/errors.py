"""The project's error base: input a user can fix, as opposed to a bug.

Every surface reports a ``UserError`` as one line (exit 2 on the command line, an error report
in Blender) and changes nothing; anything else is a bug and keeps its traceback (exit 1). It
derives from ``ValueError`` so callers that only care about "bad value" still catch it.
No bpy, mujoco or torch here.
"""

from __future__ import annotations


class UserError(ValueError):
    """Bad input; the message says what was given and what is accepted."""
