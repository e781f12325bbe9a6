"""Unicycle fingertips (issue 27, item 5): each fingertip a planar unicycle whose speed is (5.3)'s
velocity projected on its heading, so φ_i never rises and the constraints are never left; the
holonomic default is untouched; bad input is refused naming the field."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dualarm.errors import ScenarioError
from dualarm.fields.holonomic import finger_navigation_function
from dualarm.fingers.run import (
    constraint_factor_table,
    finger_system,
    initial_state,
    run_finger_rows,
    unicycle_gains,
)
from dualarm.fingers.starts import random_finger_starts
from dualarm.laws.unicycle_fingers import unicycle_inputs, unicycle_rates
from dualarm.scenario_files import apply_overrides, load_raw, scenario_to_toml
from dualarm.scenario_kind import load_scenario

SCENARIO = "fingers_unicycle"


@functools.cache
def _system():
    sc = load_scenario(SCENARIO)
    return sc, finger_system(sc), unicycle_gains(sc)


_rates = jax.jit(unicycle_rates)


def _inputs(fs, gains, y) -> tuple[np.ndarray, np.ndarray]:
    v, omega = _jit_inputs(fs, gains, y)
    return np.asarray(v), np.asarray(omega)


_jit_inputs = jax.jit(unicycle_inputs)


@functools.cache
def _phi_along_motion():
    """jit: (φ_i at y ± h·ẏ for every finger, −K (∇φ_i·h)²) at states (F, 3)."""
    _, fs, gains = _system()
    eye = jnp.eye(2)

    def phis(r):
        return jax.vmap(lambda i, ri: finger_navigation_function(fs, ri, eye, i))(
            jnp.arange(r.shape[0]), r
        )

    def evaluate(y, h):
        rate = unicycle_rates(fs, gains, y)
        grad = jax.vmap(jax.grad(lambda i, ri: finger_navigation_function(fs, ri, eye, i), 1))(
            jnp.arange(y.shape[0]), y[:, :2]
        )
        heading = jnp.stack([jnp.cos(y[:, 2]), jnp.sin(y[:, 2])], axis=1)
        exact = -fs.K * jnp.sum(grad * heading, axis=1) ** 2
        return phis(y[:, :2] + h * rate[:, :2]), phis(y[:, :2] - h * rate[:, :2]), exact

    return jax.jit(evaluate)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_phi_never_rises_and_its_rate_is_the_projection_squared(seed):
    """Along the unicycle's motion ``φ̇_i = −K (∇φ_i·h)² ≤ 0``, against central differences."""
    sc, _, _ = _system()
    row = random_finger_starts(sc, 1, seed)[0]
    y = jnp.asarray(initial_state(load_scenario(apply_overrides(load_raw(SCENARIO), row))))
    h = 1e-6  # seconds: the step along ẏ
    up, down, exact = (np.asarray(a) for a in _phi_along_motion()(y, h))
    fd = (up - down) / (2 * h)
    assert np.all(np.asarray(exact) <= 0)
    np.testing.assert_allclose(fd, exact, rtol=1e-6, atol=1e-9)


def test_the_inputs_are_finite_and_still_at_the_goal():
    """At the goal ∇φ_i = 0: no speed, no turning, no NaN; just off it the turning fades."""
    sc, fs, gains = _system()
    goal = np.array([f.goal for f in sc.fingers])
    for offset in (0.0, 1e-13):
        y = jnp.asarray(np.column_stack([goal + offset, [0.3, -2.0]]))
        v, omega = _inputs(fs, gains, y)
        assert np.all(np.isfinite(v)) and np.all(np.isfinite(omega))
        assert np.all(np.abs(v) < 1e-9) and np.all(np.abs(omega) < 1e-6)


