"""The closed loop's supervisor: the grasp's phases, one handler each (:class:`Supervisor`).

``approach`` (arms under the law, fingers open and raised above the object's top) → ``lower``
(the fingertips come down beside the object) once both hands are within
``arrive_position``/``arrive_heading`` of their goals for :data:`SETTLE` → ``close`` (the
fingers' law) → ``squeeze`` (:data:`SQUEEZE_TIME`: the fingertip targets move
:data:`SQUEEZE_DEPTH` past the surface, the 5 N force limit presses) → ``lift``
(:data:`LIFT_TIME`: the planar robot's base slide, the Panda's task height) → ``hold`` → ``done``.
The laws themselves never switch on the phase; from ``lower`` on, the controller holds each hand
at the pose it arrived at.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

import numpy as np

from dualarm.robot.loop_checks import Verdict, hands_report
from dualarm.robot.loop_mjcf import FINGER_RAISE, TIP_RADIUS
from dualarm.robot.loop_plant import Plant
from dualarm.robot.loop_replanning import Retreats
from dualarm.robot.loop_settings import LoopSettings

SETTLE = 0.1  # s the hands must stay arrived before the fingers close
SQUEEZE_TIME, SQUEEZE_DEPTH = 0.6, 0.006
LOWER_TIME = 0.3  # s: the fingertips come down from above the object
LIFT_TIME = 1.0
LIFT_FRACTION = 0.8
FINGER_DONE_GAP = 0.003  # m: a fingertip sphere this close to the surface has closed
FINGER_SETTLE = 2.0  # s: after this, within twice that counts too (the squeeze goes on)
# the Panda's hands approach in a plane this far above the agents' plane (the palm and wrist
# links clear the object's top), and come down onto it at their goals (phase "lower")
APPROACH_RISE = 0.2  # m
DESCEND_TIME = 0.8  # s
RISE_TIME = 0.5  # s: the approach plane rises from the agents' plane over this (not in a step)
FKP_RATIO = 5.0 / 500.0  # finger kv / kp (loop_mjcf)


class Phase(IntEnum):
    """The supervisor's phases, in order (the number is the ``phase`` record's)."""

    APPROACH = 0
    LOWER = 1
    CLOSE = 2
    SQUEEZE = 3
    LIFT = 4
    HOLD = 5
    DONE = 6

    @property
    def label(self) -> str:
        return self.name.lower()


PHASES = tuple(p.label for p in Phase)
UNTOUCHED = (Phase.APPROACH, Phase.LOWER)  # the object must not move yet
CLOSING = (Phase.CLOSE, Phase.SQUEEZE)  # the fingers' law runs: their gaps are recorded


def max_ticks(s: LoopSettings) -> int:
    """The most ticks a run takes: every phase's time limit, and 1.5 s to spare."""
    phases_time = s.approach_time + DESCEND_TIME + LOWER_TIME + s.finger_time + SQUEEZE_TIME
    return int((phases_time + LIFT_TIME + s.hold + 1.5) / s.dt)


Outputs = Mapping[str, np.ndarray]  # the controller's tick outputs


