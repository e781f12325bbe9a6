"""The registered ``box`` (dualarm.fields.shapes.box): its d(q, K)² against dense samples of
the core's boundary, the autodiff gradient of log β against finite differences, rotation
invariance, the sharp and the fully rounded box (the circle and the capsule), outlines,
validation through the scenario loader and a short run past it."""

from __future__ import annotations

import tomllib
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from dualarm.errors import ScenarioError
from dualarm.fields.obstacles import (
    ShapeSet,
    evenly_spaced,
    overlap_depth,
    shape_class,
    shape_clearances,
    shape_log_and_grad,
    shape_names,
)
from dualarm.native import unavailable_reason
from dualarm.scenario_files import load_raw, scenario_to_toml
from dualarm.scenario_kind import load_scenario
from dualarm.simulation import simulate
from dualarm.viz.obstacle_outlines import obstacle_extent, shape_outlines

FD_STEP = 1e-6
log_grad_j = jax.jit(shape_log_and_grad)
coord = st.floats(-1.0, 1.0, allow_nan=False)
point = st.tuples(coord, coord)
side = st.floats(0.02, 1.0)
angle = st.floats(-4.0, 4.0)
rounding = st.floats(0.0, 1.0)  # as a fraction of the largest radius allowed


def box(center=(0.0, 0.45), size=(0.4, 0.1), angle=0.0, radius=0.0, name="crate") -> dict:
    return {"name": name, "shape": "box", "center": list(center), "size": list(size),
            "angle": angle, "radius": radius}  # fmt: skip


def model(**kw):
    return shape_class("box").model_validate(box(**kw))


def fig4_with(*obstacles: dict) -> dict[str, Any]:
    raw = load_raw("fig4")
    raw["obstacles"] = [raw["obstacles"][0], *obstacles]
    return raw


def core_corners(center, size, angle, radius) -> np.ndarray:
    """K's four corners in the world frame, counter-clockwise (no use of the module's maths)."""
    hx, hy = size[0] / 2 - radius, size[1] / 2 - radius
    u = np.array([np.cos(angle), np.sin(angle)])
    v = np.array([-np.sin(angle), np.cos(angle)])
    c = np.asarray(center, float)
    return np.array([c + hx * u + hy * v, c - hx * u + hy * v, c - hx * u - hy * v,
                     c + hx * u - hy * v])  # fmt: skip


def boundary_oracle(q, center, size, angle, radius) -> tuple[float, bool]:
    """(distance from q to K's boundary by minimising over 4 × 20001 points of it, whether q
    is in K by the sides' cross products: K is convex and counter-clockwise)."""
    corners = core_corners(center, size, angle, radius)
    t = np.linspace(0.0, 1.0, 20001)[:, None]
    q = np.asarray(q, float)
    best, inside = np.inf, True
    for k in range(4):
        a, b = corners[k], corners[(k + 1) % 4]
        pts = a + t * (b - a)
        best = min(best, float(np.sqrt(np.min(np.sum((pts - q) ** 2, axis=1)))))
        edge, to_q = b - a, q - a
        inside &= bool(edge[0] * to_q[1] - edge[1] * to_q[0] >= 0)
    if min(size) / 2 - radius <= 0:  # K a segment or a point (a stadium, a circle): no interior
        inside = best == 0.0
    return best, inside


# --------------------------------------------------------------------------------------------
# The factor and its gradient


@settings(max_examples=40, deadline=None)
@given(q=point, c=point, w=side, h=side, th=angle, f=rounding, r_i=st.floats(0.0, 0.1))
def test_box_distance_matches_dense_boundary_samples(q, c, w, h, th, f, r_i):
    r = f * min(w, h) / 2
    ob = model(center=c, size=(w, h), angle=th, radius=r)
    d_boundary, inside = boundary_oracle(q, c, (w, h), th, r)
    d_sq = float(ob.core_distance_sq(ob.parameters(), np.asarray(q), np))
    expected = 0.0 if inside else d_boundary
    assert np.sqrt(d_sq) == pytest.approx(expected, abs=1e-4)  # sample spacing ≤ 1e-4
    signed = -d_boundary if inside else d_boundary  # clearance: signed inside K as well
    assert float(ob.clearance(q, r_i)) == pytest.approx(signed - r - r_i, abs=1e-4)
    if abs(signed - r - r_i) > 1e-4:  # off the boundary: inside exactly where β ≤ 0
        assert bool(ob.contains(q, r_i)) == (signed - r - r_i < 0)


