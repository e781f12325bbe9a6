"""Obstacle shapes as registered types (dualarm.fields.obstacles): the capsule's (3.4) factor
and its autodiff gradient against finite differences, a == b as the circle, runs past a
capsule, validation, and a throwaway shape registered from outside the package."""

from __future__ import annotations

import tomllib
from typing import Any, ClassVar, Literal

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from dualarm.cli import app
from dualarm.end_effectors.assemble import assemble_system
from dualarm.errors import ScenarioError
from dualarm.fields.dipolar import navigation_function, own_gradients, own_gradients_autodiff
from dualarm.fields.holonomic import finger_navigation_function
from dualarm.fields.obstacles import (
    Length,
    ObstacleShape,
    Point,
    ShapeSet,
    register_shape,
    shape_class,
    shape_clearances,
    shape_log_and_grad,
    shape_names,
    unregister_shape,
)
from dualarm.fingers.run import finger_system
from dualarm.laws.gradient import finger_velocities
from dualarm.native import unavailable_reason
from dualarm.scenario_files import load_raw, scenario_to_toml
from dualarm.scenario_kind import load_scenario
from dualarm.simulation import simulate
from dualarm.viz.obstacle_outlines import shape_outlines

FD_STEP = 1e-6
own_j = jax.jit(own_gradients)
auto_j = jax.jit(own_gradients_autodiff)
nav_j = jax.jit(navigation_function, static_argnums=2)
log_grad_j = jax.jit(shape_log_and_grad)
coord = st.floats(-1.0, 1.0, allow_nan=False)
point = st.tuples(coord, coord)


def capsule(a, b, radius, name="link") -> dict[str, Any]:
    return {"name": name, "shape": "capsule", "a": list(a), "b": list(b), "radius": radius}


def with_obstacles(name: str, obstacles: list[dict], **overrides) -> dict[str, Any]:
    raw = load_raw(name)
    raw["obstacles"] = obstacles
    raw.update(overrides)
    return raw


def segment_distance_sq(q, a, b) -> float:
    """d(q, ab)² by minimising over a fine grid of the segment (an independent oracle)."""
    t = np.linspace(0.0, 1.0, 200001)[:, None]
    pts = np.asarray(a) + t * (np.asarray(b) - np.asarray(a))
    return float(np.min(np.sum((pts - np.asarray(q)) ** 2, axis=1)))


# --------------------------------------------------------------------------------------------
# The capsule's factor and gradient


@settings(max_examples=40, deadline=None)
@given(q=point, a=point, b=point, r=st.floats(0.01, 0.3), r_i=st.floats(0.0, 0.1))
def test_capsule_distance_and_gradient_match_oracles(q, a, b, r, r_i):
    cap = shape_class("capsule").model_validate(capsule(a, b, r))
    p = cap.parameters()
    assert abs(cap.core_distance_sq(p, np.asarray(q), np) - segment_distance_sq(q, a, b)) < 1e-8
    assume(cap.clearance(q, r_i) > 0.02)
    shapes = ShapeSet.of([cap])
    Q, radius = jnp.asarray([q]), jnp.asarray([r_i])
    value, grad = log_grad_j(shapes, Q, radius)
    fd = []
    for k in range(2):
        e = np.zeros(2)
        e[k] = FD_STEP
        up = log_grad_j(shapes, Q + e, radius)[0]
        down = log_grad_j(shapes, Q - e, radius)[0]
        fd.append(float((up - down)[0]) / (2 * FD_STEP))
    beta = segment_distance_sq(q, a, b) - (r_i + r) ** 2
    assert float(value[0]) == pytest.approx(np.log(beta), rel=1e-6, abs=1e-8)
    # central differences are second order except across the planes through a and b normal
    # to the segment, where d² is only C¹ (its second derivative jumps by ≤ 2): there the
    # error is ≤ FD_STEP/β, the size of the kink (docs/scenarios.md, "Obstacle shapes")
    np.testing.assert_allclose(np.asarray(grad[0]), fd, rtol=1e-5, atol=1e-7 + FD_STEP / beta)


@pytest.fixture(scope="module")
def arm_link():
    return load_scenario("arm_link")


