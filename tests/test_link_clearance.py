"""The links' null-space clearance (robot/link_clearance.py): segment distances against brute
force, the potential's gradient against finite differences, the hand task left unchanged."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dualarm.fields.obstacles import parse_obstacle
from dualarm.robot.link_clearance import (
    arm_capsules,
    clearance_potential,
    null_space_clearance,
    object_capsule,
    segment_distance,
)
from dualarm.robot.model_chains import example_robot_data
from dualarm.robot.models import PANDA_HAND, arm_pair

PALM = PANDA_HAND
coord = st.floats(-1.0, 1.0, allow_nan=False)
point = st.tuples(coord, coord, coord).map(np.array)

DISC = parse_obstacle({"name": "object", "center": [0.0, 0.0], "radius": 0.1})


@settings(max_examples=40, deadline=None)
@given(p0=point, p1=point, q0=point, q1=point)
def test_segment_distance_is_the_minimum_over_both_segments(p0, p1, q0, q1):
    s = np.linspace(0.0, 1.0, 201)[:, None]
    a = p0 + s * (p1 - p0)
    b = q0 + s * (q1 - q0)
    brute = np.min(np.linalg.norm(a[:, None] - b[None], axis=2))
    exact = float(segment_distance(jnp.asarray(p0), jnp.asarray(p1), jnp.asarray(q0),
                                   jnp.asarray(q1)))  # fmt: skip
    seg = max(np.linalg.norm(p1 - p0), np.linalg.norm(q1 - q0))
    assert exact <= brute + 2e-6  # never more than a sampled pair (+ the 1e-6 smoothing)
    assert exact >= brute - seg / 200 - 1e-6  # within the sampling step of the true minimum


def _panda_case(seed):
    pair = arm_pair("spatial")
    rng = np.random.default_rng(seed)
    right, left = pair.arms["right"], pair.arms["left"]
    q = right.lower + (right.upper - right.lower) * rng.uniform(0.2, 0.8, right.n)
    q_other = left.lower + (left.upper - left.lower) * rng.uniform(0.2, 0.8, left.n)
    o_ends, o_radii = arm_capsules(left, q_other, PALM)
    ob_ends, ob_radii = object_capsule((0.0, 0.0), 0.1, 0.35)
    ends = jnp.concatenate([o_ends, jnp.asarray(ob_ends)])
    radii = jnp.concatenate([o_radii, jnp.asarray(ob_radii)])
    return pair, right, q, ends, radii


@pytest.mark.slow  # ≈ 7 s cold; the pair Jacobian's check against its derivative stays default
def test_the_potential_gradient_matches_finite_differences():
    checked = 0
    chain = arm_pair("spatial").arms["right"]

    @jax.jit
    def V(qq, ends, radii):  # noqa: N802
        e, r = arm_capsules(chain, qq, PALM)
        return clearance_potential(e, r, ends, radii, 0.3, jnp.ones(len(radii)))

    grad = jax.jit(jax.grad(V))
    for seed in range(30):
        pair, chain, q, ends, radii = _panda_case(seed)
        if float(V(q, ends, radii)) == 0.0:
            continue
        g = np.asarray(grad(q, ends, radii))
        h = 1e-6
        fd = np.array(
            [(V(q + h * e, ends, radii) - V(q - h * e, ends, radii)) / (2 * h)
             for e in np.eye(chain.n)]
        )  # fmt: skip
        np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-7)
        checked += 1
    assert checked >= 5  # enough configurations inside the influence distance


def test_the_null_space_term_leaves_the_hand_task_unchanged():
    moved = 0
    pair = arm_pair("spatial")
    chain = pair.arms["right"]

    @jax.jit
    def term(q, ends, radii):
        J = chain.jacobian(q)[np.array(pair.task.rows)]
        Jd = jnp.linalg.pinv(J)
        ns, repel, _ = null_space_clearance(
            chain, q, J, Jd, PALM, ends, radii, jnp.ones(len(radii)), 0.3, 20.0
        )
        return J, ns, repel

    for seed in range(40):
        _, _, q, ends, radii = _panda_case(seed)
        J, ns, repel = term(q, ends, radii)
        assert np.abs(np.asarray(J @ ns)).max() < 1e-8 * max(1.0, float(jnp.abs(repel).max()))
        moved += float(jnp.abs(ns).max()) > 1e-6
    assert moved >= 3  # and it does move the redundant joint somewhere


def test_no_potential_beyond_the_influence_distance():
    pair, chain, q, ends, radii = _panda_case(0)
    e, r = arm_capsules(chain, q, PALM)
    far = ends + jnp.array([10.0, 0.0, 0.0])
    assert float(clearance_potential(e, r, far, radii, 0.08, jnp.ones(len(radii)))) == 0.0
    # and a weight of 0 switches an obstacle off
    assert float(clearance_potential(e, r, ends, radii, 0.3, jnp.zeros(len(radii)))) == 0.0


def _mujoco_geoms(pair_name: str, q: np.ndarray):
    """Each arm's link capsules as the closed loop's MuJoCo model places them at q: ends
    {side: (G, 2, 3)}, radii, and the palm boxes' corners."""
    import mujoco

    from dualarm.robot.loop_mjcf import build_loop_mjcf

    pair = arm_pair(pair_name)
    model = mujoco.MjModel.from_xml_string(build_loop_mjcf(pair, {}, DISC))
    data = mujoco.MjData(model)
    for a, side in enumerate(pair.arms):
        for i in range(pair.arms[side].n):
            data.qpos[model.joint(f"{side}_j{i + 1}").qposadr[0]] = q[a, i]
    mujoco.mj_forward(model, data)
    out, radii, corners = {}, {}, {}
    for side, chain in pair.arms.items():
        segs = []
        for i in range(chain.n):
            g = model.geom(f"{side}_g{i + 1}").id
            capsule = model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
            half = model.geom_size[g][1] if capsule else 0.0
            axis = data.geom_xmat[g].reshape(3, 3)[:, 2]
            if half > 0:
                segs.append([data.geom_xpos[g] - half * axis, data.geom_xpos[g] + half * axis])
            radii[side] = model.geom_size[g][0]
        out[side] = np.array(segs)
        g = model.geom(f"{side}_palm").id
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            R, h = data.geom_xmat[g].reshape(3, 3), model.geom_size[g]
            signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
            corners[side] = data.geom_xpos[g] + (signs * h) @ R.T
    return pair, out, radii, corners


