"""The closed loop's controller: steps 1–5 of every control tick as one compiled function.

:func:`tick_function` is the controller in JAX — sense (forward kinematics, each viewer's noisy,
delayed view), decide (each agent's row of the scenario's law on its own view), saturate,
resolve (damped least squares, the links' clearance in the null space), act (the velocity
damper at the limits, the integrated command, a retreating arm's joint-space motion) — written
once. :class:`Controller` compiles it for the loop, as generated C (:mod:`dualarm.native`:
the whole tick one C function, ≈ 10–40 µs) or with XLA (a few hundred µs: many small kernels
and a host copy), and calls it every tick with the values that change packed into one vector
and the results coming back as one vector (unpacked into NumPy views).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dualarm.angles import wrap_angle
from dualarm.fallback import warn_fallback
from dualarm.fields.dipolar import agent_goals, with_structure
from dualarm.fields.obstacles import ShapeSet, moved_shapes, shape_clearances
from dualarm.laws.feedback import feedback
from dualarm.laws.gradient import finger_velocities
from dualarm.native import NativeUnavailableError, native, output_shapes, preferred
from dualarm.native.elementwise import NotUnrollableError
from dualarm.robot.chains import orientation_error
from dualarm.robot.link_clearance import arm_capsules, clearance_terms
from dualarm.robot.loop_settings import EVALUATIONS
from dualarm.robot.model_robots import MODEL_PAIRS, model_pair
from dualarm.robot.models import ArmPair, arm_pair
from dualarm.robot.resolved_rate import rate_terms
from dualarm.robot.safety_filter import project

LIMIT_RATE = 10.0  # 1/s: a joint approaches its limit no faster than this × the distance
RETREAT_NEAR = 0.02  # rad from the soft limit counts as pressing on it
RETREAT_GAIN = 3.0  # 1/s: the retreat's joint-space velocity, k (q_start − q), …
RETREAT_SPEED = 0.5  # … at most this fraction of each joint's speed limit
FAR_AWAY = 1e3  # m: where the other arm's capsules go when they are not obstacles


@dataclass(frozen=True)
class ControllerShape:
    """What the compiled tick depends on beyond its arguments (it keys the compiled code)."""

    pair: str
    law: str
    reading: str
    delay: int
    structure: Any
    sides: tuple[str, ...]  # the arm of each agent, in agent order


class TickInputs(NamedTuple):
    """What changes every tick."""

    buf: Any  # (delay + 1, A viewer, A seen, 3): the delay line of sensed poses
    q: Any  # (A, n) measured joint angles
    q_cmd: Any  # (A, n) the integrated joint command
    noise: Any  # (A, A, 3) this tick's sensing noise, per viewer
    height: Any  # () the task height (m)
    hold: Any  # () 1: the hands hold hold_pose (after arrival), 0: under the law
    hold_pose: Any  # (A, 3)
    fill: Any  # () 1 on the first tick: the delay line is filled with what is sensed now
    retreat: Any  # (A,) 1: that arm retreats in joint space to its posture
    fingers: Any  # (A, F, 2) measured fingertip offsets in their hand's frame


class TickConstants(NamedTuple):
    """What stays fixed over a run."""

    numbers: Any  # the law's system without its structure (dipolar.split_structure)
    limits: Any  # (A, 2) u_max, ω_max per agent
    avoid: Any  # (object capsule ends (1, 2, 3), radii (1,), weights (2,), d₀, k_c)
    posture: Any  # (A, n) where a retreating arm goes
    soft_lo: Any  # (A, n) the controller's soft joint limits
    soft_hi: Any
    hard_lo: Any  # (A, n) the joints' ranges (a measured q beyond them fails the run)
    hard_hi: Any
    ratio: Any  # (A, n) k_v / k_p of each joint's impedance (velocity feed-forward)
    windup: Any  # () rad: the integrated command stays this close to the measured q
    dt: Any  # () control period (s)
    finger_law: Any  # the fingers' systems (fingers.run.finger_system), stacked per hand
    object_centre: Any  # (2,) where the object stands (the hands sense it from their poses)
    arrive: Any  # (2,) a hand has arrived within this distance (m) and heading (rad)
    safety: Any  # (3,) the safety filter on (1) or off, c_safe (m), γ (1/s)
    arm_obstacles: Any  # (2,) the other arm's links in each hand's field on (1) or off, margin


_PAIRS: dict[str, ArmPair] = {}


def pair_named(name: str) -> ArmPair:
    """One :class:`ArmPair` object per name (its chains key the compiled code): the DH pairs
    of :mod:`~dualarm.robot.models`, the published robots of :mod:`~dualarm.robot.model_robots`."""
    if name in MODEL_PAIRS:
        return model_pair(name)
    if name not in _PAIRS:
        _PAIRS[name] = arm_pair(name)
    return _PAIRS[name]


@dataclass(frozen=True)
class TickParts:
    """What a compiled tick closes over, fixed per :class:`ControllerShape`."""

    shape: ControllerShape
    chains: list  # each agent's arm (robot.chains.Chain)
    steps: list  # each arm's resolved rate (robot.resolved_rate.rate_terms)
    heading_axis: Any  # the tool axis the agent's heading is measured along
    R0: Any  # the tool orientation at heading 0
    hand: Any
    extra: np.ndarray  # rows of the twist the agent does not control
    holds_extra: bool  # the arm's task holds some of them (the spatial pair)

    @property
    def n_agents(self) -> int:
        return len(self.shape.sides)


def tick_function(shape: ControllerShape):
    """``tick(inputs: TickInputs, constants: TickConstants) → (buf, outputs)`` (jittable):
    1. sense, 2. decide, 3. saturate, 4.–5. resolve and act per arm, then the fingers."""
    pair = pair_named(shape.pair)
    task = pair.task
    chains = [pair.arms[s] for s in shape.sides]
    extra = np.setdiff1d(np.arange(6), np.array([0, 1, 5]))  # rows the agent does not control
    parts = TickParts(
        shape=shape,
        chains=chains,
        steps=[rate_terms(c, task, pair.params) for c in chains],
        heading_axis=jnp.asarray(task.R0.T @ np.array([1.0, 0.0, 0.0])),
        R0=jnp.asarray(task.R0),
        hand=pair.hand,
        extra=extra,
        holds_extra=len(np.intersect1d(np.array(task.rows), extra)) > 0,
    )

    def tick(x: TickInputs, c: TickConstants):
        sys = with_structure(c.numbers, shape.structure)
        pose, buf, seen = sense(parts, x)
        links, u_raw, w_raw, branch = decide(parts, sys, x, c, seen)
        u, w = saturate(c, u_raw, w_raw)
        own_heading = jnp.stack([seen[i, i, 2] for i in range(parts.n_agents)])
        res = arm_commands(parts, x, c, pose, u, w, own_heading, links)
        return buf, tick_outputs(parts, sys, x, c, pose, seen, res, (u_raw, w_raw, u, w, branch))

    return tick


def rz(th):
    c, s = jnp.cos(th), jnp.sin(th)
    z, o = jnp.zeros_like(th), jnp.ones_like(th)
    return jnp.stack([jnp.stack([c, -s, z]), jnp.stack([s, c, z]), jnp.stack([z, z, o])])


def planar_pose(T, heading_axis):
    fwd = T[:3, :3] @ heading_axis
    return jnp.stack([T[0, 3], T[1, 3], jnp.arctan2(fwd[1], fwd[0])])


def sense(parts: TickParts, x: TickInputs):
    """``(pose (A, 3), the delay line, each viewer's view delay_ticks old (A, A, 3))``."""
    q = x.q
    # 1. sense: each viewer's own noisy view, delay_ticks old
    axis = parts.heading_axis
    pose = jnp.stack([planar_pose(ch.fk(q[a]), axis) for a, ch in enumerate(parts.chains)])
    views = pose[None, :, :] + x.noise  # (A viewer, A seen, 3)
    views = views.at[..., 2].set(wrap_angle(views[..., 2]))
    buf = jnp.where(
        x.fill > 0,
        jnp.broadcast_to(views, x.buf.shape),
        jnp.concatenate([x.buf[1:], views[None]]),
    )
    seen = buf[0]

    return pose, buf, seen


def decide(parts: TickParts, sys, x: TickInputs, c: TickConstants, seen):
    """``(the arms' capsules, u, ω, branch)``: each agent's row of the law on its own view."""
    q, chains, hand, shape, n_agents = x.q, parts.chains, parts.hand, parts.shape, parts.n_agents
    # 2. decide, decentralized: agent i's row of the law on agent i's view only — the
    # other hand as sensed and (option) the other arm's links, sensed from its joint
    # angles, as capsule obstacles of agent i's field (projected on the agents' plane)
    links = [arm_capsules(ch, jax.lax.stop_gradient(q[a]), hand) for a, ch in enumerate(chains)]
    far = (1.0 - c.arm_obstacles[0]) * FAR_AWAY  # off: the capsules moved out of reach
    link_sets = [
        {
            "a": links[1 - i][0][:, 0, :2] + far,
            "b": links[1 - i][0][:, 1, :2] + far,
            "radius": links[1 - i][1] + chains[i].link_radius + c.arm_obstacles[1],
        }
        for i in range(n_agents)
    ]

    def agent_input(P_view, i, capsules):
        out = feedback(with_capsules(sys, capsules), P_view, shape.law, shape.reading)
        return out.u[i], out.omega[i], out.branch[i]

    stacked = jax.tree.map(lambda *v: jnp.stack(v), *link_sets)
    u_raw, w_raw, branch = jax.vmap(agent_input)(seen, jnp.arange(n_agents), stacked)
    return links, u_raw, w_raw, branch


def saturate(c: TickConstants, u_raw, w_raw):
    # 3. saturate: one factor for u and ω keeps the path's curvature
    scale = jnp.maximum(
        1.0, jnp.maximum(jnp.abs(u_raw) / c.limits[:, 0], jnp.abs(w_raw) / c.limits[:, 1])
    )
    u, w = u_raw / scale, w_raw / scale
    return u, w


def arm_commands(parts: TickParts, x: TickInputs, c: TickConstants, pose, u, w, own_heading, links):
    """Steps 4–5 for every arm: the resolved rate, the links' clearance, the limits' damper,
    the safety filter, the integrated command; per output key, one value per arm."""
    q, chains, R0, extra, holds_extra = x.q, parts.chains, parts.R0, parts.extra, parts.holds_extra
    hand = parts.hand
    ob_ends, ob_radii, weight, d0, k_c = c.avoid
    res: dict[str, list] = {k: [] for k in (
        "qdot", "manipulability", "damping", "twist_cmd", "hold_error", "clearance",
        "repulsion", "pressing", "q_cmd", "ctrl",
    )}  # fmt: skip
    for a, step in enumerate(parts.steps):
        # 4. resolve. Under the law the reference is the measured pose (feedback only on
        # the rows the agent does not control); holding, the latched pose, no feed-forward
        ref = jnp.where(x.hold > 0, x.hold_pose[a], pose[a])
        p_d = jnp.stack([ref[0], ref[1], x.height])
        R_d = rz(ref[2]) @ R0
        cs, sn = jnp.cos(own_heading[a]), jnp.sin(own_heading[a])
        z = jnp.zeros(())
        # the law's twist only where it drives this arm (not holding, not retreating): a
        # law undefined where a retreat carried the hand (the thesis's fields inside their
        # obstacles: NaN) must not reach an arm it is not driving (NaN · 0 is NaN)
        driven = (x.hold <= 0) & (x.retreat[a] <= 0)
        law_twist = jnp.stack([u[a] * cs, u[a] * sn, z, z, z, w[a]])
        twist = jnp.where(driven, law_twist, 0.0)
        T, J, Jd, wm, l2, qd = step(q[a], (p_d, R_d, twist))
        # the links' clearance to the other arm (sensed from its measured joints) and the
        # object, in this arm's null space
        o_ends, o_radii = links[1 - a]  # sensed from its measured joints, above
        ends = jnp.concatenate([o_ends, ob_ends])
        radii = jnp.concatenate([o_radii, ob_radii])
        w_k = jnp.concatenate(
            [jnp.full(o_radii.shape, weight[0]), jnp.full(ob_radii.shape, weight[1])]
        )
        # the safety filter guards every link against both (the fingertips, which touch
        # the object, are not links)
        cl = clearance_terms(chains[a], q[a], J, Jd, hand, ends, radii, w_k, d0, k_c)
        repel, gap = cl.repulsion, jnp.min(cl.clearances)
        vmax = chains[a].velocity
        qd = qd + cl.null_space
        qd = qd / jnp.maximum(1.0, jnp.max(jnp.abs(qd) / vmax))
        lo, hi = c.soft_lo[a], c.soft_hi[a]
        pressing = jnp.any(
            ((q[a] - lo < RETREAT_NEAR) & (qd < 0)) | ((hi - q[a] < RETREAT_NEAR) & (qd > 0))
        )
        # a retreating arm: joint space toward its posture, with the links' repulsion
        # unprojected (no hand task while it retreats)
        cap = RETREAT_SPEED * vmax
        back = jnp.clip(RETREAT_GAIN * (c.posture[a] - q[a]) + repel, -cap, cap)
        qd = jnp.where(x.retreat[a] > 0, back, qd)
        # 5. act: the velocity damper at the limits and the links' safety filter (barriers
        # on every capsule pair's clearance), the integrated command (no wind-up), no
        # feed-forward into a limit the command sits on
        # (the box holds 0: a joint past its soft limit stops there rather than being
        # driven back into a link's way; the integrated command returns it)
        box_lo = jnp.minimum(jnp.maximum(LIMIT_RATE * (lo - q[a]), -vmax), 0.0)
        box_hi = jnp.maximum(jnp.minimum(LIMIT_RATE * (hi - q[a]), vmax), 0.0)
        c_safe, gamma = c.safety[1], c.safety[2]
        # the barriers at the integrated command, the servos' set point, which leads the
        # measured joints by up to `windup` (a barrier on the measured q let the set point
        # itself into the other arm: Panda start #18); to first order in that lead, so
        # the clearances' kinematics at q serve both (at q_cmd they doubled the C tick)
        at_command = cl.pairs + cl.jacobian @ (x.q_cmd[a] - q[a])
        G, g = -cl.jacobian, gamma * jnp.maximum(at_command - c_safe, 0.0)
        filtered = project(qd, G, g, box_lo, box_hi)
        qd = jnp.where(c.safety[0] > 0, filtered, jnp.clip(qd, box_lo, box_hi))
        q_c = jnp.clip(x.q_cmd[a] + c.dt * qd, lo, hi)
        q_c = jnp.clip(q_c, q[a] - c.windup, q[a] + c.windup)
        qd_ff = jnp.where(((q_c >= hi) & (qd > 0)) | ((q_c <= lo) & (qd < 0)), 0.0, qd)
        err = jnp.concatenate([p_d - T[:3, 3], orientation_error(T[:3, :3], R_d)])
        for key, value in (
            ("qdot", qd), ("manipulability", wm), ("damping", jnp.sqrt(l2)),
            ("twist_cmd", twist[jnp.array([0, 1, 5])]),
            ("hold_error", jnp.abs(err[extra]).max() if holds_extra else z),
            ("clearance", gap), ("repulsion", repel), ("pressing", pressing),
            ("q_cmd", q_c), ("ctrl", q_c + c.ratio[a] * qd_ff),
        ):  # fmt: skip
            res[key].append(value)
    return res


def tick_outputs(parts: TickParts, sys, x: TickInputs, c: TickConstants, pose, seen, res, law):
    """The fingers' velocities and what the loop reads: goals, arrival, progress, limits, and
    the law's inputs ``law`` = (u, ω before and after saturation, branch)."""
    q, n_agents = x.q, parts.n_agents
    u_raw, w_raw, u, w, branch = law
    # the fingers' law (5.3) on their measured offsets, the object placed in each hand's
    # frame from that hand's measured pose (used while they close)
    f_vel, f_gap, f_views = jax.vmap(hand_fingers, in_axes=(0, 0, 0, None))(
        c.finger_law, x.fingers, pose, c.object_centre
    )
    goal = agent_goals(sys, pose)
    out = {k: jnp.stack(v) for k, v in res.items()}
    out.update(finger_velocity=f_vel, finger_gap=f_gap, **f_views)
    dist = jnp.hypot(pose[:, 0] - goal[:, 0], pose[:, 1] - goal[:, 1])
    head = jnp.abs(wrap_angle(pose[:, 2] - goal[:, 2]))
    away = (dist > c.arrive[0]) | (head > c.arrive[1])
    out.update(
        goal_distance=dist,
        heading_error=head,
        away=away,  # (A,) this hand is not (yet) at its goal
        arrived=~jnp.any(away),
        # the stall watch's measure: distances to the goals in tolerances, summed
        progress=jnp.sum(dist / c.arrive[0] + head / c.arrive[1]),
        clearance_min=jnp.min(out["clearance"]),
    )
    driven = (x.hold <= 0) & (x.retreat <= 0)  # (A,): the law drives that agent's arm
    out.update(
        # how far the measured joints are beyond their ranges (rad; ≤ 0: inside)
        limit_excess=jnp.max(jnp.maximum(c.hard_lo - q, q - c.hard_hi)),
        # the command: every arm's joint rates, and the law's (u, ω) where it drives an arm
        # (a law not finite where it is not driving is counted, not a failure: law_finite)
        finite=jnp.all(jnp.isfinite(out["qdot"]))
        & jnp.all((jnp.isfinite(u) & jnp.isfinite(w)) | ~driven),
        law_finite=jnp.isfinite(u) & jnp.isfinite(w),
        driven=driven,
        pose=pose,
        seen=jnp.stack([seen[i, i] for i in range(n_agents)]),
        u_raw=u_raw,
        omega_raw=w_raw,
        u=u,
        omega=w,
        branch=branch,
        goal=goal,
    )
    return out


def with_capsules(sys, capsules: dict):
    """``sys`` with the capsules ``{"a", "b", "radius"}`` (K, …) added to its obstacles."""
    groups = dict(sys.shapes.groups) if sys.shapes is not None else {}
    if "capsule" in groups:
        old = groups["capsule"]
        capsules = {k: jnp.concatenate([old[k], capsules[k]]) for k in old}
    groups["capsule"] = capsules
    return sys._replace(shapes=ShapeSet(groups))


class Controller:
    """The tick compiled for one :class:`ControllerShape`: :meth:`start` per run (the
    constants), then one :meth:`__call__` per tick → ``(buf, outputs)``, outputs as NumPy
    arrays that the next call may overwrite (the C tick's are views of its output buffer, made
    once: a dozen views a tick cost ≈ 20 µs): copy what is kept (:meth:`TickOutputs.full`
    copies).

    ``evaluate``: ``"native"`` generated C (compiled once per shape and cached on disk; ≈ 20 s
    planar, a few minutes for the Panda, the first time), ``"xla"``, or ``"auto"`` (C where it
    can run here, else XLA with one warning). Both are the same JAX function; they agree to
    round-off (the tests compare them).
    """

    def __init__(self, shape: ControllerShape, example: TickInputs, constants: TickConstants,
                 evaluate: str = "auto"):  # fmt: skip
        self.shape = shape
        fn = tick_function(shape)
        self._in_sizes = [int(np.size(v)) for v in example]
        self._in_shapes = [np.shape(v) for v in example]
        buf_shape, outs = output_shapes(
            "closed_loop_tick", fn, (repr(shape),), _as_float(example), constants
        )
        self._buf_shape = tuple(buf_shape.shape)
        self._n_buf = at = int(np.prod(self._buf_shape))
        self._out_slices: dict[str, tuple[int, int, tuple[int, ...]]] = {}
        for k in sorted(outs):
            size = int(np.prod(outs[k].shape))
            self._out_slices[k] = (at, at + size, tuple(outs[k].shape))
            at += size
        ends = np.cumsum(self._in_sizes)
        self._in_slices = list(zip(ends - self._in_sizes, ends, strict=True))
        self._in_total = int(ends[-1])
        in_shapes, in_sizes = self._in_shapes, self._in_sizes

        def packed(vector, consts):
            parts, at = [], 0
            for size, shp in zip(in_sizes, in_shapes, strict=True):
                parts.append(vector[at : at + size].reshape(shp))
                at += size
            buf, out = fn(TickInputs(*parts), consts)
            return jnp.concatenate(
                [jnp.ravel(buf)] + [jnp.ravel(out[k]).astype(jnp.float64) for k in sorted(out)]
            )

        vector = np.concatenate([np.ravel(np.asarray(v, float)) for v in example])
        self.evaluation = "xla"
        self._single = None
        if evaluate in ("auto", "native"):
            self._single = _native_single(packed, shape, vector, constants, evaluate)
            if self._single is not None:
                self.evaluation = "native"
        self._jit = jax.jit(packed) if self._single is None else None
        self._vector = self._single.lane(0) if self._single is not None else vector
        if self._single is not None:  # the C kernel's output lane, viewed once
            flat = self._single.outputs[0]
            self._native_out = (
                flat[: self._n_buf].reshape(self._buf_shape),
                TickOutputs(flat, self._out_slices),
            )
        self._in_views = self._views(self._vector)
        self._constants = constants
        self.traces = 0

    def _views(self, vector: np.ndarray) -> list[np.ndarray]:
        """Each input's place in ``vector`` as a view of its shape (written in place)."""
        return [
            vector[a:b].reshape(shp)
            for (a, b), shp in zip(self._in_slices, self._in_shapes, strict=True)
        ]

    def _pack(self, x: TickInputs) -> None:
        for view, v in zip(self._in_views, x, strict=True):
            view[...] = v

    def start(self, constants: TickConstants) -> None:
        """The run's constants (written once into the C kernel's buffers)."""
        self._constants = constants
        if self._single is not None:
            leaves = jax.tree.leaves(constants)
            for k, leaf in enumerate(leaves, start=1):
                self._single.set(k, leaf)

    def __call__(self, x: TickInputs) -> tuple[np.ndarray, TickOutputs]:
        self._pack(x)
        if self._single is not None:
            self._single()  # rewrites the views of _native_out in place
            return self._native_out
        assert self._jit is not None  # the XLA tick, made where there is no C one
        flat = np.asarray(self._jit(self._vector, self._constants))
        return flat[: self._n_buf].reshape(self._buf_shape), TickOutputs(flat, self._out_slices)

    def trace_count(self) -> int:
        """How many times the XLA tick was traced (1 for a whole study; 0 for C)."""
        return 0 if self._jit is None else self._jit._cache_size()  # type: ignore[attr-defined]


class TickOutputs(dict):
    """The tick's outputs by name, each a view into the one vector that came back, made when
    first asked for (a tick reads a dozen of its thirty outputs)."""

    def __init__(self, flat: np.ndarray, slices: dict[str, tuple[int, int, tuple[int, ...]]]):
        super().__init__()
        self._flat, self._slices = flat, slices

    def __missing__(self, key: str) -> np.ndarray:
        a, b, shape = self._slices[key]
        value = self[key] = self._flat[a:b].reshape(shape)
        return value

    def __contains__(self, key: object) -> bool:
        return key in self._slices or super().__contains__(key)

    def full(self) -> dict[str, np.ndarray]:
        """Every output, as copies."""
        return {k: np.array(self[k]) for k in self._slices}


_CONTROLLERS: dict[tuple, Controller] = {}


def controller(shape: ControllerShape, example: TickInputs, constants: TickConstants,
               evaluate: str = "auto") -> Controller:  # fmt: skip
    """One :class:`Controller` per (shape, evaluation, argument shapes) in a process: every
    run of a study, and every problem of a test session, shares its compiled code."""
    shapes = tuple(np.shape(v) for v in (*example, *jax.tree.leaves(constants)))
    key = (shape, evaluate, str(jax.tree.structure(constants)), shapes)
    if key not in _CONTROLLERS:
        _CONTROLLERS[key] = Controller(shape, example, constants, evaluate)
    return _CONTROLLERS[key]


def _as_float(x: TickInputs) -> TickInputs:
    return TickInputs(*(jnp.asarray(v, jnp.float64) for v in x))


def _native_single(packed, shape: ControllerShape, vector, constants, evaluate: str):
    """The tick as generated C with one run's buffers, or None (``auto``: with a warning)."""
    if evaluate == "auto" and not preferred():
        return None
    try:
        fn = native("closed_loop_tick", packed, (repr(shape),), vector, constants, functions=True)
    except (NativeUnavailableError, NotUnrollableError) as exc:
        if evaluate == "native":
            raise
        warn_fallback("the closed loop's tick as generated C", "its XLA code", str(exc))
        return None
    single = fn.single_run()
    for k, leaf in enumerate(jax.tree.leaves(constants), start=1):
        single.set(k, leaf)
    return single


def hand_fingers(fs, r_h, p, obj):
    """The Chapter 5 law for one hand's fingers (:func:`circle_fingers` or, for an object of
    another shape, :func:`shape_fingers`): velocities, gaps, the outputs the supervisor reads."""
    return circle_fingers(fs, r_h, p, obj) if fs.shapes is None else shape_fingers(fs, r_h, p, obj)


def circle_fingers(fs, r_h, p, obj):
    """The Chapter 5 law (5.3) for one hand's fingers at measured offsets ``r_h`` (F, 2), the
    object placed in the hand's frame from the hand's measured pose ``p``: velocities (F, 2),
    gaps of the tip centres to the (tip-grown) object surface (F,), the object centre (2,)."""
    c, s = jnp.cos(p[2]), jnp.sin(p[2])
    d = obj - p[:2]
    centre = jnp.stack([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
    vel = finger_velocities(fs._replace(object_center=centre), r_h, jnp.eye(2))
    gap = jnp.linalg.norm(r_h - centre, axis=1) - fs.object_radius
    return vel, gap, {"object_in_hand": centre}


def shape_fingers(fs, r_h, p, obj):
    """:func:`circle_fingers` for a box or capsule: ``fs.shapes`` holds the object (tip-grown)
    about its reference point, moved each tick into the hand's frame by the hand's measured
    pose ``p`` and the object's position ``obj``. Besides the gaps to its surface, the
    supervisor reads the palm's gap (``palm_gap``), the gap of the point of the hand's axis
    level with the object's centre (``axis_gap``: negative when the axis crosses the object)
    and each fingertip's inward surface normal (``finger_normal``, the squeeze's direction)."""
    c, s = jnp.cos(p[2]), jnp.sin(p[2])
    Rt = jnp.array([[c, s], [-s, c]])  # world → hand
    centre = Rt @ (obj - p[:2])
    shapes = moved_shapes(fs.shapes, Rt, centre)
    vel = finger_velocities(fs._replace(shapes=shapes), r_h, jnp.eye(2))
    zero = jnp.zeros(1)

    def gap_at(q):
        return shape_clearances(shapes, q[None], zero)[0, 0]

    gap = jax.vmap(gap_at)(r_h)
    normal = -jax.vmap(jax.grad(gap_at))(r_h)
    normal = normal / jnp.maximum(jnp.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    views = {
        "object_in_hand": centre, "palm_gap": gap_at(jnp.zeros(2)),
        "axis_gap": gap_at(jnp.stack([centre[0], 0.0])), "finger_normal": normal,
    }  # fmt: skip
    return vel, gap, views


__all__ = [
    "EVALUATIONS",
    "Controller",
    "ControllerShape",
    "TickConstants",
    "TickInputs",
    "controller",
    "pair_named",
    "tick_function",
]
