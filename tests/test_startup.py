"""Start-up cost: the command line loads no plotting or table libraries it does not use.

xarray + pandas + dask + scipy cost ~0.5 s to import on this machine, matplotlib and plotly more;
`dualarm run NAME --json` needs none of them (its summary is read from NumPy arrays).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dualarm.angles import wrap_angle, wrap_angle_np
from dualarm.end_effectors.trajectory import Trajectory
from dualarm.scenario_kind import load_scenario

HEAVY = ("xarray", "pandas", "matplotlib", "dask", "distributed", "scipy", "plotly", "mujoco")


def synthetic_run(seed: int = 0) -> Trajectory:
    """A fig4-shaped run from random arrays, with NaN gaps in the clearances."""
    sc = load_scenario("fig4")
    rng = np.random.default_rng(seed)
    T, n, m = 40, len(sc.agents), len(sc.agents) + len(sc.obstacles)
    clearance = rng.uniform(0.1, 2.0, (T, n, m))
    clearance[:, np.arange(n), np.arange(n)] = np.inf  # an agent to itself, as in analysis.py
    clearance[5, 0, 1] = np.nan  # a fault: summary() skips NaN as xarray's min does
    diag = {
        "goal": rng.normal(size=(T, n, 3)),
        "branch": rng.integers(0, 3, (T, n)),
        "V": rng.uniform(0, 1, T),
        "V_dot": rng.normal(size=T),
        "clearance": clearance,
        **{k: rng.normal(size=(T, n)) for k in ("phi", "u", "omega", "theta_nh")},
    }
    return Trajectory.from_run(
        scenario=sc,
        law="second",
        solver="rk4",
        theta_nh="dipole",
        times=np.linspace(0.0, 1.0, T),
        poses=rng.normal(size=(T, n, 3)),
        diag=diag,
        reason="converged",
        steps=T,
        rejected=0,
        wall_s=0.1,
    )


CHILD = f"""
import json, sys
import dualarm.cli
heavy = {HEAVY!r}
loaded = lambda: sorted(m for m in heavy if m in sys.modules)
after_import = loaded()
sys.path.insert(0, {str(Path(__file__).parent)!r})
from test_startup import synthetic_run
summary = synthetic_run().summary()
print(json.dumps({{"import": after_import, "summary": loaded(), "result": summary}}))
"""


def test_cli_import_and_a_json_summary_load_no_heavy_library():
    # -c with a fresh interpreter: this test process has imported xarray already
    res = subprocess.run(
        [sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=120, check=True
    )
    out = json.loads(res.stdout)
    assert out["import"] == [], f"import dualarm.cli loaded {out['import']}"
    assert out["summary"] == [], f"Trajectory.summary() loaded {out['summary']}"
    assert out["result"] == synthetic_run().summary()


def test_numpy_summary_matches_the_labelled_dataset():
    import xarray as xr  # here, not at the top: the child above imports this module

    traj = synthetic_run()
    lazy = traj.summary()
    d = traj.data  # built now, from the same arrays
    assert d.time.attrs["units"] == "s" and d.x.dims == ("time", "agent")
    # a Dataset-backed Trajectory (as Trajectory.load gives) with its dims in another order
    assert Trajectory(d.transpose("other", "agent", "time")).summary() == lazy

    last = d.isel(time=-1)
    clear = d.clearance.min("time")  # xarray skips NaN
    head = xr.apply_ufunc(lambda a: np.asarray(wrap_angle(a)), d.theta - d.goal_theta)
    for a in lazy["agents"]:
        s, p = last.sel(agent=a["name"]), d.sel(agent=a["name"])
        assert a["final"] == [float(s.x), float(s.y), float(s.theta)]
        assert a["goal"] == [float(s.goal_x), float(s.goal_y), float(s.goal_theta)]
        assert a["position_error"] == float(np.hypot(s.x - s.goal_x, s.y - s.goal_y))
        assert a["heading_error"] == abs(float(head.isel(time=-1).sel(agent=a["name"])))
        assert a["path_length"] == float(np.sum(np.hypot(np.diff(p.x), np.diff(p.y))))
        for other, value in a["min_clearance"].items():
            assert value == float(clear.sel(agent=a["name"], other=other))
            assert math.isfinite(value)
        assert sum(a["branch_share"].values()) == 1.0
    assert lazy["min_clearance"] == float(d.min_clearance.min())
    assert lazy["V_initial"] == float(d.V[0]) and lazy["V_final"] == float(d.V[-1])
    assert lazy["V_max_increase"] == float(max(0.0, d.V.diff("time").max()))


def test_numpy_wrap_angle_is_the_jax_one_bit_for_bit():
    rng = np.random.default_rng(1)
    a = np.concatenate(
        [
            rng.uniform(-1e3, 1e3, 10_000),
            rng.normal(size=1000),
            [np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 2 * np.pi, 0.0, -0.0, 5e-324, -5e-324],
            [np.nextafter(np.pi, 4), np.nextafter(-np.pi, 0), np.nextafter(-np.pi, -4), 1e17],
        ]
    )
    ours, theirs = wrap_angle_np(a), np.asarray(wrap_angle(a))
    np.testing.assert_array_equal(ours.view(np.int64), theirs.view(np.int64))  # signed zeros too


def test_the_package_face_is_curated_and_loads_on_use():
    """``import dualarm`` imports nothing of its own until a name is used; every public name
    resolves to its defining module's object; an unknown one is an AttributeError."""
    child = (
        "import sys, json, dualarm as da\n"
        "before = sorted(m for m in sys.modules if m.startswith('dualarm.'))\n"
        "import dualarm.simulation, dualarm.trajectory, dualarm.scenario_kind\n"  # no shadowing
        "assert callable(da.simulate) and callable(da.load_run), (da.simulate, da.load_run)\n"
        "names = {n: getattr(da, n).__module__ for n in da.__all__}\n"
        "print(json.dumps({'before': before, 'names': names, 'dir': dir(da)}))\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", child], capture_output=True, text=True, timeout=120, check=True
    )
    out = json.loads(res.stdout)
    assert out["before"] == []
    assert out["names"]["simulate"] == "dualarm.simulation"
    assert out["names"]["load_scenario"] == "dualarm.scenario_kind"
    assert {"load_run", "run_sweep", "run_batch", "law_names", "Trajectory"} <= set(out["names"])
    assert out["dir"] == sorted([*out["names"], "__version__"])
    import dualarm

    with pytest.raises(AttributeError, match="no attribute 'simulat'"):
        dualarm.simulat  # noqa: B018
