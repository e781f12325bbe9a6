"""A formation made from the object ([enclose], thesis §6.3): goals equally spaced by arc length
on the object's offset boundary, facing it, and the edges that carry the leader's goal onto each
follower's; ring4 written with it is ring4; clear errors."""

from __future__ import annotations

import numpy as np
import pytest

import dualarm as da
from dualarm.end_effectors.assemble import edge_map
from dualarm.end_effectors.enclosure import enclosing_goals, offset_boundary
from dualarm.fields.obstacles import parse_obstacle
from dualarm.scenario_files import load_raw

BOX = {"name": "box", "shape": "box", "center": [0.2, -0.1], "size": [0.3, 0.16],
       "radius": 0.02, "angle": 0.4}  # fmt: skip
CAPSULE = {"name": "bar", "shape": "capsule", "a": [-0.2, 0.1], "b": [0.25, -0.05],
           "radius": 0.04}  # fmt: skip


def _ring(obstacle: dict, count: int, **enclose) -> dict:
    starts = [[1.2 * np.cos(a), 1.2 * np.sin(a), 0.0] for a in np.linspace(0.3, 6.0, count)]
    return {
        "agents": [{"name": f"a{i}", "start": s} for i, s in enumerate(starts)],
        "obstacles": [obstacle],
        "enclose": {"object": obstacle["name"], "agents": [f"a{i}" for i in range(count)],
                    **enclose},
    }  # fmt: skip


def test_ring4_written_with_enclose_is_ring4():
    ring4 = da.load_scenario("ring4")
    raw = load_raw("ring4")
    for a in raw["agents"][1:]:
        a.pop("goal", None)
    raw["agents"][0].pop("goal")
    raw["formation"] = []
    raw["enclose"] = {"object": "object", "agents": [a["name"] for a in raw["agents"]]}
    made = da.load_scenario(raw)
    np.testing.assert_allclose(made.agents[0].goal, ring4.agents[0].goal, atol=1e-12)
    leader = np.asarray(ring4.agents[0].goal)
    for want, got in zip(ring4.formation, made.formation, strict=True):
        a, b = edge_map(want).apply(leader), edge_map(got).apply(leader)
        np.testing.assert_allclose(b[:2], a[:2], atol=1e-12)
        assert abs((b[2] - a[2] + np.pi) % (2 * np.pi) - np.pi) < 1e-12


@pytest.mark.parametrize("obstacle, count", [(BOX, 4), (BOX, 3), (CAPSULE, 5)])
def test_goals_sit_on_the_offset_boundary_evenly_facing_the_object(obstacle, count):
    sc = da.load_scenario(_ring(obstacle, count, standoff=0.01, leader_angle=0.7))
    shape = parse_obstacle(obstacle)
    leader = np.asarray(sc.agents[0].goal)
    goals = [leader] + [edge_map(e).apply(leader) for e in sc.formation]
    for g in goals:  # on the boundary, facing the object
        assert shape.clearance(g[:2]) == pytest.approx(0.01, abs=1e-6)
        inward = np.array([np.cos(g[2]), np.sin(g[2])])
        assert shape.clearance(g[:2] + 1e-4 * inward) < shape.clearance(g[:2])
    curve = offset_boundary(shape, 0.01)
    length = np.hypot(*np.diff(curve, axis=0).T).sum()
    made = enclosing_goals(shape, count, 0.01, 0.7)
    np.testing.assert_allclose(np.asarray(goals)[:, :2], made[:, :2], atol=1e-9)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(curve, axis=0).T))])
    nearest = [int(np.argmin(np.hypot(*(curve[:-1] - g[:2]).T))) for g in made]
    spacing = np.diff(np.concatenate([arc[nearest], [arc[nearest[0]] + length]])) % length
    np.testing.assert_allclose(spacing, length / count, atol=3 * length / len(curve))


@pytest.mark.parametrize(
    "change, field",
    [
        ({"object": "nothing"}, "enclose.object"),
        ({"agents": ["a0", "ghost"]}, "enclose.agents.1"),
        ({"agents": ["a0"]}, "enclose.agents"),
        ({"standoff": 0.0}, "enclose.standoff"),
        ({"colour": "red"}, "enclose.colour"),
    ],
)
def test_a_bad_enclose_table_names_its_field(change, field):
    raw = _ring(BOX, 2)
    raw["enclose"].update(change)
    with pytest.raises(da.ScenarioError, match=field.replace(".", r"\.")):
        da.load_scenario(raw)


def test_a_follower_with_its_own_goal_is_refused():
    raw = _ring(BOX, 3)
    raw["agents"][2]["goal"] = [0.0, 0.0, 0.0]
    with pytest.raises(da.ScenarioError, match=r"enclose\.agents\.2.*has a goal"):
        da.load_scenario(raw)


@pytest.mark.slow  # compiles a new shape of the law
def test_the_built_in_box_enclosure_converges():
    traj = da.simulate("enclose_box")
    assert traj.reason == "converged"
