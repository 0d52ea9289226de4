"""The in-between engine: keys (+ pushes, seed, controller) -> dense simulated motion + report.

Deterministic for given inputs and seed. ``run_inbetween`` is a generator of progress
fractions (so a UI can show progress and stop it); ``inbetween`` drains it. A cancel or a
blow-up raises before anything is returned, so callers never write partial results. Two ways
to drive the body, one report: a controller that acts at every control step (the key tracker,
a policy) is stepped in ``BatchSim``; the sampling planner (``core.planner``) plans the whole
clip and its committed states are replayed through the same fall and contact checks.
No bpy or torch here.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace

import numpy as np

from .assist import feasibility
from .controllers import Controller, KeyTracker
from .defaults import CONTROL_HZ
from .errors import UserError
from .features import features_from_datas, reference_qpos_qvel
from .humanoid import HumanoidModel, build_humanoid
from .kinematics import forward_kinematics, qpos_to_pose
from .metrics import key_errors
from .motion import Motion
from .observation import observe
from .plan_inputs import PlanInputs, plan_inputs
from .reference import slerp_reference
from .rotations import heading_angle, wrap_angle
from .sim import BatchSim, Push, lead_targets, push_seed, random_pushes
from .support import chest_tilt_deg, unsupported

# the progress bar's share of the guided first plan: half the samples of the others
GUIDED_FIRST_SHARE = 0.3


class Cancelled(RuntimeError):
    """The user stopped the in-between; nothing was produced."""


@dataclass(frozen=True)
class KeyReport:
    time_s: float
    mpjpe_m: float
    root_error_m: float
    heading_error_deg: float


@dataclass
class InbetweenReport:
    controller: str
    seed: int
    keys: list[KeyReport]
    fall_times_s: list[float]
    pushes: list[Push]
    wall_time_s: float
    control_steps: int
    max_penetration_m: float = 0.0
    extra: dict = field(default_factory=dict)

    @property
    def fell(self) -> bool:
        return bool(self.fall_times_s)

    def to_dict(self) -> dict:
        return {
            "controller": self.controller, "seed": self.seed, "fell": self.fell,
            "fall_times_s": self.fall_times_s, "wall_time_s": self.wall_time_s,
            "control_steps": self.control_steps, "max_penetration_m": self.max_penetration_m,
            "keys": [vars(k) for k in self.keys], "pushes": [vars(p) for p in self.pushes],
            "mean_key_mpjpe_m": float(np.mean([k.mpjpe_m for k in self.keys[1:]] or [0.0])),
            "mean_key_root_error_m": float(np.mean([k.root_error_m for k in self.keys[1:]]
                                                   or [0.0])),
            **self.extra,
        }


@dataclass
class InbetweenResult:
    clip: Motion  # dense, on the keys' skeleton, at the requested frame rate
    report: InbetweenReport
    sim_clip: Motion  # at the control rate, on the humanoid's skeleton
    sim_qpos: np.ndarray | None = None  # [steps + 1, nq] the simulated states, control rate
    sim_qvel: np.ndarray | None = None  # [steps + 1, nv]


@dataclass
class _Run:
    """What both ways of driving the body share."""

    sim: BatchSim
    sim_keys: Motion  # the keys on the humanoid, times from 0
    motion: Motion  # what the PD base (and the assist) follow
    obs_keys: Motion  # what a policy observes
    pushes: list[Push]
    steps: int
    base_ctrl: np.ndarray  # [steps, nu] PD targets at every step's end, with the lead
    min_hips_m: float
    min_head_m: float


@dataclass
class _Simulated:
    """The simulated states and what was seen while making them."""

    qpos: np.ndarray  # [steps + 1, nq]
    qvel: np.ndarray  # [steps + 1, nv]
    fall_times_s: list[float]
    max_penetration_m: float
    assist_bw: np.ndarray  # [steps]
    extra: dict = field(default_factory=dict)


def _on_humanoid(keys: Motion, humanoid: HumanoidModel, t0: float) -> Motion:
    """Keys on the humanoid's skeleton (root scaled by leg length), times from ``t0``."""
    return replace(keys.on_skeleton(humanoid.skeleton), times_s=keys.times_s - t0)


def _start_state(sim: BatchSim, keys: Motion) -> tuple[np.ndarray, np.ndarray]:
    """qpos at the first key and qvel from the first key interval's interpolation."""
    dt = 1.0 / CONTROL_HZ
    root, rot = keys.sample(np.array([keys.times_s[0], keys.times_s[0] + dt]))
    qpos, qvel = reference_qpos_qvel(sim.model, sim.layout, root, rot, CONTROL_HZ)
    return qpos[0], qvel[0]


