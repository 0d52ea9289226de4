"""Tiny ONNX policies built with onnx.helper, so contract tests need no torch."""

from __future__ import annotations

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from blender_addon.core.contract import INPUT_NAME, METADATA_KEY, OUTPUT_NAME, PolicySpec


def linear_policy(path, spec: PolicySpec, obs_dim: int | None = None, scale: float = 0.0,
                  with_spec: bool = True) -> None:
    """actions = scale * obs[:, :action_dim] (zero by default: the policy adds nothing)."""
    obs_dim = obs_dim or spec.obs_dim
    w = np.zeros((obs_dim, spec.action_dim), dtype=np.float32)
    w[np.arange(min(obs_dim, spec.action_dim)), np.arange(min(obs_dim, spec.action_dim))] = scale
    graph = helper.make_graph(
        [helper.make_node("MatMul", [INPUT_NAME, "w"], [OUTPUT_NAME])], "policy",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT, ["batch", obs_dim])],
        [helper.make_tensor_value_info(OUTPUT_NAME, TensorProto.FLOAT, ["batch", spec.action_dim])],
        [numpy_helper.from_array(w, "w")])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    if with_spec:
        helper.set_model_props(model, {METADATA_KEY: spec.to_json()})
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
