"""Simulating the fingers of a still hand under the law (5.3), and their trajectory."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from dualarm import executables
from dualarm.angles import wrap_angle_np
from dualarm.arrays import Array
from dualarm.driver import drive, padded_rows, record_rows, segment_plan
from dualarm.errors import ScenarioError
from dualarm.fields.holonomic import (
    FingerSystem,
    constraint_factors,
    elbow_angle,
    finger_navigation_function,
    object_factor,
)
from dualarm.fields.obstacles import ShapeSet, shape_clearances, shape_factors
from dualarm.fingers.model import FingerScenario
from dualarm.laws.gradient import finger_velocities
from dualarm.laws.unicycle_fingers import UnicycleGains, unicycle_rates
from dualarm.rows import pad_rows, stack_trees
from dualarm.scenario_files import scenario_to_toml
from dualarm.solvers import REASONS, StepControl, integrate
from dualarm.trajectory import RunRecord, finite_or_none

CONSTRAINTS = ("max_distance", "min_distance", "angle")
OBJECT = "object"  # the margin to the grasped object's surface, where there is one


def finger_system(sc: FingerScenario) -> FingerSystem:
    fs = sc.fingers
    axes = np.array([np.asarray(f.axis) / np.linalg.norm(f.axis) for f in fs])
    return jax.tree.map(
        jnp.asarray,
        FingerSystem(
            goal=np.array([f.goal for f in fs], dtype=float),
            d_min=np.array([f.d_min for f in fs]),
            d_max=np.array([f.d_max for f in fs]),
            span=np.array([f.span for f in fs]),
            center=np.array([f.center for f in fs]),
            axis=axes,
            one_sided=np.array([f.one_sided for f in fs]),
            k=np.full(len(fs), sc.field.k),
            K=np.full(len(fs), sc.field.K),
            object_center=None if sc.object is None else np.asarray(sc.object.center, float),
            object_radius=None if sc.object is None else np.array(sc.object.radius),
            shapes=ShapeSet.of(sc.obstacles, circles=True),
            links=finger_links(fs),
        ),
    )


def unicycle_gains(sc: FingerScenario) -> UnicycleGains:
    """The unicycle fingertips' turning gains as per-finger arrays."""
    g, n = sc.unicycle_gains, len(sc.fingers)
    return jax.tree.map(
        jnp.asarray,
        UnicycleGains(
            K_omega=np.full(n, g.K_omega),
            still_speed=np.full(n, g.still_speed),
            reverse=np.full(n, g.reverse),
        ),
    )


def initial_state(sc: FingerScenario) -> np.ndarray:
    """(F, d) start offsets or, for unicycles, (F, 3) rows (x, y, θ)."""
    r0 = np.array([f.start for f in sc.fingers], dtype=float)
    if sc.agent == "holonomic":
        return r0
    theta = np.array([f.heading or 0.0 for f in sc.fingers], dtype=float)
    return np.column_stack([r0, theta])


def finger_links(fingers) -> np.ndarray | None:
    """(F, 3) rows (l1, l2, elbow sign) of the two-link fingers, zeros for the others; None
    when no finger has ``kinematics``."""
    if all(f.kinematics is None for f in fingers):
        return None
    rows = [(0.0, 0.0, 0.0) if f.kinematics is None else f.kinematics.links_row() for f in fingers]
    return np.array(rows, dtype=float)


def constraint_factor_table(fs: FingerSystem, r_h: jax.Array) -> jax.Array:
    """(F, 4): β_1, β_2, β_3 of (5.1) and the object factor (1 without an object)."""
    eye = jnp.eye(r_h.shape[-1])

    def one(i, r):
        beta = jnp.append(constraint_factors(fs, r, eye, i), object_factor(fs, r))
        if fs.shapes is not None:  # and one per obstacle shape, in field_order
            beta = jnp.concatenate([beta, shape_factors(fs.shapes, r, jnp.zeros(()))])
        return beta

    return jax.vmap(one)(jnp.arange(r_h.shape[0]), r_h)