@dataclass
class Supervisor:
    """The phase machine. Each tick, after the controller's tick and before MuJoCo's steps,
    :meth:`supervise` runs the current phase's handler: it drives the fingers and the lift,
    decides the checks the phase decides, and moves to the next phase. ``soft_lo``/``soft_hi``:
    the controller's soft joint limits (in a stalled approach's report)."""

    s: LoopSettings
    plant: Plant
    verdict: Verdict
    retreats: Retreats
    agents: list[str]
    finger_start: np.ndarray  # (A, F, 2) the open fingers
    arrive_position: float  # m: the problem's (the reports say "the law commands rest" beyond)
    soft_lo: np.ndarray
    soft_hi: np.ndarray
    height0: float  # m: the task height (the agents' plane)
    spatial: bool  # the Panda pair (the hands rise, descend and lift by their task height)
    grasped: Any  # the object's shape (a circle, box or capsule of the agents' plane)
    finger_reach: np.ndarray  # (A,) m ahead of each palm its fingers close (goals' furthest x)
    phase: Phase = Phase.APPROACH
    phase_t0: float = 0.0  # when it began
    times: dict[str, float] = field(default_factory=lambda: {"approach": 0.0})  # phase starts
    arrived_since: float | None = None  # both hands within reach of their goals since then
    object_moving: bool = False  # the object watch saw it leave the plan and waits for it
    # the squeeze's fingertip targets: made on entering it, (r0, unit, travel)
    squeeze_plan: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    rise: float = field(init=False)  # m: the approach plane above the agents' (the Panda's)
    descend: float = field(init=False)  # s the hands take to come down from it
    handlers: dict[Phase, Callable[[Outputs, float, list[bool]], None]] = field(init=False)

    def __post_init__(self) -> None:
        self.rise = APPROACH_RISE if self.spatial else 0.0
        self.descend = DESCEND_TIME if self.rise else 0.0
        self.handlers = {
            Phase.APPROACH: self.approach, Phase.LOWER: self.lower, Phase.CLOSE: self.close,
            Phase.SQUEEZE: self.squeeze, Phase.LIFT: self.lift, Phase.HOLD: self.hold,
        }  # fmt: skip

    def supervise(self, out: Outputs, t: float, touching: list[bool]) -> None:
        """One tick of the current phase (``touching``: per hand, a fingertip on the object
        after the last tick's steps); never called once ``done``."""
        self.handlers[self.phase](out, t, touching)

    def enter(self, phase: Phase, t: float) -> None:
        self.phase, self.phase_t0 = phase, t
        self.times[phase.label] = t

    def hand_height(self, t: float) -> float:
        """The controller's task height this tick: the Panda's approach plane rises over
        RISE_TIME, comes down in ``lower`` and lifts the object in ``lift``."""
        h0, phase = self.height0, self.phase
        if phase is Phase.APPROACH:
            return h0 + self.rise * min(1.0, t / RISE_TIME)
        if self.rise and phase is Phase.LOWER:
            return h0 + self.rise * max(0.0, 1.0 - (t - self.phase_t0) / self.descend)
        if self.spatial and phase in (Phase.LIFT, Phase.HOLD):
            ramp = 1.0 if phase is Phase.HOLD else min(1.0, (t - self.phase_t0) / LIFT_TIME)
            return h0 + self.s.lift * ramp
        return h0

    def approach(self, out: Outputs, t: float, touching: list[bool]) -> None:
        """Fingers open; on to ``lower`` once both hands stayed arrived for SETTLE. Fails on a
        stall with no retreat left, or after ``approach_time``."""
        self.plant.finger_ctrl[...] = self.finger_start
        if not bool(out["arrived"]):
            self.arrived_since = None
        elif self.arrived_since is None:
            self.arrived_since = t
        if self.arrived_since is not None and t - self.arrived_since >= SETTLE:
            apart = self.not_enclosing(out)
            if apart:  # at their goals, but the goals do not put the object between the hands
                self.verdict.fail("hands_enclose", f"at t = {t:.2f} s the hands are at their "
                                  f"goals but do not enclose the object: {apart}")  # fmt: skip
                return
            self.verdict.checks["hands_enclose"] = True
            self.enter(Phase.LOWER, t)
            return
        s = self.s
        if self.retreats.stuck(t, float(out["progress"])):
            self.verdict.fail(
                "hands_enclose",
                f"stalled (no progress in {s.stall_window:g} s): " + self.hands_report(out),
            )
        if t >= s.approach_time and self.verdict.checks["hands_enclose"] is None:
            self.verdict.fail(
                "hands_enclose",
                f"the hands did not arrive within {s.approach_time:g} s: " + self.hands_report(out),
            )

    def not_enclosing(self, out: Outputs) -> str:
        """Why the hands do not hold the object between them ("" when they do): each hand's
        view of the object's centre (``object_in_hand``, x forward) must lie ahead of it, its
        surface within the fingers' reach, and the hand's axis must cross the object (a circle:
        its centre no further aside than its radius)."""
        centres = np.asarray(out["object_in_hand"], float)[:, :2]
        if "palm_gap" in out:  # another shape: its gaps in each hand's frame (shape_fingers)
            r = float(self.grasped.bounding_circle()[1])
            # (the tick's gaps are to the tip-grown object)
            gaps = np.asarray(out["palm_gap"]) + TIP_RADIUS
            crossing = np.asarray(out["axis_gap"]) + TIP_RADIUS < 0
        else:
            r = self.grasped.radius
            gaps, crossing = centres[:, 0] - r, np.abs(centres[:, 1]) <= r
        for a, (x, y) in enumerate(centres):
            gap = gaps[a]  # from the palm to the object's near side
            reach = self.finger_reach[a]
            if x <= 0 or gap > reach or not crossing[a]:
                return (
                    f"{self.agents[a]}'s palm is {gap * 1e3:.0f} mm from the object's surface "
                    f"and {y * 1e3:.0f} mm aside (its fingers close {reach * 1e3:.0f} mm ahead; "
                    f"the object is {r * 1e3:.0f} mm in radius)"
                )
        return ""

    def reapproach(self, t: float) -> None:
        """The object moved before the fingers closed and the grasp was planned again: back to
        the approach (fingers open), its arrival to be seen again."""
        self.arrived_since = None
        self.plant.data.ctrl[self.plant.lm.f_az] = FINGER_RAISE  # fingertips up again
        if self.phase is not Phase.APPROACH:
            self.verdict.checks["hands_enclose"] = None
            self.enter(Phase.APPROACH, t)

    def hands_report(self, out: Outputs) -> str:
        return hands_report(
            self.agents, self.arrive_position, out, self.plant.q, self.soft_lo, self.soft_hi
        )

    def lower(self, out: Outputs, t: float, touching: list[bool]) -> None:
        """The raised fingertips down beside the object (once the Panda's hands descended)."""
        self.plant.finger_ctrl[...] = self.finger_start
        ramp = min(1.0, max(0.0, t - self.phase_t0 - self.descend) / LOWER_TIME)
        self.plant.data.ctrl[self.plant.lm.f_az] = FINGER_RAISE * (1.0 - ramp)
        if t - self.phase_t0 >= self.descend + LOWER_TIME + 0.1 and not self.object_moving:
            self.enter(Phase.CLOSE, t)  # (an object seen moving: wait for the watch's verdict)

    def close(self, out: Outputs, t: float, touching: list[bool]) -> None:
        """The fingers' law closes them: on to the squeeze once every fingertip is within
        FINGER_DONE_GAP of the surface (within twice that once a hand touches or after
        FINGER_SETTLE); fails after ``finger_time``."""
        r = self.plant.fingers
        self.plant.finger_ctrl[...] = r + FKP_RATIO * out["finger_velocity"]
        gap = out["finger_gap"]
        near = (gap <= 2 * FINGER_DONE_GAP).all()
        settled = t - self.phase_t0 >= FINGER_SETTLE  # the law's last millimetres are slow
        if (gap <= FINGER_DONE_GAP).all() or near and (any(touching) or settled):
            self.enter(Phase.SQUEEZE, t)
            if "finger_normal" in out:  # another shape: along its inward normals
                unit = np.asarray(out["finger_normal"], float)
            else:  # a circle: towards its centre
                to_c = out["object_in_hand"][:, None, :] - r
                unit = to_c / np.linalg.norm(to_c, axis=2)[..., None]
            self.squeeze_plan = (r.copy(), unit, gap + SQUEEZE_DEPTH)
        elif t - self.phase_t0 >= self.s.finger_time:
            worst = np.unravel_index(np.argmax(gap), gap.shape)
            self.verdict.fail(
                "fingers_hold",
                f"the fingers did not close within {self.s.finger_time:g} s: "
                f"{self.agents[worst[0]]} finger {worst[1] + 1} stopped "
                f"{gap[worst] * 1e3:.1f} mm from the object",
            )

    def squeeze(self, out: Outputs, t: float, touching: list[bool]) -> None:
        """The fingertip targets move past the surface; after SQUEEZE_TIME the fingertips of
        both hands must touch the object."""
        assert self.squeeze_plan is not None  # made on entering the squeeze
        r0, unit, travel = self.squeeze_plan
        ramp = min(1.0, (t - self.phase_t0) / (0.7 * SQUEEZE_TIME))
        self.plant.finger_ctrl[...] = r0 + unit * (ramp * travel)[..., None]
        if t - self.phase_t0 >= SQUEEZE_TIME:
            held = all(touching)
            self.verdict.checks["fingers_hold"] = held
            if not held:
                miss = [a for a, on in zip(self.agents, touching, strict=True) if not on]
                self.verdict.reason = (
                    f"after the squeeze the fingertips of {', '.join(miss)} do not touch the object"
                )
            self.enter(Phase.LIFT, t)

    def lift_object(self, t: float) -> float:
        """The planar robot's base slide ramps up over LIFT_TIME from the lift's start (the
        Panda lifts by its task height); the object's rise so far (m)."""
        lift_act = self.plant.lm.lift_act
        if lift_act is not None:
            ramp = min(1.0, (t - self.times["lift"]) / LIFT_TIME)
            self.plant.data.ctrl[lift_act] = self.s.lift * ramp
        return float(self.plant.object_pos[2] - self.plant.object_start[2])

    def lift(self, out: Outputs, t: float, touching: list[bool]) -> None:
        """After the lift (and 0.2 s), the object must have risen LIFT_FRACTION of it, touching
        both hands."""
        rise = self.lift_object(t)
        if t - self.phase_t0 >= LIFT_TIME + 0.2:
            lifted = rise >= LIFT_FRACTION * self.s.lift and all(touching)
            self.verdict.checks["lifted"] = lifted
            if not lifted:
                self.verdict.reason = (
                    f"the object rose {rise * 1e3:.1f} mm of {self.s.lift * 1e3:.0f} mm "
                    f"(touching: {touching})"
                )
            self.enter(Phase.HOLD, t)

    def hold(self, out: Outputs, t: float, touching: list[bool]) -> None:
        """The object must stay up and touching both hands for ``hold`` seconds."""
        rise = self.lift_object(t)
        if not (all(touching) and rise >= LIFT_FRACTION * self.s.lift):
            self.verdict.fail(
                "held",
                f"the object slipped {t - self.phase_t0:.2f} s into the hold (rise "
                f"{rise * 1e3:.1f} mm, touching {touching})",
            )
        elif t - self.phase_t0 >= self.s.hold:
            self.verdict.checks["held"] = True
            self.enter(Phase.DONE, t)


__all__ = [
    "APPROACH_RISE",
    "CLOSING",
    "PHASES",
    "UNTOUCHED",
    "Phase",
    "Supervisor",
    "max_ticks",
]
