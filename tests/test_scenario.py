"""Scenario loading, overrides and validation (messages name the field)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dualarm as da
from dualarm.expressions import evaluate_number
from dualarm.scenario_files import apply_overrides, load_raw, scenario_to_toml


def test_every_builtin_loads_and_round_trips_through_toml(tmp_path):
    for name in da.builtin_names():
        sc = da.load_scenario(name)
        path = tmp_path / f"{name}.toml"
        path.write_text(scenario_to_toml(sc))
        again = da.load_scenario(path)
        assert again.model_dump(exclude={"name"}) == sc.model_dump(exclude={"name"})


def test_pi_expressions_in_files_and_overrides():
    sc = da.load_scenario("fig4", ['agents.leader.start=[0.5, 0.9, "-3*pi/4"]'])
    assert sc.agents[0].start[2] == pytest.approx(-3 * math.pi / 4)
    assert sc.agents[0].goal[2] == pytest.approx(-math.pi)
    assert evaluate_number("2*pi/3") == pytest.approx(2 * math.pi / 3)
    with pytest.raises(ValueError):
        evaluate_number("__import__('os')")


def test_overrides_by_index_and_by_name_agree():
    raw = load_raw("fig4")
    a = apply_overrides(raw, ["agents.0.start=[0.7, 0.7, 0.0]"])
    b = apply_overrides(raw, ["agents.leader.start=[0.7, 0.7, 0.0]"])
    assert a == b and a["agents"][0]["start"] == [0.7, 0.7, 0.0]
    assert raw["agents"][0]["start"] != [0.7, 0.7, 0.0]  # the original is not modified


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"formation": [{"source": "leader", "target": "ghost", "kind": "mirror"}]}, "ghost"),
        ({"formation": []}, "agents.1"),
        ({"agents.follower.name": "leader"}, "unique"),
        ({"solver.dt_min": 1.0}, "dt_min"),
        ({"field.lam": 0.0}, "field.lam"),
        ({"obstacles.object.radius": -0.1}, "obstacles.object.radius"),
        ({"law": "third"}, "law"),
        ({"agents.leader.start": [0.1, 0.0, 0.0]}, "agents.leader.start"),
        ({"formation.0.angle": 1.0}, "formation.0"),
    ],
)
def test_invalid_scenarios_are_rejected_with_the_field_named(overrides, field):
    with pytest.raises(da.ScenarioError) as info:
        da.load_scenario("fig4", overrides)
    assert field in str(info.value)


@settings(max_examples=40, deadline=None)
@given(
    x=st.floats(-1.0, 1.0),
    y=st.floats(-1.0, 1.0),
)
def test_start_feasibility_matches_geometry(x, y):
    """A start is accepted iff it is outside the object and not on the other agent."""
    inside = math.hypot(x, y) <= 0.1
    on_follower = math.hypot(x + 0.8, y - 0.8) <= 0.0
    try:
        da.load_scenario("fig4", {"agents.leader.start": [x, y, 0.0]})
        accepted = True
    except da.ScenarioError as exc:
        accepted = False
        assert "agents.leader.start" in str(exc)
    assert accepted == (not inside and not on_follower)


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(1, 60),
    m=st.integers(0, 60),
    seed=st.integers(0, 2**16),
    scale=st.floats(0.05, 3.0),
)
def test_overlapping_pairs_by_kd_tree_equal_the_distance_matrix(n, m, seed, scale):
    """The KD-tree path (large scenes) finds exactly the pairs, in the order, of the dense
    distance matrix (small ones), for discs and for a set with itself."""
    import numpy as np

    import dualarm.scenario as scenario

    rng = np.random.default_rng(seed)
    a, ra = rng.random((n, 2)) * scale, rng.random(n) * 0.1
    b, rb = (rng.random((m, 2)) * scale, rng.random(m) * 0.1) if m else (None, None)
    dense_limit = scenario.DENSE_PAIRS
    try:
        scenario.DENSE_PAIRS = 10**12
        dense = scenario.overlapping_pairs(a, ra, b, rb)
        scenario.DENSE_PAIRS = 0
        tree = scenario.overlapping_pairs(a, ra, b, rb)
    finally:
        scenario.DENSE_PAIRS = dense_limit
    assert np.array_equal(dense[0], tree[0]) and np.array_equal(dense[1], tree[1])
    assert np.allclose(dense[2], tree[2]) and (tree[2] <= 0).all()


def test_a_start_inside_one_of_twenty_thousand_posts_is_named():
    """Large scenes take the KD-tree path: the post an agent starts in is still the one named."""
    raw = load_raw("fig4")
    posts = [
        {"name": f"p{k}", "center": [3.0 + 0.1 * (k % 200), 3.0 + 0.1 * (k // 200)],
         "radius": 0.02}
        for k in range(20_000)
    ]  # fmt: skip
    posts[12_345]["center"] = raw["agents"][1]["start"][:2]
    raw["obstacles"] = raw["obstacles"] + posts
    with pytest.raises(da.ScenarioError, match=r"agents\.follower\.start.*'p12345'"):
        da.load_scenario(raw)


def test_a_grasp_scenarios_arm_errors_name_the_key_under_arms():
    """The grasp's end effectors sit under [arms]: an error names arms.agents…, a key that
    --set takes as it is (agents.0.start alone is not one)."""
    with pytest.raises(da.ScenarioError, match=r"^arms\.agents\.(leader|0)\.start: .*inside"):
        da.load_scenario("grasp", ["arms.agents.0.start=[0.05, 0.0, 0]"])
