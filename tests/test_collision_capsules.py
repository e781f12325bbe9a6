"""Link capsules fitted from a model's collision geometry (robot/collision_capsules.py): they
contain every ball and every vertex, recover a capsule given as one, and the pairs they prune
never touch."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from dualarm.robot.collision_capsules import (
    body_balls,
    chain_capsules,
    enclosing_capsule,
    pairs_that_can_touch,
    segment_distance,
)

mujoco = pytest.importorskip("mujoco")

from dualarm.robot.model_chains import compile_model, example_robot_data, model_chain  # noqa: E402

PUBLISHED = example_robot_data()
needs_models = pytest.mark.skipif(PUBLISHED is None, reason="extra 'models' not installed")
PANDA = "panda_description/urdf/panda.urdf"


@settings(max_examples=60, deadline=None)
@given(
    centres=arrays(float, st.tuples(st.integers(1, 40), st.just(3)),
                   elements=st.floats(-1.0, 1.0, allow_nan=False)),
    radius=st.floats(0.0, 0.3),
)  # fmt: skip
def test_the_capsule_holds_every_ball(centres, radius):
    radii = np.full(len(centres), radius)
    a, b, r = enclosing_capsule(centres, radii)
    assert np.all(segment_distance(centres, a, b) + radii <= r * (1 + 1e-12) + 1e-12)


def test_a_capsule_given_as_its_balls_is_found_again():
    a0, b0 = np.array([0.1, -0.2, 0.3]), np.array([0.4, 0.2, -0.1])
    along = np.linspace(0.0, 1.0, 7)[:, None]
    a, b, r = enclosing_capsule(a0 + along * (b0 - a0), np.full(7, 0.05))
    assert r == pytest.approx(0.05, rel=1e-9)
    ends = sorted([a, b], key=lambda p: float(np.linalg.norm(p - a0)))
    np.testing.assert_allclose(ends[0], a0, atol=1e-9)
    np.testing.assert_allclose(ends[1], b0, atol=1e-9)


def test_a_box_gets_the_capsule_round_its_long_axis():
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    a, b, r = enclosing_capsule(corners * [0.5, 0.05, 0.05])
    assert abs((b - a)[0]) > 0.5 and r == pytest.approx(np.hypot(0.05, 0.05), rel=1e-6)


@needs_models
@pytest.mark.parametrize(
    ("file", "base", "tool"),
    [
        (PANDA, "panda_link0", "panda_hand_tcp"),
        ("ur_description/urdf/ur5_robot.urdf", "base_link", "tool0"),
        ("baxter_description/urdf/baxter.urdf", "torso", "left_gripper"),
    ],
)
def test_published_capsules_hold_every_collision_vertex(file, base, tool):
    model, _ = compile_model(PUBLISHED / file)
    chain = model_chain(PUBLISHED / file, base, tool)
    capsules = chain_capsules(model, chain)
    names = [model.body(i).name for i in range(model.nbody)]
    fitted = [c for c in capsules if c is not None]
    assert len(fitted) >= 5
    for cap in fitted:
        centres, radii = body_balls(model, names.index(cap.body))
        assert np.all(cap.distance(centres) + radii <= 1e-12)
        assert 0.01 < cap.radius < 0.15  # a link's girth, not a sphere round the arm
    if file == PANDA:
        bodies = [c.body for c in fitted]
        assert bodies == [f"panda_link{i}" for i in range(1, 8)] + ["panda_hand"]


def _world_capsules(frames, capsules):
    """The capsules in the world, given the bodies' world poses (bodies, 4, 4)."""
    out = []
    for T, cap in zip(frames, capsules, strict=True):
        if cap is None:
            out.append(None)
            continue
        R, p = T[:3, :3], T[:3, 3]
        out.append((R @ cap.a + p, R @ cap.b + p, cap.radius))
    return out


def _segment_gap(p, q):
    """The capsules' gap (a lower bound within 1/64 of a segment's length: one is sampled)."""
    (a, b, r), (c, d, s) = p, q
    pts = a + np.linspace(0.0, 1.0, 65)[:, None] * (b - a)
    return float(segment_distance(pts, c, d).min()) - r - s - np.linalg.norm(b - a) / 128


@needs_models
def test_pruned_pairs_of_two_arms_never_touch():
    """Two published Pandas 0.9 m apart: the hands' pair is kept; the shoulders' is pruned, and
    no pruned pair touches at 150 random joint configurations of both."""
    model, _ = compile_model(PUBLISHED / PANDA)
    right = model_chain(PUBLISHED / PANDA, "panda_link0", "panda_hand_tcp")
    left = model_chain(PUBLISHED / PANDA, "panda_link0", "panda_hand_tcp")
    shifted = np.eye(4)
    shifted[:3, :3] = np.diag([-1.0, -1.0, 1.0])
    shifted[0, 3] = -0.9
    left = type(left)(**{**left.__dict__, "base": shifted @ left.base})
    kept = set(pairs_that_can_touch(model, right, model, left))
    capsules = chain_capsules(model, right)
    last = len(capsules) - 2  # panda_hand (the tcp frame has no geometry)
    assert (last, last) in kept and (0, 0) not in kept
    rng = np.random.default_rng(3)
    shaped = [i for i, c in enumerate(capsules) if c is not None]
    pruned = [(i, j) for i in shaped for j in shaped if (i, j) not in kept]
    assert pruned
    poses = {}
    for name, chain in (("right", right), ("left", left)):
        q = rng.uniform(chain.lower, chain.upper, size=(150, chain.n))
        poses[name] = np.asarray(jax.vmap(jax.jit(chain.frames))(q))[:, 1:-1]
    for fr, fl in zip(poses["right"], poses["left"], strict=True):
        A, B = _world_capsules(fr, capsules), _world_capsules(fl, capsules)
        assert min(_segment_gap(A[i], B[j]) for i, j in pruned) > 0
