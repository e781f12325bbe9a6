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
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from dualarm.config import computes_in_float64
from dualarm.end_effectors.assemble import assemble_system
from dualarm.errors import ScenarioError
from dualarm.fields.dipolar import split_structure
from dualarm.fingers.run import finger_system
from dualarm.robot.link_clearance import object_capsule
from dualarm.robot.loop_controller import (
    ControllerShape,
    TickConstants,
    TickInputs,
    controller,
    pair_named,
)
from dualarm.robot.loop_mjcf import (
    FINGER_RAISE,
    OBJECT_HALF_HEIGHT,
    TIP_RADIUS,
    build_loop_mjcf,
    joint_gains,
    object_height,
)
from dualarm.robot.loop_settings import LoopSettings
from dualarm.robot.models import ArmPair

CLOSED_LOOP_ROBOTS = {"mujoco": "planar", "mujoco-panda": "spatial"}
PHASES = ("approach", "lower", "close", "squeeze", "lift", "hold", "done")
CHECKS = (
    "no_collision",  # no contact except fingertip–object and object–support
    "joint_limits",  # no joint beyond its range (by more than JOINT_LIMIT_TOL)
    "object_undisturbed",  # the object does not move before the fingers close
    "hands_enclose",  # both hands at their goals (the law converged on the robot)
    "fingers_hold",  # fingertips of both hands touch the object after the squeeze
    "lifted",  # the object rose ≥ 80 % of the lift with the hands
    "held",  # and stays held (touching both hands, still up) for the hold time
)
COLLISION = 1 << 7  # contact codes (LoopModel.contact_code): a contact that is a collision
TIP_CODES = COLLISION - 1  # bits 0–6: a fingertip of that hand on the object
REPORT_EVERY = 25  # ticks between progress reports (0.1 s at 250 Hz)
SETTLE = 0.1  # s the hands must stay arrived before the fingers close
SQUEEZE_TIME, SQUEEZE_DEPTH = 0.6, 0.006
LOWER_TIME = 0.3  # s: the fingertips come down from above the object
LIFT_TIME = 1.0
JOINT_LIMIT_TOL = 0.0  # rad: any excursion beyond a joint's range fails the run
PUSH_TOL = 0.005  # m the object may move before the fingers close
LIMIT_MARGIN = 0.03  # rad: the controller's soft limits lie this far inside each range
LIFT_FRACTION = 0.8
FINGER_DONE_GAP = 0.003  # m: a fingertip sphere this close to the surface has closed
FINGER_SETTLE = 2.0  # s: after this, within twice that counts too (the squeeze goes on)
# re-planning (engineering, not the thesis): an arm whose hand the law drives into a joint limit
# retreats in joint space to the scenario's start posture, then the law resumes
RETREAT_AFTER = 0.5  # s a joint must press on its limit (hand not arrived) before a retreat
RETREAT_DONE = 0.05  # rad: the retreat ends within this of the start posture (every joint)
RETREAT_MAX = 3.0  # s: or after this long (the links' repulsion may hold it off the posture)
# the Panda's hands approach in a plane this far above the agents' plane (the palm and wrist
# links clear the object's top), and come down onto it at their goals (phase "lower")
APPROACH_RISE = 0.2  # m
DESCEND_TIME = 0.8  # s
RISE_TIME = 0.5  # s: the approach plane rises from the agents' plane over this (not in a step)


# --------------------------------------------------------------------------------------------
# The plant


@dataclass
class LoopModel:
    """The MuJoCo model of one scenario on one arm pair, with the index arrays the loop uses."""

    pair: ArmPair
    model: Any
    sides: tuple[str, ...]  # arm of each agent (agent order)
    qadr: np.ndarray  # (A, n) qpos addresses of the arm joints
    dadr: np.ndarray  # (A, n) qvel addresses
    act: np.ndarray  # (A, n) actuator ids
    f_q: np.ndarray  # (A, F, 2) finger slide qpos addresses
    f_act: np.ndarray  # (A, F, 2)
    f_z: np.ndarray  # (A, F) qpos addresses of the fingers' vertical slides
    f_az: np.ndarray  # (A, F) their actuators
    lift_act: int | None
    contact_code: np.ndarray  # (ngeom, ngeom): 1 << a a tip of hand a on the object, COLLISION
    tip_geoms: list[set[int]]  # per agent
    object_geom: int
    object_body: int
    geom_names: list[str]


