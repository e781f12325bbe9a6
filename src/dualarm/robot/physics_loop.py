"""The laws in the loop: each control tick, from what the robot measures, where its hands go.

Every tick (period ``1/rate_hz``, 250 Hz by default, MuJoCo stepping ``1/physics_hz`` = 2 ms
underneath) the controller (:mod:`dualarm.robot.loop_controller`: one compiled function, as
generated C or with XLA) senses — forward kinematics of the measured joints, each agent's own
noisy, delayed view —, decides — each agent's row of the scenario's law on its own view,
decentralized —, saturates (u, ω), resolves the hand twist into joint rates (damped least
squares, the links' clearance in the null space), filters them for the links' safety
(:mod:`dualarm.robot.safety_filter`) and the joint limits, and integrates the joints' command;
the fingers' Chapter 5 law (5.3) runs on their measured offsets in the same call.

This module is the plant loop around it: MuJoCo's model and steps, the supervisor's phases —
``approach`` (arms under the law, fingers open and raised above the object's top) → ``lower``
(the fingertips come down beside the object) once both hands are within
``arrive_position``/``arrive_heading`` of their goals for 0.1 s; from then on each hand holds
the pose it arrived at (the resolved-rate feedback on the latched pose, as the agents' model
holds the hands while the fingers close) → ``close`` → ``squeeze`` (0.6 s: the fingertip
targets move 6 mm past the surface, the 5 N force limit presses) → ``lift`` (1 s: the planar
robot's base slide, the Panda's task height) → ``hold`` —, the re-planning (an arm pressing on
a joint limit, or both arms when the hands stall, retreat to the start posture), and the
checks. Success = every check passes (:data:`CHECKS`); the first to fail, and why, is reported.

Each tick of :func:`run_loop`: the controller's tick, the monitors on its outputs (joint limits,
a finite command), the re-planning, the current phase's handler, MuJoCo's steps, the contacts
and the object, the record. Its parts live beside it: :mod:`~dualarm.robot.loop_plant` (MuJoCo's
model and one run's state in it), :mod:`~dualarm.robot.loop_phases` (the supervisor),
:mod:`~dualarm.robot.loop_replanning` (the retreats and the stall watch) and
:mod:`~dualarm.robot.loop_checks` (the monitors, the verdict, the metrics).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from dualarm.config import computes_in_float64
from dualarm.end_effectors.assemble import assemble_system
from dualarm.end_effectors.enclosure import offset_boundary
from dualarm.errors import ScenarioError
from dualarm.fields.dipolar import split_structure
from dualarm.fields.obstacles import ShapeSet, grown_shapes, is_circle, translated
from dualarm.fingers.run import finger_system
from dualarm.robot.link_clearance import covering_capsules, object_capsule
from dualarm.robot.loop_checks import (
    CHECKS,
    Monitors,
    Verdict,
    executed_twists,
    run_metrics,
    twist_errors,
)
from dualarm.robot.loop_controller import (
    ControllerShape,
    TickConstants,
    TickInputs,
    controller,
    pair_named,
)
from dualarm.robot.loop_mjcf import (
    OBJECT_HALF_HEIGHT,
    PEDESTAL_RADIUS,
    TIP_RADIUS,
    joint_gains,
    object_height,
)
from dualarm.robot.loop_object import REGRASPS, ObjectPush, ObjectWatch, moved_scenario
from dualarm.robot.loop_phases import CLOSING, UNTOUCHED, Phase, Supervisor, max_ticks
from dualarm.robot.loop_plant import LoopModel, Plant, build_model, grid_view, import_mujoco
from dualarm.robot.loop_replanning import Retreats, StallWatch
from dualarm.robot.loop_settings import LoopSettings
from dualarm.robot.mink_baseline import MinkApproach
from dualarm.robot.model_robots import MODEL_PAIRS, PUBLISHED_ROBOTS, TABLE_ROBOT, table_pair_name
from dualarm.robot.models import ArmPair

# --robot → its arm pair: the DH pairs, and the published robots (robot.model_robots)
CLOSED_LOOP_ROBOTS = {"mujoco": "planar", "mujoco-panda": "spatial", **PUBLISHED_ROBOTS,
                      TABLE_ROBOT: "the scenario's [robot]"}  # fmt: skip
REPORT_EVERY = 25  # ticks between progress reports (0.1 s at 250 Hz)
LIMIT_MARGIN = 0.03  # rad: the controller's soft limits lie this far inside each range


# --------------------------------------------------------------------------------------------
# One closed-loop run


@dataclass
class ClosedLoopResult:
    """What a closed-loop run did: the verdict, per-check results, and (``record``) every tick."""

    robot: str
    law: str
    settings: LoopSettings
    success: bool
    failed: str | None  # the first check that failed
    reason: str
    checks: dict[str, bool | None]
    times: dict[str, float]  # phase start times
    metrics: dict[str, Any]
    wall_s: float
    sim_s: float
    records: dict[str, np.ndarray] = field(default_factory=dict)
    qpos: np.ndarray | None = None  # (ticks, nq) for replays and animations
    agents: list[str] = field(default_factory=list)
    sides: tuple[str, ...] = ()
    interrupted: bool = False  # Ctrl-C: the ticks before it are kept

    @property
    def real_time_factor(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("inf")

    def summary(self) -> dict[str, Any]:
        return {
            "robot": self.robot,
            "mode": "closed_loop",
            "law": self.law,
            "controller": self.settings.controller,  # "agents" (the law) or the mink baseline
            "success": self.success,
            "failed": self.failed,
            "reason": self.reason,
            "checks": self.checks,
            "phase_times": self.times,
            "metrics": self.metrics,
            "sim_s": self.sim_s,
            "wall_s": self.wall_s,
            "real_time_factor": self.real_time_factor,
            "interrupted": self.interrupted,
            "settings": {k: v for k, v in self.settings.__dict__.items()},
        }


@dataclass
class LoopProblem:
    """Everything fixed across runs of one (scenario, arm pair, law, settings): compile once,
    run from many starts (:meth:`run`)."""

    robot: str
    grasp: Any
    law: str
    settings: LoopSettings
    # made by __post_init__ from the above
    pair: ArmPair = field(init=False)
    agents: list[str] = field(init=False)
    sides: tuple[str, ...] = field(init=False)
    lm: LoopModel = field(init=False)

    @computes_in_float64
    def __post_init__(self):
        sc = self.grasp.arms
        if self.robot not in CLOSED_LOOP_ROBOTS:
            raise ScenarioError("--robot", f"{self.robot!r} has no closed loop")
        self.pair = pair_named(loop_pair_name(self.robot, self.settings, self.grasp))
        self.agents = [a.name for a in sc.agents]
        hands = {h.agent: h for h in self.grasp.hands}
        if set(hands) != set(self.agents) or len({len(h.fingers) for h in hands.values()}) != 1:
            raise ScenarioError(
                "hands", "the closed loop needs one hand per agent, same finger count"
            )
        if hands[self.agents[0]].dim != 2:
            raise ScenarioError("hands", "the closed loop runs 2D fingers (the hand's plane)")
        self.sides = tuple("right" if a.start[0] >= 0 else "left" for a in sc.agents)
        if len(set(self.sides)) != 2:
            raise ScenarioError("arms.agents", "one agent per arm: starts on either side of x = 0")
        self.ob = next(o for o in sc.obstacles if o.name == self.grasp.object)
        order = [hands[a] for a in self.agents]
        self.lm = build_model(
            self.pair, self.sides, [[f.name for f in h.fingers] for h in order], self.ob,
            1.0 / self.settings.physics_hz,
        )  # fmt: skip
        # the fingers' systems: object factor from the scenario (its centre is replaced by the
        # one each hand senses every tick), radius grown by the tip's
        systems = []
        for a in self.agents:
            k = next(j for j, h in enumerate(self.grasp.hands) if h.agent == a)
            fs = finger_system(self.grasp.finger_scenario(k))
            if is_circle(self.ob):
                fs = fs._replace(
                    object_center=jnp.zeros(2),
                    object_radius=jnp.asarray(self.ob.radius + TIP_RADIUS),
                )
            else:  # about its reference point, tip-grown: each tick moves it into the hand
                about = ShapeSet.of([translated(self.ob, -self.ob.centre())], circles=True)
                assert about is not None  # one obstacle
                fs = fs._replace(shapes=grown_shapes(about, TIP_RADIUS))
            fs = fs._replace(K=fs.K * self.settings.finger_speedup)
            systems.append(fs)
        self.fingers = jax.tree.map(lambda *x: jnp.stack(x), *systems)
        self.finger_start = np.array([[f.start for f in h.fingers] for h in order], float)
        # how far ahead of each palm its fingers close (their goals' furthest forward reach)
        self.finger_reach = np.array([max(f.goal[0] for f in h.fingers) for h in order], float)
        sys = assemble_system(robot_scenario(sc, self.settings), self.law)
        self.numbers, structure = split_structure(sys)
        s = self.settings
        self.limits = np.array(
            [[s.u_max or self.pair.v_max, s.omega_max or self.pair.w_max]] * len(self.agents)
        )
        self.gains = joint_gains(self.pair)
        shape = ControllerShape(
            self.pair.name, self.law, sc.theta_nh, s.delay_ticks, structure, self.sides
        )
        self.tick = controller(shape, self.tick_inputs(), self.constants(s), s.evaluate)

    @computes_in_float64
    def start_configuration(self) -> np.ndarray:
        """(A, n) joint angles that put each hand at its agent's start (reachability IK)."""
        from dualarm.robot.reach import check_pose

        out = []
        for a, side in zip(self.grasp.arms.agents, self.sides, strict=True):
            out.append(
                check_pose(
                    self.pair, side, a.start, self.pair.home[side], f"arms.agents.{a.name}.start"
                )
            )
        return np.stack(out)

    @computes_in_float64
    def tick_inputs(self, q=None, **values) -> TickInputs:
        """The tick's per-tick inputs, zeros (q: the start configuration) unless given."""
        A, n = len(self.agents), self.pair.arms[self.sides[0]].n
        q = np.zeros((A, n)) if q is None else np.asarray(q, float)
        base = dict(
            buf=np.zeros((self.settings.delay_ticks + 1, A, A, 3)), q=q, q_cmd=q,
            noise=np.zeros((A, A, 3)), height=self.pair.task.height, hold=0.0,
            hold_pose=np.zeros((A, 3)), fill=1.0, retreat=np.zeros(A),
            fingers=self.finger_start,
        )  # fmt: skip
        base.update(values)
        return TickInputs(**base)

    @computes_in_float64
    def constants(self, s: LoopSettings, numbers=None, object_xy=None) -> TickConstants:
        """The tick's constants for a run with settings ``s`` (``numbers``: the law's, if not
        the scenario's; ``object_xy``: where the object is, if not where the scenario puts it:
        :meth:`numbers_at` gives the law's numbers for it)."""
        centre = np.asarray(self.ob.centre() if object_xy is None else object_xy, float)
        chains = [self.pair.arms[sd] for sd in self.sides]
        hard_lo, hard_hi = np.stack([c.lower for c in chains]), np.stack([c.upper for c in chains])
        lo, hi = hard_lo + LIMIT_MARGIN, hard_hi - LIMIT_MARGIN
        kp, kv, _ = self.gains
        posture = self.retreat_posture if s.retreats else np.zeros_like(lo)
        return TickConstants(
            numbers=self.numbers if numbers is None else numbers, limits=self.limits,
            avoid=self.avoidance(s, centre), posture=posture, soft_lo=lo, soft_hi=hi,
            hard_lo=hard_lo, hard_hi=hard_hi, finger_law=self.fingers,
            object_centre=centre,
            arrive=np.array([s.arrive_position, s.arrive_heading]),
            safety=np.array([float(s.safety_distance > 0), s.safety_distance, s.safety_rate]),
            arm_obstacles=np.array([float(s.arm_obstacles > 0), s.arm_obstacles]),
            ratio=np.broadcast_to(kv / kp, lo.shape).copy(), dt=np.float64(s.dt),
            windup=np.float64(s.windup),
        )  # fmt: skip

    @computes_in_float64
    def avoidance(self, s: LoopSettings, centre=None) -> tuple:
        """The tick's ``avoid`` argument: the object's capsule (at ``centre``, default the
        scenario's), the obstacles' weights (the other arm; the object, for the Panda only: the
        planar links pass above it), d₀, k_c."""
        z_top = object_height(self.pair) + OBJECT_HALF_HEIGHT
        centre = self.ob.centre() if centre is None else centre
        weights = np.array([1.0, 1.0 if self.pair.kind == "spatial" else 0.0])
        if weights[1] > 0:
            ob_ends, ob_radii = object_capsules(self.ob, centre, z_top)
        else:  # the planar links pass above the object: one capsule, unused (weight 0)
            ob_ends, ob_radii = object_capsule(centre, self.ob.bounding_circle()[1], z_top)
        gain = s.clearance_gain if s.link_clearance else 0.0
        return ob_ends, ob_radii, weights, s.link_clearance or 1.0, gain

    @computes_in_float64
    def numbers_at(self, object_xy: np.ndarray):
        """The law's numbers with the object at ``object_xy`` and the grasp moved with it
        (:func:`~dualarm.robot.loop_object.moved_scenario`); the structure, so the compiled
        tick, is the same."""
        delta = np.asarray(object_xy, float) - self.ob.centre()
        moved = moved_scenario(self.grasp.arms, self.grasp.object, delta)
        numbers, _ = split_structure(
            assemble_system(robot_scenario(moved, self.settings), self.law)
        )
        return numbers

    @functools.cached_property
    @computes_in_float64
    def retreat_posture(self) -> np.ndarray:
        """(A, n): where a retreating arm goes, the scenario's start posture (its IK)."""
        return self.start_configuration()

    @computes_in_float64
    def run(
        self,
        q0: np.ndarray,
        *,
        settings: LoopSettings | None = None,
        report: Callable[[float, float], None] | None = None,
    ) -> ClosedLoopResult:
        """One grasp from joint angles ``q0`` (A, n); ``report(t, t_max)`` is called every
        :data:`REPORT_EVERY` ticks (a progress bar); Ctrl-C ends the run with the ticks so
        far (``interrupted``)."""
        return run_loop(self, q0, settings or self.settings, report)


