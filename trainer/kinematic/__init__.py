"""Learned kinematic in-betweener: keys around a gap -> dense canonical poses.

A small MLP predicts a residual over the keys' slerp, trained supervised on mocap; exported to
ONNX with a ``KinematicSpec`` and run by ``blender_addon.core.kinematic_model`` (no torch there).
``python -m trainer kinematic {prepare,train,export,evaluate} --help`` (or
``python -m trainer.kinematic ...``). Importing this package does not import torch.
"""
