"""The entry-by-entry evaluation of jaxprs (dualarm.native.elementwise) against the array
code."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from systems import is_feasible, make_system, poses

from dualarm.config import reproducible_isa
from dualarm.end_effectors.run import closed_loop_rate
from dualarm.fields.dipolar import own_gradients, split_structure, with_structure
from dualarm.native.elementwise import NotUnrollableError, batch_minor, unrolled

SETTINGS = settings(max_examples=25, deadline=None)


def _rate(structure, law, reading):
    def rate(numbers, P):
        return closed_loop_rate(with_structure(numbers, structure), P, law, reading)

    return rate


# one compiled function per configuration, shared by every Hypothesis example
_CASES = {}


def _compiled(n_agents, law, reading):
    key = (n_agents, law, reading)
    if key not in _CASES:
        numbers, structure = split_structure(make_system(n_agents, k=6.0))
        rate = _rate(structure, law, reading)
        _CASES[key] = (numbers, jax.jit(rate), jax.jit(unrolled(rate)))
    return _CASES[key]


@pytest.mark.slow  # cold: 8 s; the default suite's 5 minutes (native vs array stays in it)
@SETTINGS
@given(
    data=st.data(),
    case=st.sampled_from(
        [(2, "first", "thesis"), (3, "first-z", "dipole"), (3, "second", "thesis")]
    ),
)
def test_unrolled_closed_loop_equals_the_array_code(data, case):
    n_agents, law, reading = case
    numbers, array_rate, entry_rate = _compiled(n_agents, law, reading)
    P = data.draw(poses(n_agents))
    sys = with_structure(numbers, split_structure(make_system(n_agents))[1])
    assume(is_feasible(sys, P))
    want, got = np.asarray(array_rate(numbers, P)), np.asarray(entry_rate(numbers, P))
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.max(np.abs(want)))


def test_batch_minor_equals_vmap_and_does_not_depend_on_the_batch_size():
    numbers, structure = split_structure(make_system(3, k=6.0))
    rate = _rate(structure, "second", "dipole")
    fast = jax.jit(jax.vmap(batch_minor(rate)))
    plain = jax.jit(jax.vmap(rate))
    rng = np.random.default_rng(4)
    P = np.array([[0.5, 0.5, 0.3], [-0.6, 0.4, 1.0], [0.1, -0.7, -2.0]])
    runs = P[None] + rng.uniform(-0.05, 0.05, (17, 3, 3))
    stacked = jax.tree.map(lambda x: np.broadcast_to(x, (17, *np.shape(x))), numbers)
    full = np.asarray(fast(stacked, runs))
    np.testing.assert_allclose(full, np.asarray(plain(stacked, runs)), rtol=1e-11, atol=1e-10)
    assert reproducible_isa()  # dualarm.configure() caps the ISA before the CPU backend starts
    for size in (1, 5):  # every lane rounds the same at every vector width
        part = jax.tree.map(lambda x, s=size: x[:s], stacked)
        np.testing.assert_array_equal(np.asarray(fast(part, runs[:size])), full[:size])


def test_own_gradients_unrolled():
    numbers, structure = split_structure(make_system(2))
    P = jnp.array([[0.6, 0.3, 0.2], [-0.5, 0.4, -1.0]])

    def grads(numbers, P):
        f = own_gradients(with_structure(numbers, structure), P)
        return f.phi, f.bracket, f.log_scale

    for a, b in zip(jax.jit(unrolled(grads))(numbers, P), grads(numbers, P), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-13)


def test_rules_for_dots_scatters_gathers_pads_and_reductions():
    idx = np.array([2, 0, 2])

    def f(A, x, v):
        y = A @ x  # dot_general
        z = jnp.zeros(3).at[idx].add(v)  # scatter-add with concrete indices, repeated index
        g = x[idx]  # gather
        p = jnp.pad(x, (1, 2), constant_values=7.0)
        s = jnp.sum(-jnp.zeros(2)) + jnp.prod(x) + jnp.max(x) - jnp.min(v)
        return y, z, g, p, jnp.concatenate([x, v])[::-1], s, jnp.all(x > 0)

    A = np.arange(9.0).reshape(3, 3) / 7
    x, v = np.array([1.5, 2.0, 0.5]), np.array([0.25, -1.0, 3.0])
    for a, b in zip(unrolled(f)(A, x, v), f(A, x, v), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-15)
    # a sum starts from +0 as XLA's does, so a sum of −0 is +0
    assert np.signbit(np.asarray(unrolled(lambda x: jnp.sum(x))(-np.zeros(2)))) == np.False_


def test_batched_entries_and_wrong_batch_shapes():
    f = unrolled(lambda x, y: jnp.stack([x[0] * y, x[1] + y]), batch_ndim=1)
    x, y = np.array([[1.0, 2.0], [3.0, 4.0]]), np.array([10.0, 20.0])
    np.testing.assert_array_equal(np.asarray(f(x, y)), [[10.0, 40.0], [13.0, 24.0]])
    with pytest.raises(ValueError, match="trailing batch shape"):
        f(x, np.array([1.0, 2.0, 3.0]))


def test_loops_are_not_unrolled_and_batch_minor_falls_back_to_vmap():
    def loop(x):
        return jax.lax.fori_loop(0, 3, lambda _, y: y * 2.0, x)

    with pytest.raises(NotUnrollableError, match="scan|while"):
        unrolled(loop)(np.ones(2))
    out = jax.vmap(batch_minor(loop))(np.ones((4, 2)))
    np.testing.assert_array_equal(np.asarray(out), np.full((4, 2), 8.0))


def test_reductions_over_empty_axes():
    """A scenario without obstacles reduces over a zero-length axis (the swarm's batches)."""

    def f(x):
        return jnp.sum(x, axis=1), jnp.prod(x, axis=(1, 2))

    x = np.zeros((3, 0, 2))
    for got, want in zip(unrolled(f)(x), f(x), strict=True):
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
