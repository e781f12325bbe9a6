"""Angles without a central unit (issue 27, item 3): `angles = "neighbours"` bounds the angle at
a finger between two of its neighbours, from relative positions only; the factor is shared by
the three; the law (5.2) keeps every margin positive from random feasible starts."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dualarm.errors import ScenarioError
from dualarm.fields.network import navigation_functions
from dualarm.network.run import run_network_rows
from dualarm.network.system import network_of
from dualarm.scenario_files import load_raw
from dualarm.scenario_kind import load_scenario

SCENARIO = "fingers_relative"


def _rotation(a: float) -> np.ndarray:
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


@settings(max_examples=10, deadline=None)
@given(angle=st.floats(-np.pi, np.pi), dx=st.floats(-1, 1), dy=st.floats(-1, 1))
def test_the_constraint_needs_no_frame(angle, dx, dy):
    """The whole formation turned and moved anywhere: every finger's log G (what the angle and
    distance constraints make of it) is the same — nothing is measured against a frame."""
    from dualarm.fields.network import agent_parts

    sc = load_scenario(SCENARIO)
    net = network_of(sc)
    q = jnp.asarray(sc.positions())
    moved = jnp.asarray(np.asarray(q) @ _rotation(angle).T + [dx, dy])
    _, before = agent_parts(net, q, q)
    _, after = agent_parts(net, moved, moved)
    np.testing.assert_allclose(np.asarray(after), np.asarray(before), rtol=1e-9, atol=1e-12)


def test_each_angle_is_in_all_three_fingers_fields():
    """Moving any one of a triple's fingers changes that finger's G through the shared angle
    factor; the partial gradient the law descends matches finite differences."""
    sc = load_scenario(SCENARIO)
    net = network_of(sc)
    q = jnp.asarray(sc.positions())
    grad = np.asarray(jax.grad(lambda s: jnp.sum(navigation_functions(net, s, q)))(q))
    phi = jax.jit(lambda s: navigation_functions(net, s, q))
    h = 1e-9
    for i in range(3):
        for axis in range(2):
            step = jnp.zeros_like(q).at[i, axis].set(h)
            fd = (float(phi(q + step)[i]) - float(phi(q - step)[i])) / (2 * h)
            assert grad[i, axis] == pytest.approx(fd, rel=1e-5, abs=1e-9)


@pytest.mark.slow  # a batch kernel of its own (≈ 5 s cold); the 1000-start study is committed
def test_fingers_keep_every_margin_from_random_starts():
    """32 random feasible starts (studies/fingers_without_centre.py runs 1000): every run
    converges to the formation and no margin reaches 0."""
    raw = load_raw(SCENARIO)
    rng = np.random.default_rng(11)
    scenarios: list = []
    while len(scenarios) < 32:
        starts = rng.uniform(-0.03, 0.03, size=(3, 2))
        agents = [{**a, "start": s.tolist()} for a, s in zip(raw["agents"], starts, strict=True)]
        try:
            scenarios.append(load_scenario({**raw, "agents": agents}))
        except ScenarioError:
            continue
    out = run_network_rows(scenarios, 32)
    assert np.all(out["min_margin"] > 0)
    assert np.all(out["position_error"] <= scenarios[0].stop.position_tol)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"reference": None}, "needs its second neighbour"),
        ({"reference": "thumb"}, "must differ"),
        ({"reference": "ring"}, "is not one of"),
    ],
)
def test_a_bad_reference_is_refused_naming_it(change, message):
    raw = load_raw(SCENARIO)
    raw["edges"][0].update(change)
    if change["reference"] is None:
        del raw["edges"][0]["reference"]
    with pytest.raises(ScenarioError, match=message) as err:
        load_scenario(raw)
    assert err.value.field == "edges.0.reference"


def test_a_reference_belongs_to_the_neighbours_convention():
    raw = load_raw(SCENARIO)
    raw["angles"] = "relative"
    with pytest.raises(ScenarioError, match='belongs to angles = "neighbours"'):
        load_scenario(raw)
