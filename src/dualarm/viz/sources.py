"""The runs the picture commands draw: a saved ``trajectory.nc`` read back, or a scenario
simulated with the progress bar of ``dualarm run`` (``dualarm animate``, ``field``, ``view``)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from dualarm.config import enable_compilation_cache
from dualarm.console import plain, progress_bar
from dualarm.end_effectors.trajectory import Trajectory
from dualarm.errors import ScenarioError
from dualarm.scenario_kind import kind_of, load_scenario
from dualarm.simulation import simulate
from dualarm.viz.common import (
    check_drawable,
    check_output,
    is_trajectory_file,
    scenario_drawing,
    scenario_of,
)
from dualarm.viz.field import SUFFIXES, FieldSlice, check_agent, plot_field, slice_at, time_index
from dualarm.work import check_size


def simulate_with_progress(sc: Any, quiet: bool = False, yes: bool = False) -> Trajectory:
    """``simulate(sc)`` with the rich progress bar of ``dualarm run`` (on stderr); refused past
    the work limits unless ``yes`` (docs/sweeps.md)."""

    try:
        enable_compilation_cache()
    except OSError as exc:
        raise ScenarioError("DUALARM_CACHE_DIR", f"cannot use it as a directory: {exc}") from exc
    kind = kind_of(sc)
    check_size(kind.work(sc), yes)
    evaluation = kind.evaluation(sc, "auto")  # large systems: the array code
    if quiet:
        return simulate(sc, evaluation=evaluation)
    t_max = kind.t_max(sc)
    with progress_bar("t = {task.completed:.3g} / {task.total:.3g} s") as bar:
        task = bar.add_task(f"simulate {plain(sc.name)}", total=t_max)
        return simulate(
            sc, evaluation=evaluation, progress=lambda t, _tmax: bar.update(task, completed=t)
        )


def obtain(
    source: str | Path,
    overrides: list[str] | None = None,
    quiet: bool = False,
    check: Callable[[Any], None] | None = None,
    yes: bool = False,
    trust_unchecked: bool = False,
):
    """A trajectory from ``trajectory.nc`` (read; one without a checksum only when
    ``trust_unchecked``) or from a scenario name/file (simulated). ``check(scenario)`` runs
    before any simulation time is spent."""
    if is_trajectory_file(source):
        if overrides:
            raise ScenarioError("--set", "applies to scenarios, not to a saved trajectory")
        traj = Trajectory.load(source, trust_unchecked)
        if check is not None:
            check(scenario_of(traj))
        return traj
    sc = load_scenario(source, overrides or [])
    if check is not None:
        check(sc)
    return simulate_with_progress(sc, quiet=quiet, yes=yes)


def field_picture(
    source: str,
    agent: str,
    t: float,
    out: Path,
    overrides: list[str] | None = None,
    resolution: int = 160,
    quiet: bool = False,
    yes: bool = False,
    trust_unchecked: bool = False,
) -> FieldSlice:
    """What ``dualarm field`` does: check, simulate up to ``t`` if needed, draw."""
    check_output(out, SUFFIXES)
    if not 16 <= resolution <= 600:
        raise ScenarioError("--resolution", "must be between 16 and 600")
    if not np.isfinite(t) or t < 0:
        raise ScenarioError("--time", f"{t:g} s is outside the run; use a time ≥ 0")
    traj: Trajectory | None  # None: the field at the scenario's start, no run
    if is_trajectory_file(source):
        if overrides:
            raise ScenarioError("--set", "applies to scenarios, not to a saved trajectory")
        traj = Trajectory.load(source, trust_unchecked)
        sc = scenario_of(traj)
        check_drawable(sc)
        check_agent(sc, agent)
        time_index(traj, t)
    else:
        sc = load_scenario(source, overrides or [])
        check_agent(sc, agent)
        check_drawable(sc)
        t_max = kind_of(sc).t_max(sc)
        if t_max is not None and t > t_max:
            raise ScenarioError("--time", f"{t:g} s is after the run's t_max = {t_max:g} s")
        needs_run = t > 0 or scenario_drawing(sc).field_needs_run(agent)
        traj = simulate_with_progress(sc, quiet=quiet, yes=yes) if needs_run else None
    fsl = slice_at(sc, traj, agent, t, n=resolution)
    plot_field(fsl, out)
    return fsl
