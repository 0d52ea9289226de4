"""A SAMCON-style sampling planner: fully physical motion that follows a reference to the keys.

The motion is planned in segments of ``segment_steps`` control steps (0.1 s). Each segment
starts from every kept simulator state; from each, candidates run with PD targets = the
reference's (``base_ctrl``, the same targets the key tracker uses) + a Gaussian offset on the
legs and trunk held over the segment (drawn fresh each segment, as SAMCON's); the first
candidate per state runs with no offset. All candidates of a segment are one
``mujoco.rollout`` call on the thread pool. The ``kept`` cheapest end states go on
(``planner_cost.StepCost``: reference tracking, balance, key hits, falls). When every candidate
fell (a dead end) the search goes back ``backtrack_s`` and retries with more samples; a
segment whose cost spikes above its recent history is redone with twice the samples; a key
whose root the plan misses by more than ``key_tolerance_m`` is planned again from the previous
key, the closest attempt kept. An optional second pass (``refine_samples``) plans the clip again
around the first plan's offsets, low-passed, with half the noise, half of its kept states chosen
with a cost on the joints' jerk too; it is kept unless it tracks worse. With a guide
(``planner_guide.PolicyGuide``) the base is a policy's PD targets, computed at every control
step from each candidate's own state. At the end the parent links are followed back from the
cheapest state: the committed motion is the simulated states of one candidate chain, exactly
what MuJoCo computed from the chosen controls (``PlanResult.ctrl`` replays it). Deterministic
for a seed, and independent of the thread count (each rollout is its own simulation; only the
noise is random, drawn here).
No bpy or torch here.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass, field, replace

import numpy as np

from .planner_cost import (
    CostWeights,
    Readings,
    StepCost,
    jerk_cost,
    planner_xml,
    reference_readings,
    rms_jerk_m_s3,
)

# Sampling noise (rad) per actuated joint and axis (x, y, z for balls; hinges use the first):
# legs and trunk only, arms follow the reference. The knees' is wide enough to straighten a
# stance knee at push-off, which the learned reference smooths away.
NOISE_RAD: dict[str, tuple[float, float, float]] = {
    "UpperLeg_L": (0.30, 0.35, 0.10), "UpperLeg_R": (0.30, 0.35, 0.10),
    "Foot_L": (0.20, 0.30, 0.10), "Foot_R": (0.20, 0.30, 0.10),
    "Spine": (0.05, 0.05, 0.05), "Chest": (0.05, 0.05, 0.05),
    "LowerLeg_L": (0.25, 0.0, 0.0), "LowerLeg_R": (0.25, 0.0, 0.0),
    "Toes_L": (0.10, 0.0, 0.0), "Toes_R": (0.10, 0.0, 0.0),
}  # fmt: skip
KNEES = ("LowerLeg_L", "LowerLeg_R")
# The jerk cost's unit is the reference's RMS jerk (walks ~70 m/s³, runs ~300), not below this
# (a reference standing still).
JERK_FLOOR_M_S3 = 50.0
DEFAULT_SAMPLES = 550
# Wall time per physics step of a planner bake on 2 cores, rollouts and cost together
# (``python -m blender_addon bench``: 23 µs here idle, more when shared): the panel's estimate.
SECONDS_PER_STEP_2_CORES = 25e-6


# Physics steps spent per step of a plan without retries, replanned keys included (550
# samples): 1.8 on the bundled 10 s walk, 2.3 over the 16 held-out-style clips of the results page.
REPLAN_FACTOR = 2.0


def estimated_seconds(samples: int, motion_s: float, passes: int = 1,
                      physics_hz: int = 240) -> float:
    """A planner bake's expected wall time on 2 cores with typical key replanning and no dead
    ends (each adds ~1 s of motion at 2-8× the samples); ``passes`` 2: with the second pass."""
    return passes * samples * physics_hz * motion_s * SECONDS_PER_STEP_2_CORES * REPLAN_FACTOR


@dataclass(frozen=True)
class PlannerConfig:
    """How hard the planner searches."""

    samples: int = DEFAULT_SAMPLES
    """Candidates per segment (the budget): cost grows linearly with it."""
    kept: int = 0
    """States kept per segment; 0: samples / 10."""
    segment_steps: int = 3
    """Control steps per segment (3 at 30 Hz: 0.1 s)."""
    noise_scale: float = 1.0
    """Multiplies ``NOISE_RAD``."""
    knee_noise_rad: float | None = None
    """The knees' sampling noise (rad, before ``noise_scale``) instead of ``NOISE_RAD``'s."""
    offset_memory: float = 0.0
    """Correlation of a segment's offset with its parent's (0: fresh every segment); higher
    means smaller changes of the PD targets from one segment to the next."""
    backtrack_s: float = 1.0
    """How far a dead end goes back."""
    max_backtracks: int = 20
    """Dead ends retried per clip before a fall is accepted (and reported). Clips without
    pushes rarely need more than 3; a pushed 5 s turn needed 10-16 to stay up."""
    backtrack_growth: float = 2.0
    """Samples multiply by this on each retry of the same stretch (up to 8×)."""
    key_tolerance_m: float = 0.05
    """A key whose root the cheapest kept state misses by more than this (m) is replanned
    from the previous key, up to ``key_retries`` times; the best attempt is kept."""
    key_retries: int = 2
    """Replans per key (0: none); each costs the key interval's planning again."""
    key_far_m: float = 0.15
    key_far_retries: int = 0
    """Further replans for a key whose best attempt still misses it by more than
    ``key_far_m``. Off by default: 2 of them cut the key error on validation clips (25.8 ->
    17.3 cm over two seeds) but not on the held-out styles (11.8 -> 12.1 cm, 24 % more physics
    steps), and a pushed held-out walk fell with them (docs/training-log.md)."""
    spike_factor: float = 4.0
    """A segment costing more than this × the median of the last 10 is redone with 2× samples."""
    offset_ramp_steps: int = 1
    """Physics steps over which a segment's offset ramps from its parent's (1: a step, as
    SAMCON; a ramp as long as the segment delays the body's answer to the offset, and falls)."""
    lock_feet: bool = False
    """Follow the learned reference with its stance feet held still (``foot_lock``), as the
    kinematic preview shows it, where its root is no faster than ``lock_max_speed_m_s``. Off:
    on held-out clips at two seeds it missed keys by about as much, with more jerk and skate
    and one more fall (docs/results.md)."""
    lock_max_speed_m_s: float | None = 2.0
    """Root speed (m/s, averaged over 0.5 s) above which ``lock_feet`` leaves the stance feet
    as learned: on validation runs holding them missed keys by twice as much, on walks not."""
    smooth_targets: bool = True
    """Interpolate the reference's targets between control steps at every physics step
    (False: hold each control step's target over its substeps, as a stepped controller)."""
    contact_timeconst_s: float | None = None
    """Time constant of every contact in the planner's simulation (MuJoCo's ``solref``; the
    humanoid's own: 0.015 s), None: the humanoid's. Stiffer contacts let the feet sink less
    into the floor; MuJoCo takes nothing under two physics steps (0.0083 s at 240 Hz)."""
    refine_samples: int = 0
    """Samples per segment of a second pass (0: none) around the first plan's offsets,
    low-passed over ``refine_smooth_s`` (a Gaussian's σ), with the noise ×
    ``refine_noise_scale``; its plan is kept unless it tracks worse than the first or misses the
    keys by more than ``refine_key_slack_m``."""
    refine_smooth_s: float = 0.05
    refine_noise_scale: float = 0.5
    refine_jerk: float = 0.5
    """Weight of the second pass's jerk cost (``planner_cost.jerk_cost``, in units of the
    reference's RMS jerk, so a run may be as much jerkier than a walk as its reference is),
    which picks the candidates whose joints move smoothest; the first pass has none (there
    it cost keys and falls: docs/training-log.md)."""
    refine_jerk_kept_share: float = 0.5
    """Share of the second pass's kept states chosen with its jerk cost; the rest on tracking
    alone (all with it, the second pass met dead ends on 7 of 12 validation runs)."""
    refine_key_slack_m: float = 0.01
    """The second plan is kept only if its root misses the keys by at most this much more
    (mean, m) than the first plan's."""
    refine_offset_memory: float = 0.0
    """``offset_memory`` of the second pass: 0.5 lowered jerk further on validation clips and
    missed keys by a little more (docs/training-log.md)."""
    restarts: int = 2
    """Whole plans at most, from the seeds seed, seed + 1, ...: another is made while the best
    so far fell or misses the keys by more than ``restart_above_m`` (key MPJPE); the one whose
    poses hit the keys closest is kept, a fall always losing (``engine``). The search is
    chaotic: two seeds of one clip often differ 2× in key error, so a second plan where the
    first missed buys more than a second pass does (docs/results.md)."""
    restart_above_m: float = 0.10
    """Key MPJPE (m) a plan must miss by for another to be made (0: always ``restarts``)."""
    fall_restarts: int = 2
    """Further whole plans, beyond ``restarts``, while every plan so far fell: a bake that
    falls is of no use, and another seed often stands (docs/results.md). 0: none."""
    guided_share: float = 0.5
    """Samples per segment of a first, policy-guided plan (``planner_guide``) as a share of
    ``samples`` (0: none), made before the plans above where the planner has a policy for it
    (``SamplingPlanner``'s ``first_guide_policy``): kept if it stands within
    ``restart_above_m`` of the keys, else the plans above are made and the closest of all is
    kept. On Bandai-Namco clips the guided plan hits the keys closer than the unguided at
    half the samples; off them (CMU) the policy leads it astray and the unguided plans are
    kept (docs/results.md)."""
    guided_noise_scale: float = 1.0
    """The guided first plan's sampling noise as a share of the unguided plans'
    (``noise_scale``). Smaller offsets mean less jerk, but the plan then stands within 10 cm
    of the keys only where the policy knows the motion: at 0.3 on 8 of 16 held-out ds-2 clips
    (15 at 1), no ds-1 or CMU clip, and it fell under pushes (docs/results.md), so the
    default is 1."""
    guided_jerk: float = 0.0
    """Weight of a jerk cost in a guided plan's selection (as ``refine_jerk``, on
    ``refine_jerk_kept_share`` of its kept states; 0: none). At 0.5 on six validation clips
    at two seeds: a quarter less jerk on the walks, none on the runs, the keys 0.2 cm closer
    at one seed and 1.3 cm further at the other (docs/training-log.md): off."""
    threads: int | None = None
    """Rollout threads; None: every core."""
    weights: CostWeights = field(default_factory=CostWeights)

    def kept_states(self) -> int:
        return max(1, self.kept or self.samples // 10)

    def guided_samples(self) -> int:
        """Samples per segment of the guided first plan (0: none)."""
        return int(round(self.samples * self.guided_share))


def key_masks(steps: int, key_steps, key_joints) -> tuple[np.ndarray, np.ndarray | None]:
    """[steps] bool: the steps ending on a key; [steps, J] bool or None: the joints each step's
    key sets (every joint where no key is)."""
    at_key = np.zeros(steps, dtype=bool)
    at_key[np.asarray(key_steps, dtype=int)] = True
    joints = None
    if key_joints is not None:
        joints = np.ones((steps, np.shape(key_joints)[1]), dtype=bool)
        joints[np.asarray(key_steps, dtype=int)] = key_joints
    return at_key, joints


def sampling_noise_rad(humanoid, config: PlannerConfig) -> np.ndarray:
    """[nu]: the offsets' standard deviation (rad) per actuated coordinate, ``noise_scale``
    applied: what a bake records of how its planner sampled."""
    from .sim import ActuatorLayout

    actuators = ActuatorLayout.of(humanoid)
    table = dict(NOISE_RAD)
    if config.knee_noise_rad is not None:
        table.update({k: (config.knee_noise_rad, 0.0, 0.0) for k in KNEES})
    sigma = np.zeros(actuators.nu)
    for name, first in zip(actuators.joints, actuators.first):
        s = table.get(name)
        if s is None:
            continue
        n = 3 if humanoid.joint_kind[name] == "ball" else 1
        sigma[first:first + n] = s[:n]
    return sigma * config.noise_scale


@dataclass
class PlanStats:
    samples: int = 0
    physics_steps: int = 0
    backtracks: int = 0
    redone_segments: int = 0
    dead_ends_s: list[float] = field(default_factory=list)
    segments: int = 0
    key_retries: int = 0
    refined: bool = False  # the second pass's plan was kept
    pass_costs: list[float] = field(default_factory=list)  # each finished pass's plan, no jerk
    pass_key_root_m: list[float] = field(default_factory=list)  # and its mean root miss at keys


@dataclass
class PlanResult:
    qpos: np.ndarray  # [steps + 1, nq] at every control step, from the start state
    qvel: np.ndarray  # [steps + 1, nv]
    ctrl: np.ndarray  # [steps * substeps, nu + xfrc]: the controls that reproduce it
    stats: PlanStats
    segment_cost: np.ndarray  # [segments] the committed chain's cost of each segment (no jerk)
    # [segments, nu] the committed chain's sampled offsets (rad) on its pass's base: the
    # correction the search chose over the reference's (or the guide's) PD targets
    offsets: np.ndarray


@dataclass
class _Beam:
    """The kept states after one segment, and how they were reached."""

    state: np.ndarray  # [B, nstate] at the segment's end
    offset: np.ndarray  # [B, nu] offset the segment ended with
    parent: np.ndarray  # [B] index into the previous beam
    cost: np.ndarray  # [B] this segment's cost, what the search ranks (jerk included)
    qpos: np.ndarray  # [B, L, nq] after each control step of the segment
    qvel: np.ndarray  # [B, L, nv]
    fallen: np.ndarray  # [B, L]
    ctrl: np.ndarray  # [B, L * substeps, ncontrol]
    tail: np.ndarray  # [B, 3, 3J] the joints' world positions at the last 3 control steps
    track: np.ndarray  # [B] this segment's cost without the jerk


class SamplingPlanner:
    """Plans one clip: ``plan`` yields progress in [0, 1], then a :class:`PlanResult`."""

    name = "planner (sampling, physical)"
    observation = None  # reads the simulator's states, not a policy observation
    velocity_lead_s = 0.1  # PD targets led like the policies' (kd / kp)
    reference = "kinematic"  # the keys' slerp is no gait: sampling around it falls

    def __init__(self, humanoid, config: PlannerConfig = PlannerConfig(), guide_policy=None,
                 first_guide_policy=None):
        import mujoco

        from .kinematics import QposLayout
        from .sim import ActuatorLayout, quiet_mujoco_log

        quiet_mujoco_log()
        self._mj = mujoco
        self.config = config
        self.guide_policy = guide_policy  # a policy whose PD targets are the base, or None
        # the guided first plan's planner (``PlannerConfig.guided_share``), or None
        self.guided_first = None
        if first_guide_policy is not None and guide_policy is None and config.guided_samples():
            self.guided_first = SamplingPlanner(
                humanoid, replace(config, samples=config.guided_samples(), guided_share=0.0,
                                  noise_scale=config.noise_scale * config.guided_noise_scale),
                first_guide_policy)
        xml, self.sensors = planner_xml(humanoid)
        self.model = mujoco.MjModel.from_xml_string(xml)
        # Each segment starts from a saved state, which carries no solver warm start; with the
        # warm start off everywhere, the committed chain is exactly one continuous simulation
        # of its controls (``PlanResult.ctrl``) from the start state.
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_WARMSTART)
        if config.contact_timeconst_s is not None:
            self.model.geom_solref[:, 0] = config.contact_timeconst_s
        self.layout = QposLayout.of(humanoid, self.model)
        self.actuators = ActuatorLayout.of(humanoid)
        self.substeps = humanoid.config.physics_hz // 30
        self.cost = StepCost(self.layout, self.sensors, humanoid.skeleton.offsets_m[0, 2],
                             config.weights)
        self.sigma = sampling_noise_rad(humanoid, config)
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.nstate = mujoco.mj_stateSize(self.model, self.spec)
        self.threads = max(1, config.threads or os.cpu_count() or 1)

    def start_state(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        mj = self._mj
        d = mj.MjData(self.model)
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        mj.mj_forward(self.model, d)
        out = np.empty(self.nstate)
        mj.mj_getState(self.model, d, out, self.spec)
        return out

    def _root_beam(self, start: np.ndarray, qpos0: np.ndarray, qvel0: np.ndarray,
                   ncontrol: int) -> _Beam:
        """The beam every pass starts from: the start state alone, with no jerk history."""
        nbodies = self.sensors.bodies.stop - self.sensors.bodies.start
        return _Beam(start[None], np.zeros((1, self.actuators.nu)), np.zeros(1, int),
                     np.zeros(1), qpos0[None, None], qvel0[None, None],
                     np.zeros((1, 1), bool), np.zeros((1, 0, ncontrol)),
                     np.full((1, 3, nbodies), np.nan), np.zeros(1))

    def plan(self, qpos0: np.ndarray, qvel0: np.ndarray, base_ctrl: np.ndarray,
             ref_qpos: np.ndarray, ref_qvel: np.ndarray, key_steps: np.ndarray,
             xfrc: np.ndarray | None = None, seed: int = 0,
             key_joints: np.ndarray | None = None, guide=None) -> Iterator[float | PlanResult]:
        """``base_ctrl`` [steps, nu]: the reference's PD targets of each control step;
        ``ref_qpos``/``ref_qvel`` [steps, ...]: the reference after each step; ``key_steps``:
        indices of steps ending on a key; ``xfrc`` [steps * substeps, nbody * 6] or None:
        pushes per physics step; ``key_joints`` [len(key_steps), J] bool or None: the joints
        each key sets (partial keys aim only at those); ``guide`` (a ``PolicyGuide``) or None:
        corrects the base from each candidate's state at every control step. Yields progress,
        then the result."""
        from mujoco import rollout

        steps = len(base_ctrl)
        ref = reference_readings(self.model, ref_qpos, ref_qvel)
        at_key, joints = key_masks(steps, key_steps, key_joints)
        start = self.start_state(qpos0, qvel0)
        ncontrol = self.actuators.nu + (xfrc.shape[1] if xfrc is not None else 0)
        root = self._root_beam(start, qpos0, qvel0, ncontrol)
        rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5A3C]))
        stats = PlanStats()
        c = self.config
        share = c.samples / (c.samples + c.refine_samples)
        runner = _Runner(self, rollout, base_ctrl, ref, at_key, xfrc, joints, guide,
                         jerk=c.guided_jerk if guide is not None else 0.0)
        try:
            beams = yield from self._chain(runner, root, c.samples, rng, stats, key_steps, share)
        finally:
            runner.close()
        result = _trace(beams, ncontrol, stats)
        if c.refine_samples > 0:
            # Around the first plan's offsets, low-passed, with smaller noise: the first plan
            # found where to go; the second keeps most of it with smoother PD targets.
            offsets = _per_control_step(result.ctrl[:, :self.actuators.nu]
                                        - runner._base(0, steps), self.substeps)
            smooth = _gaussian_smooth(offsets, c.refine_smooth_s * 30)
            runner = _Runner(self, rollout, base_ctrl + smooth, ref, at_key, xfrc, joints,
                             None, sigma=self.sigma * c.refine_noise_scale,
                             memory=c.refine_offset_memory, jerk=c.refine_jerk)
            try:
                again = yield from self._chain(runner, root, c.refine_samples, rng, stats,
                                               key_steps, 1.0 - share, share, give_up=True)
            finally:
                runner.close()
            refined = None if again is None else _trace(again, ncontrol, stats)
            if self._keep_second(result, refined, ref_qpos, key_steps, stats):
                result, beams, stats.refined = refined, again, True
            yield 1.0
        stats.segments = len(beams) - 1
        yield result

    def _keep_second(self, first: PlanResult, second: PlanResult | None, ref_qpos: np.ndarray,
                     key_steps, stats: PlanStats) -> bool:
        """Whether the second plan replaces the first: not if it tracks worse (a fall costs more
        than any miss) or misses the keys by more (a smoother plan that tracks as well overall
        can drift off them). Records both plans' figures in ``stats``."""
        plans = [p for p in (first, second) if p is not None]
        stats.pass_costs = [round(float(p.segment_cost.sum()), 3) for p in plans]
        stats.pass_key_root_m = [round(self._key_root_m(p, ref_qpos, key_steps), 4)
                                 for p in plans]
        return (second is not None
                and second.segment_cost.sum() <= first.segment_cost.sum()
                and stats.pass_key_root_m[1]
                <= stats.pass_key_root_m[0] + self.config.refine_key_slack_m)

    def _key_root_m(self, plan: PlanResult, ref_qpos: np.ndarray, key_steps) -> float:
        """Mean distance (m) of the plan's root from the reference's at the keys."""
        steps = np.asarray(key_steps, dtype=int)
        if len(steps) == 0:
            return 0.0
        r = self.layout.qpos_adr["Hips"]
        return float(np.linalg.norm(plan.qpos[steps + 1, r:r + 3] - ref_qpos[steps, r:r + 3],
                                    axis=-1).mean())

    def _chain(self, runner, root, samples: int, rng, stats: PlanStats, key_steps,
               share: float = 1.0, done: float = 0.0, give_up: bool = False
               ) -> Iterator[float]:
        """One pass over the clip from ``root``: yields progress (scaled to ``share`` after
        ``done``), returns the beams of the committed segments, or None at the first dead end
        with ``give_up`` (the second pass: its small noise rarely finds a way back, and each
        retry multiplies the samples)."""
        seg = self.config.segment_steps
        steps = len(runner.base)
        bounds = list(range(0, steps, seg)) + [steps]
        beams: list[_Beam] = [root]
        retries: dict[int, int] = {}
        keys = _KeyRetries(self.config, key_steps, seg, runner.ref.qpos, self.layout)
        k, backtracks = 0, stats.backtracks
        while k < len(bounds) - 1:
            grow = self.config.backtrack_growth ** min(retries.get(k, 0), 3)
            beam = runner.segment(beams[k], bounds[k], bounds[k + 1], int(samples * grow), rng,
                                  stats)
            dead_end = bool(np.all(beam.fallen.any(axis=1)))
            if dead_end and (give_up or stats.backtracks - backtracks < self.config.max_backtracks):
                stats.dead_ends_s.append(round(bounds[k + 1] / 30, 2))
                if give_up:
                    return None
                back = max(0, k - int(round(self.config.backtrack_s * 30 / seg)))
                retries[back] = retries.get(back, 0) + 1
                stats.backtracks += 1
                del beams[back + 1:]
                keys.forget_after(back)
                k = back
                continue
            beams.append(beam)
            k = keys.after_segment(k, beams, stats)
            yield done + share * bounds[k] / steps
        return beams