@settings(max_examples=25, deadline=None)
@given(p0=point, p1=point, th=st.tuples(coord, coord))
def test_field_with_capsule_gradient_by_hand_equals_autodiff_and_fd(arm_link, p0, p1, th):
    sys = jax.tree.map(jnp.asarray, assemble_system(arm_link))
    P = np.array([[p0[0], p0[1], 3 * th[0]], [p1[0], p1[1], 3 * th[1]]])
    clear = np.asarray(shape_clearances(sys.shapes, jnp.asarray(P[:, :2]), sys.radius))
    assume(clear.min() > 0.02 and np.hypot(*P[:, :2].T).min() > 0.15)
    assume(np.hypot(*(P[0, :2] - P[1, :2])) > 0.05)
    mine, oracle = own_j(sys, jnp.asarray(P)), auto_j(sys, jnp.asarray(P))
    np.testing.assert_allclose(mine.log_b, oracle.log_b, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(mine.bracket, oracle.bracket, rtol=1e-8, atol=1e-10)
    for i in range(2):
        fd = []
        for k in range(3):
            e = np.zeros_like(P)
            e[i, k] = FD_STEP
            up = nav_j(sys, jnp.asarray(P + e), i)
            down = nav_j(sys, jnp.asarray(P - e), i)
            fd.append(float(up - down) / (2 * FD_STEP))
        np.testing.assert_allclose(np.asarray(mine.grad[i]), fd, rtol=1e-4, atol=1e-8)


# --------------------------------------------------------------------------------------------
# Runs


@pytest.mark.slow  # 10 s cold; the capsule factor against its oracles stays in the default run
def test_degenerate_capsule_is_the_circle_over_a_whole_run():
    base = load_scenario("fig4", {"solver.t_max": 0.4})
    raw = with_obstacles("fig4", [capsule((0.0, 0.0), (0.0, 0.0), 0.1, name="object")])
    degenerate = load_scenario(raw, {"solver.t_max": 0.4})
    a, b = simulate(base, evaluation="array"), simulate(degenerate, evaluation="array")
    assert a.data.sizes["time"] == b.data.sizes["time"] > 300
    for v in ("x", "y", "theta", "clearance"):
        np.testing.assert_allclose(a.data[v].values, b.data[v].values, rtol=0, atol=1e-9)


@pytest.fixture(scope="module")
def arm_link_run(arm_link):
    return simulate(load_scenario("arm_link", {"solver.t_max": 0.5}), evaluation="array")


def test_run_past_the_capsule_keeps_clear_of_it(arm_link_run):
    gap = arm_link_run.data.clearance.sel(other="link").values  # (time, agent); passed by 0.1 s
    assert np.all(gap > 0)
    assert gap.min() < 0.1  # it does pass the link, not far around it
    assert arm_link_run.data.clearance.sel(other="object").values.min() > 0


@pytest.mark.slow
@pytest.mark.parametrize("evaluation", ["elementwise", "native"])
def test_capsule_runs_elementwise_and_native_like_array(arm_link_run, evaluation):
    if evaluation == "native" and unavailable_reason():
        pytest.skip(unavailable_reason())
    other = simulate(load_scenario("arm_link", {"solver.t_max": 0.5}), evaluation=evaluation)
    assert other.data.attrs["evaluation"] == evaluation
    ref = arm_link_run.data
    common = np.intersect1d(other.data.time.values, ref.time.values)  # native adds rows
    assert len(common) > 50 and common[-1] == ref.time.values[-1]
    for v in ("x", "y", "theta"):
        mine, theirs = other.data[v].sel(time=common), ref[v].sel(time=common)
        np.testing.assert_allclose(mine.values, theirs.values, rtol=0, atol=1e-8)


def test_capsule_survives_the_stored_toml(arm_link):
    again = load_scenario(tomllib.loads(scenario_to_toml(arm_link)))
    assert again.obstacles == arm_link.obstacles
    text = scenario_to_toml(load_scenario("fig4"))
    assert "shape" not in text  # circles are written as before shapes existed


# --------------------------------------------------------------------------------------------
# Validation


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        ({"agents.leader.start": [0.0, 0.36, 0.0]}, "agents.leader.start", "obstacles.link"),
        ({"agents.leader.goal": [0.3, 0.36, 0.0]}, "scenario", "agents.leader.goal lies inside"),
        ({"obstacles.link.shape": "cone"}, "obstacles.link.shape", "one of box, capsule, circle"),
        ({"obstacles.link.a": [0.0, 0.3, 0.2]}, "obstacles.link", "b: has 2 coordinates"),
        ({"obstacles.link.a": [0, 0, 1], "obstacles.link.b": [0, 0, 2]}, "obstacles.link", "2D"),
        ({"obstacles.link.b": [0.0, "x"]}, "obstacles.link.b.1", ""),
        ({"obstacles.link.radius": -1.0}, "obstacles.link.radius", "greater than 0"),
        ({"obstacles.link.b": [0.0, 0.1]}, "obstacles.link", "overlaps obstacle 'object'"),
    ],
)
def test_bad_capsules_are_refused_by_name(change, field, words):
    with pytest.raises(ScenarioError) as err:
        load_scenario("arm_link", change)
    assert err.value.field == field, err.value
    assert words in err.value.message


