"""A grasp made from the object (issue 27, item 1): ``[approach]`` derives the hands' goals, the
formation and the fingers' goals from the object's geometry (antipodal faces of a box, the waist
of a capsule, a diameter of a circle); the hand-written form still loads."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dualarm.end_effectors.assemble import edge_map
from dualarm.errors import ScenarioError
from dualarm.fields.obstacles import parse_obstacle
from dualarm.formation import mirror_map, reflection_map
from dualarm.scenario_files import load_raw
from dualarm.scenario_kind import load_scenario
from dualarm.simulation import simulate

STANDOFF, RADIUS = 0.004, 0.006  # grasp_box's: 10 mm from the hand's centre to the face


def _with_object(obstacle: dict, **approach) -> dict:
    raw = load_raw("grasp_box")
    raw["arms"]["obstacles"][0] = {"name": "object", **obstacle}
    raw["approach"].update(approach)
    return raw


def test_grasp_box_is_the_hand_written_grasp():
    """The derived goals, formation and fingers' goals of `grasp_box` are the ones it wrote by
    hand before it had an [approach] table."""
    sc = load_scenario("grasp_box")
    np.testing.assert_allclose(sc.arms.agents[0].goal, [0.11, 0.0, -np.pi], atol=1e-15)
    (edge,) = sc.arms.formation
    assert (edge.kind, edge.source, edge.target, edge.axis_x) == ("mirror", "leader", "follower", 0)
    for hand in sc.hands:
        goals = sorted(tuple(f.goal) for f in hand.fingers)
        np.testing.assert_allclose(goals, [(0.03, -0.035), (0.03, 0.035)], atol=1e-15)
    assert sc.avoid_object


def test_a_reflection_at_a_right_angle_is_the_thesis_mirror():
    a, b = reflection_map(np.pi / 2, (0.3, -1.0)), mirror_map(0.3)
    np.testing.assert_allclose(a.A, b.A, atol=1e-15)
    np.testing.assert_allclose(a.b, b.b, atol=1e-15)
    assert (a.sigma, a.c) == (b.sigma, b.c)


@settings(max_examples=50, deadline=None)
@given(
    angle=st.floats(-np.pi, np.pi),
    centre=st.tuples(st.floats(-1, 1), st.floats(-1, 1)),
    pose=st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(-np.pi, np.pi)),
)
def test_a_reflection_is_an_involution_fixing_its_line(angle, centre, pose):
    m = reflection_map(angle, centre)
    twice = m.apply(m.apply(np.array(pose)))
    np.testing.assert_allclose(twice[:2], pose[:2], atol=1e-12)
    assert abs((twice[2] - pose[2] + np.pi) % (2 * np.pi) - np.pi) < 1e-12
    on_line = np.array([*np.add(centre, 0.7 * np.array([np.cos(angle), np.sin(angle)])), 0.0])
    np.testing.assert_allclose(m.apply(on_line)[:2], on_line[:2], atol=1e-12)


def _faces_the_object(shape, pose) -> None:
    """The pose is ``STANDOFF + RADIUS`` from the surface, its heading along the inward normal."""
    q, h = np.asarray(pose[:2]), np.array([np.cos(pose[2]), np.sin(pose[2])])
    assert shape.clearance(q[None])[0] == pytest.approx(STANDOFF + RADIUS, abs=1e-9)
    eps = 1e-7
    grad = np.array([shape.clearance((q + d)[None])[0] - shape.clearance((q - d)[None])[0]
                     for d in (np.array([eps, 0]), np.array([0, eps]))]) / (2 * eps)  # fmt: skip
    np.testing.assert_allclose(h, -grad / np.linalg.norm(grad), atol=1e-6)


@settings(max_examples=25, deadline=None)
@given(
    size=st.tuples(st.floats(0.08, 0.3), st.floats(0.08, 0.3)),
    angle=st.floats(-np.pi, np.pi),
    centre=st.tuples(st.floats(-0.1, 0.1), st.floats(-0.1, 0.1)),
    toward=st.floats(-np.pi, np.pi),
)
def test_a_box_is_grasped_across_its_antipodal_faces(size, angle, centre, toward):
    obstacle = {"shape": "box", "center": list(centre), "size": list(size), "angle": angle,
                "radius": 0.01}  # fmt: skip
    sc = load_scenario(_with_object(obstacle, toward=toward))
    shape = parse_obstacle({"name": "object", **obstacle})
    leader = np.asarray(sc.arms.agents[0].goal)
    follower = edge_map(sc.arms.formation[0]).apply(leader)
    for pose in (leader, follower):
        _faces_the_object(shape, pose)
    normal = -np.array([np.cos(leader[2]), np.sin(leader[2])])
    faces = np.array([[np.cos(angle + k * np.pi / 2), np.sin(angle + k * np.pi / 2)]
                      for k in range(4)])  # fmt: skip
    assert np.min(np.linalg.norm(faces - normal, axis=1)) < 1e-9  # a face's normal
    wanted = np.array([np.cos(toward), np.sin(toward)])
    assert normal @ wanted >= np.max(faces @ wanted) - 1e-9  # the one closest to `toward`
    np.testing.assert_allclose(follower[:2] - centre, -(leader[:2] - centre), atol=1e-9)


def test_a_capsule_is_grasped_at_its_waist_and_a_circle_on_the_hands_line():
    capsule = {"shape": "capsule", "a": [-0.03, -0.05], "b": [0.03, 0.05], "radius": 0.04}
    sc = load_scenario(_with_object(capsule))
    goal = np.asarray(sc.arms.agents[0].goal)
    core = np.array([0.06, 0.1])
    assert abs(np.array([np.cos(goal[2]), np.sin(goal[2])]) @ core) < 1e-12  # across the core
    assert goal[0] > 0  # on the leader's side (it starts at x = +0.8, the follower at −0.8)
    _faces_the_object(parse_obstacle({"name": "object", **capsule}), goal)
    assert sc.arms.formation[0].kind == "reflection"
    disc = load_scenario(_with_object({"center": [0.0, 0.0], "radius": 0.1}, toward=1.0))
    np.testing.assert_allclose(disc.arms.agents[0].goal, [0.11 * np.cos(1.0), 0.11 * np.sin(1.0),
                                                          1.0 - np.pi], atol=1e-12)  # fmt: skip


def test_finger_goals_stay_in_their_regions():
    """A face wider than the fingers reach: each goal is moved towards the hand's axis until it
    lies in the finger's region (box top face: 0.7 × 90 mm across would be 70 mm out)."""
    box = {"shape": "box", "center": [0.0, 0.0], "size": [0.2, 0.12], "radius": 0.01}
    sc = load_scenario(_with_object(box, toward=np.pi / 2))
    for hand in sc.hands:
        for f in hand.fingers:
            assert np.all(f.factors(np.asarray(f.goal)) > 0)
            assert f.goal[0] == pytest.approx(0.03) and 0.03 < abs(f.goal[1]) < 0.063


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (lambda r: r["arms"]["agents"][0].update(goal=[0.1, 0.0, 0.0]), "arms.agents.leader.goal"),
        (
            lambda r: r["arms"].update(
                formation=[{"source": "leader", "target": "follower", "kind": "mirror"}]
            ),
            "arms.formation",
        ),  # fmt: skip
        (
            lambda r: r["arms"]["agents"].append({"name": "third", "start": [0.0, 0.9, 0.0]}),
            "arms.agents",
        ),  # fmt: skip
        (lambda r: r.update(avoid_object=False), "avoid_object"),
        (lambda r: r["approach"].update(spread=1.5), "approach.spread"),
        (lambda r: r["approach"].update(sideways=1.0), "approach.sideways"),
        (lambda r: r["approach"].update(standoff=float("nan")), "approach.standoff"),
    ],
)
def test_bad_approach_tables_name_their_field(change, field):
    raw = load_raw("grasp_box")
    change(raw)
    with pytest.raises(ScenarioError) as err:
        load_scenario(raw)
    assert err.value.field == field, err.value


def test_hands_at_one_point_ask_for_a_direction():
    raw = load_raw("grasp_box")
    raw["arms"]["agents"][1]["start"] = copy.deepcopy(raw["arms"]["agents"][0]["start"])
    with pytest.raises(ScenarioError) as err:
        load_scenario(raw)
    assert err.value.field == "approach.toward"


@pytest.mark.slow  # a grasp run of its own kernel (≈ 6 s)
def test_a_capsule_is_held_at_its_waist():
    s = simulate(load_scenario("grasp_capsule")).summary()
    assert s["grasp"]["held"], s["grasp"]
    for f in s["fingers"]:
        assert f["goal_inside_object"] and 0 < f["gap_to_object"] <= 0.005
