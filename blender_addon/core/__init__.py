"""bpy-free core: file formats, skeletons, rotations and the policy contract."""