def test_missing_capsule_end_and_cli_exit_status(tmp_path):
    raw = with_obstacles("fig4", [{"name": "link", "shape": "capsule", "a": [0, 1], "radius": 1}])
    with pytest.raises(ScenarioError) as err:
        load_scenario(raw)
    assert (err.value.field, err.value.message) == ("obstacles.link.b", "required field is missing")
    res = CliRunner().invoke(app, ["run", "arm_link", "--set", "agents.leader.start=[0,0.36,0]"])
    assert res.exit_code == 2 and "obstacles.link" in res.output and "Traceback" not in res.output


def test_two_capsules_overlap_checked_apart_and_crossing():
    apart = [capsule((-1, 0.5), (1, 0.5), 0.05, "a"), capsule((-1, 0.62), (1, 0.62), 0.05, "b")]
    load_scenario(with_obstacles("fig4", apart))
    crossing = [capsule((-1, 0.5), (1, 0.5), 0.05, "a"), capsule((0, 0.3), (0, 0.7), 0.05, "b")]
    with pytest.raises(ScenarioError, match="overlaps obstacle 'a'"):
        load_scenario(with_obstacles("fig4", crossing))


# --------------------------------------------------------------------------------------------
# A shape from outside the package: one class, registered, and everything works


class Box(ObstacleShape):
    """An axis-aligned square of half side ``half`` grown by ``radius`` (a rounded square)."""

    kind: ClassVar[str] = "test_box"
    shape: Literal["test_box"]
    center: Point
    half: Length
    radius: Length

    def parameters(self):
        return {
            "center": np.asarray(self.center, float),
            "half": np.float64(self.half),
            "radius": np.float64(self.radius),
        }

    @staticmethod
    def core_distance_sq(p, q, xp=np):
        return xp.sum(xp.maximum(xp.abs(q - p["center"]) - p["half"], 0.0) ** 2, axis=-1)

    def outline(self, n: int = 96):
        c, h = np.asarray(self.center), self.half + self.radius
        return c + h * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]], float)

    def bounding_circle(self):
        return np.asarray(self.center, float), float(np.sqrt(2) * self.half + self.radius)


@pytest.fixture
def box_shape():
    register_shape(Box)
    yield Box
    unregister_shape(Box.kind)


def test_a_registered_throwaway_shape_loads_runs_and_draws(box_shape):
    box = {"name": "crate", "shape": "test_box", "center": [0.0, 0.45], "half": 0.1, "radius": 0.02}
    raw = with_obstacles("fig4", [load_raw("fig4")["obstacles"][0], box])
    sc = load_scenario(raw)
    assert "test_box" in shape_names() and shape_class("test_box") is Box
    sys = jax.tree.map(jnp.asarray, assemble_system(sc))
    P = jnp.asarray([[0.3, 0.5, 0.2], [-0.2, 0.7, -1.0]])
    np.testing.assert_allclose(own_j(sys, P).bracket, auto_j(sys, P).bracket, rtol=1e-9)
    with pytest.raises(ScenarioError, match="obstacles.crate"):
        load_scenario(raw, {"agents.leader.start": [0.05, 0.5, 0.0]})
    traj = simulate(sc.model_copy(update={"solver": sc.solver.model_copy(update={"t_max": 0.2})}))
    assert np.all(traj.data.clearance.sel(other="crate").values > 0)
    ((xs, ys, name),) = shape_outlines(sc.obstacles)
    assert name == "crate" and xs.max() == pytest.approx(0.12)


def test_registering_needs_a_kind_and_no_duplicates():
    class Nameless(ObstacleShape):
        pass

    with pytest.raises(TypeError, match="kind"):
        register_shape(Nameless)

    class Other(Box):
        kind: ClassVar[str] = "capsule"

    with pytest.raises(ValueError, match="already registered"):
        register_shape(Other)
    assert shape_class("capsule").__name__ == "Capsule"