def _set_up(keys: Motion, controller, humanoid: HumanoidModel, reference: Motion | None,
            schedule: list[Push], min_hips_fraction: float) -> _Run:
    sim_keys = _on_humanoid(keys, humanoid, keys.times_s[0])
    observed = getattr(controller, "observation", None)
    if reference is None and observed == "tracking":
        reference = slerp_reference(keys)
    motion = sim_keys if reference is None or observed == "keys" else _on_humanoid(
        reference, humanoid, keys.times_s[0])
    obs_keys = motion if observed == "tracking" else sim_keys
    sim = BatchSim(humanoid, 1, control_hz=CONTROL_HZ, threads=1)
    for p in schedule:
        if p.body not in sim.body_id:
            sim.close()
            raise UserError(f"push on unknown body {p.body!r}; bodies: {', '.join(sim.body_id)}")
    steps = int(round(sim_keys.duration_s * CONTROL_HZ))
    # PD targets at every step's end, t + 1/30, led (if the controller asks) by the motion's
    # velocity: one grid from 0 to one step past the last holds "before", "at" and "after"
    grid = sim.actuators.ctrl_from_pose(motion.sample(np.arange(steps + 2) / CONTROL_HZ)[1])
    base = lead_targets(grid[1:-1], grid[:-2], grid[2:], 1.0 / CONTROL_HZ,
                        float(getattr(controller, "velocity_lead_s", 0.0)))
    rest_hips = humanoid.skeleton.offsets_m[0, 2]
    return _Run(sim, sim_keys, motion, obs_keys, schedule, steps, base,
                min_hips_fraction * rest_hips, 0.5 * rest_hips)


def run_inbetween(keys: Motion, controller: Controller | None = None,
                  humanoid: HumanoidModel | None = None, pushes: list[Push] | None = None,
                  random_push_seed: int | None = None, seed: int = 0, out_fps: float = 30.0,
                  min_hips_fraction: float = 0.45, assist: float = 0.0,
                  key_frames: np.ndarray | None = None, reference: Motion | None = None
                  ) -> Iterator[float | InbetweenResult]:
    """Yield progress in [0, 1] after each control step (planner: each segment), then the
    result.

    ``controller``: the key tracker (default), a policy, or a ``SamplingPlanner``.
    ``assist`` in [0, 1]: the pelvis assist (0: fully physical, identical to no assist; the
    planner is always fully physical). ``key_frames``: the user's frame number of each key, for
    the feasibility suggestions. ``reference``: a dense motion through the keys
    (``core.reference``) that a tracking controller follows: the key tracker's and the
    planner's PD targets and cost, the assist's target, a tracking policy's observation. A
    tracking policy without one gets the keys' slerp (the paper's baseline); a keys-only policy
    always sees the keys. Reports are always against the keys. ``seed`` draws the planner's
    samples and, combined with ``random_push_seed``, the random pushes."""
    from .request import check_assist

    t_start = time.perf_counter()
    controller = controller or KeyTracker()
    planned = hasattr(controller, "plan")
    check_assist("planner" if planned else "stepped", assist)
    humanoid = humanoid or build_humanoid(keys.skeleton)
    duration = float(keys.times_s[-1] - keys.times_s[0])
    schedule = list(pushes or [])
    if random_push_seed is not None:
        schedule += random_pushes(push_seed(random_push_seed, seed), duration)
    run = _set_up(keys, controller, humanoid, reference, schedule, min_hips_fraction)
    try:
        if planned:
            result = yield from _best_plan(keys, run, controller, seed, key_frames, out_fps,
                                           t_start)
        else:
            motion = yield from _stepped(run, controller, assist)
            result = _result(keys, run, motion, controller.name, seed, assist, key_frames,
                             out_fps, time.perf_counter() - t_start)
    finally:
        run.sim.close()
    yield result