def test_turning_steers_to_the_line_of_the_descent():
    """Facing nearly up φ_i, the tip backs down and turns the short way to the line of
    −∇φ_i (reverse); with ``reverse = false`` it turns round to face −∇φ_i itself. Either way
    it moves only along its heading."""
    sc, fs, gains = _system()
    r0 = initial_state(sc)[:, :2]
    # v = −K ∇φ·h(θ): facing x, then y, the speeds are (5.3)'s velocity's components
    along_x, _ = _inputs(fs, gains, jnp.asarray(np.column_stack([r0, [0.0, 0.0]])))
    along_y, _ = _inputs(fs, gains, jnp.asarray(np.column_stack([r0, [np.pi / 2] * 2])))
    down = np.arctan2(along_y[0], along_x[0])  # the direction of −∇φ_0
    y = jnp.asarray(np.column_stack([r0, [down + np.pi - 0.2, 0.0]]))
    v, omega = _inputs(fs, gains, y)
    assert v[0] < 0 and omega[0] == pytest.approx(3.0 * 0.2, rel=1e-6)
    forward = gains._replace(reverse=jnp.zeros(2, bool))
    _, omega = _inputs(fs, forward, y)
    assert omega[0] == pytest.approx(-3.0 * (np.pi - 0.2), rel=1e-6)
    rate = np.asarray(_rates(fs, gains, y))
    h = np.column_stack([np.cos(y[:, 2]), np.sin(y[:, 2])])
    np.testing.assert_allclose(rate[:, 0] * h[:, 1] - rate[:, 1] * h[:, 0], 0.0, atol=1e-15)


@functools.cache
def _plain_rk4(steps: int, dt: float):
    """jit: states (runs, F, 3) → (φ_i, every factor) after each of ``steps`` plain RK4 steps
    (no step refused: the integrator's safeguard is not what keeps these inside)."""
    _, fs, gains = _system()
    eye = jnp.eye(2)

    into, weight = jnp.array([0.0, 0.5, 0.5, 1.0]) * dt, jnp.array([1.0, 2.0, 2.0, 1.0]) * dt / 6

    def stage(j, carry):  # the four stages as a loop: the rates compile once
        y, k, total = carry
        k = unicycle_rates(fs, gains, y + into[j] * k)
        return y, k, total + weight[j] * k

    def step(y, _):
        zero = jnp.zeros_like(y)
        y = y + jax.lax.fori_loop(0, 4, stage, (y, zero, zero))[2]
        phi = jax.vmap(lambda i, r: finger_navigation_function(fs, r, eye, i))(
            jnp.arange(y.shape[0]), y[:, :2]
        )
        return y, (phi, constraint_factor_table(fs, y[:, :2]))

    return jax.jit(jax.vmap(lambda y: jax.lax.scan(step, y, None, length=steps)))


def test_random_starts_stay_inside_and_descend_under_plain_rk4():
    """8 random starts, 600 plain RK4 steps of the scenario's dt (6 s): every factor stays
    positive and φ_i never rises (beyond rounding), the fingertips end near their goals."""
    sc, fs, _ = _system()
    rows = random_finger_starts(sc, 8, seed=21)
    y0 = np.stack([initial_state(load_scenario(apply_overrides(load_raw(SCENARIO), r)))
                   for r in rows])  # fmt: skip
    final, (phi, factors) = _plain_rk4(600, sc.solver.dt)(jnp.asarray(y0))
    phi, factors = np.asarray(phi), np.asarray(factors)
    assert np.all(factors > 0)
    assert np.all(np.diff(phi, axis=1) <= 1e-12)
    error = np.linalg.norm(np.asarray(final)[..., :2] - np.asarray(fs.goal), axis=-1)
    assert np.median(error) < 1e-3


def test_random_starts_are_feasible_seeded_and_have_headings():
    sc, _, _ = _system()
    rows = random_finger_starts(sc, 40, seed=3)
    assert rows == random_finger_starts(sc, 40, seed=3) and rows != random_finger_starts(sc, 40, 4)
    for row in rows:
        s = load_scenario(apply_overrides(load_raw(SCENARIO), row))  # validation: inside
        assert all(-np.pi <= f.heading < np.pi for f in s.fingers)
    fig11 = load_scenario("fig11")  # 3D cones: no heading, inside by volume
    for row in random_finger_starts(fig11, 20, seed=1):
        assert not any(k.endswith("heading") for k in row)
        load_scenario(apply_overrides(load_raw("fig11"), row))


