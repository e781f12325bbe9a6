"""The closed-loop grasp from random arm starts: the rows of ``dualarm sweep grasp --robot
mujoco|mujoco-panda --random-starts N`` and of ``studies/closed_loop_grasp.py``, and their table.

:func:`run_starts` runs them one at a time in this process (a run's tick is one C call of
10–30 µs and MuJoCo's step is single-threaded); :mod:`dualarm.robot.start_processes` runs the
same rows on one process per core.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from dualarm.robot.loop_settings import LoopSettings
from dualarm.robot.physics_loop import CHECKS, LoopProblem
from dualarm.robot.random_starts import iter_starts


def sensing_label(s: LoopSettings) -> str:
    """``ideal``, or the noise and delay a run senses with (``1 mm / 0.01 rad / 2 ticks``)."""
    if not (s.noise_position or s.noise_heading or s.delay_ticks):
        return "ideal"
    return f"{s.noise_position * 1e3:g} mm / {s.noise_heading:g} rad / {s.delay_ticks} ticks"


@dataclass
class StartDraws:
    """Random feasible starts of one arm pair, drawn when first asked for and kept: the k-th
    start depends only on ``seed``, so every law and sensing setting meets the same starts."""

    prob: LoopProblem
    seed: int = 1
    starts: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    draws: int = 0  # pairs of arms drawn so far (accepted or not)
    # a pool's map that draws the arms of many candidates at once (None: here, one by one);
    # the starts are the same either way (random_starts.iter_starts)
    pool_map: Callable | None = None

    def __post_init__(self) -> None:
        self._stream = iter_starts(self.prob, seed=self.seed, evaluator=lambda: self.pool_map)

    def __getitem__(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Start ``i``: joint angles (A, n) and the hands' planar poses (A, 3)."""
        while len(self.starts) <= i:
            q, pose, self.draws = next(self._stream)
            self.starts.append((q, pose))
        return self.starts[i]


@dataclass
class StartSweep:
    """The rows so far; ``interrupted``: Ctrl-C stopped it (the row it stopped is not kept)."""

    rows: list[dict[str, Any]]
    interrupted: bool = False


def run_starts(
    prob: LoopProblem,
    draws: StartDraws,
    count: int,
    *,
    settings: LoopSettings | None = None,
    sensing: str | None = None,
    budget_s: float | None = None,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> StartSweep:
    """``count`` grasps from ``draws``'s starts 0 … count − 1 (run ``i`` draws its sensing noise
    with seed ``settings.seed + i``), stopping early when ``budget_s`` wall seconds have passed;
    ``on_row`` sees each row as it is made (a study writes its file, a progress bar advances).
    ``sensing`` labels the rows (default :func:`sensing_label`)."""
    s = settings or prob.settings
    sensing = sensing or sensing_label(s)
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    for i in range(count):
        if budget_s and time.perf_counter() - t0 > budget_s:
            break
        try:  # Ctrl-C anywhere in a run (drawing its start, its ticks, its report) ends here
            q0, pose0 = draws[i]
            res = prob.run(q0, settings=replace(s, seed=s.seed + i))
            if res.interrupted:
                return StartSweep(rows, interrupted=True)
            row = res.summary()
            row.pop("settings")
            row.update(sensing=sensing, start=i, q0=q0.tolist(), pose0=pose0.tolist())
            rows.append(row)
            if on_row is not None:
                on_row(row)
        except KeyboardInterrupt:
            return StartSweep(rows, interrupted=True)
    return StartSweep(rows)


def table(rows: list[dict]) -> list[dict]:
    """One line per (robot, law, sensing): success, first failures, collisions, joint limits,
    time to grasp, tracking error, real-time factor, retreats."""
    out = []
    keys = sorted({(r["robot"], driver(r), r["sensing"]) for r in rows}, key=str)
    for robot, law, sensing in keys:
        rs = [r for r in rows if (r["robot"], driver(r), r["sensing"]) == (robot, law, sensing)]
        ok = [r for r in rs if r["success"]]
        fails = {c: sum(r["failed"] == c for r in rs) for c in CHECKS}
        grasp = [r["metrics"]["time_to_grasp"] for r in ok]
        # (None where a run reports none: a baseline controller's, whose twist is not the law's)
        lin = [v for r in ok if (v := r["metrics"]["twist_error_linear_rms"]) is not None]
        lin_all = [
            r["metrics"]["twist_error_linear_rms"]
            for r in rs
            if r["metrics"]["twist_error_linear_rms"] is not None
        ]
        ang = [v for r in ok if (v := r["metrics"]["twist_error_angular_rms"]) is not None]
        out.append({
            "robot": robot, "law": law, "sensing": sensing, "runs": len(rs),
            "success": len(ok), "success_rate": len(ok) / len(rs) if rs else None,
            "failed_first": {k: v for k, v in fails.items() if v},
            "collisions": sum(r["checks"]["no_collision"] is False for r in rs),
            "joint_limit_violations": sum(r["checks"]["joint_limits"] is False for r in rs),
            "time_to_grasp_median_s": float(np.median(grasp)) if grasp else None,
            "time_to_grasp_max_s": float(np.max(grasp)) if grasp else None,
            # over the successful runs: a stalled arm cannot execute what the law commands
            "twist_error_linear_rms_mean": float(np.mean(lin)) if lin else None,
            "twist_error_angular_rms_mean": float(np.mean(ang)) if ang else None,
            "twist_error_linear_rms_all_median": float(np.median(lin_all)) if lin_all else None,
            "real_time_factor": sum(r["sim_s"] for r in rs) / sum(r["wall_s"] for r in rs),
            "runs_with_retreat": sum(bool(r["metrics"].get("retreats")) for r in rs),
            "successes_with_retreat": sum(bool(r["metrics"].get("retreats")) for r in ok),
            # the links' least clearance in the approach (the same capsules for every driver)
            "link_clearance_min": min(clear) if (clear := link_clearances(rs)) else None,
            "link_clearance_median": float(np.median(clear)) if clear else None,
            "approach_command_us_median": float(np.median(cost)) if (cost := [
                r["metrics"]["approach_command_us"] for r in rs
                if r["metrics"].get("approach_command_us") is not None]) else None,
        })  # fmt: skip
    return out


def driver(row: dict) -> str:
    """What drove the arms in a row's approach: its law, or the baseline controller."""
    controller = row.get("controller", "agents")
    return row["law"] if controller == "agents" else f"{controller} (baseline)"


def link_clearances(rows: list[dict]) -> list[float]:
    return [
        float(c)
        for r in rows
        if (c := r["metrics"].get("link_clearance_min_approach")) is not None and np.isfinite(c)
    ]


__all__ = ["StartDraws", "StartSweep", "run_starts", "sensing_label", "table"]