def _best_plan(keys: Motion, run: _Run, planner, seed: int, key_frames, out_fps: float,
               t_start: float) -> Iterator[float]:
    """The guided first plan where the planner has one (``planner.guided_first``), kept if it
    stands within ``restart_above_m`` of the keys; else (or without one) up to
    ``planner.config.restarts`` plans from seeds ``seed``, ``seed + 1``, ..., until one stands
    that close, and up to ``fall_restarts`` more while every plan fell. Returns the result
    whose poses are closest to the keys (key MPJPE, as the results page measures it), a fall
    always losing. Its report carries that plan's seed, every plan's figures and the physics
    steps of all of them."""
    good_enough = (False, planner.config.restart_above_m)

    def plan(planner_k, k):
        return _one_plan(keys, run, planner_k, seed + k, key_frames, out_fps, t_start)

    plans, share = [], 0.0  # plans: ((fell, key MPJPE), result, report line)
    if planner.guided_first is not None:
        share = GUIDED_FIRST_SHARE
        plans.append((yield from _share_of_progress(plan(planner.guided_first, 0), 0.0, share)))
        plans[0][2]["guided"] = True
    if not plans or plans[0][0] > good_enough:
        n = max(1, planner.config.restarts)
        n_falling = n + max(0, planner.config.fall_restarts)
        # the bar never goes back: the first n plans share [0, 0.9) of what is left (all of
        # it without plans after falls), each plan after falls half of what is left
        top, reserve = 0.0, 0.9 if n_falling > n else 1.0
        chain = []
        for k in range(n_falling):
            lo, span = (k * reserve / n, reserve / n) if k < n else (top, (1.0 - top) / 2)
            top = lo + span
            chain.append((yield from _share_of_progress(
                plan(planner, k), share + lo * (1 - share), span * (1 - share))))
            best = min(r for r, *_ in chain)
            if best <= good_enough or (k + 1 >= n and not best[0]):
                break
        plans += chain
    kept = min(range(len(plans)), key=lambda i: plans[i][0])
    res = plans[kept][1]
    yield 1.0
    res.report.wall_time_s = time.perf_counter() - t_start
    if len(plans) > 1:
        res.report.extra["planner"].update(
            restarts=[line for *_, line in plans], restart_kept=kept,
            physics_steps=sum(line["physics_steps"] for *_, line in plans))
    return res


def _one_plan(keys: Motion, run: _Run, planner, seed: int, key_frames, out_fps: float,
              t_start: float) -> Iterator[float]:
    """One whole plan; returns ((fell, key MPJPE), its result, its line of the report)."""
    motion = yield from _planned(run, planner, seed)
    res = _result(keys, run, motion, planner.name, seed, 0.0, key_frames, out_fps,
                  time.perf_counter() - t_start)
    miss = float(np.mean(key_errors(res.clip, keys)["key_mpjpe_m"][1:])) \
        if keys.num_frames > 1 else 0.0
    line = {"seed": seed, "fell": res.report.fell, "key_mpjpe_m": round(miss, 5),
            "physics_steps": motion.extra["planner"]["physics_steps"]}
    return (res.report.fell, miss), res, line


def _share_of_progress(gen: Iterator, lo: float, span: float) -> Iterator[float]:
    """Yield ``gen``'s progress mapped onto [lo, lo + span], below 1 (the caller says when it
    is done); return what it returns."""
    while True:
        try:
            item = next(gen)
        except StopIteration as stop:
            return stop.value
        yield min(lo + span * item, 0.999)


def _stepped(run: _Run, controller, assist: float) -> Iterator[float]:
    """Step a controller that acts at every control step; returns a ``_Simulated``."""
    sim, steps = run.sim, run.steps
    qpos0, qvel0 = _start_state(sim, run.motion)
    sim.reset(0, qpos0, qvel0)
    sim.pushes[0] = run.pushes
    qpos_log = np.empty((steps + 1, sim.model.nq))
    qvel_log = np.empty((steps + 1, sim.model.nv))
    qpos_log[0], qvel_log[0] = sim.datas[0].qpos, sim.datas[0].qvel
    falls: list[float] = []
    max_pen = 0.0
    assist_bw = np.zeros(steps)
    t_now = np.arange(steps) / CONTROL_HZ
    if assist > 0.0:
        ref_root, ref_rot = run.motion.sample(t_now)
        ref_vel = (run.motion.sample(t_now + 1.0 / CONTROL_HZ)[0] - ref_root) * CONTROL_HZ
    obs = np.zeros((1, 0), dtype=np.float32)
    for s in range(steps):
        if controller.observation is not None:
            feats = features_from_datas(sim.model, sim.datas, sim.layout, sim.body_ids)
            obs = observe(feats, run.obs_keys, t_now[s:s + 1])
        if assist > 0.0:
            sim.set_assist(np.array([0]), np.array([assist]), ref_root[s:s + 1],
                           ref_rot[s:s + 1, 0], ref_vel[s:s + 1])
        sim.step(controller.act(obs, run.base_ctrl[s:s + 1]))
        assist_bw[s] = sim.assist_force_n[0] / (sim.mass_kg * 9.81)
        max_pen = max(max_pen, _penetration(sim.datas[0]))
        if not falls and sim.fallen(run.min_hips_m, run.min_head_m)[0]:
            falls.append(round((s + 1) / CONTROL_HZ, 4))
        qpos_log[s + 1], qvel_log[s + 1] = sim.datas[0].qpos, sim.datas[0].qvel
        yield (s + 1) / steps
    return _Simulated(qpos_log, qvel_log, falls, max_pen, assist_bw)