@pytest.mark.parametrize(
    ("change", "field", "message"),
    [
        ({"hand": {"position": [0.0, 0.0, 0.0]}}, "agent", "hand is 3D"),
        (
            {"agent": "holonomic", "unicycle": None},
            "fingers.thumb.heading",
            "holonomic fingertip has no heading",
        ),
        ({"agent": "legged"}, "agent", "'holonomic' or 'unicycle'"),
        ({"unicycle": {"K_omega": 0.0}}, "unicycle.K_omega", "greater than 0"),
        ({"unicycle": {"Kw": 1.0}}, "unicycle.Kw", "unknown field"),
        ({"unicycle": {"reverse": 1}}, "unicycle.reverse", "boolean"),
    ],
)
def test_bad_unicycle_input_is_refused_naming_the_field(change, field, message):
    raw = {**load_raw(SCENARIO), **change}
    with pytest.raises(ScenarioError) as err:
        load_scenario(raw)
    shown = f"{err.value.field}: {err.value.message}"  # as the command line prints it
    assert field in shown and message in shown, shown


def test_a_unicycle_table_needs_unicycles():
    raw = load_raw("fig8")
    with pytest.raises(ScenarioError, match='unicycle: applies only with agent = "unicycle"'):
        load_scenario({**raw, "unicycle": {"K_omega": 2.0}})


def test_the_holonomic_default_is_unchanged():
    """fig8 is holonomic and its saved scenario text carries no new key (files as before);
    a unicycle scenario's text loads back to the same scenario."""
    sc = load_scenario("fig8")
    assert sc.agent == "holonomic" and sc.unicycle is None
    text = scenario_to_toml(sc)
    assert "agent" not in text and "heading = " not in text.split("[[fingers]]", 1)[1]
    assert initial_state(sc).shape == (2, 2)
    uni = load_scenario(SCENARIO)
    import tomllib

    assert load_scenario(tomllib.loads(scenario_to_toml(uni))) == uni


@pytest.mark.slow  # a batch kernel of its own (≈ 5 s cold); the 1000-start study is committed
def test_unicycles_stay_inside_and_arrive_from_random_starts():
    """64 random starts (studies/fingers_unicycle.py runs 1000): every run converges and no
    margin ever reaches 0."""
    raw = load_raw(SCENARIO)
    base = load_scenario(raw)
    rows = random_finger_starts(base, 64, seed=11)
    out = run_finger_rows([load_scenario(apply_overrides(raw, r)) for r in rows], 64)
    assert np.all(out["position_error"] <= base.stop.position_tol)
    assert np.all(out["min_margin"] > 0)
    assert out["final_heading"].shape == (64, 2) and np.all(np.abs(out["final_heading"]) <= np.pi)


@pytest.mark.slow  # a run and its figure (≈ 6 s cold)
def test_a_unicycle_run_records_headings_and_draws(tmp_path):
    from dualarm.simulation import simulate

    traj = simulate(load_scenario(SCENARIO))
    s = traj.summary()
    assert traj.converged and all(a["position_error"] <= 1e-5 for a in s["agents"])
    assert all(m > 0 for m in s["min_margin"].values())
    assert "heading" in traj.data and "final_heading" in s["agents"][0]
    assert traj.data.heading.isel(time=0).values.tolist() == [0.0, 0.0]
    with pytest.raises(ScenarioError, match="sets no heading"):
        traj.heading_error()
    from dualarm.kinds import kind_of

    kind_of(load_scenario(SCENARIO)).plot(traj, tmp_path / "run.png")
    assert (tmp_path / "run.png").stat().st_size > 10_000
