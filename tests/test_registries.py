"""Laws and scenario kinds are registered types: a new one is one module that registers itself,
and everything that names laws or kinds (loading, simulate, --law, branch names, titles,
saved runs, sweeps) then knows it."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
import xarray as xr
from pydantic import Field

import dualarm as da
from dualarm.end_effectors.trajectory import Trajectory
from dualarm.errors import ScenarioError
from dualarm.fields.dipolar import own_gradients
from dualarm.laws.heading import desired_heading
from dualarm.laws.registry import (
    Law,
    LawOutput,
    branch_name,
    law_aliases,
    law_named,
    law_names,
    register_law,
    resolve_law,
    unregister_law,
)
from dualarm.scenario import StrictModel
from dualarm.scenario_kind import (
    ScenarioKind,
    kind_named,
    kind_of,
    register_kind,
    registered_kinds,
    unregister_kind,
)


def test_builtin_laws_and_kinds_are_registered():
    assert set(law_names()) == {
        "first",
        "first-z",
        "second",
        "hybrid",
        "modulated",
        "modulated-forward",
        "cbf_qp",
    }
    assert law_aliases()["2"] == "second" and law_aliases()["1z"] == "first-z"
    assert law_aliases()["mod-fwd"] == "modulated-forward"
    assert {"end_effectors", "fingers", "network", "grasp"} <= set(registered_kinds())
    assert branch_name("second", 0) == "turn_to_heading" and branch_name("hybrid", 4) == "arrive"
    assert branch_name("second", 99) == "branch_99"  # a code the law lacks is named, no KeyError


def test_a_new_law_is_one_registration_and_runs_everywhere(tmp_path, request):
    """A proportional law registered from outside the package: the scenario's law key, --law
    spellings, simulate, the branch shares of the summary and a saved run all know it."""

    def evaluate(sys, P, reading):
        f = own_gradients(sys, P)
        theta_nh = desired_heading(f.bracket, P, f.goal, reading)
        dx = f.goal[:, :2] - P[:, :2]
        heading = jnp.stack([jnp.cos(P[:, 2]), jnp.sin(P[:, 2])], axis=1)
        u = jnp.sum(dx * heading, axis=1)
        omega = jnp.sin(theta_nh - P[:, 2])
        return LawOutput(u, omega, jnp.full(P.shape[0], 41), theta_nh, f)

    register_law(
        Law(
            name="proportional",
            title="proportional law (test)",
            evaluate=evaluate,
            branches={41: "proportional"},
            aliases=("p",),
        )
    )
    request.addfinalizer(lambda: unregister_law("proportional"))
    assert resolve_law("p") == "proportional"
    sc = da.load_scenario("fig4", ["law='proportional'", "solver.t_max=0.2"])
    traj = da.simulate(sc)
    summary = traj.summary()
    assert summary["law"] == "proportional"
    assert set(summary["agents"][0]["branch_share"]) == {"proportional"}
    assert np.isfinite(summary["t_final"])
    traj.save(tmp_path / "run.nc")
    assert Trajectory.load(tmp_path / "run.nc").summary()["law"] == "proportional"


def test_law_registry_refuses_clashes_and_unknown_names(request):
    # branch codes are each law's own: a second law may use code 0 for its own branch
    register_law(Law("second-copy", "x", law_named("second").evaluate, {0: "x"}))
    request.addfinalizer(lambda: unregister_law("second-copy"))
    assert branch_name("second-copy", 0) == "x" and branch_name("second", 0) == "turn_to_heading"
    with pytest.raises(ValueError, match="alias '2'"):
        register_law(Law("other", "x", law_named("second").evaluate, {}, aliases=("2",)))
    with pytest.raises(ScenarioError, match="--law: 'third' is not one of"):
        resolve_law("third")
    with pytest.raises(ScenarioError, match="law: unknown law 'third'"):
        da.load_scenario("fig4", ["law='third'"])


class CountdownScenario(StrictModel):
    kind: str = "countdown"
    name: str = "countdown"
    start: float = Field(gt=0)


class Countdown(ScenarioKind):
    """A toy kind: x' = −x from ``start``; its trajectory is an end-effector-free Dataset."""

    name = "countdown"
    model = CountdownScenario
    required_variables = ("x",)

    def simulate(self, scenario, progress=None, **options):
        t = np.linspace(0.0, 1.0, 11)
        data = xr.Dataset(
            {"x": ("time", scenario.start * np.exp(-t))},
            coords={"time": t},
            attrs={
                "kind": self.name,
                "scenario_toml": f"kind = 'countdown'\nstart = {scenario.start}\n",
            },
        )
        return Trajectory(data)

    def trajectory_class(self):
        return Trajectory


def test_a_new_kind_is_one_registration(request):
    register_kind(Countdown())
    request.addfinalizer(lambda: unregister_kind("countdown"))
    sc = da.load_scenario({"kind": "countdown", "start": 2.0})
    assert isinstance(sc, CountdownScenario) and kind_of(sc) is kind_named("countdown")
    traj = da.simulate(sc)
    assert traj.data.x.values[0] == 2.0
    assert isinstance(traj.scenario(), CountdownScenario)
    with pytest.raises(ScenarioError, match="start"):
        da.load_scenario({"kind": "countdown", "start": -1.0})
    with pytest.raises(ScenarioError, match="applies to end-effector scenarios, not to countdown"):
        da.simulate(sc, law="second")
    with pytest.raises(ScenarioError, match="have no figure"):
        traj.plot()
    with pytest.raises(ScenarioError, match="cannot be swept"):
        kind_named("countdown").check_sweep(None, "auto", None)


def test_unknown_kind_names_the_known_ones():
    with pytest.raises(ScenarioError, match="kind: unknown scenario kind 'hands'.*end_effectors"):
        da.load_scenario({"kind": "hands"})
