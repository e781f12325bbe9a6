"""The closed loop's re-planning (engineering, not the thesis): an arm whose hand the law drives
into a joint limit retreats in joint space to the scenario's start posture, then the law resumes;
when the hands stall (no progress toward their goals), both arms retreat.

The retreat itself runs inside the controller's tick (its ``retreat`` input); this module decides
when an arm starts and stops retreating (:class:`Retreats`) and when the hands have stalled
(:class:`StallWatch`). Used by :func:`dualarm.robot.physics_loop.run_loop` during the approach.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

RETREAT_AFTER = 0.5  # s a joint must press on its limit (hand not arrived) before a retreat
RETREAT_DONE = 0.05  # rad: the retreat ends within this of the start posture (every joint)
RETREAT_MAX = 3.0  # s: or after this long (the links' repulsion may hold it off the posture)


@dataclass
class StallWatch:
    """Whether the hands' progress toward their goals (the tick's ``progress``, a distance)
    shrinks by 1 % per ``window`` seconds."""

    window: float
    mark: float = 0.0  # when the current window began
    best: float = np.inf  # the progress at its start; inf: no window open

    def restart(self) -> None:
        self.best = np.inf

    def stalled(self, t: float, progress: float) -> bool:
        """True at the end of a window without progress; every window's end opens the next."""
        if self.best == np.inf:
            self.mark, self.best = t, progress
            return False
        if t - self.mark < self.window:
            return False
        stalled = progress > 0.99 * self.best
        self.mark, self.best = t, progress
        return stalled


@dataclass
class Retreats:
    """Which arms retreat to ``posture`` (A, n), since when, and how many retreats each arm has
    made (at most ``allowed``); ``active`` is the tick's ``retreat`` input, changed in place."""

    allowed: int
    posture: np.ndarray
    sides: tuple[str, ...]
    stall: StallWatch
    active: np.ndarray = field(init=False)  # (A,) 1.0 while that arm retreats
    blocked: np.ndarray = field(init=False)  # (A,) s each arm has pressed on a limit
    count: np.ndarray = field(init=False)  # (A,) retreats so far
    since: np.ndarray = field(init=False)  # (A,) when each arm's retreat began
    log: list[tuple[float, str]] = field(default_factory=list)  # (t, which arms and why)

    def __post_init__(self) -> None:
        A = len(self.sides)
        self.active, self.blocked = np.zeros(A), np.zeros(A)
        self.count, self.since = np.zeros(A, int), np.zeros(A)

    def watch_limits(
        self, out: Mapping[str, Any], q: np.ndarray, lo: np.ndarray, hi: np.ndarray,
        t: float, dt: float,
    ) -> None:  # fmt: skip
        """One approach tick: an arm the law presses on a joint limit (``lo``, ``hi``: the soft
        limits), away from its goal, for RETREAT_AFTER retreats in joint space (inside the tick)
        to its posture; a retreat ends there or after RETREAT_MAX."""
        for a in range(len(self.sides)):
            if self.active[a]:
                err = self.posture[a] - q[a]
                if np.abs(err).max() < RETREAT_DONE or t - self.since[a] > RETREAT_MAX:
                    self.active[a] = False
                    self.stall.restart()  # the stall watch restarts from here
                continue
            pressing = out["pressing"][a] and out["away"][a]
            self.blocked[a] = self.blocked[a] + dt if pressing else 0.0
            if self.blocked[a] >= RETREAT_AFTER and self.count[a] < self.allowed:
                self.active[a], self.blocked[a], self.since[a] = True, 0.0, t
                self.count[a] += 1
                j = int(np.argmin(np.minimum(q[a] - lo[a], hi[a] - q[a])))
                self.log.append((t, f"{self.sides[a]} arm, joint {j + 1}"))

    def stuck(self, t: float, progress: float) -> bool:
        """One approach tick of the stall watch: True when the hands stalled and not every arm
        has a retreat left (the run fails). Re-planning from a stall (a deadlock of the arms, a
        local minimum the law holds): with retreats left, both arms back to the start posture."""
        if self.active.any():
            self.stall.restart()  # a retreat moves away from the goal on purpose
            return False
        if not self.stall.stalled(t, progress):
            return False
        if not (self.allowed and (self.count < self.allowed).all()):
            return True
        self.active[:], self.blocked[:], self.since[:] = 1.0, 0.0, t
        self.count += 1
        self.log.append((t, "both arms, stalled"))
        return False


__all__ = ["RETREAT_AFTER", "RETREAT_DONE", "RETREAT_MAX", "Retreats", "StallWatch"]
