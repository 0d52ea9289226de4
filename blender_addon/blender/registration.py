"""Register and unregister every class of the add-on, in order and in reverse."""

from __future__ import annotations

import bpy

from . import ops_bake, ops_edit, panel, props

CLASSES = props.CLASSES + ops_bake.CLASSES + ops_edit.CLASSES + panel.CLASSES


def register() -> None:
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    props.register_props()


def unregister() -> None:
    props.unregister_props()
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