@settings(max_examples=25, deadline=None)
@given(q=point, c=point, w=side, h=side, th=angle, f=rounding, r_i=st.floats(0.0, 0.1))
def test_log_factor_gradient_matches_finite_differences(q, c, w, h, th, f, r_i):
    r = f * min(w, h) / 2
    ob = model(center=c, size=(w, h), angle=th, radius=r)
    assume(float(ob.clearance(q, r_i)) > 0.02)
    shapes = ShapeSet.of([ob])
    Q, radius = jnp.asarray([q]), jnp.asarray([r_i])
    value, grad = log_grad_j(shapes, Q, radius)
    beta = float(ob.core_distance_sq(ob.parameters(), np.asarray(q), np)) - (r_i + r) ** 2
    assert float(value[0]) == pytest.approx(np.log(beta), rel=1e-9, abs=1e-12)
    fd = []
    for k in range(2):
        e = np.zeros(2)
        e[k] = FD_STEP
        up, down = log_grad_j(shapes, Q + e, radius)[0], log_grad_j(shapes, Q - e, radius)[0]
        fd.append(float((up - down)[0]) / (2 * FD_STEP))
    # second order except across the lines through K's sides, where d² is only C¹ (its second
    # derivative jumps by ≤ 2): there the error is ≤ FD_STEP/β (the capsule's allowance)
    np.testing.assert_allclose(np.asarray(grad[0]), fd, rtol=1e-5, atol=1e-7 + FD_STEP / beta)
    assert np.all(np.isfinite(np.asarray(grad)))


def test_gradient_is_finite_and_zero_inside_and_on_the_axes():
    """No NaN from abs or maximum: on the box's axes, at a sharp corner's diagonal, inside K."""
    ob = model(center=(0.2, -0.1), size=(0.4, 0.2), angle=0.3)
    p = {k: jnp.asarray(v) for k, v in ob.parameters().items()}
    d_sq = jax.jit(jax.grad(lambda q: ob.core_distance_sq(p, q, jnp)))
    for q in ([0.2, -0.1], [0.25, -0.08], ob.outline()[0], [0.2 + 0.5 * np.cos(0.3), -0.1]):
        g = np.asarray(d_sq(jnp.asarray(q, float)))
        assert np.all(np.isfinite(g))
    np.testing.assert_array_equal(np.asarray(d_sq(jnp.asarray([0.2, -0.1]))), 0.0)


@settings(max_examples=20, deadline=None)
@given(q=point, c=point, w=side, h=side, th=angle, f=rounding, turn=angle)
def test_rotating_point_and_box_together_changes_nothing(q, c, w, h, th, f, turn):
    r = f * min(w, h) / 2
    R = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
    one = model(center=c, size=(w, h), angle=th, radius=r)
    two = model(center=tuple(R @ c), size=(w, h), angle=th + turn, radius=r)
    qq = R @ np.asarray(q)
    assert float(two.core_distance_sq(two.parameters(), qq, np)) == pytest.approx(
        float(one.core_distance_sq(one.parameters(), np.asarray(q), np)), rel=1e-9, abs=1e-12
    )
    assert float(two.clearance(qq)) == pytest.approx(float(one.clearance(q)), abs=1e-12)
    assume(float(one.clearance(q)) > 0.01)
    g1 = log_grad_j(ShapeSet.of([one]), jnp.asarray([q]), jnp.zeros(1))[1][0]
    g2 = log_grad_j(ShapeSet.of([two]), jnp.asarray([qq]), jnp.zeros(1))[1][0]
    np.testing.assert_allclose(np.asarray(g2), R @ np.asarray(g1), rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(two.outline(), one.outline() @ R.T, atol=1e-12)


# --------------------------------------------------------------------------------------------
# Sharp and fully rounded boxes


def test_fully_rounded_square_is_the_circle_and_rectangle_the_capsule():
    rng = np.random.default_rng(3)
    q = rng.uniform(-1.0, 1.0, size=(200, 2))
    square = model(center=(0.1, 0.2), size=(0.3, 0.3), angle=0.7, radius=0.15)
    circle = shape_class("circle").model_validate(
        {"name": "c", "center": [0.1, 0.2], "radius": 0.15}
    )
    np.testing.assert_allclose(
        square.core_distance_sq(square.parameters(), q),
        circle.core_distance_sq(circle.parameters(), q),
        rtol=1e-12, atol=1e-15,
    )  # fmt: skip
    np.testing.assert_allclose(square.clearance(q, 0.01), circle.clearance(q, 0.01), atol=1e-12)
    stadium = model(center=(0.1, 0.2), size=(0.5, 0.2), angle=np.pi / 2, radius=0.1)
    cap = shape_class("capsule").model_validate(
        {"name": "k", "shape": "capsule", "a": [0.1, 0.05], "b": [0.1, 0.35], "radius": 0.1}
    )
    np.testing.assert_allclose(
        stadium.core_distance_sq(stadium.parameters(), q),
        cap.core_distance_sq(cap.parameters(), q),
        rtol=1e-9, atol=1e-14,
    )  # fmt: skip
    np.testing.assert_allclose(stadium.bounding_circle()[1], cap.bounding_circle()[1])


@pytest.mark.parametrize("radius", [0.0, 0.02, 0.05])
def test_outline_is_closed_on_the_boundary_and_inside_the_bounding_circle(radius):
    ob = model(center=(0.3, -0.2), size=(0.4, 0.1), angle=0.4, radius=radius)
    poly = ob.outline()
    assert np.array_equal(poly[0], poly[-1])
    assert np.all(np.linalg.norm(np.diff(poly, axis=0), axis=1) > 0)  # no point twice
    if radius == 0:
        assert len(poly) == 5  # the four corners, closed
    np.testing.assert_allclose(ob.clearance(poly), 0.0, atol=1e-12)  # vertices on it
    dense = evenly_spaced(poly, 512)  # sides exact, arcs by chords (inside)
    assert np.all(ob.clearance(dense) <= 1e-12)
    assert np.all(ob.clearance(dense) > -radius * (1 - np.cos(np.pi / 2 / 23)) - 1e-12)
    centre, r = ob.bounding_circle()
    reach = np.linalg.norm(poly - centre, axis=1)
    assert reach.max() == pytest.approx(r, rel=1e-4) and np.all(reach <= r + 1e-12)  # tight
    # counter-clockwise, with the box's area
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))
    exact = 0.4 * 0.1 - (4 - np.pi) * radius**2
    assert area == pytest.approx(exact, rel=2e-3)


