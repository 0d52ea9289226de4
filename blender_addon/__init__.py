"""Physics In-between: sparse keys on a humanoid armature in, physically simulated motion out.

As a Blender extension this package is ``bl_ext.<repo>.physics_inbetween``; ``register()``
and ``unregister()`` import the Blender side lazily, so ``python -m blender_addon`` (the BVH
command line) works without bpy.
"""


def register() -> None:
    from .blender import registration

    registration.register()


def unregister() -> None:
    from .blender import registration

    registration.unregister()