def margins(fs: FingerSystem, r_h: jax.Array) -> jax.Array:
    """Margins in natural units, (F, 3) or, with an object, (F, 4): d_max − ρ, ρ − d_min (m),
    the angle margin (rad) and the gap to the object's surface (m).

    Each is positive exactly when its factor is; the angle margin is
    dθ − |ψ| (two-sided) or min(ψ, dθ − ψ) (one-sided).
    """
    rho = jnp.linalg.norm(r_h, axis=-1)
    beta3 = constraint_factor_table(fs, r_h)[:, 2]
    if r_h.shape[-1] == 2:
        psi = jnp.arctan2(r_h[:, 1], r_h[:, 0]) - fs.center
        if fs.links is not None:  # a two-link finger's angle is measured from its elbow's lead
            psi = psi - jax.vmap(elbow_angle)(jnp.asarray(fs.links), rho)
        psi = jnp.pi - jnp.mod(jnp.pi - psi, 2 * jnp.pi)
        angle: Array = jnp.where(
            fs.one_sided, jnp.minimum(psi, fs.span - psi), fs.span - jnp.abs(psi)
        )
    else:
        angle = fs.span - jnp.sqrt(jnp.maximum(fs.span**2 - beta3, 0.0))
    columns = [fs.d_max - rho, rho - fs.d_min, angle]
    if fs.object_center is not None:
        columns.append(jnp.linalg.norm(r_h - fs.object_center, axis=-1) - fs.object_radius)
    out = jnp.stack(columns, axis=1)
    if fs.shapes is not None:  # the clearance to each obstacle shape (m)
        out = jnp.concatenate([out, shape_clearances(fs.shapes, r_h, jnp.zeros(len(r_h)))], 1)
    return out


@functools.lru_cache(maxsize=16)
def finger_segment_runner(max_records: int):
    """One segment of the fingers' run under (5.3): ``run(fs, r0, control, t0, t_end, dt0,
    position_tol)``; ``vmap`` it for a batch (sweeps). A step that would leave the feasible set
    {every factor of (5.1) > 0} is refused and retried shorter; the monitor is the smallest
    margin of each constraint kind."""

    def run(fs, r0, control, t0, t_end, dt0, position_tol):
        eye = jnp.eye(r0.shape[-1])
        rates = lambda r: finger_velocities(fs, r, eye)  # noqa: E731
        return integrate_fingers(fs, rates, lambda r: r, r0, control, t0, t_end, dt0,
                                 position_tol, max_records)  # fmt: skip

    return jax.jit(run)


def integrate_fingers(fs, rates, positions, y0, control, t0, t_end, dt0, position_tol,
                      max_records):  # fmt: skip
    """RK4 of the fingertips' ``rates`` from states ``y0``, stopping when every fingertip's
    position (``positions`` of a state) is within ``position_tol`` of its goal; a step that
    leaves the constraint set is refused, the margins per constraint kind are monitored."""

    def stop(y):
        return jnp.all(jnp.linalg.norm(positions(y) - fs.goal, axis=1) <= position_tol)

    return integrate(
        rates,
        y0,
        control,
        t0=t0,
        t_end=t_end,
        dt0=dt0,
        method="rk4",
        max_records=max_records,
        stop=stop,
        feasible=lambda y: jnp.all(constraint_factor_table(fs, positions(y)) > 0),
        monitor=lambda y: jnp.min(margins(fs, positions(y)), axis=0),  # per constraint kind
    )


