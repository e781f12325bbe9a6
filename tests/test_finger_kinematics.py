"""Two-link fingers (issue 27, item 4): the allowed region is exactly the tip's reachable set
under the joint limits, the law (5.3) keeps every fingertip inside it, and bad kinematics are
refused naming the field."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dualarm.errors import ScenarioError
from dualarm.fields.holonomic import constraint_factors, elbow_angle
from dualarm.fingers.model import FingerKinematics
from dualarm.fingers.run import finger_system, run_finger_rows
from dualarm.scenario_files import load_raw
from dualarm.scenario_kind import load_scenario

SCENARIO = "fingers_kinematic"
unit = st.floats(0.0, 1.0)


def _inside_joints(kin: FingerKinematics, p: np.ndarray) -> bool:
    """Inverse kinematics of the tip p with the finger's elbow sign: joints within limits?"""
    l1, l2 = kin.links
    rho = float(np.hypot(*p))
    c = (rho**2 - l1**2 - l2**2) / (2 * l1 * l2)
    if abs(c) >= 1:
        return False
    q2 = math.acos(c) * (1 if kin.middle[0] > 0 else -1)
    q1 = math.atan2(p[1], p[0]) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    lo, hi = kin.base
    q1 = lo + (q1 - lo) % (2 * math.pi)  # the turn of q1 that starts at the range's low end
    return lo < q1 < hi and kin.middle[0] < q2 < kin.middle[1]


@settings(max_examples=80, deadline=None)
@given(finger=st.integers(0, 1), x=unit, y=unit)
def test_the_region_is_the_reachable_set(finger, x, y):
    """A point passes every factor of (5.1), in NumPy and in JAX, exactly when the finger's
    inverse kinematics puts both joints inside their limits."""
    sc = load_scenario(SCENARIO)
    f = sc.fingers[finger]
    kin = f.kinematics
    assert kin is not None
    p = np.array([-0.005 + 0.03 * x, -0.025 + 0.05 * y])
    reachable = _inside_joints(kin, p)
    beta = f.factors(p)
    fs = finger_system(sc)
    beta_jax = np.asarray(constraint_factors(fs, jnp.asarray(p), jnp.eye(2), finger))
    np.testing.assert_allclose(beta_jax, beta, rtol=1e-9, atol=1e-15)
    if np.min(np.abs(beta)) > 1e-12:  # off the boundary, where rounding decides
        assert bool(np.all(beta > 0)) == reachable


@settings(max_examples=40, deadline=None)
@given(finger=st.integers(0, 1), u=unit, v=unit)
def test_every_joint_configuration_is_inside(finger, u, v):
    f = load_scenario(SCENARIO).fingers[finger]
    kin = f.kinematics
    assert kin is not None
    (a, b), (c, d) = kin.base, kin.middle
    s, t = 0.01 + 0.98 * u, 0.01 + 0.98 * v
    assert np.all(f.factors(kin.tip(a + s * (b - a), c + t * (d - c))) > 0)


def test_the_elbow_angle_has_its_derivative():
    links = jnp.array([0.012, 0.010, 1.0])
    for rho in (0.0135, 0.017, 0.021):
        exact = float(jax.grad(elbow_angle, argnums=1)(links, jnp.float64(rho)))
        h = 1e-7
        fd = (float(elbow_angle(links, rho + h)) - float(elbow_angle(links, rho - h))) / (2 * h)
        assert exact == pytest.approx(fd, rel=1e-6)


@pytest.mark.slow  # a batch kernel of its own (≈ 5 s cold); the 1000-start study is committed
def test_fingers_stay_inside_and_arrive_from_random_starts():
    """32 starts drawn over the joints' limits (studies/finger_workspaces.py, which runs
    1000): every run converges and no margin ever reaches 0."""
    raw = load_raw(SCENARIO)
    base = load_scenario(raw)
    rng = np.random.default_rng(5)
    scenarios = []
    for _ in range(32):
        fingers = []
        for spec, f in zip(raw["fingers"], base.fingers, strict=True):
            kin = f.kinematics
            (a, b), (c, d) = kin.base, kin.middle
            s, t = 0.01 + 0.98 * rng.random(2)
            fingers.append({**spec, "start": kin.tip(a + s * (b - a), c + t * (d - c)).tolist()})
        scenarios.append(load_scenario({**raw, "fingers": fingers}))
    out = run_finger_rows(scenarios, 32)
    assert np.all(out["position_error"] <= base.stop.position_tol)
    assert np.all(out["min_margin"] > 0)


@pytest.mark.parametrize(
    ("change", "field", "message"),
    [
        ({"middle": [-0.2, 1.0]}, "kinematics: middle", "inside (0, pi)"),
        ({"base": [0.5, 0.1]}, "kinematics: base", "lower end"),
        ({"links": [0.0, 0.01]}, "kinematics.links", "greater than 0"),
    ],
)
def test_bad_kinematics_are_refused_naming_the_field(change, field, message):
    raw = load_raw(SCENARIO)
    spec = raw["fingers"][0]
    spec["kinematics"] = {**spec["kinematics"], **change}
    with pytest.raises(ScenarioError) as err:
        load_scenario(raw)
    shown = f"{err.value.field}: {err.value.message}"  # as the command line prints it
    assert shown.startswith("fingers.index.") and field in shown and message in shown


def test_a_given_band_must_agree_with_the_kinematics():
    raw = load_raw(SCENARIO)
    raw["fingers"][0]["d_min"] = 0.011
    with pytest.raises(ScenarioError, match="d_min: derived from kinematics") as err:
        load_scenario(raw)
    assert err.value.field == "fingers.index"
    shown = load_scenario(SCENARIO).model_dump()  # what `dualarm show` prints loads again
    assert load_scenario(shown).fingers[0].region == load_scenario(SCENARIO).fingers[0].region
