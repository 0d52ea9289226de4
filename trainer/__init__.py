"""The trainer: PPO (rsl_rl) on the core's batched MuJoCo humanoid, ONNX export, evaluation.

Imports torch; the core (``blender_addon.core``) never does. ``python -m trainer --help``.
"""