def robot_scenario(sc, s: LoopSettings):
    """The arms' scenario with the law's gains fitted to the arm: heading gain K_ω at most
    ``s.Kw`` (the agents' K_ω = 100 /s exceeds the joint servos' bandwidth, k_p/k_v = 20 /s
    planar, and chatters in a 2 ms loop) and the hybrid law's arrive radius ``s.arrive_radius``
    (0.5 mm in the agents' model; on the arm, drive mode that close to the goal chases the
    field's axis, which turns fast there, and the heading chatters)."""
    gains = sc.gains.model_copy(update={"Kw": min(sc.gains.Kw, s.Kw)})
    hybrid = sc.hybrid.model_copy(update={"arrive_radius": s.arrive_radius})
    return sc.model_copy(update={"gains": gains, "hybrid": hybrid})


# --------------------------------------------------------------------------------------------
# The loop


@dataclass
class ControllerState:
    """What the controller's tick carries from one tick to the next, and its sensing noise."""

    tick: Callable[[TickInputs], tuple[np.ndarray, Mapping[str, np.ndarray]]]
    buf: np.ndarray  # the delay line of sensed poses (the tick's)
    q_cmd: np.ndarray  # (A, n) the joints' integrated command
    rng: np.random.Generator
    sigma: np.ndarray  # (3,) the noise's std on each sensed x, y, heading
    last_pose: np.ndarray | None = None  # the hands' poses the last tick measured (its view)
    hold_pose: np.ndarray | None = None  # where they hold from the lower phase on
    noisy: bool = field(init=False)
    no_noise: np.ndarray = field(init=False)
    zeros_pose: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        A = len(self.q_cmd)
        self.noisy, self.no_noise = bool(self.sigma.any()), np.zeros((A, A, 3))
        self.zeros_pose = np.zeros((A, 3))

    def decide(
        self, k: int, plant: Plant, height: float, holding: bool, retreat: np.ndarray
    ) -> Mapping[str, np.ndarray]:
        """Tick ``k``: sense (each agent's noisy view), decide, resolve into the joints'
        command; ``holding``: the hands hold the pose the last approach tick measured."""
        A = len(self.q_cmd)
        noise = self.rng.standard_normal((A, A, 3)) * self.sigma if self.noisy else self.no_noise
        if holding and self.hold_pose is None:
            assert self.last_pose is not None  # the approach ran a tick before any other phase
            self.hold_pose = self.last_pose.copy()
        hold_pose = self.hold_pose if holding else self.zeros_pose
        self.buf, out = self.tick(
            TickInputs(self.buf, plant.q, self.q_cmd, noise, height, float(holding), hold_pose,
                       float(k == 0), retreat, plant.fingers)
        )  # fmt: skip
        return out

    def act(self, out: Mapping[str, np.ndarray], plant: Plant) -> None:
        """The tick's joint command to the arms' actuators."""
        self.last_pose = out["pose"]
        self.q_cmd = out["q_cmd"]
        plant.arm_ctrl[...] = out["ctrl"]


