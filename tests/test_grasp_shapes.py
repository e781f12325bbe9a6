"""Grasping a box or a bar (issue 27, item 1, the kinematic grasp): the object joins each hand's
finger fields as an obstacle of its own shape; the fingertips stop on its face and never enter
it; 3D fingers refuse a box (their capsule: tests/test_grasp3d_shapes.py)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dualarm.errors import ScenarioError
from dualarm.scenario_files import load_raw
from dualarm.scenario_kind import load_scenario
from dualarm.simulation import simulate


def _held(raw):
    traj = simulate(load_scenario(raw))
    s = traj.summary()
    sc = load_scenario(raw)
    obstacle = sc.grasped_object()
    world = traj.data.finger_position.values  # (T, fingers, 2)
    # the recorded gap is the shape's own clearance, recomputed here from the world positions
    np.testing.assert_allclose(traj.data.finger_gap.values, obstacle.clearance(world), atol=1e-12)
    return s


def test_the_box_is_grasped_on_its_end_faces():
    s = _held(load_raw("grasp_box"))
    assert s["grasp"]["held"], s["grasp"]
    for f in s["fingers"]:
        assert f["goal_inside_object"] and 0 < f["gap_to_object"] <= 0.005
        assert f["min_margin"]["object"] > 0


@pytest.mark.slow  # a second grasp run (≈ 5 s): the box's is in the default run
def test_a_bar_on_its_side_is_grasped_at_its_caps():
    s = _held(load_raw("grasp_bar"))
    assert s["grasp"]["held"], s["grasp"]


def test_3d_fingers_need_a_circle():
    raw = load_raw("grasp3d")
    obstacle = next(o for o in raw["arms"]["obstacles"] if o["name"] == raw["object"])
    obstacle.update({"shape": "box", "size": [0.2, 0.12]})
    del obstacle["radius"]
    with pytest.raises(ScenarioError, match="3D fingers close on a circle"):
        load_scenario(raw)


@settings(max_examples=40, deadline=None)
@given(
    x=st.floats(-1, 1), y=st.floats(-1, 1), theta=st.floats(-np.pi, np.pi),
    px=st.floats(-0.5, 0.5), py=st.floats(-0.5, 0.5), shape=st.sampled_from(["box", "capsule"]),
)  # fmt: skip
def test_the_object_in_a_hand_frame_is_the_same_object(x, y, theta, px, py, shape):
    """A point's clearance to the object placed in a hand's frame is the world point's
    clearance to the object (boxes turned, capsules moved end by end)."""
    from dualarm.fields.shapes.box import Box
    from dualarm.fields.shapes.capsule import Capsule
    from dualarm.grasp.model import in_hand_frame

    obstacle = (
        Box(name="o", shape="box", center=(0.1, -0.05), size=(0.2, 0.12), angle=0.3, radius=0.01)
        if shape == "box"
        else Capsule(name="o", shape="capsule", a=(-0.04, 0.02), b=(0.06, -0.03), radius=0.05)
    )
    pose = np.array([x, y, theta])
    local = in_hand_frame(obstacle, pose)
    c, s = np.cos(theta), np.sin(theta)
    point = np.array([px, py])  # in the hand's frame
    world = pose[:2] + np.array([[c, -s], [s, c]]) @ point
    expected = float(obstacle.clearance(world))
    assert float(local.clearance(point)) == pytest.approx(expected, abs=1e-12)
