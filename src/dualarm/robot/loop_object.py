"""The object in the closed loop: sensed every tick, and the grasp moved with it.

Engineering beyond the thesis, whose goals and formation are constants of the scenario. Each tick
the object's position is sensed with the hands' position noise and smoothed
(:class:`ObjectWatch`: an exponential average over ``SMOOTHING`` s, so that 1 mm of noise moves
the estimate by ≈ 0.1 mm); when the estimate has left the position the grasp was planned for
by more than ``FOLLOW_TOL`` before the fingers close, and settled for ``SETTLE``, the grasp is
planned again where the object is (:func:`moved_scenario`: the object's obstacle, the leaders'
goals and the formation's absolute references translated) and the hands approach it again, up
to ``REGRASPS`` times.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dualarm.fields.obstacles import translated

FOLLOW_TOL = 0.005  # m the object may move before the grasp is planned again where it is
SMOOTHING = 0.1  # s: the sensed position's averaging time
SETTLE = 5 * SMOOTHING  # s an estimate that moved is given to settle (within 1 % of a step)
REGRASPS = 3  # re-approaches per run; a fourth move fails object_undisturbed


def moved_scenario(sc, object_name: str, delta: np.ndarray):
    """The arms' scenario ``sc`` with the object ``object_name`` moved by ``delta`` (x, y) and
    the grasp with it: the object's obstacle, every goal (positions; headings kept), a mirror
    edge's axis and a rotation or reflection edge's centre; offsets are relative and stay."""
    dx, dy = float(delta[0]), float(delta[1])
    obstacles = [translated(o, (dx, dy)) if o.name == object_name else o for o in sc.obstacles]
    agents = [
        a
        if a.goal is None
        else a.model_copy(update={"goal": (a.goal[0] + dx, a.goal[1] + dy, a.goal[2])})
        for a in sc.agents
    ]
    formation = []
    for e in sc.formation:
        if e.kind == "mirror":
            e = e.model_copy(update={"axis_x": e.axis_x + dx})
        elif e.kind in ("rotation", "reflection"):
            e = e.model_copy(update={"center": (e.center[0] + dx, e.center[1] + dy)})
        formation.append(e)
    return sc.model_copy(update={"obstacles": obstacles, "agents": agents, "formation": formation})


@dataclass
class ObjectWatch:
    """The object's sensed position, smoothed, against the one the grasp is planned for
    (``planned``); ``moves`` counts the re-plans."""

    planned: np.ndarray  # (2,) where the current plan puts the object
    noise: float  # m: the position noise's standard deviation
    dt: float  # s: the control period
    seed: int
    estimate: np.ndarray = field(init=False)
    moves: int = 0
    since: float | None = None  # when the estimate left the plan (it settles before a re-plan)
    rng: np.random.Generator = field(init=False)

    def __post_init__(self) -> None:
        self.planned = np.asarray(self.planned, float).copy()
        self.estimate = self.planned.copy()
        # its own stream: the hands' noise draws stay those of a run without the watch
        self.rng = np.random.default_rng([self.seed, 0x0B1EC7])
        self.alpha = min(1.0, self.dt / SMOOTHING)

    def sense(self, true_xy: np.ndarray, t: float) -> np.ndarray | None:
        """One tick at ``t``: the smoothed estimate moves toward this tick's sensed position.
        Once it has left the planned position by more than FOLLOW_TOL, it is given SETTLE to
        come to rest; then, still that far, it becomes the new plan (returned)."""
        seen = np.asarray(true_xy, float)
        if self.noise:
            seen = seen + self.rng.standard_normal(2) * self.noise
        self.estimate += self.alpha * (seen - self.estimate)
        far = np.hypot(*(self.estimate - self.planned)) > FOLLOW_TOL
        if self.since is None:
            if far:
                self.since = t
            return None
        if t - self.since < SETTLE:
            return None
        self.since = None
        if not far:  # it came back
            return None
        self.planned = self.estimate.copy()
        self.moves += 1
        return self.planned


@dataclass
class ObjectPush:
    """A side force on the held object during the hold (``--loop push_object_…``): on from
    ``at`` s into the hold for ``duration`` s; ``moved`` is the farthest (m, horizontal) the
    object has been from where it was when the push began, until the run ends."""

    force: tuple[float, float]  # N (x, y)
    at: float
    duration: float
    on: bool = False
    origin: np.ndarray | None = None
    moved: float = 0.0

    def apply(self, plant, hold_t: float | None) -> None:
        """Before a tick's physics steps; ``hold_t``: the time into the hold (None: not
        holding)."""
        active = hold_t is not None and self.at <= hold_t < self.at + self.duration
        if active != self.on:
            plant.push_object(*(self.force if active else (0.0, 0.0)))
            self.on = active
            if active and self.origin is None:
                self.origin = plant.object_pos[:2].copy()
        if self.origin is not None:
            gap = float(np.hypot(*(plant.object_pos[:2] - self.origin)))
            self.moved = max(self.moved, gap)


__all__ = [
    "FOLLOW_TOL",
    "REGRASPS",
    "SETTLE",
    "SMOOTHING",
    "ObjectPush",
    "ObjectWatch",
    "moved_scenario",
]
