"""The closed loop's checks and verdict: what every tick watches besides the supervisor's phases
(:class:`Monitors`: the joints' ranges, a finite command, the links' clearance, the contacts, the
object before the grasp), the checks' state and the reason of a failure (:class:`Verdict`), the
reports that say where the hands stand, and the run's metrics (:func:`run_metrics`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dualarm.robot.loop_plant import COLLISION, TIP_CODES
from dualarm.robot.loop_replanning import Retreats

CHECKS = (
    "no_collision",  # no contact except fingertip–object and object–support
    "joint_limits",  # no joint beyond its range (by more than JOINT_LIMIT_TOL)
    "object_undisturbed",  # the object does not move before the fingers close
    "hands_enclose",  # both hands at their goals (the law converged on the robot)
    "fingers_hold",  # fingertips of both hands touch the object after the squeeze
    "lifted",  # the object rose ≥ 80 % of the lift with the hands
    "held",  # and stays held (touching both hands, still up) for the hold time
)
JOINT_LIMIT_TOL = 0.0  # rad: any excursion beyond a joint's range fails the run
PUSH_TOL = 0.005  # m the object may move before the fingers close


def first_failure(checks: dict[str, bool | None]) -> str | None:
    return next((k for k in CHECKS if checks.get(k) is False), None)


def initial_checks() -> dict[str, bool | None]:
    """Every check undecided but those that hold until something breaks them."""
    checks: dict[str, bool | None] = {k: None for k in CHECKS}
    checks.update(no_collision=True, joint_limits=True, object_undisturbed=True)
    return checks


@dataclass
class Verdict:
    """The checks so far (None: not decided yet) and the reason the latest failure gave."""

    checks: dict[str, bool | None] = field(default_factory=initial_checks)
    reason: str = ""

    def fail(self, check: str, reason: str) -> None:
        self.checks[check] = False
        self.reason = reason

    @property
    def failing(self) -> bool:
        return False in self.checks.values()

    def conclude(
        self, phase: str, done: bool, interrupted: bool, sim: float
    ) -> tuple[bool, str | None]:
        """After the last tick, in ``phase`` (``done``: the hold ended): (success, the first
        check that failed); the reason says why it ended."""
        if not self.reason and not done:
            self.reason = f"ended in phase {phase}"
        failed = first_failure(self.checks)
        success = failed is None and done and not interrupted
        if success:
            self.reason = "grasped, lifted and held"
        if interrupted:
            self.reason = f"interrupted at t = {sim:.3f} s, in phase {phase}"
        return success, failed


@dataclass
class Monitors:
    """The checks that watch every tick: the joints' ranges (``hard_lo``, ``hard_hi``: the
    MJCF's), a finite command, the links' clearance in the approach, the contacts after MuJoCo's
    steps (``contact_code``: :attr:`LoopModel.contact_code` as Python ints), the object."""

    verdict: Verdict
    sides: tuple[str, ...]
    hard_lo: np.ndarray
    hard_hi: np.ndarray
    contact_code: list[list[int]]
    geom_names: list[str]
    touching: list[bool] = field(init=False)  # per hand: a fingertip on the object
    touch_sets: list[list[bool]] = field(init=False)  # touching, by the tip bits of the codes
    limit_overshoot: float = 0.0  # rad: the furthest a joint went beyond its range
    min_clearance: float = np.inf  # m: the links' least clearance in the approach
    max_penetration: float = 0.0  # m: the deepest a fingertip pressed into the object
    first_collision: str | None = None
    # ticks whose law command was not finite for an arm it was not driving (retreating or
    # holding): not a failure, counted (the thesis's fields are undefined inside obstacles)
    law_not_finite_ticks: int = 0
    # the scenario's obstacles and the agents' radii: where a law's command failed
    obstacles: tuple = ()
    agent_radii: tuple = ()
    flat_lo: list[float] = field(init=False)  # hard_lo, hard_hi as Python floats (row-major)
    flat_hi: list[float] = field(init=False)

    def __post_init__(self) -> None:
        A = len(self.sides)
        self.flat_lo = np.broadcast_to(self.hard_lo, (A, self.hard_lo.shape[-1])).ravel().tolist()
        self.flat_hi = np.broadcast_to(self.hard_hi, (A, self.hard_hi.shape[-1])).ravel().tolist()
        self.touching = [False] * A
        self.touch_sets = [[bool(c >> a & 1) for a in range(A)] for c in range(TIP_CODES + 1)]

    def joint_limits(self, over: float, q: np.ndarray, t: float) -> None:
        """``over``: how far the joints ``q`` are beyond their ranges at ``t``."""
        if over > self.limit_overshoot:
            self.limit_overshoot = over
            if over > JOINT_LIMIT_TOL and self.verdict.checks["joint_limits"]:
                self.verdict.fail(
                    "joint_limits", limit_report(self.sides, q, self.hard_lo, self.hard_hi, t)
                )

    def tick_outputs(
        self, out: Mapping[str, np.ndarray], q: np.ndarray, t: float, approach: bool
    ) -> bool:
        """The controller's outputs for the measured joints ``q``; False: its command is not
        finite (the run ends)."""
        self.joint_limits(float(out["limit_excess"]), q, t)
        law_finite = np.asarray(out["law_finite"]) > 0  # the tick returns floats
        if not out["finite"]:
            seen = out["seen"].round(4).tolist()
            undefined = ~law_finite & (np.asarray(out["driven"]) > 0)
            if undefined.any():  # the law, where it drives an arm
                bad = " and ".join(self.sides[a] for a in np.flatnonzero(undefined))
                what = f"the law's command for the {bad} hand is not finite"
                what += self.where_undefined(np.flatnonzero(undefined), out["seen"])
            else:
                what = "the controller's joint command is not finite"
            self.verdict.fail(
                "hands_enclose" if approach else "held", f"{what} at t = {t:.3f} s (sensed {seen})"
            )
            return False
        if not law_finite.all():
            self.law_not_finite_ticks += 1
        if approach:
            self.min_clearance = min(self.min_clearance, float(out["clearance_min"]))
        return True

    def where_undefined(self, agents: np.ndarray, seen: np.ndarray) -> str:
        """Why a law can be undefined there: the sensed hands inside an obstacle of the field
        (a thesis's navigation function exists only outside them: the log of a negative
        factor); empty when none is."""
        inside = [
            f"the {self.sides[a]} hand {-gap * 1e3:.2g} mm inside obstacle '{ob.name}'"
            for a in agents
            for ob in self.obstacles
            if (gap := float(ob.clearance(np.asarray(seen[a][:2]), self.radius(a)))) < 0
        ]
        if not inside:
            return ""
        return f" ({'; '.join(inside)}, where the law's field is not defined)"

    def radius(self, agent: int) -> float:
        return self.agent_radii[agent] if agent < len(self.agent_radii) else 0.0

    def final_joints(self, q: np.ndarray, t: float) -> None:
        """The joints after the last tick's steps (the ticks checked the ones before)."""
        self.joint_limits(float(np.max(np.maximum(self.hard_lo - q, q - self.hard_hi))), q, t)

    def between_ticks(self, q: np.ndarray, t: float) -> None:
        """The joints ``q`` after a tick's inner physics step (at ``t``) against their ranges:
        the tick itself checks the joints it measures, i.e. those after its last step."""
        # Python floats: a few joints, numpy's calls on a strided view cost 6 µs a step
        over = max(
            max(lo - v, v - hi)
            for v, lo, hi in zip(q.ravel().tolist(), self.flat_lo, self.flat_hi, strict=True)
        )
        if over > self.limit_overshoot:
            self.joint_limits(over, q, t)

    def contacts(self, data: Any, t: float) -> None:
        """MuJoCo's contacts after a physics step: a collision, the hands touching the object,
        how deep their fingertips press."""
        seen_codes = 0
        if data.ncon:
            contact = data.contact
            pairs = contact.geom.tolist()  # a few contacts: Python's ints beat numpy's calls
            codes = [self.contact_code[i][j] for i, j in pairs]
            for code in codes:
                seen_codes |= code
            if seen_codes & COLLISION and self.verdict.checks["no_collision"]:
                i, j = next(p for p, c in zip(pairs, codes, strict=True) if c & COLLISION)
                self.first_collision = f"{self.geom_names[i]} – {self.geom_names[j]}"
                self.verdict.fail(
                    "no_collision", f"collision {self.first_collision} at t = {t:.3f} s"
                )
            if seen_codes & TIP_CODES:  # how deep the fingertips press into the object
                dist = contact.dist.tolist()
                deepest = min(d for d, c in zip(dist, codes, strict=True) if c & TIP_CODES)
                self.max_penetration = max(self.max_penetration, -deepest)
        self.touching = self.touch_sets[seen_codes & TIP_CODES]

    def object_undisturbed(self, pos: np.ndarray, start: np.ndarray, t: float) -> None:
        """Before the fingers close: the object has not moved from ``start``."""
        moved = math.dist(pos, start)
        if moved > PUSH_TOL:
            self.verdict.fail(
                "object_undisturbed",
                f"the object was pushed {moved * 1e3:.1f} mm before the fingers closed "
                f"(t = {t:.3f} s)",
            )


