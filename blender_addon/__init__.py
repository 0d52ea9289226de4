"""Physics In-between Blender add-on."""