@settings(max_examples=10, deadline=None)
@given(name=st.sampled_from(["planar", "spatial"]), seed=st.integers(0, 2**16))
def test_the_collision_model_is_the_mujoco_model(name, seed):
    """The controller's capsules are the plant's: every MuJoCo link capsule is one of
    arm_capsules' segments with the same radius, and the palm box lies inside the palm capsule
    (a model that differed let a Panda wrist into the other arm 5.7 cm 'clear' of it)."""
    pair = arm_pair(name)
    rng = np.random.default_rng(seed)
    q = np.stack([c.lower + (c.upper - c.lower) * rng.random(c.n) for c in pair.arms.values()])
    pair, geoms, radii, corners = _mujoco_geoms(name, q)
    for a, (side, chain) in enumerate(pair.arms.items()):
        ends, rads = (np.asarray(v) for v in arm_capsules(chain, q[a], pair.hand))
        links = ends[: len(geoms[side])]
        assert len(links) == len(geoms[side])
        for seg in geoms[side]:  # the same segment, either way round
            gap = np.minimum(
                np.abs(links - seg).max(axis=(1, 2)), np.abs(links - seg[::-1]).max(axis=(1, 2))
            )
            assert gap.min() < 1e-9
        np.testing.assert_allclose(rads[: len(links)], radii[side])
        if side in corners:
            e, r = jnp.asarray(ends[-1]), rads[-1]
            for c in corners[side]:
                c = jnp.asarray(c)
                assert float(segment_distance(e[0], e[1], c, c)) <= r + 1e-9