def limit_report(sides: tuple[str, ...], q, lo, hi, t: float) -> str:
    excess = np.maximum(lo - q, q - hi)
    arm, joint = np.unravel_index(np.argmax(excess), excess.shape)
    return (
        f"{sides[arm]} arm joint {joint + 1} {excess[arm, joint]:.4f} rad beyond its "
        f"limit at t = {t:.3f} s"
    )


def hands_report(
    agents: list[str], arrive_position: float, out: Mapping[str, np.ndarray], q, lo, hi
) -> str:
    """Where each hand stands and what holds it: joint limit, singularity, or the field."""
    parts = []
    for a, name in enumerate(agents):
        d, h = out["goal_distance"][a], out["heading_error"][a]
        margin = np.minimum(q[a] - lo[a], hi[a] - q[a])
        j = int(np.argmin(margin))
        why = []
        if margin[j] < 0.02:
            why.append(f"joint {j + 1} at its limit")
        if out["damping"][a] > 0:
            why.append(f"near a singularity (manipulability {out['manipulability'][a]:.3g})")
        if abs(out["u"][a]) < 1e-3 and abs(out["omega"][a]) < 1e-3 and d > arrive_position:
            why.append("the law commands rest (a critical point or an obstacle in the way)")
        parts.append(
            f"{name} {d * 1e3:.1f} mm / {h:.3f} rad from its goal"
            + (f" ({'; '.join(why)})" if why else "")
        )
    return "; ".join(parts)