def import_mujoco():
    """mujoco, with the GL backend chosen as the replay's module does (physics needs no GL)."""
    from dualarm.robot.mujoco_model import import_mujoco as imp

    return imp()


def build_model(
    pair: ArmPair, sides: tuple[str, ...], finger_names: list[list[str]], ob, timestep: float
):
    mujoco = import_mujoco()
    names = {s: [f"{s}_{f}" for f in fs] for s, fs in zip(sides, finger_names, strict=True)}
    xml = build_loop_mjcf(pair, names, ob.center, ob.radius, timestep)
    model = mujoco.MjModel.from_xml_string(xml)
    jq = lambda n: model.joint(n).qposadr[0]  # noqa: E731
    jd = lambda n: model.joint(n).dofadr[0]  # noqa: E731
    ai = lambda n: model.actuator(n).id  # noqa: E731
    n = pair.arms[sides[0]].n
    qadr = np.array([[jq(f"{s}_j{i + 1}") for i in range(n)] for s in sides])
    dadr = np.array([[jd(f"{s}_j{i + 1}") for i in range(n)] for s in sides])
    act = np.array([[ai(f"{s}_a{i + 1}") for i in range(n)] for s in sides])
    f_q = np.array([[[jq(f"{f}_x"), jq(f"{f}_y")] for f in names[s]] for s in sides])
    f_act = np.array([[[ai(f"{f}_ax"), ai(f"{f}_ay")] for f in names[s]] for s in sides])
    f_z = np.array([[jq(f"{f}_z") for f in names[s]] for s in sides])
    f_az = np.array([[ai(f"{f}_az") for f in names[s]] for s in sides])
    lift = ai("lift") if pair.kind == "planar" else None
    obj_g = model.geom("object").id
    support = {model.geom("floor").id}
    if pair.kind == "spatial":
        support.add(model.geom("pedestal").id)
    tips = [{model.geom(f"{f}_tip").id for f in names[s]} for s in sides]
    code = np.full((model.ngeom, model.ngeom), COLLISION, np.int64)
    for g in support | set().union(*tips):
        code[g, obj_g] = code[obj_g, g] = 0
    for a, hand in enumerate(tips):
        for g in hand:
            code[g, obj_g] = code[obj_g, g] = 1 << a
    geom_names = [model.geom(i).name or f"geom{i}" for i in range(model.ngeom)]
    return LoopModel(
        pair, model, sides, qadr, dadr, act, f_q, f_act, f_z, f_az, lift, code, tips,
        obj_g, model.body("object").id, geom_names,
    )  # fmt: skip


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
        self.pair = pair_named(CLOSED_LOOP_ROBOTS[self.robot])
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
            fs = fs._replace(
                object_center=jnp.zeros(2),
                object_radius=jnp.asarray(self.ob.radius + TIP_RADIUS),
                K=fs.K * self.settings.finger_speedup,
            )
            systems.append(fs)
        self.fingers = jax.tree.map(lambda *x: jnp.stack(x), *systems)
        self.finger_start = np.array([[f.start for f in h.fingers] for h in order], float)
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
    def constants(self, s: LoopSettings, numbers=None) -> TickConstants:
        """The tick's constants for a run with settings ``s`` (``numbers``: the law's, if not
        the scenario's)."""
        chains = [self.pair.arms[sd] for sd in self.sides]
        hard_lo, hard_hi = np.stack([c.lower for c in chains]), np.stack([c.upper for c in chains])
        lo, hi = hard_lo + LIMIT_MARGIN, hard_hi - LIMIT_MARGIN
        kp, kv, _ = self.gains
        posture = self.retreat_posture if s.retreats else np.zeros_like(lo)
        return TickConstants(
            numbers=self.numbers if numbers is None else numbers, limits=self.limits,
            avoid=self.avoidance(s), posture=posture, soft_lo=lo, soft_hi=hi,
            hard_lo=hard_lo, hard_hi=hard_hi, finger_law=self.fingers,
            object_centre=np.asarray(self.ob.center, float),
            arrive=np.array([s.arrive_position, s.arrive_heading]),
            safety=np.array([float(s.safety_distance > 0), s.safety_distance, s.safety_rate]),
            arm_obstacles=np.array([float(s.arm_obstacles > 0), s.arm_obstacles]),
            ratio=np.broadcast_to(kv / kp, lo.shape).copy(), dt=np.float64(s.dt),
            windup=np.float64(s.windup),
        )  # fmt: skip

    @computes_in_float64
    def avoidance(self, s: LoopSettings) -> tuple:
        """The tick's ``avoid`` argument: the object's capsule, the obstacles' weights (the
        other arm; the object, for the Panda only: the planar links pass above it), d₀, k_c."""
        z_top = object_height(self.pair) + OBJECT_HALF_HEIGHT
        ob_ends, ob_radii = object_capsule(self.ob.center, self.ob.radius, z_top)
        weights = np.array([1.0, 1.0 if self.pair.kind == "spatial" else 0.0])
        gain = s.clearance_gain if s.link_clearance else 0.0
        return ob_ends, ob_radii, weights, s.link_clearance or 1.0, gain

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


