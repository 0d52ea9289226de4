"""One in-between request, one run: what the CLI, the batch script and the panel all call.

``InbetweenRequest`` is everything a physics in-between is asked to do, in core types (keys on
the canonical skeleton, pushes in seconds and canonical axes). ``run`` chooses the controller,
loads the policy or the kinematic model, builds the reference, the pushes and the warnings, and
drives the engine: the only place that makes those choices. The surfaces only convert their
own input into a request and the result back.
No bpy or torch here; onnxruntime and mujoco are imported when a run needs them.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import UserError
from .key_spacing import key_spacing
from .motion import Motion
from .sim import Push, push_seed, random_pushes

CONTROLLERS = ("planner", "policy", "tracker")
"""planner: the sampling planner (fully physical, the default); policy: the ONNX policy (fast);
tracker: PD servos on the reference (no learning, no balance: a baseline)."""
MIN_BUDGET = 20
MAX_RESTARTS = 8  # whole plans per bake: each costs a plan's time


def check_assist(controller: str, assist: float) -> None:
    """The assist a controller takes: 0 to 1, and none for the planner (UserError)."""
    if not (np.isfinite(assist) and 0.0 <= assist <= 1.0):
        raise UserError(f"assist must be between 0 and 1, got {assist:g}")
    if controller == "planner" and assist > 0.0:
        raise UserError("the planner is fully physical and takes no assist; use the policy "
                        "or the key tracker for an assisted bake")


@dataclass(frozen=True)
class RandomPushes:
    """Random horizontal chest pushes: one every ``interval_s`` (uniform), ``magnitude_n``."""

    seed: int = 0
    interval_s: tuple[float, float] = (2.0, 4.0)
    magnitude_n: tuple[float, float] = (150.0, 300.0)
    duration_s: float = 0.2


@dataclass(frozen=True)
class InbetweenRequest:
    keys: Motion
    """The keys on the canonical skeleton (times in seconds)."""
    controller: str = "planner"
    """One of ``CONTROLLERS``."""
    policy_file: str | None = None
    """The policy for ``controller="policy"``; None: the bundled ``assets/policy.onnx``."""
    reference: str | None = None
    """"slerp", "kinematic", or None: what the controller was built for (the planner and the
    bundled policy: the learned kinematic motion; the key tracker: the slerp)."""
    kinematic_model_file: str | None = None
    """The learned reference's model; None: the bundled ``assets/kinematic.onnx``."""
    assist: float = 0.0
    """Pelvis assist 0-1 for the policy and the key tracker; the planner takes none."""
    pushes: tuple[Push, ...] = ()
    random_pushes: RandomPushes | None = None
    seed: int = 0
    """Draws the planner's samples; combined with the random pushes' seed."""
    budget: int | None = None
    """The planner's samples per 0.1 s segment; None: ``planner.DEFAULT_SAMPLES``."""
    refine: bool = False
    """The planner plans the clip a second time around its first plan's offsets, low-passed,
    with half the noise (``PlannerConfig.refine_samples`` = its samples): about twice the bake
    time, smoother motion; the first plan is kept where the second tracks worse, misses the
    keys by more (``PlannerConfig.refine_key_slack_m``) or meets a dead end."""
    restarts: int | None = None
    """The planner's whole plans at most (``PlannerConfig.restarts``; None: its default, 2):
    another is made while the best so far fell or misses the keys by more than
    ``PlannerConfig.restart_above_m``; the one closest to the keys is kept. Each costs a
    plan's time."""
    fall_restarts: int | None = None
    """The planner's further whole plans while every plan fell (``PlannerConfig.fall_restarts``;
    None: its default, 2; 0: none)."""
    planner_config: object | None = None
    """A whole ``planner.PlannerConfig`` (measurement scripts, the trainer's bake); None: the
    defaults. ``budget``, ``refine``, ``restarts`` and ``fall_restarts``, when given, set its
    fields."""
    guide: bool = False
    """Every plan's base corrected by the policy (``policy_file``, or the bundled one) from
    each candidate's state (``core.planner_guide``)."""
    guided_plan: bool | None = None
    """The planner's first plan guided by the policy (``PlannerConfig.guided_share``):
    ``policy_file``, or the bundled one where it is installed. None: on for the planner;
    False: the unguided plans only."""
    out_fps: float = 30.0
    key_frames: tuple[float, ...] | None = None
    """The user's frame number of each key (for messages); None: times × ``out_fps``."""
    frame_rate: float | None = None
    """Frames per second of ``key_frames``; None: ``out_fps``."""

    def check(self) -> None:
        """Raise ``ValueError`` on anything no run accepts, before anything is loaded."""
        if self.controller not in CONTROLLERS:
            raise UserError(f"controller {self.controller!r} is not one of "
                             f"{', '.join(CONTROLLERS)}")
        check_assist(self.controller, self.assist)
        if self.budget is not None and (self.controller != "planner" or self.budget < MIN_BUDGET):
            raise UserError(f"a budget (samples per segment, at least {MIN_BUDGET}) applies to "
                             f"the planner only, got {self.budget} for the {self.controller}")
        if self.refine and self.controller != "planner":
            raise UserError(f"a second pass (refine) applies to the planner only, not the "
                            f"{self.controller}")
        if self.restarts is not None and (self.controller != "planner"
                                          or not 1 <= self.restarts <= MAX_RESTARTS):
            raise UserError(f"restarts (whole plans, 1-{MAX_RESTARTS}) apply to the planner "
                            f"only, got {self.restarts} for the {self.controller}")
        if self.fall_restarts is not None and (self.controller != "planner"
                                               or not 0 <= self.fall_restarts <= MAX_RESTARTS):
            raise UserError(f"fall restarts (whole plans after falls, 0-{MAX_RESTARTS}) apply "
                            f"to the planner only, got {self.fall_restarts} for the "
                            f"{self.controller}")
        if self.reference not in (None, "slerp", "kinematic"):
            raise UserError(f"reference {self.reference!r} is not one of slerp, kinematic")
        if self.planner_config is not None and self.controller != "planner":
            raise UserError(f"a planner configuration applies to the planner only, not the "
                            f"{self.controller}")
        if (self.guide or self.guided_plan is not None) and self.controller != "planner":
            raise UserError(f"a policy guides the planner only, not the {self.controller}")
        if self.policy_file is not None and (self.controller == "tracker" or (
                self.controller == "planner" and not self.guide and self.guided_plan is False)):
            raise UserError("a policy file applies only to the policy controller and the "
                            "planner's guide")

    def frames(self) -> np.ndarray:
        if self.key_frames is not None:
            return np.asarray(self.key_frames, dtype=np.float64)
        return np.round((self.keys.times_s - self.keys.times_s[0]) * self.out_fps)

    def fps(self) -> float:
        return float(self.frame_rate or self.out_fps)