def test_sharp_box_field_clearance_and_sensing_with_zero_radius():
    """radius = 0 where the arrays read p["radius"]: shape_radii, the sensed factor, clearance."""
    sc = load_scenario(fig4_with(box()), {"field.sensing_radius": 0.3})
    sharp = sc.obstacles[1]
    assert sharp.kind == "box" and sharp.radius == 0.0
    shapes = ShapeSet.of(sc.obstacles)
    assert shapes is not None and len(shapes) == 1
    Q = jnp.asarray([[0.0, 0.6], [0.3, 0.45], [0.5, 0.8]])
    r = jnp.asarray([0.01, 0.0, 0.02])
    np.testing.assert_allclose(
        np.asarray(shape_clearances(shapes, Q, r))[:, 0], sharp.clearance(np.asarray(Q), r),
        atol=1e-12,
    )  # fmt: skip
    value, grad = log_grad_j(shapes, Q, r, 0.3)
    assert np.all(np.isfinite(np.asarray(value))) and np.all(np.isfinite(np.asarray(grad)))
    np.testing.assert_array_equal(np.asarray(grad[2]), 0.0)  # beyond sensing: clipped
    assert bool(sharp.contains([0.0, 0.45])) and bool(sharp.contains([0.2, 0.5]))  # on it
    assert not bool(sharp.contains([0.2 + 1e-9, 0.5]))


# --------------------------------------------------------------------------------------------
# Validation through the scenario loader


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        ({"size": [0.0, 0.1]}, "obstacles.crate.size.0", "greater than 0"),
        ({"size": [0.4, -0.1]}, "obstacles.crate.size.1", "greater than 0"),
        ({"size": [0.4]}, "obstacles.crate.size", "expected [width, height]"),
        ({"size": 0.4}, "obstacles.crate.size", "expected [width, height]"),
        ({"radius": 0.06}, "obstacles.crate.radius", "give radius ≤ 0.05"),
        ({"radius": -0.01}, "obstacles.crate.radius", "greater than or equal to 0"),
        ({"size": [float("nan"), 0.1]}, "obstacles.crate.size.0", "NaN"),
        ({"angle": float("nan")}, "obstacles.crate.angle", "NaN"),
        ({"radius": float("inf")}, "obstacles.crate.radius", "within"),
        ({"angle": True}, "obstacles.crate.angle", "boolean"),
        ({"colour": "red"}, "obstacles.crate.colour", "unknown field"),
        ({"center": [0.0, 0.45, 0.1]}, "obstacles.crate.center", "expected [x, y]"),
    ],
)
def test_bad_boxes_are_refused_by_name(change, field, words):
    with pytest.raises(ScenarioError) as err:
        load_scenario(fig4_with({**box(), **change}))
    assert err.value.field == field, err.value
    assert words in err.value.message, err.value


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        ({"agents.leader.start": [0.0, 0.45, 0.0]}, "agents.leader.start", "obstacles.crate"),
        ({"agents.leader.start": [0.19, 0.49, 0.0]}, "agents.leader.start", "obstacles.crate"),
        ({"agents.follower.radius": 0.02, "agents.follower.start": [0.0, 0.515, 0.0]},
         "agents.follower.start", "obstacles.crate"),
        ({"agents.leader.goal": [0.1, 0.45, 0.0]}, "scenario", "agents.leader.goal lies inside"),
        ({"obstacles.crate.center": [0.0, 0.12]}, "obstacles.crate", "overlaps obstacle 'object'"),
    ],
)  # fmt: skip
def test_starts_goals_and_overlaps_in_a_box_are_refused(change, field, words):
    with pytest.raises(ScenarioError) as err:
        load_scenario(fig4_with(box()), change)
    assert err.value.field == field, err.value
    assert words in err.value.message, err.value