def executed_twists(poses: np.ndarray, dt: float) -> np.ndarray:
    """The hands' executed planar twists (ticks, A, 3) from the measured poses: entry k over
    tick k − 1 → k (zero at the first)."""
    d = np.zeros_like(poses)
    d[1:] = poses[1:] - poses[:-1]
    d[..., 2] = (d[..., 2] + np.pi) % (2 * np.pi) - np.pi
    return d / dt


def twist_errors(
    commanded: np.ndarray, executed: np.ndarray, law_ticks: np.ndarray, A: int
) -> tuple[np.ndarray, np.ndarray]:
    """The linear (m/s) and angular (rad/s) errors of the executed twists against the commanded
    ones (both (ticks, A, 3)) over the ticks the law commands: the command of tick k is executed
    over tick k → k+1."""
    under_law = np.asarray(law_ticks)[:-1]
    tc = commanded[:-1][under_law]
    te = executed[1:][under_law]
    lin = np.linalg.norm(tc[..., :2] - te[..., :2], axis=-1) if len(tc) else np.zeros((0, A))
    ang = np.abs(tc[..., 2] - te[..., 2]) if len(tc) else np.zeros((0, A))
    return lin, ang


def run_metrics(
    times: dict[str, float], lin: np.ndarray, ang: np.ndarray, monitors: Monitors,
    retreats: Retreats, object_rise: float, ticks: int, dt: float,
) -> dict[str, Any]:  # fmt: skip
    """The run's metrics: phase times, tracking errors (:func:`twist_errors`), what the
    monitors and the re-planning saw."""
    return {
        "time_to_enclose": times.get("close"),
        "time_to_grasp": times.get("lift"),  # fingertips pressing after the squeeze
        "twist_error_linear_rms": float(np.sqrt(np.mean(lin**2))) if lin.size else None,
        "twist_error_linear_max": float(lin.max()) if lin.size else None,
        "twist_error_angular_rms": float(np.sqrt(np.mean(ang**2))) if ang.size else None,
        "twist_error_angular_max": float(ang.max()) if ang.size else None,
        "object_rise": object_rise,
        "object_max_penetration": monitors.max_penetration,
        "joint_limit_overshoot_max": monitors.limit_overshoot,
        "first_collision": monitors.first_collision,
        "law_not_finite_ticks": monitors.law_not_finite_ticks,
        "retreats": int(retreats.count.sum()),
        "link_clearance_min_approach": monitors.min_clearance,
        "retreat_log": [f"t = {tr:.2f} s: {who}" for tr, who in retreats.log],
        "ticks": ticks,
        "control_dt": dt,
    }


__all__ = [
    "CHECKS",
    "JOINT_LIMIT_TOL",
    "PUSH_TOL",
    "Monitors",
    "Verdict",
    "executed_twists",
    "first_failure",
    "hands_report",
    "initial_checks",
    "limit_report",
    "run_metrics",
    "twist_errors",
]