@dataclass
class Plan:
    """What ``prepare`` chose: the controller and everything fed to the engine."""

    controller: object
    humanoid: object
    reference: Motion | None
    reference_kind: str
    pushes: list[Push]
    warnings: list[str] = field(default_factory=list)
    policy_summary: str = ""


def load_controller(controller: str, policy_file: str | None = None,
                    budget: int | None = None, planner_config=None, guide: bool = False,
                    refine: bool = False, restarts: int | None = None,
                    fall_restarts: int | None = None, guided_plan: bool | None = None):
    """(controller, humanoid, PolicySpec or None) for one of ``CONTROLLERS`` (raises
    PolicyError); the panel's policy check calls it too, so it checks what a bake would run.
    ``guide``: the planner's base is corrected by the policy at ``policy_file``; ``refine``:
    the planner makes a second pass with its samples; ``restarts``: its whole plans at most,
    ``fall_restarts``: its further plans while they fall (None: the config's); ``guided_plan``
    False: no guided first plan."""
    from .controllers import KeyTracker
    from .defaults import DEFAULT_POLICY_FILE, default_humanoid

    humanoid = default_humanoid()
    if controller == "tracker":
        return KeyTracker(), humanoid, None
    if controller == "planner":
        from dataclasses import replace

        from .planner import PlannerConfig, SamplingPlanner

        config = planner_config or PlannerConfig()
        config = config if budget is None else replace(config, samples=int(budget))
        config = replace(config, refine_samples=config.samples) if refine else config
        config = config if restarts is None else replace(config, restarts=int(restarts))
        config = config if fall_restarts is None else replace(config,
                                                              fall_restarts=int(fall_restarts))
        if guided_plan is False:
            config = replace(config, guided_share=0.0)
        guide_policy = load_policy(policy_file, humanoid) if guide else None
        first_policy = None
        installed = policy_file is not None or DEFAULT_POLICY_FILE.is_file()
        if not guide and config.guided_samples() > 0 and installed:
            first_policy = load_policy(policy_file, humanoid)
        return SamplingPlanner(humanoid, config, guide_policy, first_policy), humanoid, None
    policy = load_policy(policy_file, humanoid)
    return policy, humanoid, policy.spec


