"""The Blender side of the add-on: properties, operators, panel, action reading and writing.

Modules named ``*_logic``, ``rotation_modes``, ``bake_options`` and ``report_text`` are
bpy-free; the others import bpy and are only imported inside Blender (``register()``, an
operator, the batch script).
"""