def test_rounded_corner_leaves_its_corner_free():
    rounded = fig4_with(box(radius=0.05))
    corner = {"agents.leader.start": [0.195, 0.495, 0.0]}  # in the sharp box, not the rounded
    load_scenario(rounded, corner)
    with pytest.raises(ScenarioError, match="obstacles.crate"):
        load_scenario(fig4_with(box()), corner)


def test_boxes_overlapping_boxes_and_capsules_are_refused():
    far = box(center=(0.0, 0.8), name="lid")
    load_scenario(fig4_with(box(), far))
    crossing = box(center=(0.0, 0.45), size=(0.05, 0.3), name="lid")  # a sharp cross
    with pytest.raises(ScenarioError, match="overlaps obstacle 'crate'"):
        load_scenario(fig4_with(box(), crossing))
    inner = box(center=(0.05, 0.45), size=(0.1, 0.05), name="lid")  # wholly inside
    with pytest.raises(ScenarioError, match="overlaps obstacle"):
        load_scenario(fig4_with(box(), inner))
    assert overlap_depth(model(), shape_class("box").model_validate(inner)) > 0
    rod = {"name": "rod", "shape": "capsule", "a": [-0.1, 0.3], "b": [0.1, 0.6], "radius": 0.01}
    with pytest.raises(ScenarioError, match="overlaps obstacle"):
        load_scenario(fig4_with(box(), rod))


# --------------------------------------------------------------------------------------------
# Registry, stored TOML, drawing, a run


def test_box_is_registered_stored_and_drawn():
    assert "box" in shape_names()
    sc = load_scenario(fig4_with(box(angle="pi/8", radius=0.02)))
    again = load_scenario(tomllib.loads(scenario_to_toml(sc)))
    assert again.obstacles == sc.obstacles
    ((xs, ys, name),) = shape_outlines(sc.obstacles)
    assert name == "crate" and xs[0] == xs[-1] and ys[0] == ys[-1]
    (_, box_x), (_, box_y) = obstacle_extent(sc.obstacles)
    assert box_x[0] <= xs.min() and xs.max() <= box_x[1]
    assert box_y[0] <= ys.min() and ys.max() <= box_y[1]


@pytest.fixture(scope="module")
def box_run():
    raw = fig4_with(box(center=(0.0, 0.4), angle=0.3, radius=0.02))
    return load_scenario(raw, {"solver.t_max": 0.3})


@pytest.mark.slow  # the default run covers boxes end to end in test_modulated_law (cluttered)
def test_run_past_a_box_keeps_clear_of_it(box_run):
    traj = simulate(box_run, evaluation="array")
    gap = traj.data.clearance.sel(other="crate").values
    assert np.all(gap > 0) and np.all(np.isfinite(traj.data.x.values))


@pytest.mark.slow
def test_box_runs_native_like_array(box_run):
    if unavailable_reason():
        pytest.skip(unavailable_reason())
    ref = simulate(box_run, evaluation="array").data
    other = simulate(box_run, evaluation="native").data
    assert other.attrs["evaluation"] == "native"  # no fallback: abs, max are generated
    common = np.intersect1d(other.time.values, ref.time.values)
    assert len(common) > 20
    for v in ("x", "y", "theta"):
        np.testing.assert_allclose(
            other[v].sel(time=common).values, ref[v].sel(time=common).values, atol=1e-10
        )