def grid_view(base: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``base[index]`` as a view, read and written in place, for a 1-D ``base`` and an index
    array that is an evenly spaced grid (every arm's joints, actuators and fingers are laid out
    alike in the MJCF): a tick then reads the joints without a gather."""
    index = np.asarray(index)
    if not index.size:
        raise ValueError("no indices to view")
    start = int(index.flat[0])
    steps = [int(np.take(index, 1, axis=ax).flat[0]) - start if n > 1 else 0
             for ax, n in enumerate(index.shape)]  # fmt: skip
    grid = start + sum(
        np.arange(n).reshape([-1 if a == ax else 1 for a in range(index.ndim)]) * step
        for ax, (n, step) in enumerate(zip(index.shape, steps, strict=True))
    )
    inside = index.min() >= 0 and index.max() < base.size
    distinct = np.unique(index).size == index.size
    if base.ndim != 1 or not inside or not distinct or not np.array_equal(grid, index):
        raise ValueError(f"indices {index.tolist()} are not an evenly spaced grid")
    # steps may be negative (a scenario whose first agent is the left arm: its joints come
    # second in the MJCF); every entry the view reaches is one of base's, checked above
    return np.lib.stride_tricks.as_strided(
        base[start:], shape=index.shape, strides=[step * base.strides[0] for step in steps]
    )


def _first_failure(checks: dict[str, bool | None]) -> str | None:
    return next((k for k in CHECKS if checks.get(k) is False), None)


def run_loop(
    prob: LoopProblem,
    q0: np.ndarray,
    s: LoopSettings,
    report: Callable[[float, float], None] | None = None,
) -> ClosedLoopResult:
    mujoco = import_mujoco()
    lm, pair = prob.lm, prob.pair
    model = lm.model
    data = mujoco.MjData(model)
    A = len(prob.agents)
    _, _, tau = prob.gains
    for a in range(A):  # every run: a run with weaker actuators must not leave them weak
        model.actuator_forcerange[lm.act[a]] = np.stack([-tau, tau], 1) * s.torque_scale
    chains = [pair.arms[sd] for sd in prob.sides]
    lo_hw = np.stack([c.lower for c in chains])  # the joints' ranges (the MJCF's, checked)
    hi_hw = np.stack([c.upper for c in chains])
    lo, hi = lo_hw + LIMIT_MARGIN, hi_hw - LIMIT_MARGIN  # the controller's soft limits
    q0 = np.asarray(q0, float)
    data.qpos[lm.qadr] = q0
    data.qpos[lm.f_q] = prob.finger_start
    data.ctrl[lm.act] = q0
    data.ctrl[lm.f_act] = prob.finger_start
    data.qpos[lm.f_z] = FINGER_RAISE
    data.ctrl[lm.f_az] = FINGER_RAISE
    mujoco.mj_forward(model, data)
    # views into MuJoCo's buffers, made once: a tick reads and writes them without gathers
    q_now, r_now = grid_view(data.qpos, lm.qadr), grid_view(data.qpos, lm.f_q)
    arm_ctrl, finger_ctrl = grid_view(data.ctrl, lm.act), grid_view(data.ctrl, lm.f_act)
    obj_now = data.xpos[lm.object_body]
    obj0 = obj_now.copy()
    dt, n_sub = s.dt, s.substeps
    rng = np.random.default_rng(s.seed)
    sigma = np.array([s.noise_position, s.noise_position, s.noise_heading])
    noisy, no_noise = bool(sigma.any()), np.zeros((A, A, 3))
    fixed = ("delay_ticks", "rate_hz", "physics_hz")
    if any(getattr(s, k) != getattr(prob.settings, k) for k in fixed):
        raise ValueError(f"{', '.join(fixed)} are the problem's: make a LoopProblem for them")
    prob.tick.start(prob.constants(s))
    buf = np.zeros((s.delay_ticks + 1, A, A, 3))
    height0 = pair.task.height
    q_cmd = q0.copy()
    fkp_ratio = 5.0 / 500.0  # finger kv / kp (loop_mjcf)

    checks: dict[str, bool | None] = {k: None for k in CHECKS}
    checks.update(no_collision=True, joint_limits=True, object_undisturbed=True)
    times = {"approach": 0.0}
    phase = "approach"
    phase_t0 = 0.0
    arrived_since = None
    reason = ""
    stall_mark, stall_best = 0.0, np.inf
    squeeze_plan: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (r0, unit, travel)
    phases_time = s.approach_time + DESCEND_TIME + LOWER_TIME + s.finger_time + SQUEEZE_TIME
    max_ticks = int((phases_time + LIFT_TIME + s.hold + 1.5) / dt)
    rec_keys = ("pose", "seen", "u", "omega", "u_raw", "omega_raw", "twist_cmd", "goal",
                "goal_distance", "heading_error", "manipulability", "damping",
                "hold_error", "q_cmd", "clearance", "qdot")  # fmt: skip
    rec: dict[str, list] = {k: [] for k in rec_keys}
    rec.update(t=[], q=[], phase=[], object=[], fingers=[], finger_gap=[], retreat=[])
    qpos_hist = []
    max_pen = 0.0
    first_collision = None
    jl_worst = 0.0
    touching = [False] * A
    touch_sets = [[bool(c >> a & 1) for a in range(A)] for c in range(TIP_CODES + 1)]
    contact_code = lm.contact_code.tolist()
    lifted_ok = None
    prev_pose: np.ndarray | None = None
    hold_pose, zeros_pose = None, np.zeros((A, 3))
    min_gap = np.inf
    rise = APPROACH_RISE if pair.kind == "spatial" else 0.0
    descend = DESCEND_TIME if rise else 0.0
    retreating = np.zeros(A)
    no_retreat = np.zeros(A)
    blocked = np.zeros(A)
    retreats = np.zeros(A, int)
    retreat_t0 = np.zeros(A)
    retreat_log: list[tuple[float, str]] = []
    wall0 = time.perf_counter()
    k = 0
    interrupted = False
    try:
        for k in range(max_ticks):
            t = k * dt
            if report is not None and k % REPORT_EVERY == 0:
                report(t, max_ticks * dt)
            q, r = q_now, r_now  # views: read before this tick's steps
            noise = rng.standard_normal((A, A, 3)) * sigma if noisy else no_noise
            height = height0 + rise * min(1.0, t / RISE_TIME) if phase == "approach" else height0
            if rise and phase == "lower":
                height = height0 + rise * max(0.0, 1.0 - (t - phase_t0) / descend)
            if pair.kind == "spatial" and phase in ("lift", "hold"):
                ramp = 1.0 if phase == "hold" else min(1.0, (t - phase_t0) / LIFT_TIME)
                height = height0 + s.lift * ramp
            holding = phase != "approach"
            if holding and hold_pose is None:
                assert prev_pose is not None  # the approach ran a tick before any other phase
                hold_pose = prev_pose.copy()
            retreat_now = retreating if phase == "approach" else no_retreat
            buf, out = prob.tick(
                TickInputs(buf, q, q_cmd, noise, height, float(holding),
                           hold_pose if holding else zeros_pose, float(k == 0), retreat_now, r)
            )  # fmt: skip
            over = float(out["limit_excess"])
            if over > jl_worst:
                jl_worst = over
                if over > JOINT_LIMIT_TOL and checks["joint_limits"]:
                    checks["joint_limits"] = False
                    reason = _limit_report(prob, q, lo_hw, hi_hw, t)
            if not out["finite"]:
                checks["hands_enclose" if phase == "approach" else "held"] = False
                seen = out["seen"].round(4).tolist()
                reason = f"the controller's command is not finite at t = {t:.3f} s (sensed {seen})"
                break
            if phase == "approach":
                min_gap = min(min_gap, float(out["clearance_min"]))
            prev_pose = out["pose"]
            closing = phase in ("close", "squeeze")
            if phase == "approach" and s.retreats:
                # re-planning (engineering): an arm the law presses on a joint limit, away from its
                # goal, for RETREAT_AFTER retreats in joint space (inside the tick) to its posture
                for a in range(A):
                    if retreating[a]:
                        err = prob.retreat_posture[a] - q[a]
                        if np.abs(err).max() < RETREAT_DONE or t - retreat_t0[a] > RETREAT_MAX:
                            retreating[a] = False
                            stall_best = np.inf  # the stall watch restarts from here
                        continue
                    pressing = out["pressing"][a] and out["away"][a]
                    blocked[a] = blocked[a] + dt if pressing else 0.0
                    if blocked[a] >= RETREAT_AFTER and retreats[a] < s.retreats:
                        retreating[a], blocked[a], retreat_t0[a] = True, 0.0, t
                        retreats[a] += 1
                        j = int(np.argmin(np.minimum(q[a] - lo[a], hi[a] - q[a])))
                        retreat_log.append((t, f"{prob.sides[a]} arm, joint {j + 1}"))
            q_cmd = out["q_cmd"]
            arm_ctrl[...] = out["ctrl"]
            # ---- phase logic (a supervisor; the laws themselves never switch on it)
            if phase == "approach":
                finger_ctrl[...] = prob.finger_start
                ok = bool(out["arrived"])
                arrived_since = (arrived_since if arrived_since is not None else t) if ok else None
                if arrived_since is not None and t - arrived_since >= SETTLE:  # not None: ok
                    checks["hands_enclose"] = True
                    phase, phase_t0 = "lower", t
                    times["lower"] = t
                else:
                    progress = float(out["progress"])
                    if retreating.any():
                        stall_best = np.inf  # a retreat moves away from the goal on purpose
                    elif stall_best == np.inf:
                        stall_mark, stall_best = t, progress
                    elif t - stall_mark >= s.stall_window:
                        if progress > 0.99 * stall_best:
                            if s.retreats and (retreats < s.retreats).all():
                                # re-planning from a stall (a deadlock of the arms, a local
                                # minimum the law holds): both arms back to the start posture
                                retreating[:], blocked[:], retreat_t0[:] = 1.0, 0.0, t
                                retreats += 1
                                retreat_log.append((t, "both arms, stalled"))
                            else:
                                checks["hands_enclose"] = False
                                reason = f"stalled (no progress in {s.stall_window:g} s): " + (
                                    _hands_report(prob, out, q, lo, hi)
                                )
                        stall_mark, stall_best = t, progress
                    if t >= s.approach_time and checks["hands_enclose"] is None:
                        checks["hands_enclose"] = False
                        reason = f"the hands did not arrive within {s.approach_time:g} s: " + (
                            _hands_report(prob, out, q, lo, hi)
                        )
            elif phase == "lower":  # the raised fingertips down beside the object
                finger_ctrl[...] = prob.finger_start
                ramp = min(1.0, max(0.0, t - phase_t0 - descend) / LOWER_TIME)
                data.ctrl[lm.f_az] = FINGER_RAISE * (1.0 - ramp)
                if t - phase_t0 >= descend + LOWER_TIME + 0.1:
                    phase, phase_t0 = "close", t
                    times["close"] = t
            elif phase == "close":
                finger_ctrl[...] = r + fkp_ratio * out["finger_velocity"]
                gap = out["finger_gap"]
                near = (gap <= 2 * FINGER_DONE_GAP).all()
                settled = t - phase_t0 >= FINGER_SETTLE  # the law's last millimetres are slow
                if (gap <= FINGER_DONE_GAP).all() or near and (any(touching) or settled):
                    phase, phase_t0 = "squeeze", t
                    times["squeeze"] = t
                    to_c = out["object_in_hand"][:, None, :] - r
                    dist = np.linalg.norm(to_c, axis=2)
                    squeeze_plan = (r.copy(), to_c / dist[..., None], gap + SQUEEZE_DEPTH)
                elif t - phase_t0 >= s.finger_time:
                    checks["fingers_hold"] = False
                    worst = np.unravel_index(np.argmax(gap), gap.shape)
                    reason = (
                        f"the fingers did not close within {s.finger_time:g} s: "
                        f"{prob.agents[worst[0]]} finger {worst[1] + 1} stopped "
                        f"{gap[worst] * 1e3:.1f} mm from the object"
                    )
            elif phase == "squeeze":
                assert squeeze_plan is not None  # made on entering the squeeze
                r0, unit, travel = squeeze_plan
                ramp = min(1.0, (t - phase_t0) / (0.7 * SQUEEZE_TIME))
                finger_ctrl[...] = r0 + unit * (ramp * travel)[..., None]
                if t - phase_t0 >= SQUEEZE_TIME:
                    checks["fingers_hold"] = all(touching)
                    if not checks["fingers_hold"]:
                        miss = [a for a, on in zip(prob.agents, touching, strict=True) if not on]
                        reason = (
                            f"after the squeeze the fingertips of {', '.join(miss)} do not touch "
                            "the object"
                        )
                    phase, phase_t0 = "lift", t
                    times["lift"] = t
            elif phase in ("lift", "hold"):
                if lm.lift_act is not None:
                    ramp = min(1.0, (t - times["lift"]) / LIFT_TIME)
                    data.ctrl[lm.lift_act] = s.lift * ramp
                rise = float(obj_now[2] - obj0[2])
                if phase == "lift" and t - phase_t0 >= LIFT_TIME + 0.2:
                    lifted_ok = rise >= LIFT_FRACTION * s.lift and all(touching)
                    checks["lifted"] = lifted_ok
                    if not lifted_ok:
                        reason = (
                            f"the object rose {rise * 1e3:.1f} mm of {s.lift * 1e3:.0f} mm "
                            f"(touching: {touching})"
                        )
                    phase, phase_t0 = "hold", t
                    times["hold"] = t
                elif phase == "hold":
                    if not (all(touching) and rise >= LIFT_FRACTION * s.lift):
                        checks["held"] = False
                        reason = (
                            f"the object slipped {t - phase_t0:.2f} s into the hold (rise "
                            f"{rise * 1e3:.1f} mm, touching {touching})"
                        )
                    elif t - phase_t0 >= s.hold:
                        checks["held"] = True
                        phase = "done"
                        times["done"] = t
            for _ in range(n_sub):
                mujoco.mj_step(model, data)
            # ---- monitors: the contacts after the steps (the joints' ranges: next tick's input)
            seen_codes = 0
            if data.ncon:
                contact = data.contact
                pairs = contact.geom.tolist()  # a few contacts: Python's ints beat numpy's calls
                codes = [contact_code[i][j] for i, j in pairs]
                for code in codes:
                    seen_codes |= code
                if seen_codes & COLLISION and checks["no_collision"]:
                    i, j = next(p for p, c in zip(pairs, codes, strict=True) if c & COLLISION)
                    checks["no_collision"] = False
                    first_collision = f"{lm.geom_names[i]} – {lm.geom_names[j]}"
                    reason = f"collision {first_collision} at t = {t:.3f} s"
                if seen_codes & TIP_CODES:  # how deep the fingertips press into the object
                    dist = contact.dist.tolist()
                    deepest = min(d for d, c in zip(dist, codes, strict=True) if c & TIP_CODES)
                    max_pen = max(max_pen, -deepest)
            touching = touch_sets[seen_codes & TIP_CODES]
            if phase in ("approach", "lower"):
                moved = math.dist(obj_now, obj0)
                if moved > PUSH_TOL:
                    checks["object_undisturbed"] = False
                    reason = (
                        f"the object was pushed {moved * 1e3:.1f} mm before the fingers closed "
                        f"(t = {t:.3f} s)"
                    )
            if s.record:
                for key in rec_keys:
                    rec[key].append(out[key].copy())
                rec["t"].append(t)
                rec["q"].append(q_now.copy())
                rec["phase"].append(PHASES.index(phase))
                rec["retreat"].append(retreat_now.copy())
                rec["object"].append(obj_now.copy())
                rec["fingers"].append(r_now.copy())
                rec["finger_gap"].append(
                    out["finger_gap"].copy()
                    if closing
                    else np.full(prob.finger_start.shape[:2], np.nan)
                )
                qpos_hist.append(data.qpos.copy())
            else:
                for key in ("twist_cmd", "pose"):
                    rec[key].append(out[key].copy())
                rec["phase"].append(PHASES.index(phase))
                rec["retreat"].append(retreat_now.copy())
            failed = _first_failure(checks) if False in checks.values() else None
            if failed is not None or phase == "done":
                break
    except KeyboardInterrupt:  # Ctrl-C: the ticks recorded whole are kept, with the reason
        interrupted = True
        each_tick = [*rec.values(), qpos_hist] if s.record else [
            rec[key] for key in ("twist_cmd", "pose", "phase", "retreat")
        ]  # fmt: skip
        kept = min(len(v) for v in each_tick)
        for v in each_tick:
            del v[kept:]
        k = kept - 1
    wall = time.perf_counter() - wall0
    sim = (k + 1) * dt
    qn = data.qpos[lm.qadr]  # after the last steps (the ticks checked the ones before)
    over = float(np.max(np.maximum(lo_hw - qn, qn - hi_hw)))
    if over > jl_worst:
        jl_worst = over
        if over > JOINT_LIMIT_TOL and checks["joint_limits"]:
            checks["joint_limits"] = False
            reason = _limit_report(prob, qn, lo_hw, hi_hw, sim)
    if not reason and phase != "done":
        reason = f"ended in phase {phase}"
    failed = _first_failure(checks)
    success = failed is None and phase == "done" and not interrupted
    if success:
        reason = "grasped, lifted and held"
    if interrupted:
        reason = f"interrupted at t = {sim:.3f} s, in phase {phase}"
    # the command of tick k is executed over tick k → k+1; measured while the law commands
    executed = _executed(np.reshape(rec["pose"], (-1, A, 3)), dt)  # (ticks, A, 3), 0 at the first
    rec["twist_exe"] = list(executed)
    # … and not while an arm retreats (it then executes a joint-space motion, not the law's)
    retreat_any = np.reshape(rec["retreat"], (len(rec["phase"]), A)).any(axis=1)
    law_ticks = (np.asarray(rec["phase"]) == 0) & ~retreat_any
    under_law = np.asarray(law_ticks)[:-1]
    tc = np.reshape(rec["twist_cmd"], (-1, A, 3))[:-1][under_law]
    te = executed[1:][under_law]
    lin = np.linalg.norm(tc[..., :2] - te[..., :2], axis=-1) if len(tc) else np.zeros((0, A))
    ang = np.abs(tc[..., 2] - te[..., 2]) if len(tc) else np.zeros((0, A))
    metrics = {
        "time_to_enclose": times.get("close"),
        "time_to_grasp": times.get("lift"),  # fingertips pressing after the squeeze
        "twist_error_linear_rms": float(np.sqrt(np.mean(lin**2))) if lin.size else None,
        "twist_error_linear_max": float(lin.max()) if lin.size else None,
        "twist_error_angular_rms": float(np.sqrt(np.mean(ang**2))) if ang.size else None,
        "twist_error_angular_max": float(ang.max()) if ang.size else None,
        "object_rise": float(obj_now[2] - obj0[2]),
        "object_max_penetration": max_pen,
        "joint_limit_overshoot_max": jl_worst,
        "first_collision": first_collision,
        "retreats": int(retreats.sum()),
        "link_clearance_min_approach": min_gap,
        "retreat_log": [f"t = {tr:.2f} s: {who}" for tr, who in retreat_log],
        "ticks": k + 1,
        "control_dt": dt,
    }
    records = {}
    if s.record:
        records = {key: np.asarray(v) for key, v in rec.items()}
    return ClosedLoopResult(
        robot=prob.robot, law=prob.law, settings=s, success=success, failed=failed,
        reason=reason, checks=checks, times=times, metrics=metrics, wall_s=wall, sim_s=sim,
        records=records, qpos=np.asarray(qpos_hist) if s.record else None,
        agents=prob.agents, sides=prob.sides, interrupted=interrupted,
    )  # fmt: skip


def _executed(poses: np.ndarray, dt: float) -> np.ndarray:
    """The hands' executed planar twists (ticks, A, 3) from the measured poses: entry k over
    tick k − 1 → k (zero at the first)."""
    d = np.zeros_like(poses)
    d[1:] = poses[1:] - poses[:-1]
    d[..., 2] = (d[..., 2] + np.pi) % (2 * np.pi) - np.pi
    return d / dt


def _limit_report(prob: LoopProblem, q, lo, hi, t: float) -> str:
    excess = np.maximum(lo - q, q - hi)
    arm, joint = np.unravel_index(np.argmax(excess), excess.shape)
    return (
        f"{prob.sides[arm]} arm joint {joint + 1} {excess[arm, joint]:.4f} rad beyond its "
        f"limit at t = {t:.3f} s"
    )


def _hands_report(prob: LoopProblem, out, q, lo, hi) -> str:
    """Where each hand stands and what holds it: joint limit, singularity, or the field."""
    parts = []
    for a, name in enumerate(prob.agents):
        d, h = out["goal_distance"][a], out["heading_error"][a]
        margin = np.minimum(q[a] - lo[a], hi[a] - q[a])
        j = int(np.argmin(margin))
        why = []
        if margin[j] < 0.02:
            why.append(f"joint {j + 1} at its limit")
        if out["damping"][a] > 0:
            why.append(f"near a singularity (manipulability {out['manipulability'][a]:.3g})")
        if (
            abs(out["u"][a]) < 1e-3
            and abs(out["omega"][a]) < 1e-3
            and d > prob.settings.arrive_position
        ):
            why.append("the law commands rest (a critical point or an obstacle in the way)")
        parts.append(
            f"{name} {d * 1e3:.1f} mm / {h:.3f} rad from its goal"
            + (f" ({'; '.join(why)})" if why else "")
        )
    return "; ".join(parts)


def object_centre_height(pair: ArmPair) -> float:
    return object_height(pair)


__all__ = [
    "CHECKS",
    "CLOSED_LOOP_ROBOTS",
    "ClosedLoopResult",
    "LoopProblem",
    "run_loop",
]