RECORDED = ("pose", "seen", "u", "omega", "u_raw", "omega_raw", "twist_cmd", "goal",
            "goal_distance", "heading_error", "manipulability", "damping",
            "hold_error", "q_cmd", "clearance", "qdot")  # fmt: skip
METRICS_RECORDED = ("twist_cmd", "pose", "phase", "retreat")  # kept with record off too


@dataclass
class Recorder:
    """Every tick's state (``full``: the settings' ``record``), or what the metrics need."""

    full: bool
    gap_shape: tuple[int, ...]  # (A, F): the fingers' gaps, NaN outside the close and squeeze
    rec: dict[str, list] = field(init=False)
    qpos: list[np.ndarray] = field(default_factory=list)  # (full) MuJoCo's qpos after each tick

    def __post_init__(self) -> None:
        self.rec = {k: [] for k in RECORDED}
        self.rec.update(t=[], q=[], phase=[], object=[], fingers=[], finger_gap=[], retreat=[])

    def record(
        self, out: Mapping[str, np.ndarray], t: float, plant: Plant, phase: Phase,
        retreat: np.ndarray, closing: bool,
    ) -> None:  # fmt: skip
        rec = self.rec
        if not self.full:
            for key in ("twist_cmd", "pose"):
                rec[key].append(out[key].copy())
            rec["phase"].append(phase.value)
            rec["retreat"].append(retreat.copy())
            return
        for key in RECORDED:
            rec[key].append(out[key].copy())
        rec["t"].append(t)
        rec["q"].append(plant.q.copy())
        rec["phase"].append(phase.value)
        rec["retreat"].append(retreat.copy())
        rec["object"].append(plant.object_pos.copy())
        rec["fingers"].append(plant.fingers.copy())
        rec["finger_gap"].append(
            out["finger_gap"].copy() if closing else np.full(self.gap_shape, np.nan)
        )
        self.qpos.append(plant.data.qpos.copy())

    def keep_whole_ticks(self) -> int:
        """After Ctrl-C: the ticks recorded whole (every record as long), their number."""
        each_tick = [*self.rec.values(), self.qpos] if self.full else [
            self.rec[key] for key in METRICS_RECORDED
        ]  # fmt: skip
        kept = min(len(v) for v in each_tick)
        for v in each_tick:
            del v[kept:]
        return kept

    def twist_errors(self, A: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The executed twists (recorded as ``twist_exe``) and their errors against the
        commanded ones, linear and angular (:func:`~dualarm.robot.loop_checks.twist_errors`)."""
        rec = self.rec
        # the command of tick k is executed over tick k → k+1; measured while the law commands
        executed = executed_twists(np.reshape(rec["pose"], (-1, A, 3)), dt)  # 0 at the first
        rec["twist_exe"] = list(executed)
        # … and not while an arm retreats (it then executes a joint-space motion, not the law's)
        retreat_any = np.reshape(rec["retreat"], (len(rec["phase"]), A)).any(axis=1)
        law_ticks = (np.asarray(rec["phase"]) == Phase.APPROACH.value) & ~retreat_any
        return twist_errors(np.reshape(rec["twist_cmd"], (-1, A, 3)), executed, law_ticks, A)

    def arrays(self) -> dict[str, np.ndarray]:
        return {key: np.asarray(v) for key, v in self.rec.items()} if self.full else {}


@dataclass
class LoopRun:
    """One run's parts (:meth:`start`), each holding its own state."""

    prob: LoopProblem
    s: LoopSettings
    plant: Plant
    control: ControllerState
    verdict: Verdict
    monitors: Monitors
    retreats: Retreats
    supervisor: Supervisor
    recorder: Recorder
    soft_lo: np.ndarray  # (A, n) the controller's soft joint limits
    soft_hi: np.ndarray
    no_retreat: np.ndarray  # (A,) the tick's retreat input outside the approach
    watch: ObjectWatch  # the object, sensed every tick before the fingers close
    regrasp_log: list[str]  # when the grasp was planned again, and where
    push: ObjectPush | None = None  # a side force on the object during the hold
    baseline: MinkApproach | None = None  # --loop controller=mink: it drives the approach
    command_s: list[float] = field(default_factory=list)  # per approach tick: the command's cost

    @classmethod
    def start(cls, prob: LoopProblem, q0: np.ndarray, s: LoopSettings) -> LoopRun:
        lm, A = prob.lm, len(prob.agents)
        plant = Plant.start(
            lm,
            q0,
            prob.finger_start,
            prob.gains[2],
            s.torque_scale,
            s.substeps,
            s.noslip_iterations,
        )
        fixed = ("delay_ticks", "rate_hz", "physics_hz")
        if any(getattr(s, k) != getattr(prob.settings, k) for k in fixed):
            raise ValueError(f"{', '.join(fixed)} are the problem's: make a LoopProblem for them")
        c = prob.constants(s)
        prob.tick.start(c)
        sigma = np.array([s.noise_position, s.noise_position, s.noise_heading])
        buf = np.zeros((s.delay_ticks + 1, A, A, 3))
        control = ControllerState(prob.tick, buf, q0.copy(), np.random.default_rng(s.seed), sigma)
        verdict = Verdict()
        arms = prob.grasp.arms
        monitors = Monitors(
            verdict, prob.sides, c.hard_lo, c.hard_hi, lm.contact_code.tolist(), lm.geom_names,
            obstacles=tuple(arms.obstacles), agent_radii=tuple(a.radius for a in arms.agents),
        )  # fmt: skip
        baseline = MinkApproach(prob, lm, c, s) if s.controller == "mink" else None
        retreats = Retreats(s.retreats, c.posture, prob.sides, StallWatch(s.stall_window))
        supervisor = Supervisor(
            s, plant, verdict, retreats, prob.agents, prob.finger_start,
            prob.settings.arrive_position, c.soft_lo, c.soft_hi, prob.pair.task.height,
            prob.pair.kind == "spatial", prob.ob, prob.finger_reach,
        )  # fmt: skip
        recorder = Recorder(s.record, prob.finger_start.shape[:2])
        watch = ObjectWatch(prob.ob.centre(), s.noise_position, s.dt, s.seed)
        force = (s.push_object_x, s.push_object_y)
        push = ObjectPush(force, s.push_object_at, s.push_object_for) if any(force) else None
        return cls(prob, s, plant, control, verdict, monitors, retreats, supervisor, recorder,
                   c.soft_lo, c.soft_hi, np.zeros(A), watch, [], push, baseline)  # fmt: skip

    def follow_object(self, t: float) -> None:
        """Before the fingers close: the object sensed; moved past FOLLOW_TOL, the grasp is
        planned again where it is and the hands approach it again (at most REGRASPS times,
        then object_undisturbed fails)."""
        moved = self.watch.sense(self.plant.object_pos[:2], t)
        self.supervisor.object_moving = self.watch.since is not None
        if moved is None:
            return
        if self.watch.moves > REGRASPS:
            self.monitors.object_undisturbed(self.plant.object_pos, self.plant.object_start, t)
            return
        self.prob.tick.start(self.prob.constants(self.s, self.prob.numbers_at(moved), moved))
        self.supervisor.reapproach(t)
        self.retreats.stall.restart()
        self.regrasp_log.append(f"t = {t:.2f} s: to ({moved[0]:.3f}, {moved[1]:.3f}) m")

    def result(self, ticks: int, wall: float, interrupted: bool) -> ClosedLoopResult:
        """The verdict and metrics after ``ticks`` ticks."""
        prob, s = self.prob, self.s
        sim = ticks * s.dt
        self.monitors.final_joints(self.plant.q, sim)
        phase = self.supervisor.phase
        success, failed = self.verdict.conclude(phase.label, phase is Phase.DONE, interrupted, sim)
        lin, ang = self.recorder.twist_errors(len(prob.agents), s.dt)
        if self.baseline is not None:  # the recorded twist is the law's, which mink overrode
            lin, ang = lin[:0], ang[:0]
        rise = float(self.plant.object_pos[2] - self.plant.object_start[2])
        metrics = run_metrics(
            self.supervisor.times, lin, ang, self.monitors, self.retreats, rise, ticks, s.dt
        )
        metrics.update(regrasps=len(self.regrasp_log), regrasp_log=self.regrasp_log)
        if self.command_s:  # what one approach tick's command cost (the tick, and mink's QP)
            metrics.update(approach_command_us=1e6 * float(np.median(self.command_s)))
        if self.push is not None:  # how far the push moved the held object
            metrics.update(
                push_displacement=self.push.moved if self.push.origin is not None else None
            )
        return ClosedLoopResult(
            robot=prob.robot, law=prob.law, settings=s, success=success, failed=failed,
            reason=self.verdict.reason, checks=self.verdict.checks, times=self.supervisor.times,
            metrics=metrics, wall_s=wall, sim_s=sim, records=self.recorder.arrays(),
            qpos=np.asarray(self.recorder.qpos) if s.record else None, agents=prob.agents,
            sides=prob.sides, interrupted=interrupted,
        )  # fmt: skip


def run_loop(
    prob: LoopProblem,
    q0: np.ndarray,
    s: LoopSettings,
    report: Callable[[float, float], None] | None = None,
) -> ClosedLoopResult:
    """One closed-loop run from joint angles ``q0`` (:meth:`LoopProblem.run`): tick by tick
    until the hold ends, a check fails or time runs out; Ctrl-C ends it with the whole ticks so
    far (``interrupted``)."""
    run = LoopRun.start(prob, np.asarray(q0, float), s)
    plant, control, monitors = run.plant, run.control, run.monitors
    retreats, supervisor = run.retreats, run.supervisor
    dt, n_ticks = s.dt, max_ticks(s)
    h, last = dt / s.substeps, s.substeps - 1  # MuJoCo's step; the tick's last step
    moving_at = s.move_object_at if (s.move_object_x or s.move_object_y) else np.inf
    t = 0.0

    def check_step(i: int) -> None:
        monitors.contacts(plant.data, t + (i + 1) * h)
        if i < last:
            monitors.between_ticks(plant.q, t + (i + 1) * h)

    wall0 = time.perf_counter()
    k = 0
    interrupted = False
    try:
        for k in range(n_ticks):
            t = k * dt
            if report is not None and k % REPORT_EVERY == 0:
                report(t, n_ticks * dt)
            phase = supervisor.phase  # this tick's (the supervisor may move on below)
            approach = phase is Phase.APPROACH
            # this tick's input (a copy: the re-planning below changes the next tick's)
            retreat = (retreats.active if approach else run.no_retreat).copy()
            # the controller: sense, decide, resolve (q: read before this tick's steps)
            tic = time.perf_counter()
            height = supervisor.hand_height(t)
            out = control.decide(k, plant, height, not approach, retreat)
            if approach and run.baseline is not None:  # mink's IK drives the arms instead
                run.baseline.command(out, plant.data.qpos, control.q_cmd, height, retreat)
            if approach:
                run.command_s.append(time.perf_counter() - tic)
            if not monitors.tick_outputs(out, plant.q, t, approach):
                break  # the command is not finite
            if approach and s.retreats:
                retreats.watch_limits(out, plant.q, run.soft_lo, run.soft_hi, t, dt)
            control.act(out, plant)
            supervisor.supervise(out, t, monitors.touching)  # the phases
            if run.push is not None:  # a side push on the held object (--loop push_object_…)
                holding = supervisor.phase is Phase.HOLD
                run.push.apply(plant, t - supervisor.phase_t0 if holding else None)
            # every physics step: its contacts; the joints' ranges of the inner ones (the last
            # one's joints are the next tick's input, checked there)
            plant.step(check_step)
            if supervisor.phase in UNTOUCHED:  # the object sensed: moved, the grasp follows
                run.follow_object(t)
            if moving_at <= t < moving_at + dt:  # a disturbance (--loop move_object_…)
                plant.move_object(s.move_object_x, s.move_object_y)
            run.recorder.record(out, t, plant, supervisor.phase, retreat, phase in CLOSING)
            if run.verdict.failing or supervisor.phase is Phase.DONE:
                break
    except KeyboardInterrupt:  # Ctrl-C: the ticks recorded whole are kept, with the reason
        interrupted = True
        k = run.recorder.keep_whole_ticks() - 1
    wall = time.perf_counter() - wall0
    return run.result(k + 1, wall, interrupted)


COVER_INSET = 0.03  # m: the covering capsules of a box or capsule object stand this far inside
COVER_SPACING = 0.03  # m apart (a 200 × 120 mm box: 15, ≈ 4 mm beyond a face, 15 at a corner)


def object_capsules(ob, centre, z_top: float) -> tuple[np.ndarray, np.ndarray]:
    """The object as the link-clearance filter sees it, at ``centre``: a circle's one vertical
    capsule (:func:`~dualarm.robot.link_clearance.object_capsule`), else the capsules that
    cover its prism's side (:func:`~dualarm.robot.link_clearance.covering_capsules`) on the
    curve ``COVER_INSET`` inside its outline (less for a thinner shape), with the pedestal's."""
    if is_circle(ob):
        return object_capsule(centre, ob.radius, z_top)
    moved = translated(ob, np.asarray(centre, float) - ob.centre())
    inset = min(COVER_INSET, -0.5 * float(moved.clearance(moved.centre())))
    outline = offset_boundary(moved, 0.0)
    ends, radii = covering_capsules(offset_boundary(moved, -inset), outline, COVER_SPACING, z_top)
    pedestal_ends, pedestal_radii = object_capsule(
        centre, PEDESTAL_RADIUS, z_top - 2 * OBJECT_HALF_HEIGHT
    )
    return np.concatenate([ends, pedestal_ends]), np.concatenate([radii, pedestal_radii])


def loop_pair_name(robot: str, settings: LoopSettings, grasp=None) -> str:
    """The arm pair a closed-loop robot runs with these settings (``--loop link_geometry``);
    ``mujoco-model``: the one the grasp scenario's ``[robot]`` table names."""
    if robot == TABLE_ROBOT:
        table = getattr(grasp, "robot", None)
        if table is None:
            raise ScenarioError(
                "robot",
                f"--robot {TABLE_ROBOT} drives the robot the scenario's [robot] table names, and "
                "it has none: add one (`dualarm show mujoco-ur5` prints one to start from)",
            )
        return table_pair_name(table)
    name = CLOSED_LOOP_ROBOTS[robot]
    if settings.link_geometry == "rows" or name in MODEL_PAIRS:  # a model's: always its own
        return name
    if name != "spatial":
        raise ScenarioError(
            "--loop link_geometry",
            f"{settings.link_geometry}: only the Panda pair (mujoco-panda) has a published model",
        )
    return f"{name}-{settings.link_geometry}"


def object_centre_height(pair: ArmPair) -> float:
    return object_height(pair)


__all__ = [
    "CHECKS",
    "CLOSED_LOOP_ROBOTS",
    "ClosedLoopResult",
    "LoopProblem",
    "grid_view",
    "import_mujoco",
    "run_loop",
]