class _Runner:
    """One segment's candidates: controls, one rollout call, costs, selection."""

    def __init__(self, planner: SamplingPlanner, rollout, base_ctrl, ref: Readings,
                 at_key: np.ndarray, xfrc, key_joints: np.ndarray | None, guide=None,
                 sigma: np.ndarray | None = None, memory: float | None = None,
                 jerk: float = 0.0):
        self.p, self.base, self.ref, self.at_key, self.xfrc = planner, base_ctrl, ref, at_key, xfrc
        self.jerk = jerk
        # jerk in units of the reference's own (a run's is several times a walk's)
        self.jerk_scale = max(JERK_FLOOR_M_S3,
                              rms_jerk_m_s3(ref.sensors[:, planner.sensors.bodies]))
        self.sigma = planner.sigma if sigma is None else sigma
        self.memory = planner.config.offset_memory if memory is None else memory
        self.guide = guide
        self.key_joints = key_joints
        self.nu = planner.actuators.nu
        self.ncontrol = self.nu + (xfrc.shape[1] if xfrc is not None else 0)
        mj = planner._mj
        self.control_spec = mj.mjtState.mjSTATE_CTRL | (
            mj.mjtState.mjSTATE_XFRC_APPLIED if xfrc is not None else 0)
        self.datas = [mj.MjData(planner.model) for _ in range(planner.threads)]
        self.pool = rollout.Rollout(nthread=planner.threads) if planner.threads > 1 else None
        self.rollout = rollout
        self.history: list[float] = []

    def close(self) -> None:
        if self.pool is not None:
            self.pool.close()
            self.pool = None

    def segment(self, beam: _Beam, s0: int, s1: int, samples: int, rng, stats: PlanStats
                ) -> _Beam:
        out = self._search(beam, s0, s1, samples, rng, stats)
        best = float(out.cost.min())
        recent = self.history[-10:]
        if len(recent) >= 3 and best > self.p.config.spike_factor * float(np.median(recent)):
            stats.redone_segments += 1
            again = self._search(beam, s0, s1, 2 * samples, rng, stats)
            out = _best_of(out, again, self.p.config.kept_states())
        self.history.append(float(out.cost.min()))
        return out

    def _blew_up(self, state: np.ndarray, t0: np.ndarray) -> np.ndarray:
        """[n] bool: non-finite values, absurd speeds, or MuJoCo's reset after a bad
        acceleration (its clock starts again)."""
        from .sim import MAX_SPEED

        dt = self.p.model.opt.timestep
        clock = t0[:, None] + dt * (np.arange(state.shape[1]) + 1.0)
        qvel = state[:, :, 1 + self.p.model.nq:1 + self.p.model.nq + self.p.model.nv]
        return (~np.all(np.isfinite(state), axis=(1, 2))
                | np.any(np.abs(state[:, :, 0] - clock) > 0.5 * dt, axis=1)
                | ~np.all(np.abs(qvel) <= MAX_SPEED, axis=(1, 2)))

    def _base(self, s0: int, s1: int) -> np.ndarray:
        """[L × substeps, nu]: the reference's targets at every physics step, interpolated
        between the control steps' (centred on them), so the PD targets never jump."""
        sub = self.p.substeps
        if not self.p.config.smooth_targets:
            return np.repeat(self.base[s0:s1], sub, axis=0)
        f = s0 - 0.5 + (np.arange((s1 - s0) * sub) + 1.0) / sub
        f = np.clip(f, 0.0, len(self.base) - 1.0)
        i0 = np.minimum(np.floor(f).astype(int), len(self.base) - 2) if len(self.base) > 1 \
            else np.zeros(len(f), int)
        w = (f - i0)[:, None]
        i1 = np.minimum(i0 + 1, len(self.base) - 1)
        return self.base[i0] * (1.0 - w) + self.base[i1] * w

    def _rollout(self, states: np.ndarray, ctrl: np.ndarray):
        kwargs = dict(control_spec=self.control_spec, skip_checks=False)
        ctrl = np.ascontiguousarray(ctrl)
        if self.pool is not None:
            return self.pool.rollout(self.p.model, self.datas, states, ctrl, **kwargs)
        return self.rollout.rollout(self.p.model, self.datas[0], states, ctrl, **kwargs)

    def _guided_rollout(self, states: np.ndarray, ctrl: np.ndarray, s0: int, length: int):
        """One control step at a time, the guide's correction from each candidate's own state
        added to its controls (``ctrl`` is updated in place, so the chain replays)."""
        sub, nu = self.p.substeps, self.nu
        out_state, out_sensors = [], []
        for j in range(length):
            part = slice(j * sub, (j + 1) * sub)
            ctrl[:, part, :nu] += self.guide.residual(states, s0 + j)[:, None]
            state, sensors = self._rollout(states, ctrl[:, part])
            out_state.append(state)
            out_sensors.append(sensors)
            states = state[:, -1]
        return np.concatenate(out_state, axis=1), np.concatenate(out_sensors, axis=1)

    def simulate(self, states: np.ndarray, ctrl: np.ndarray, s0: int
                 ) -> tuple[np.ndarray, np.ndarray, Readings]:
        """Candidates from ``states`` [n, nstate] under PD targets ``ctrl`` [n, L × substeps,
        nu] from control step ``s0``, the pushes (and the guide's corrections) added: (the
        controls that replay them, the physics states, the readings after each control
        step)."""
        p, sub = self.p, self.p.substeps
        n, length = len(ctrl), ctrl.shape[1] // sub
        if self.xfrc is not None:
            push = np.broadcast_to(self.xfrc[None, s0 * sub:(s0 + length) * sub],
                                   (n, length * sub, self.xfrc.shape[1]))
            ctrl = np.concatenate([ctrl, push], axis=-1)
        if self.guide is not None:
            state, sensors = self._guided_rollout(states, ctrl, s0, length)
        else:
            state, sensors = self._rollout(states, ctrl)
        ends = np.arange(length) * sub + sub - 1
        nq, nv = p.model.nq, p.model.nv
        return ctrl, state, Readings(state[:, ends, 1:1 + nq], state[:, ends, 1 + nq:1 + nq + nv],
                                     sensors[:, ends])

    def _search(self, beam: _Beam, s0: int, s1: int, samples: int, rng, stats) -> _Beam:
        p, sub = self.p, self.p.substeps
        n_beam = len(beam.state)
        per = max(1, samples // n_beam)
        parent = np.repeat(np.arange(n_beam), per)
        n = len(parent)
        rho = self.memory
        old = beam.offset[parent]
        fresh = rng.standard_normal((n, self.nu)) * self.sigma
        fresh[::per] = 0.0  # the first candidate of each state decays towards the reference
        new = rho * old + np.sqrt(1.0 - rho**2) * fresh
        length = s1 - s0
        # the new offset is reached after ``offset_ramp_steps`` physics steps
        blend = np.minimum((np.arange(length * sub) + 1.0) / p.config.offset_ramp_steps, 1.0)
        ctrl = self._base(s0, s1)[None] + old[:, None] + blend[None, :, None] * (new - old)[:, None]
        ctrl, state, sim = self.simulate(beam.state[parent], ctrl, s0)
        qpos, qvel = sim.qpos, sim.qvel
        stats.samples += n
        stats.physics_steps += n * length * sub
        ref = Readings(self.ref.qpos[s0:s1], self.ref.qvel[s0:s1], self.ref.sensors[s0:s1])
        joints = None if self.key_joints is None else self.key_joints[s0:s1]
        step_cost = p.cost(sim, ref, self.at_key[s0:s1], joints)
        bodies = sim.sensors[:, :, p.sensors.bodies]
        tail = np.concatenate([beam.tail[parent], bodies], axis=1)[:, -3:]
        track = step_cost.sum(axis=1)
        if self.jerk > 0:
            step_cost = step_cost + jerk_cost(beam.tail[parent], bodies, self.jerk,
                                              self.jerk_scale)
        bad = self._blew_up(state, beam.state[parent, 0])
        if bad.all():
            from .sim import SimulationBlowUp

            raise SimulationBlowUp(f"the simulation blew up at t = {s0 / 30:.2f} s in every "
                                   f"one of {n} candidates; nothing was written")
        cost = np.where(bad, np.inf, step_cost.sum(axis=1))
        track = np.where(bad, np.inf, track)
        fallen = p.cost.fallen(sim) | bad[:, None]
        share = p.config.refine_jerk_kept_share if self.jerk > 0 else 1.0
        keep = _select(cost, track, p.config.kept_states(), share)
        return _Beam(state[keep, -1], new[keep], parent[keep], cost[keep], qpos[keep],
                     qvel[keep], fallen[keep], ctrl[keep], tail[keep], track[keep])


class _KeyRetries:
    """Replans a key interval whose key the plan misses, keeping the best of the attempts."""

    def __init__(self, config: PlannerConfig, key_steps, seg: int, ref_qpos: np.ndarray,
                 layout):
        self.config, self.ref_qpos, self.seg = config, ref_qpos, seg
        self.key_steps = {int(s) // seg: int(s) for s in np.asarray(key_steps, dtype=int)}
        order = sorted(self.key_steps)
        self.start = {kk: (order[i - 1] + 1 if i else 0) for i, kk in enumerate(order)}
        self.root = layout.qpos_adr["Hips"]
        self.tries: dict[int, int] = {}
        self.best: dict[int, tuple[float, list[_Beam]]] = {}

    def forget_after(self, k: int) -> None:
        """Attempts that start after segment ``k`` no longer start from the kept plan."""
        self.best = {kk: v for kk, v in self.best.items() if self.start[kk] <= k}

    def miss_m(self, kk: int, beam: _Beam, seg_start: int) -> float:
        """How far (m) the root of the beam's cheapest state is from key ``kk``'s."""
        i = int(np.argmin(beam.cost))
        step = self.key_steps[kk]
        r = self.root
        return float(np.linalg.norm(beam.qpos[i, step - seg_start, r:r + 3]
                                    - self.ref_qpos[step, r:r + 3]))

    def after_segment(self, k: int, beams: list[_Beam], stats: PlanStats) -> int:
        """The next segment to plan after segment ``k`` was appended to ``beams``."""
        if k not in self.key_steps or self.config.key_retries <= 0:
            return k + 1
        start = self.start[k]
        miss = self.miss_m(k, beams[-1], k * self.seg)
        best = self.best.get(k)
        if best is None or miss < best[0]:
            self.best[k] = best = (miss, beams[start + 1:])
        tries = self.tries.get(k, 0)
        c = self.config
        allowed = c.key_retries + (c.key_far_retries if best[0] > c.key_far_m else 0)
        if miss > c.key_tolerance_m and tries < allowed:
            self.tries[k] = tries + 1
            stats.key_retries += 1
            del beams[start + 1:]
            return start
        beams[start + 1:] = best[1]
        del self.best[k]
        return k + 1


def _select(cost: np.ndarray, track: np.ndarray, kept: int, share: float) -> np.ndarray:
    """Indices of the ``kept`` states that go on: ``share`` of them the cheapest on ``cost``,
    the rest the cheapest on ``track`` (tracking alone) among the others; the calmest states
    alone lead into dead ends."""
    keep = np.argsort(cost, kind="stable")[:kept]
    n_track = int(round(kept * (1.0 - share)))
    if n_track <= 0:
        return keep
    first = keep[:kept - n_track]
    others = np.setdiff1d(np.arange(len(cost)), first)
    return np.concatenate([first, others[np.argsort(track[others], kind="stable")[:n_track]]])


def _best_of(a: _Beam, b: _Beam, kept: int) -> _Beam:
    """The ``kept`` cheapest of two searches of the same segment from the same beam."""
    cost = np.concatenate([a.cost, b.cost])
    keep = np.argsort(cost, kind="stable")[:kept]
    return _Beam(*(np.concatenate([getattr(a, f), getattr(b, f)])[keep]
                   for f in _Beam.__dataclass_fields__))


def _per_control_step(x: np.ndarray, substeps: int) -> np.ndarray:
    """[steps × substeps, n] -> [steps, n]: the mean over each control step's physics steps."""
    return x.reshape(-1, substeps, x.shape[-1]).mean(axis=1)


def _gaussian_smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    """``x`` [T, n] low-passed along T by a Gaussian of ``sigma`` samples (edges held)."""
    if sigma <= 0 or len(x) < 2:
        return x.copy()
    r = int(np.ceil(3 * sigma))
    w = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    w /= w.sum()
    padded = np.concatenate([np.repeat(x[:1], r, axis=0), x, np.repeat(x[-1:], r, axis=0)])
    return np.stack([np.convolve(padded[:, j], w, mode="valid") for j in range(x.shape[1])], 1)


def _trace(beams: list[_Beam], ncontrol: int, stats: PlanStats) -> PlanResult:
    """Follow the parent links back from the cheapest final state."""
    i = int(np.argmin(beams[-1].cost))
    qpos, qvel, ctrl, cost, offsets = [], [], [], [], []
    for beam in reversed(beams[1:]):
        qpos.append(beam.qpos[i])
        qvel.append(beam.qvel[i])
        ctrl.append(beam.ctrl[i])
        cost.append(float(beam.track[i]))
        offsets.append(beam.offset[i])
        i = int(beam.parent[i])
    first = beams[0]
    return PlanResult(np.concatenate([first.qpos[0], *reversed(qpos)]),
                      np.concatenate([first.qvel[0], *reversed(qvel)]),
                      np.concatenate(list(reversed(ctrl))) if ctrl else np.zeros((0, ncontrol)),
                      stats, np.array(cost[::-1]),
                      np.array(offsets[::-1]).reshape(len(offsets), first.offset.shape[1]))
