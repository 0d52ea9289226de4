"""Export a trained kinematic in-betweener to ONNX with its contract in the metadata.

The graph: ``keys`` [G, F] float32 and ``tau`` [G, N] float32 in; ``rot_residual``
[G, N, J, 3], ``root_residual`` [G, N, 3], ``contact`` [G, N, C] out, G and N dynamic; the
feature normaliser is inside. Checked three ways: ``onnx.checker``, the I/O names (by loading it
with the core's runner, which validates the contract), and ONNX Runtime against torch.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import torch

from blender_addon.core.kinematic_model import (
    KEYS_INPUT,
    KINEMATIC_METADATA_KEY,
    OUTPUT_NAMES,
    TAU_INPUT,
    KinematicModel,
    KinematicSpec,
)
from blender_addon.core.skeleton import Skeleton

from .net import ExportWrapper, KinematicNet
from .train import load_checkpoint

LICENCE_NOTE = ("Trained on the Bandai-Namco Research Motion Dataset 2 (© 2022 Bandai Namco "
                "Research Inc.), CC BY-NC 4.0: non-commercial use only, with attribution.")
LICENCE_NOTE_DS12 = ("Trained on the Bandai-Namco Research Motion Datasets 1 and 2 (© 2022 "
                     "Bandai Namco Research Inc.), CC BY-NC 4.0: non-commercial use only, with "
                     "attribution.")


def licence_note(train_names=()) -> str:
    """The licence note for a model trained on clips of these names (dataset 1 too, or not)."""
    return LICENCE_NOTE_DS12 if any(n.startswith("dataset-1_") for n in train_names) \
        else LICENCE_NOTE


def spec_for(ckpt: dict, note: str = LICENCE_NOTE) -> KinematicSpec:
    sk = Skeleton(np.array(ckpt["skeleton_offsets_m"]), np.array(ckpt["skeleton_end_offsets_m"]),
                  float(ckpt["foot_pitch_rad"]))
    lo, hi = ckpt["train_cfg"]["gap_frames"]
    mc = ckpt["model_cfg"]
    return KinematicSpec.for_skeleton(
        sk, key_interval_s=(lo / 30.0, hi / 30.0), fps=30.0,
        notes=(f"MLP {mc['layers']}x{mc['hidden']}, {mc['modes']} sine modes; residual over "
               f"slerp. {note}"))


def export_net(net: KinematicNet, spec: KinematicSpec, path: str | Path,
               note: str = LICENCE_NOTE) -> Path:
    """Write ``net`` as ONNX (opset 18, torch.export-based exporter) at ``path`` with
    ``spec`` in its metadata."""
    path = Path(path)
    net.eval()
    wrapper = ExportWrapper(net).eval()
    keys = torch.zeros(2, net.feat_mean.shape[1])
    tau = torch.rand(2, 5)
    gaps, frames = torch.export.Dim("gaps"), torch.export.Dim("frames")
    with torch.no_grad():
        program = torch.onnx.export(wrapper, (keys, tau), input_names=[KEYS_INPUT, TAU_INPUT],
                                    output_names=list(OUTPUT_NAMES), opset_version=18,
                                    dynamo=True, verbose=False,
                                    dynamic_shapes={"keys": {0: gaps},
                                                    "tau": {0: gaps, 1: frames}})
    model = program.model_proto
    onnx.helper.set_model_props(model, {KINEMATIC_METADATA_KEY: spec.to_json(),
                                        "licence": note})
    model.producer_name = "physics-inbetween trainer.kinematic"
    onnx.checker.check_model(model, full_check=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(model, str(path))
    return path


def parity(net: KinematicNet, path: str | Path, features: np.ndarray, tau: np.ndarray) -> float:
    """Largest absolute difference between torch and ONNX Runtime (through the core's runner,
    which validates the file's contract) on the given inputs."""
    runner = KinematicModel(path)
    got = runner.run(features, tau)
    with torch.no_grad():
        want = ExportWrapper(net)(torch.from_numpy(features).float(),
                                  torch.from_numpy(tau).float())
    return max(float(np.max(np.abs(g - w.double().numpy()))) for g, w in zip(got, want))


def run_export(checkpoint: str | Path, out: str | Path, parity_inputs=None,
               note: str = LICENCE_NOTE) -> dict:
    """Export ``checkpoint`` to ``out`` and check parity on ``parity_inputs`` (features
    [G, F], tau [G, N]); returns the figures."""
    net, ckpt = load_checkpoint(checkpoint)
    path = export_net(net, spec_for(ckpt, note), out, note)
    result = {"path": str(path), "bytes": path.stat().st_size}
    if parity_inputs is not None:
        result["parity_max_abs"] = parity(net, path, *parity_inputs)
        result["parity_gaps"] = int(parity_inputs[0].shape[0])
    return result


def write_licence_note(model_path: str | Path, text: str = LICENCE_NOTE) -> Path:
    """The licence note beside a shipped (or candidate) model file."""
    model_path = Path(model_path)
    note = model_path.with_name(model_path.stem + ".LICENSE.md")
    note.write_text(
        f"# {model_path.name}: licence of the trained weights\n\n"
        f"{text}\n\n"
        "The weights are a work derived from that dataset "
        "(<https://github.com/BandaiNamcoResearchInc/Bandai-Namco-Research-Motiondataset>), "
        "so the model file is distributed under the same terms: Creative Commons "
        "Attribution-NonCommercial 4.0 International "
        "(<https://creativecommons.org/licenses/by-nc/4.0/>). Attribution: \"Bandai-Namco "
        "Research Motion Dataset, © 2022 Bandai Namco Research Inc.\". It may not be used "
        "commercially. The code that trained and runs it is the project's own (GPL-3.0-or-later)."
        "\n\nMade with `python -m trainer kinematic train` and `... export`; figures in "
        "`docs/results.md` (section \"Kinematic in-betweener\").\n")
    return note