@functools.lru_cache(maxsize=16)
def unicycle_segment_runner(max_records: int):
    """:func:`finger_segment_runner` for unicycle fingertips, states (F, 3) = (x, y, θ):
    ``run(fs, gains, y0, control, t0, t_end, dt0, position_tol)``; the feasible set, the
    monitor and the stop rule read the positions alone (the heading at the goal is free)."""

    def run(fs, gains, y0, control, t0, t_end, dt0, position_tol):
        rates = lambda y: unicycle_rates(fs, gains, y)  # noqa: E731
        return integrate_fingers(fs, rates, lambda y: y[:, :2], y0, control, t0, t_end, dt0,
                                 position_tol, max_records)  # fmt: skip

    return jax.jit(run)


def segment_call(sc: FingerScenario, fs: FingerSystem, max_records: int):
    """``call(y, budget, t0, t_end, dt, context)`` of one segment of ``sc``'s fingers."""
    tol = np.array(sc.stop.position_tol)
    head: tuple[Any, ...]  # the runner's leading arguments: the system (and the gains)
    if sc.agent == "unicycle":
        runner = unicycle_segment_runner(max_records)
        name, head = "unicycle-finger-segment", (fs, unicycle_gains(sc))
    else:
        runner = finger_segment_runner(max_records)
        name, head = "finger-segment", (fs,)

    def call(y, budget, t0, t_end, dt, context):
        return executables.call(name, runner, (max_records,), *head, y, budget, t0, t_end, dt, tol)

    return call


@jax.jit
def _diagnostics(fs: FingerSystem, states: jax.Array):
    """φ_i and the margins over the whole record buffer (one shape: one compile)."""
    eye = jnp.eye(states.shape[-1])

    def one(r):
        idx = jnp.arange(r.shape[0])
        phi = jax.vmap(lambda i, ri: finger_navigation_function(fs, ri, eye, i))(idx, r)
        return phi, margins(fs, r)

    return jax.vmap(one)(states)


def margin_run_summary(traj: RunRecord, kind: str) -> dict[str, Any]:
    """The summary keys shared by every run whose constraints are margins (fingers, networks):
    the run's outcome, V at both ends, and the smallest margin of each constraint kind."""
    d = traj.data
    kinds = [str(c) for c in d.constraint.values]
    return {
        "scenario": d.attrs["scenario"],
        "kind": kind,
        "law": d.attrs["law"],
        "solver": "rk4",
        "converged": traj.converged,
        "reason": traj.reason,
        "t_final": float(d.time.values[-1]),
        "steps": int(d.attrs["steps"]),
        "rejected_steps": int(d.attrs["rejected_steps"]),
        "wall_s": float(d.attrs["wall_s"]),
        "V_initial": finite_or_none(d.V.isel(time=0)),
        "V_final": finite_or_none(d.V.isel(time=-1)),
        "min_clearance": finite_or_none(
            d.margin.sel(constraint=[c for c in kinds if c != "angle"]).min()
        ),
        "min_margin": {c: finite_or_none(d.margin.sel(constraint=c).min()) for c in kinds},
    }


def simulate_fingers(sc: FingerScenario, progress=None) -> FingerTrajectory:
    """The fingers of one hand under (5.3) — holonomic, or unicycles descending the same φ_i —
    through the driver every kind shares."""
    fs = finger_system(sc)
    s = sc.solver
    control = StepControl.from_settings(s)
    plan = segment_plan(s, progress)
    call = segment_call(sc, fs, plan.max_records)
    run = drive(call, initial_state(sc), control, s, plan, progress)
    n = len(run.times)
    dim = sc.hand.dim
    states = padded_rows(run.states[..., :dim], record_rows(s))  # one compile per shape
    phi, marg = (np.asarray(a)[:n] for a in _diagnostics(fs, jnp.asarray(states)))
    offsets = run.states[..., :dim]
    R0 = sc.hand.rotation()
    world = np.asarray(sc.hand.position) + offsets @ R0.T
    return FingerTrajectory.build(
        sc,
        run.times,
        offsets,
        world,
        phi,
        marg,
        "interrupted" if run.interrupted else REASONS[run.status],
        run.steps,
        run.wall_s,
        rejected=run.rejected,
        heading=run.states[..., dim] if sc.agent == "unicycle" else None,
    )