def _penetration(d) -> float:
    return float(-np.min(d.contact.dist[:d.ncon])) if d.ncon else 0.0


def _push_forces(run: _Run) -> np.ndarray | None:
    """[steps × substeps, nbody × 6] world forces of the pushes, held at control-step
    resolution as ``BatchSim`` holds them; None without pushes."""
    if not run.pushes:
        return None
    sim = run.sim
    sub = sim.substeps
    out = np.zeros((run.steps * sub, sim.model.nbody, 6))
    for s in range(run.steps):
        for p in run.pushes:
            if p.active(s / CONTROL_HZ + 1e-9):
                out[s * sub:(s + 1) * sub, sim.body_id[p.body], :3] += p.force_n()
    return out.reshape(len(out), -1)


def _planned(run: _Run, planner, seed: int) -> Iterator[float]:
    """Plan the clip with the sampling planner, then replay its states through the same fall
    and contact checks as a stepped run; returns a ``_Simulated``."""
    sim, steps = run.sim, run.steps
    qpos0, qvel0 = _start_state(sim, run.motion)
    inputs = plan_inputs(run, planner, _push_forces(run))
    plan = None
    whole = inputs.window(0)
    guide = whole["guide"]
    for item in planner.plan(qpos0, qvel0, seed=seed, **whole):
        if isinstance(item, float):
            yield item
        else:
            plan = item
    if not np.all(np.isfinite(plan.qpos)):
        from .sim import SimulationBlowUp

        raise SimulationBlowUp("the planner's simulation blew up; nothing was written")
    import mujoco

    d = sim.datas[0]
    falls: list[float] = []
    max_pen = 0.0
    for s in range(1, steps + 1):
        d.qpos[:] = plan.qpos[s]
        d.qvel[:] = plan.qvel[s]
        mujoco.mj_forward(sim.model, d)
        max_pen = max(max_pen, _penetration(d))
        if not falls and sim.fallen(run.min_hips_m, run.min_head_m)[0]:
            falls.append(round(s / CONTROL_HZ, 4))
    st = plan.stats
    extra = {"planner": {"samples_per_segment": planner.config.samples,
                         "kept_states": planner.config.kept_states(),
                         "refine_samples_per_segment": planner.config.refine_samples,
                         "refined": st.refined, "pass_costs": st.pass_costs,
                         "pass_key_root_m": st.pass_key_root_m,
                         "guide": guide.policy.name if guide is not None else None,
                         "samples": st.samples, "segments": st.segments,
                         "backtracks": st.backtracks, "redone_segments": st.redone_segments,
                         "key_retries": st.key_retries,
                         "cost_per_key": _cost_per_key(plan, inputs.key_steps, planner),
                         "physics_steps": st.physics_steps, "dead_ends_s": st.dead_ends_s}}
    return _Simulated(plan.qpos, plan.qvel, falls, max_pen, np.zeros(steps), extra)


def planner_inputs(keys: Motion, planner, humanoid: HumanoidModel | None = None,
                   reference: Motion | None = None, pushes: list[Push] | None = None
                   ) -> PlanInputs:
    """What the planner takes for ``keys``, ``reference`` and ``pushes`` as ``run_inbetween``
    plans them, to plan windows of the clip from states reached another way; the states of
    a stepped run of the same keys (``InbetweenResult.sim_qpos``) are on the same steps, and
    its report's pushes are the ones it felt."""
    humanoid = humanoid or build_humanoid(keys.skeleton)
    run = _set_up(keys, planner, humanoid, reference, list(pushes or []), 0.45)
    try:
        return plan_inputs(run, planner, _push_forces(run))
    finally:
        run.sim.close()