def test_the_pair_jacobian_is_the_derivative_of_the_pair_clearances():
    """clearance_terms' rows (the closest points' motion, Danskin) against forward-mode
    autodiff through every pair's distance, at random Panda configurations near the other arm
    and the object."""
    from dualarm.robot.link_clearance import clearance_terms, pair_clearances

    pair = arm_pair("spatial")
    chain = pair.arms["right"]
    J0, Jd0 = jnp.zeros((6, chain.n)), jnp.zeros((chain.n, 6))

    @jax.jit
    def both(q, ends, radii):
        w = jnp.ones(len(radii))
        t = clearance_terms(chain, q, J0, Jd0, PALM, ends, radii, w, 0.3, 1.0)
        auto = jax.jacfwd(lambda qq: pair_clearances(*arm_capsules(chain, qq, PALM), ends,
                                                     radii, w))(q)  # fmt: skip
        return t.pairs, t.jacobian, auto.reshape(t.jacobian.shape)

    for seed in range(20):
        _, _, q, ends, radii = _panda_case(seed)
        pairs, jac, auto = both(q, ends, radii)
        np.testing.assert_allclose(np.asarray(jac), np.asarray(auto), atol=1e-8)
        assert np.asarray(pairs).min() < 1.0  # some pairs near


@pytest.mark.skipif(example_robot_data() is None, reason="extra 'models' not installed")
def test_the_mesh_fitted_collision_model_is_the_mujoco_model():
    """``--loop link_geometry=meshes``: every colliding geom of the arms in the plant is one of
    arm_capsules' fitted capsules (the same ends and radius), one per capsule, hand included, and
    each capsule holds its link's published collision mesh at a random configuration."""
    import mujoco

    from dualarm.robot.collision_capsules import body_balls, segment_distance
    from dualarm.robot.loop_mjcf import build_loop_mjcf
    from dualarm.robot.model_chains import compile_model, model_chain
    from dualarm.robot.models import PANDA_MODEL

    pair = arm_pair("spatial-meshes")
    model = mujoco.MjModel.from_xml_string(build_loop_mjcf(pair, {}, DISC))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(7)
    q = {s: c.lower + (c.upper - c.lower) * rng.random(c.n) for s, c in pair.arms.items()}
    for side, chain in pair.arms.items():
        for i in range(chain.n):
            data.qpos[model.joint(f"{side}_j{i + 1}").qposadr[0]] = q[side][i]
    mujoco.mj_forward(model, data)
    bits = {"right": 4, "left": 8}
    for side, chain in pair.arms.items():
        ends, radii = (np.asarray(v) for v in arm_capsules(chain, q[side], pair.hand))
        plant = [g for g in range(model.ngeom) if model.geom_contype[g] == bits[side]]
        assert len(plant) == len(ends) == chain.n + 1  # seven links and the hand
        for g in plant:
            half, axis = model.geom_size[g][1], data.geom_xmat[g].reshape(3, 3)[:, 2]
            seg = np.array([data.geom_xpos[g] - half * axis, data.geom_xpos[g] + half * axis])
            gap = np.minimum(np.abs(ends - seg).max(axis=(1, 2)),
                             np.abs(ends - seg[::-1]).max(axis=(1, 2)))  # fmt: skip
            k = int(np.argmin(gap))
            assert gap[k] < 1e-9 and model.geom_size[g][0] == pytest.approx(radii[k], rel=1e-9)
    urdf_path = example_robot_data(PANDA_MODEL)
    urdf, _ = compile_model(urdf_path)
    chain = model_chain(urdf_path, "panda_link0", "panda_hand_tcp")
    right = pair.arms["right"]
    placed = type(chain)(**{**chain.__dict__, "base": right.base @ chain.base})
    frames = np.asarray(placed.frames(q["right"]))[1:-1]
    ends, radii = (np.asarray(v) for v in arm_capsules(right, q["right"], pair.hand))
    names = [urdf.body(i).name for i in range(urdf.nbody)]
    for body, T in zip(placed.bodies, frames, strict=True):
        vertices = body_balls(urdf, names.index(body))[0]
        if len(vertices) == 0:
            continue
        world = vertices @ T[:3, :3].T + T[:3, 3]
        inside = np.min([segment_distance(world, e[0], e[1]) - r
                         for e, r in zip(ends, radii, strict=True)], axis=0)  # fmt: skip
        assert inside.max() <= 1e-9, body