class FingerTrajectory(RunRecord):
    """Fingers of one hand: ``offset`` (hand frame) and ``position`` (world) over
    (time, finger, axis), ``phi`` (time, finger), ``margin`` (time, finger, constraint)."""

    def position_error(self) -> xr.DataArray:
        """(time, finger): the distance of each fingertip from its goal (hand frame)."""
        d = self.data
        return np.sqrt(((d.offset - d.goal) ** 2).sum("axis")).rename("position_error")

    def heading_error(self) -> xr.DataArray:
        if "heading" in self.data:
            raise ScenarioError("heading_error", "a unicycle fingertip's goal sets no heading")
        raise ScenarioError("heading_error", "fingertips are holonomic points: no heading")

    @classmethod
    def build(
        cls,
        sc,
        times,
        offsets,
        world,
        phi,
        marg,
        reason,
        steps,
        wall,
        rejected: int = 0,
        heading: np.ndarray | None = None,
    ) -> FingerTrajectory:
        """The run's Dataset; ``heading`` (time, finger): unicycle fingertips' θ in the hand
        frame, unwrapped (absent for holonomic ones, whose files stay as they were)."""
        dim = offsets.shape[-1]
        axes = ["x", "y", "z"][:dim]
        names = [f.name for f in sc.fingers]
        data = xr.Dataset(
            {
                "offset": (("time", "finger", "axis"), offsets),
                "position": (("time", "finger", "axis"), world),
                "goal": (("finger", "axis"), np.array([f.goal for f in sc.fingers], float)),
                "phi": (("time", "finger"), phi),
                "V": ("time", phi.sum(axis=1)),
                "margin": (("time", "finger", "constraint"), marg),
            },
            coords={
                "time": times,
                "finger": names,
                "axis": axes,
                "constraint": list(CONSTRAINTS)
                + ([OBJECT] if sc.object is not None else [])
                + [o.name for o in sorted(sc.obstacles, key=lambda o: o.kind)],
            },
            attrs={
                "scenario": sc.name,
                "description": sc.description,
                "kind": "fingers",
                "law": "gradient (5.3)",
                "solver": "rk4",
                "reason": reason,
                "steps": steps,
                "rejected_steps": rejected,
                "wall_s": wall,
                "position_tol": sc.stop.position_tol,
                "scenario_toml": scenario_to_toml(sc),
                "object_avoided": int(sc.object is not None),
            },
        )
        if heading is not None:
            data["heading"] = (("time", "finger"), heading)
            data.attrs["agent"] = "unicycle"
            data.attrs["law"] = "unicycle: (5.3) projected on the heading"
        if sc.object is not None:
            for axis, value in zip(axes, sc.object.center, strict=True):
                data.attrs[f"object_center_{axis}"] = float(value)
            data.attrs["object_radius"] = float(sc.object.radius)
        return cls(data)

    @property
    def agents(self) -> list[str]:
        return [str(f) for f in self.data["finger"].values]

    def summary(self) -> dict[str, Any]:
        d = self.data
        last = d.isel(time=-1)
        err = np.linalg.norm((last.offset - d.goal).values, axis=1)
        low = d.margin.min("time")
        sc_raw = self._finger_table()
        kinds = [str(c) for c in d.constraint.values]
        scales = np.array(  # the object's gap compares with the distance band
            [
                [f["d_max"] - f["d_min"]] * 2 + [f["span"]] + [f["d_max"] - f["d_min"]] * len(kinds)
                for f in sc_raw
            ]
        )[:, : len(kinds)]
        fingers = []
        for j, name in enumerate(self.agents):
            final_margin = last.margin.sel(finger=name).values
            fingers.append(
                {
                    "name": name,
                    "final": last.offset.sel(finger=name).values.tolist(),
                    "goal": d.goal.sel(finger=name).values.tolist(),
                    "position_error": float(err[j]),
                    "heading_error": None,
                    "min_margin": {
                        c: finite_or_none(low.sel(finger=name, constraint=c)) for c in kinds
                    },
                    # margins relative to their band / span, so metres and radians compare
                    "active_constraint": kinds[int(np.argmin(final_margin / scales[j]))],
                    "final_margin": {c: float(m) for c, m in zip(kinds, final_margin, strict=True)},
                }
            )
            if "heading" in d:  # wrapped, in the hand frame
                fingers[-1]["final_heading"] = float(wrap_angle_np(last.heading.values[j]))
        return {**margin_run_summary(self, "fingers"), "agents": fingers}

    def _finger_table(self) -> list[dict]:
        import tomllib

        from dualarm.expressions import evaluate_number

        fingers = tomllib.loads(self.data.attrs["scenario_toml"])["fingers"]
        return [
            {
                k: evaluate_number(v) if isinstance(v, str) else v
                for k, v in f.items()
                if k in ("d_min", "d_max", "span")
            }
            for f in fingers
        ]

    def write_csv(self, path: Path) -> None:
        self.data[["offset", "position"]].to_dataframe().reset_index().to_csv(path, index=False)


