"""Generated C (dualarm.native) against the XLA code it is generated from."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from systems import is_feasible, make_system, poses
from typer.testing import CliRunner

from dualarm import fallback
from dualarm.cli import app
from dualarm.end_effectors.run import closed_loop_rate
from dualarm.errors import ScenarioError
from dualarm.fallback import EvaluationFallbackWarning
from dualarm.fields.dipolar import split_structure, with_structure
from dualarm.native import LANES, c_kernel, native, unavailable_reason
from dualarm.native import build as native_build
from dualarm.native.elementwise import NotUnrollableError
from dualarm.simulation import simulate

pytestmark = pytest.mark.skipif(
    unavailable_reason() is not None, reason=f"native code cannot run: {unavailable_reason()}"
)
RNG = np.random.default_rng(7)


def _check(name, fn, *batched, rtol=1e-14, functions=False):
    """``fn`` compiled to C equals ``vmap(fn)`` on the batch: exactly for integers and
    booleans, to ``rtol`` for floats (libmvec's few ulp for transcendentals), and bit for bit,
    signs of zero included, with ``rtol=0``."""
    one = jax.tree.map(lambda x: np.asarray(x)[0], batched)
    got = native(name, fn, (), *one, functions=functions)(*batched)
    want = jax.vmap(fn)(*batched)
    for g, w in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
        w = np.asarray(w)
        assert g.shape == w.shape and g.dtype == w.dtype, (g.dtype, w.dtype)
        if w.dtype.kind == "f" and rtol > 0:
            scale = max(1.0, np.max(np.abs(w[np.isfinite(w)]), initial=0.0))
            np.testing.assert_allclose(g, w, rtol=rtol, atol=rtol * scale)
        else:
            np.testing.assert_array_equal(g, w)
            if w.dtype.kind == "f":
                np.testing.assert_array_equal(np.signbit(g), np.signbit(w))


def test_arithmetic_transcendentals_and_reductions():
    def f(x, y):
        return (
            x + y * 2.0 - x / (1.0 + y * y),
            jnp.exp(x) + jnp.log1p(jnp.abs(y)) + jnp.sin(x) * jnp.cos(y) + jnp.tanh(y),
            jnp.arctan2(y, x) + jnp.arctan(x) + jnp.sqrt(jnp.abs(x)) + x**3 + x**-2,
            jnp.sum(x) + jnp.prod(y) + jnp.max(x) - jnp.min(y),
            jnp.floor(3 * x) + jnp.ceil(y) + jnp.round(2.5 * x) + jnp.sign(y),
            jnp.clip(x, -0.5, 0.5) + jnp.mod(x, 0.3),
            x @ jnp.outer(y, x),
        )

    x = RNG.normal(size=(9, 3))
    _check("arith", f, x, RNG.normal(size=(9, 3)), rtol=1e-13)


def test_comparisons_booleans_integers_and_non_finite_values():
    def f(x, i, b):
        ok = jnp.isfinite(x) & (x > 0) | b
        return (
            ok,
            jnp.where(ok, x, -1.0),
            jnp.maximum(x, 0.0),  # NaN propagates, as XLA's max
            i // 3 + i % 3 + (i << 1) + (i >> 1),
            jax.lax.div(i, i - i[0]), jax.lax.rem(i, i - i[0]),
            jax.lax.shift_left(i, i), jax.lax.shift_right_arithmetic(i, i + 60),
            jax.lax.shift_right_logical(i, jnp.abs(i) * 4),
            ok.astype(jnp.int64) + b.astype(jnp.float64).astype(jnp.int64),
            jnp.argmax(x), jnp.argmin(i),
            jnp.select([x > 1, x < -1], [x, -x], 0.0),
            b < ok,  # booleans order False < True
        )  # fmt: skip

    x = RNG.normal(size=(10, 4)) * 2
    x[1, 2], x[3, 0] = np.nan, np.inf
    i = RNG.integers(-20, 20, size=(10, 4))
    i[0, :2] = 0  # integer division by zero: XLA's value, no trap
    b = RNG.random((10, 4)) < 0.5
    _check("logic", f, x, i, b)


def test_fmod_is_exact():
    """wrap_angle's remainder: the vector fast path and its fallback equal XLA's exact rem."""
    x = np.concatenate(
        [
            RNG.normal(size=4000) * 10.0 ** RNG.integers(-3, 4, size=4000),
            np.pi * np.arange(-40, 40) / 2,  # exact and near multiples of the divisor
            np.nextafter(2 * np.pi * np.arange(-8, 9), np.inf),
            [0.0, -0.0, np.inf, -np.inf, np.nan, 1e300, -1e-300, 5e-324],
        ]
    )
    y = np.full_like(x, 2 * np.pi)
    y[:50] = RNG.normal(size=50)
    y[50:54] = (0.0, np.inf, -np.inf, np.nan)
    pad = (-len(x)) % LANES
    x, y = np.concatenate([x, np.ones(pad)]), np.concatenate([y, np.ones(pad)])

    def f(a, b):
        return jax.lax.rem(a, b), jnp.mod(a, b)

    got = native("fmod", f, (), x[0], y[0])(x, y)
    want = jax.vmap(f)(x, y)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g, np.asarray(w))
        np.testing.assert_array_equal(np.signbit(g), np.signbit(np.asarray(w)))


def test_loops_branches_and_run_time_indices():
    """A while loop whose trip count differs per lane, a branch per lane, and gathers and
    scatters whose index is only known at run time (what an integration's records need)."""

    def f(x, i):
        def body(c):
            n, v = c
            return n + 1, v * 1.7 + 0.1

        n, v = jax.lax.while_loop(lambda c: c[1] < 5.0, body, (0, jnp.abs(x[0])))
        picked = x[i] + jnp.take(x, (i + 1) % 3)
        written = jnp.zeros((3, 2)).at[i].set(jnp.array([x[1], x[2]]))
        window = jax.lax.dynamic_slice(x, (i // 2,), (2,))
        updated = jax.lax.dynamic_update_slice(jnp.zeros(4), x[:2], (i,))
        branch = jax.lax.cond(x[0] > 0, lambda y: jnp.sin(y), lambda y: y * 3.0, x[1])
        return n, v, picked, written, window, updated, branch

    x = RNG.normal(size=(11, 3))
    _check("control", f, x, RNG.integers(0, 3, size=11), rtol=1e-13)


def test_a_primitive_without_a_rule_is_refused_while_tracing():
    with pytest.raises(NotUnrollableError, match="sort"):
        c_kernel(lambda x: jnp.sort(x), np.zeros(4))


_RATES = {}


def _native_rate(n_agents, law, reading):
    key = (n_agents, law, reading)
    if key not in _RATES:
        numbers, structure = split_structure(make_system(n_agents, k=6.0))

        def rate(numbers, P):
            return closed_loop_rate(with_structure(numbers, structure), P, law, reading)

        one = jax.tree.map(np.asarray, (numbers, np.zeros((n_agents, 3))))
        _RATES[key] = (numbers, structure, jax.jit(rate), native(f"rate{key}", rate, key, *one))
    return _RATES[key]


@settings(max_examples=30, deadline=None)
@given(
    data=st.data(),
    case=st.sampled_from(
        [(2, "first", "thesis"), (3, "first-z", "dipole"), (3, "second", "thesis")]
    ),
)
def test_native_closed_loop_equals_the_array_code(data, case):
    n_agents, law, reading = case
    numbers, structure, array_rate, c_rate = _native_rate(*case)
    P = data.draw(poses(n_agents))
    assume(is_feasible(with_structure(numbers, structure), P))
    want = np.asarray(array_rate(numbers, P))
    got = c_rate(*jax.tree.map(lambda x: np.asarray(x)[None], (numbers, P)))[0]
    np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-11 * np.max(np.abs(want)))


def test_a_lane_does_not_depend_on_its_block_or_batch():
    numbers, _, _, c_rate = _native_rate(3, "second", "thesis")
    P = np.array([[0.5, 0.5, 0.3], [-0.6, 0.4, 1.0], [0.1, -0.7, -2.0]])
    runs = P[None] + RNG.uniform(-0.05, 0.05, (3 * LANES + 1, 3, 3))
    stacked = jax.tree.map(lambda x: np.broadcast_to(x, (len(runs), *np.shape(x))), numbers)
    full = c_rate(stacked, runs)
    for start, size in ((0, 1), (5, 3), (2, 2 * LANES)):  # other blocks, other lanes
        part = jax.tree.map(lambda x, a=start, n=size: x[a : a + n], stacked)
        got = c_rate(part, runs[start : start + size])
        np.testing.assert_array_equal(got, full[start : start + size])


def test_fig4_native_takes_the_same_steps_as_the_array_code():
    native_run = simulate("fig4", evaluation="native").summary()
    array_run = simulate("fig4").summary()
    assert native_run["reason"] == array_run["reason"] == "converged"
    assert native_run["steps"] == array_run["steps"]
    assert native_run["t_final"] == array_run["t_final"]
    for a, b in zip(native_run["agents"], array_run["agents"], strict=True):
        np.testing.assert_allclose(a["final"], b["final"], rtol=0, atol=1e-9)


@pytest.mark.slow  # cold: 5–11 s; the default suite's 5 minutes
def test_without_a_compiler_auto_falls_back_and_native_says_why(monkeypatch):
    from dualarm.end_effectors.batch import run_batch
    from dualarm.scenario_kind import load_scenario

    monkeypatch.setenv("DUALARM_CC", "/nonexistent/cc")
    native_build._compiler_version.cache_clear()
    monkeypatch.setattr(native_build, "_memory", {})
    monkeypatch.setattr(native_build, "_failed", {})
    assert "not an executable file" in unavailable_reason()
    scs = [load_scenario("fig4_first", {"solver.dt": 1e-3, "solver.t_max": 0.05})] * 2
    fallback.reset()
    with pytest.warns(EvaluationFallbackWarning, match="generated C.*not an executable file"):
        assert {row["evaluation"] for row in run_batch(scs)} == {"elementwise"}
    with pytest.raises(ScenarioError, match="evaluation.*C compiler"):
        run_batch(scs, evaluation="native")
    res = CliRunner().invoke(
        app, ["run", "--allow-unconverged", "fig4", "--evaluation", "native", "--json"]
    )
    assert res.exit_code == 2 and "evaluation" in res.output and "Traceback" not in res.output
    native_build._compiler_version.cache_clear()


@pytest.mark.slow  # cold: 5–11 s; the default suite's 5 minutes
def test_a_scenario_without_a_c_translation_falls_back():
    from dualarm.end_effectors.batch import run_batch
    from dualarm.scenario_kind import load_scenario

    # a sensing radius builds cell lists (a sort): no C rule, so auto uses XLA
    sc = load_scenario("swarm", {"swarm.n": 8, "solver.t_max": 0.02, "solver.segments": 1})
    fallback.reset()
    with pytest.warns(EvaluationFallbackWarning, match="generated C.*sort"):
        assert {row["evaluation"] for row in run_batch([sc, sc])} == {"elementwise"}
    with pytest.raises(ScenarioError, match="native cannot translate"):
        run_batch([sc], evaluation="native")


def _exact(name, fn, *batched, functions=False):
    return _check(name, fn, *batched, rtol=0, functions=functions)


def test_xla_semantics_at_the_edges():
    """Where C differs from XLA: integer overflow and traps, conversions out of range,
    narrow and unsigned integers, the sign of zero (found in review, each fixed)."""
    big = np.iinfo(np.int64).min

    def ints(i, j):
        return (
            jax.lax.div(i, j), jax.lax.rem(i, j),  # INT_MIN / −1 must not trap
            (i.astype(jnp.int32) < 0), i.astype(jnp.int32) * 3,  # int32 wraps
            jax.lax.shift_right_logical(i.astype(jnp.int32), jnp.int32(1)),
            (i.astype(jnp.uint32) - jnp.uint32(1)) > 5,
        )  # fmt: skip

    i = np.array([big, 2**31, -1, 7, 0, 2**40 + 5, -(2**33), 3])
    j = np.array([-1, -1, 0, 2, 5, -1, 3, -3])
    _exact("edges-int", ints, i, j)

    def floats(x, y):
        return (
            x.astype(jnp.int64), x.astype(jnp.int32), x.astype(jnp.uint32),
            1.0 / jnp.maximum(x * 0.0, y * 0.0), 1.0 / jnp.minimum(x * 0.0, y * 0.0),
            1.0 / jnp.sum(y[None] * 0.0),  # a one-element sum keeps −0, as XLA
        )  # fmt: skip

    x = np.array([np.nan, np.inf, -np.inf, 1e30, -1e30, 3e9, -1.0, 2.5])
    y = np.array([-1.0, 1.0, -2.0, 3.0, -1.0, 1.0, 1.0, -4.0])
    _exact("edges-float", floats, x, y)


def test_run_time_indices_out_of_range_and_of_other_types():
    def f(x, i, j32):
        m = x.reshape(3, 3)
        return (
            jax.lax.dynamic_slice(x, (i,), (2,)),  # clamped at both ends
            jax.lax.dynamic_slice(m, (0, i), (1, 1)),  # one index out of range, one not
            jax.lax.dynamic_update_slice(jnp.zeros(9), x[:3], (i,)),
            x.at[i].get(mode="fill", fill_value=4.0),
            jax.lax.dynamic_slice(m, (j32, j32), (1, 2)),  # int32 indices
            1.0 / (x * 0.0)[jnp.clip(i, 0, 8)],  # −0.0 picked at run time
        )

    x = RNG.normal(size=(8, 9))
    x[:, 4] = -x[:, 4]
    i = np.array([-10, -1, 0, 4, 8, 9, 100, 3])
    _exact("indices", f, x, i, (np.abs(i) % 3).astype(np.int32))


def test_subnormals_are_flushed_to_zero_as_xla_does():
    """XLA on the CPU computes with subnormals flushed (x * 2 of x = 1e-309 is 0): the C too,
    bit for bit (once the C kept them, and a heading's sign flipped where an agent stood at
    x = −2.2e-309)."""

    def f(x):
        return x * 2.0, jnp.sign(x), x * 1e-300, jnp.arctan2(x * 1e-10, x), x * 3.0 - x

    tiny = np.array([-2.225073858507203e-309, 1e-310, 5e-324, -1e-300, 0.0, -0.0, 3.0, 1e-200])
    _check("subnormals", f, np.resize(tiny, 12), rtol=0)


def test_while_updates_its_carries_at_once():
    def f(x, y):
        def body(c):
            return c[1], c[0] + 1.0, c[2] + 1

        return jax.lax.while_loop(lambda c: c[2] < 3, body, (x, y, 0))

    _exact("swap", f, RNG.normal(size=8), RNG.normal(size=8))


def test_functions_are_keyed_on_their_constants_too(monkeypatch):
    from dualarm.native import codegen

    monkeypatch.setattr(codegen, "FUNCTION_EQNS", 1)

    def make(v):
        return jax.jit(lambda x: jax.jit(lambda y: y * np.array([v, 2.0, 7.0]))(x) * 2.0)

    def f(x):
        return make(3.0)(x), make(5.0)(x)

    _exact("nested-consts", f, RNG.normal(size=(4, 3)), functions=True)


def test_precision_below_float64_is_refused():
    with pytest.raises(NotUnrollableError, match="reduce_precision"):
        c_kernel(lambda x: jax.lax.reduce_precision(x, 8, 7), np.zeros(3))


def test_a_single_run_computes_the_same_run_in_every_lane():
    """A control loop's tick: the per-call input is written once and every lane runs it, so a
    while loop stops when this run stops (zeros beside it once tripled the tick's QP)."""

    def f(x, scale):
        def body(c):
            return c[0] + 1, c[1] * 1.5

        n, v = jax.lax.while_loop(lambda c: c[1] < 100.0, body, (0, jnp.abs(x[0]) + 1e-3))
        return n, v * scale

    fn = native("single-lanes", f, (), np.zeros(2), np.float64(2.0))
    one = fn.single_run()
    one.set(1, 2.0)
    vector = one.lane(0)
    assert one.lane(0) is vector
    for x0 in (3.0, 50.0, 0.01):
        vector[:] = (x0, 0.0)
        n, v = one()
        want_n, want_v = jax.jit(f)(np.array([x0, 0.0]), 2.0)
        assert int(n[0]) == int(want_n) and v[0] == float(want_v)
        assert (one.inputs(0) == vector[:, None]).all()
        assert np.float64(1e-310) * np.float64(3.0) != 0.0  # the caller's MXCSR is restored
    with pytest.raises(ValueError, match="set"):
        native("single-lanes-int", lambda i: i + 1, (), np.int64(3)).single_run().lane(0)


def test_output_shapes_are_traced_once_and_then_read_from_disk(monkeypatch):
    def f(x, c):
        return x * c["k"], {"sum": jnp.sum(x), "pair": jnp.stack([x, x])}

    args = (np.zeros(3), {"k": np.float64(2.0)})
    want = jax.eval_shape(f, *args)
    assert native_build.output_shapes("shapes-once", f, (), *args) == want
    monkeypatch.setattr(jax, "eval_shape", lambda *a: pytest.fail("traced again"))
    assert native_build.output_shapes("shapes-once", f, (), *args) == want
    with pytest.raises(pytest.fail.Exception, match="traced again"):  # other shapes: traced
        native_build.output_shapes("shapes-once", f, (), np.zeros(4), args[1])
