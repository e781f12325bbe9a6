"""3D fingers closing on a capsule (issue 27, item 1, the 3D part): the planar capsule of [arms]
is, for 3D fingers, a bar lying in the arms' plane (`dualarm.grasp.solid`), placed in each
hand's 3D frame at its final pose as an obstacle of the fingers' fields; the fingertips stop on
it and never enter it; the recorded gaps are its 3D clearance; a box in 3D is refused."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dualarm.errors import ScenarioError
from dualarm.fields.shapes.capsule import Capsule
from dualarm.fields.shapes.circle import Circle
from dualarm.grasp.model import hand_rotation
from dualarm.grasp.solid import is_sphere, solid, solid_in_frame
from dualarm.scenario_files import load_raw
from dualarm.scenario_kind import load_scenario

BAR = Capsule(name="o", shape="capsule", a=(-0.04, 0.02), b=(0.06, -0.03), radius=0.05)


def test_a_box_in_3d_is_refused_naming_object_and_the_fix():
    raw = load_raw("grasp3d_bar")
    obstacle = raw["arms"]["obstacles"][0]
    for key in ("a", "b"):
        del obstacle[key]
    obstacle.update({"shape": "box", "center": [0.0, 0.0], "size": [0.2, 0.12], "radius": 0.01})
    with pytest.raises(ScenarioError) as err:
        load_scenario(raw)
    assert err.value.field == "object"
    assert "3D fingers close on a circle's sphere or a capsule" in err.value.message
    assert 'shape = "capsule"' in err.value.message and "2D fingers" in err.value.message


def test_the_solids_of_a_circle_and_a_capsule():
    sphere = solid(Circle(name="o", center=(0.1, -0.2), radius=0.1))
    assert is_sphere(sphere) and sphere.a == (0.1, -0.2, 0.0) and sphere.radius == 0.1
    bar = solid(BAR)
    assert not is_sphere(bar) and bar.a == (-0.04, 0.02, 0.0) and bar.b == (0.06, -0.03, 0.0)
    q = np.array([[0.3, 0.1, 0.2], [0.0, 0.0, -0.01], [0.11, 0.0, 0.0]])
    expected = np.linalg.norm(q - [0.1, -0.2, 0.0], axis=1) - 0.1
    np.testing.assert_allclose(sphere.clearance(q), expected, atol=1e-15)


@settings(max_examples=60, deadline=None)
@given(
    x=st.floats(-1, 1), y=st.floats(-1, 1), theta=st.floats(-np.pi, np.pi),
    height=st.floats(-0.2, 0.2), pitch=st.floats(-1.5, 1.5),
    p=st.tuples(*[st.floats(-0.3, 0.3)] * 3), shape=st.sampled_from(["circle", "capsule"]),
)  # fmt: skip
def test_the_solid_in_a_hand_frame_is_the_same_solid(x, y, theta, height, pitch, p, shape):
    """A hand-frame point's clearance to the solid placed in the hand's 3D frame is its world
    position's clearance to the solid in the world; in the arms' plane the bar's clearance is
    the planar capsule's (the bar's shadow is the capsule the arms avoid)."""
    obstacle = BAR if shape == "capsule" else Circle(name="o", center=(0.1, -0.05), radius=0.1)
    body = solid(obstacle)
    R = hand_rotation(np.asarray(theta), pitch, 3)
    origin = np.array([x, y, height])
    point = np.asarray(p)
    world = origin + R @ point
    local = solid_in_frame(body, origin, R)
    assert float(local.clearance(point)) == pytest.approx(float(body.clearance(world)), abs=1e-12)
    in_plane = np.array([world[0], world[1], 0.0])
    planar = float(obstacle.clearance(world[:2]))
    assert float(body.clearance(in_plane)) == pytest.approx(planar, abs=1e-12)
    assert float(body.clearance(world)) >= planar - 1e-12  # off the plane: farther


def test_the_bar_joins_each_hands_3d_fingers_at_its_final_pose():
    sc = load_scenario("grasp3d_bar")
    pose = np.array([0.11, 0.0, -np.pi])  # the leader's goal
    fsc = sc.finger_scenario(0, pose)
    assert fsc.object is None and len(fsc.obstacles) == 1
    placed = fsc.obstacles[0]
    assert isinstance(placed, Capsule) and placed.dimension == 3
    # the bar's near cap, 10 mm ahead of the hand along its axis
    assert placed.clearance(np.array([0.01, 0.0, 0.0])) == pytest.approx(0.0, abs=1e-12)
    for f in fsc.fingers:  # the goals lie inside the bar, the starts 4+ mm clear of it
        assert placed.contains(f.goal) and f.expect == "boundary"
        assert placed.clearance(f.start) > 0.004
    assert sc.finger_scenario(0).obstacles == []  # no pose: the hands' own validation


def test_the_3d_capsule_factor_gradient_matches_finite_differences():
    """(3.4)'s log factor of a 3D capsule (tilted out of every coordinate plane) and its
    autodiff gradient, against central differences, beside its side and beyond both caps."""
    import jax.numpy as jnp

    from dualarm.fields.obstacles import ShapeSet, shape_log_and_grad

    bar = Capsule(
        name="o", shape="capsule", a=(-0.04, 0.02, 0.01), b=(0.05, -0.03, 0.04), radius=0.03
    )
    shapes = ShapeSet.of([bar], circles=True)
    assert shapes is not None
    Q = np.array([
        [0.0, 0.05, 0.03],  # beside the side
        [-0.09, 0.04, -0.01],  # beyond the cap at a
        [0.1, -0.05, 0.07],  # beyond the cap at b
        [0.02, -0.06, -0.02],
    ])  # fmt: skip
    assert np.all(bar.clearance(Q) > 0.005)
    value, grad = shape_log_and_grad(shapes, jnp.asarray(Q), jnp.zeros(len(Q)))

    def log_beta(q: np.ndarray) -> float:
        return float(np.log(bar.core_distance_sq(bar.parameters(), q) - bar.radius**2))

    h = 1e-6
    fd = np.array([
        [(log_beta(q + h * e) - log_beta(q - h * e)) / (2 * h) for e in np.eye(3)] for q in Q
    ])  # fmt: skip
    np.testing.assert_allclose(np.asarray(value), [log_beta(q) for q in Q], rtol=1e-12)
    np.testing.assert_allclose(np.asarray(grad), fd, rtol=1e-6, atol=1e-6)


@pytest.mark.slow  # a whole grasp (≈ 5 s cold: the 3D fingers' field with a capsule compiles)
def test_grasp3d_bar_holds_the_bar_its_fingertips_on_its_caps():
    from dualarm.fingers.run import CONSTRAINTS
    from dualarm.grasp.trajectory import REST_SPEED
    from dualarm.simulation import simulate

    sc = load_scenario("grasp3d_bar")
    traj = simulate(sc)
    s = traj.summary()
    d = traj.data
    assert s["grasp"]["held"], s["grasp"]
    body = solid(sc.grasped_object())
    world = d.finger_position.values  # (T, fingers, 3)
    # the recorded gap is the bar's 3D clearance, recomputed here from the world positions
    np.testing.assert_allclose(d.finger_gap.values, body.clearance(world), atol=1e-12)
    assert float(d.finger_gap.min()) > 0  # never entered, the approach included
    for f in s["fingers"]:  # every goal inside the bar: each fingertip rests on its cap
        assert f["goal_inside_object"] and 0 < f["gap_to_object"] <= 0.002
        assert f["final_speed"] <= REST_SPEED
        assert min(f["min_margin"].values()) > 0
    # in each hand's frame, the fingers' object margin is the placed bar's clearance
    t_close = s["grasp"]["hands_t_final"]
    closing = d.time.values >= t_close
    final = d.isel(time=-1)
    for i, hand in enumerate(sc.hands):
        pose = final.sel(agent=hand.agent)
        fsc = sc.finger_scenario(i, np.array([float(pose.x), float(pose.y), float(pose.theta)]))
        placed = fsc.obstacles[0]
        for f in hand.fingers:
            name = f"{hand.agent}.{f.name}"
            off = d.finger_offset.sel(finger=name).values[closing]
            margin = d.finger_margin.sel(finger=name, constraint="object").values[closing]
            np.testing.assert_allclose(margin, placed.clearance(off), atol=1e-9)
    assert list(d.constraint.values) == [*CONSTRAINTS, "object"]