def load_policy(path: str | None, humanoid=None):
    """The ``OnnxPolicy`` at ``path`` (None: the bundled one), checked against this build's
    contract (raises PolicyError)."""
    from .contract import PolicyError
    from .controllers import OnnxPolicy
    from .defaults import DEFAULT_POLICY_FILE, default_humanoid, expected_spec

    if not path and path is not None:
        raise PolicyError("no policy file chosen")
    file = Path(path) if path else DEFAULT_POLICY_FILE
    if path is None and not file.is_file():
        raise PolicyError(f"the policy controller needs a policy file: the bundled {file} is "
                          "missing; give one, or use the planner")
    return OnnxPolicy(file, expected_spec(humanoid or default_humanoid()))


def load_kinematic_model(path: str | None, purpose: str = "the learned reference"):
    from . import kinematic_model as km

    if path is None:
        if not km.DEFAULT_KINEMATIC_FILE.is_file():
            raise km.KinematicModelError(
                f"{purpose} needs a model file: the bundled {km.DEFAULT_KINEMATIC_FILE} is "
                "missing; choose a kinematic model file")
        return km.KinematicModel(km.DEFAULT_KINEMATIC_FILE)
    return km.KinematicModel(Path(path))


def request_pushes(request: InbetweenRequest) -> list[Push]:
    """The authored pushes plus the random ones (seeded by both seeds, independently)."""
    pushes = list(request.pushes)
    rp = request.random_pushes
    if rp is not None:
        if min(rp.interval_s) <= 0 or min(rp.magnitude_n) < 0 or rp.duration_s <= 0:
            raise UserError("random pushes: interval and duration must be > 0, strength ≥ 0")
        pushes += random_pushes(push_seed(rp.seed, request.seed), request.keys.duration_s,
                                interval_s=rp.interval_s,
                                magnitude_n=rp.magnitude_n, push_s=rp.duration_s)
    return pushes


def prepare(request: InbetweenRequest) -> Plan:
    """Load and choose everything the run needs; raises the user errors of ``core.errors``."""
    from . import reference as ref

    request.check()
    controller, humanoid, spec = load_controller(request.controller, request.policy_file,
                                                 request.budget, request.planner_config,
                                                 request.guide, request.refine,
                                                 request.restarts, request.fall_restarts,
                                                 request.guided_plan)
    kind = request.reference or ref.preferred_reference(controller)
    warnings: list[str] = []
    reference = None
    if kind == "kinematic":
        model = load_kinematic_model(request.kinematic_model_file)
        spacing = key_spacing(request.frames(), request.fps(), tuple(model.spec.key_interval_s),
                              "kinematic model")
        if spacing.warning():
            warnings.append(f"learned reference: {spacing.warning()}")
        config = getattr(controller, "config", None)
        lock = bool(getattr(config, "lock_feet", False))
        reference, kind, notes = ref.engine_reference(
            request.keys, kind, model, lock_feet=lock,
            lock_max_speed_m_s=getattr(config, "lock_max_speed_m_s", None))
        warnings += notes
    if spec is not None and getattr(controller, "observation", None) == "keys":
        spacing = key_spacing(request.frames(), request.fps(), tuple(spec.key_interval_s))
        warnings += [spacing.warning()] if spacing.warning() else []
    summary = spec.summary() if spec is not None else controller.name
    return Plan(controller, humanoid, reference, kind, request_pushes(request), warnings,
                summary)


def run(request: InbetweenRequest) -> Iterator[float | object]:
    """Yield progress in [0, 1], then the engine's ``InbetweenResult`` (its report names the
    reference followed and carries the warnings)."""
    from .engine import InbetweenResult, run_inbetween

    plan = prepare(request)
    frames = np.round(request.frames()).astype(int)
    for item in run_inbetween(request.keys, controller=plan.controller, humanoid=plan.humanoid,
                              pushes=plan.pushes, seed=request.seed, out_fps=request.out_fps,
                              assist=float(request.assist), key_frames=frames,
                              reference=plan.reference):
        if isinstance(item, InbetweenResult):
            item.report.extra.update(
                reference=plan.reference_kind, warnings=plan.warnings, policy=plan.policy_summary,
                observation=getattr(plan.controller, "observation", None))
        yield item