def _cost_per_key(plan, key_steps: np.ndarray, planner) -> list[float]:
    """The committed chain's cost of the segment ending each key (after the first)."""
    seg = planner.config.segment_steps
    return [round(float(plan.segment_cost[min(int(s) // seg, len(plan.segment_cost) - 1)]), 3)
            for s in key_steps if 0 <= s]


def _result(keys: Motion, run: _Run, motion: _Simulated, name: str, seed: int, assist: float,
            key_frames: np.ndarray | None, out_fps: float, wall_s: float) -> InbetweenResult:
    humanoid = run.sim.humanoid
    root, rot = qpos_to_pose(run.sim.layout, motion.qpos)
    sim_clip = Motion.at_rate(root, rot, float(CONTROL_HZ), humanoid.skeleton, "simulated")
    report = _report(run.sim_keys, sim_clip, name, seed, motion.fall_times_s, run.pushes,
                     wall_s, run.steps, motion.max_penetration_m)
    frames = key_frames if key_frames is not None else np.round(keys.times_s * out_fps)
    bw = motion.assist_bw
    intervals = feasibility(np.asarray(frames), run.sim_keys.times_s, run.sim_keys.root_pos_m,
                            np.array([k.mpjpe_m for k in report.keys]),
                            np.array([k.root_error_m for k in report.keys]), bw,
                            CONTROL_HZ, humanoid.skeleton.offsets_m[0, 2])
    report.extra.update({
        "assist": assist,
        "assist_mean_bw": float(bw.mean()) if run.steps else 0.0,
        "assist_peak_bw": float(bw.max()) if run.steps else 0.0,
        "feasibility": [vars(i) for i in intervals],
        "infeasible_key_frames": [i.end_frame for i in intervals if i.suggestion],
        **unsupported(bw, chest_tilt_deg(humanoid.skeleton, root[1:], rot[1:]), CONTROL_HZ),
        **motion.extra,
    })
    out = replace(sim_clip, name="inbetween")
    return InbetweenResult(out.on_skeleton(keys.skeleton).resampled(out_fps), report, sim_clip,
                           motion.qpos, motion.qvel)


def _report(keys: Motion, sim_clip: Motion, name: str, seed: int, falls: list[float],
            pushes: list[Push], wall_s: float, steps: int, max_pen: float) -> InbetweenReport:
    frames = np.clip(np.round(keys.times_s * sim_clip.fps).astype(int), 0, sim_clip.num_frames - 1)
    sim_rot, sim_pos = forward_kinematics(sim_clip.skeleton, sim_clip.root_pos_m[frames],
                                          sim_clip.local_quat_wxyz[frames])
    key_rot, key_pos = forward_kinematics(keys.skeleton, keys.root_pos_m, keys.local_quat_wxyz)
    mpjpe = np.linalg.norm(sim_pos - key_pos, axis=-1).mean(axis=-1)
    root_err = np.linalg.norm(sim_pos[:, 0] - key_pos[:, 0], axis=-1)
    yaw_err = wrap_angle(heading_angle(sim_rot[:, 0]) - heading_angle(key_rot[:, 0]))
    head = np.degrees(np.abs(yaw_err))
    reports = [KeyReport(float(t), float(m), float(r), float(h))
               for t, m, r, h in zip(keys.times_s, mpjpe, root_err, head)]
    return InbetweenReport(name, seed, reports, falls, pushes, wall_s, steps, max(max_pen, 0.0))


def inbetween_result(steps: Iterator[float | InbetweenResult],
                     progress: Callable[[float], None] | None = None,
                     cancel: Callable[[], bool] | None = None) -> InbetweenResult:
    """Drain a run (``run_inbetween`` or ``core.request.run``); ``cancel()`` returning True
    stops it with :class:`Cancelled`."""
    try:
        for item in steps:
            if isinstance(item, InbetweenResult):
                return item
            if progress is not None:
                progress(item)
            if cancel is not None and cancel():
                raise Cancelled("in-between cancelled; nothing was written")
    finally:
        close = getattr(steps, "close", None)
        if close is not None:
            close()
    raise RuntimeError("engine ended without a result")  # unreachable: the generator yields one


def inbetween(keys: Motion, progress: Callable[[float], None] | None = None,
              cancel: Callable[[], bool] | None = None, **kwargs) -> InbetweenResult:
    """Run the engine to the end; ``cancel()`` returning True stops it with :class:`Cancelled`."""
    return inbetween_result(run_inbetween(keys, **kwargs), progress, cancel)