@functools.lru_cache(maxsize=8)
def batched_finger_runner():
    """The fingers' segment of a single run (:func:`finger_segment_runner`), ``vmap``-ped over
    runs, final state only."""
    return jax.jit(jax.vmap(finger_segment_runner(2)))


@functools.lru_cache(maxsize=8)
def batched_unicycle_runner():
    """:func:`unicycle_segment_runner` ``vmap``-ped over runs, final state only."""
    return jax.jit(jax.vmap(unicycle_segment_runner(2)))


def run_finger_rows(scenarios: list, chunk_size: int) -> dict[str, np.ndarray]:
    """A sweep chunk of finger rows (None: invalid) as one batch, padded to ``chunk_size``;
    unicycle rows add ``final_heading`` (runs, F), wrapped, in the hand frame."""

    first = next(s for s in scenarios if s is not None)
    shape = (len(first.fingers), first.hand.dim, first.agent)
    for i, s in enumerate(scenarios):
        if s is not None and (len(s.fingers), s.hand.dim, s.agent) != shape:
            raise ScenarioError(
                "--vary", f"row {i} changes the number of fingers, the dimension or the agent"
            )
    padded = pad_rows(scenarios, chunk_size)
    systems = stack_trees([jax.tree.map(np.asarray, finger_system(s)) for s in padded])
    y0 = np.stack([initial_state(s) for s in padded])
    tol = np.array([s.stop.position_tol for s in padded])
    control = StepControl.stacked([(s.solver, None) for s in padded])
    zero = np.zeros(len(padded))
    if first.agent == "unicycle":
        gains = stack_trees([jax.tree.map(np.asarray, unicycle_gains(s)) for s in padded])
        out = batched_unicycle_runner()(
            systems, gains, y0, control, zero, control.t_max, control.dt, tol
        )
    else:
        out = batched_finger_runner()(systems, y0, control, zero, control.t_max, control.dt, tol)
    dim = first.hand.dim
    final = np.asarray(out.y_final)[..., :dim]
    final_margins = np.asarray(jax.vmap(margins)(systems, jnp.asarray(final)))
    rows = {
        "status": np.asarray(out.status),
        "t_final": np.asarray(out.t_final),
        "steps": np.asarray(out.steps),
        "position_error": np.linalg.norm(final - np.asarray(systems.goal), axis=-1),
        "min_margin": np.asarray(out.monitor_min),  # (runs, 3) over the whole run
        "final_margin": final_margins.min(axis=1),  # (runs, 3) at the end
        "final": final,
    }
    if first.agent == "unicycle":
        rows["final_heading"] = wrap_angle_np(np.asarray(out.y_final)[..., dim])
    return rows