def test_circle_by_autodiff_equals_the_closed_form():
    """The registry's circle (autodiff) against the fast path it does not replace."""
    sc = load_scenario("fig4")
    sys = assemble_system(sc)
    via_registry = sys._replace(
        obstacle_center=np.zeros((0, 2)), obstacle_radius=np.zeros(0),
        shapes=ShapeSet({"circle": {"center": np.zeros((1, 2)), "radius": np.array([0.1])}}),
    )  # fmt: skip
    P = jnp.asarray([[0.3, 0.5, 0.2], [-0.2, 0.7, -1.0]])
    a, b = own_j(sys, P), own_j(via_registry, P)
    np.testing.assert_allclose(a.log_b, b.log_b, rtol=1e-13)
    np.testing.assert_allclose(a.bracket, b.bracket, rtol=1e-12)


# --------------------------------------------------------------------------------------------
# Fingertips (Chapter 5): obstacle shapes in the hand frame, 2D and 3D

RIDGE = {"name": "ridge", "shape": "capsule", "a": [0.013, -0.002], "b": [0.013, 0.004],
         "radius": 0.001}  # fmt: skip


def finger_raw(obstacles=(RIDGE,), **finger) -> dict[str, Any]:
    tip = {"name": "thumb", "start": [0.008, 0.004], "goal": [0.018, 0.006], "d_min": 0.005,
           "d_max": 0.025, "span": "pi/3", "center": 0.0, **finger}  # fmt: skip
    return {"kind": "fingers", "name": "ridge", "hand": {"position": [0.0, 0.0], "heading": 0.3},
            "field": {"k": 6.0, "K": 1e-3}, "fingers": [tip], "obstacles": list(obstacles),
            "solver": {"t_max": 6.0, "dt": 0.01, "record_dt": 0.02, "dt_max": 0.01}}  # fmt: skip


def finger_raw_3d() -> dict[str, Any]:
    raw = load_raw("fig12")
    raw["fingers"][0]["goal"] = [0.004, 0.0, 0.015]
    link = {"name": "rod", "shape": "capsule", "a": [-0.004, 0.002, 0.012],
            "b": [0.006, 0.002, 0.012], "radius": 0.0015}  # fmt: skip
    raw["obstacles"] = [link]
    return raw


@pytest.mark.parametrize("make", [finger_raw, finger_raw_3d], ids=["2d", "3d"])
def test_finger_field_with_capsule_gradient_matches_fd(make):
    sc = load_scenario(make())
    fs = finger_system(sc)
    phi = jax.jit(finger_navigation_function, static_argnums=3)
    velocities = jax.jit(finger_velocities)
    R0 = jnp.asarray(sc.hand.rotation())
    start = np.asarray(sc.fingers[0].start, float)
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(20):
        r = start + rng.normal(scale=0.002, size=start.shape)
        if not np.isfinite(float(phi(fs, jnp.asarray(r), R0, 0))):
            continue
        grad = -np.asarray(velocities(fs, jnp.asarray(r)[None], R0))[0] / float(fs.K[0])
        fd = [
            float(phi(fs, jnp.asarray(r + e), R0, 0) - phi(fs, jnp.asarray(r - e), R0, 0))
            / (2 * FD_STEP * 1e-2)
            for e in np.eye(len(r)) * FD_STEP * 1e-2
        ]
        np.testing.assert_allclose(grad, fd, rtol=1e-4, atol=1e-6 * np.abs(fd).max())
        checked += 1
    assert checked >= 10


def test_finger_passes_the_capsule_and_keeps_clear():
    traj = simulate(load_scenario(finger_raw()))
    gap = traj.data.margin.sel(constraint="ridge").values  # (time, finger)
    assert np.all(gap > 0) and gap.min() < 0.002
    assert traj.summary()["min_margin"]["ridge"] == pytest.approx(gap.min())


@pytest.mark.parametrize(
    ("raw", "words"),
    [
        (
            finger_raw(start=[0.013, 0.0]),
            "fingers.thumb.start: finger 'thumb' starts inside or on obstacle obstacles.ridge",
        ),
        (
            finger_raw(goal=[0.013, 0.001]),
            "fingers.thumb.goal: lies inside obstacle obstacles.ridge",
        ),
        (finger_raw([{**RIDGE, "a": [0.0, 0.0, 0.01], "b": [0, 0, 0.02]}]), "hand is 2D"),
        (finger_raw([RIDGE, {**RIDGE, "name": "twin"}]), "overlaps obstacle 'ridge'"),
    ],
)
def test_bad_finger_obstacles_are_refused(raw, words):
    with pytest.raises(ScenarioError) as err:
        load_scenario(raw)
    assert words in f"{err.value.field}: {err.value.message}"
