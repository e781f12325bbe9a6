"""Sweeps: axes, batched rows equal to single runs, one compilation, invalid rows, maps, CLI."""

from __future__ import annotations

import json
import shlex

import jax
import numpy as np
import pytest
from typer.testing import CliRunner

from dualarm.cli import app
from dualarm.end_effectors.batch import batched_runner
from dualarm.errors import ScenarioError
from dualarm.native import unavailable_reason
from dualarm.scenario_kind import load_scenario
from dualarm.simulation import simulate
from dualarm.sweep import SweepResult, parse_axis, run_sweep
from dualarm.sweep.axes import grid_rows, random_starts

# fig4_first (law 1, k = 6) on a coarse step converges in under a second of model time.
CHEAP = ["solver.dt=1e-3", "solver.t_max=3.0"]
# "auto" evaluates batches as generated C wherever it can run (dualarm.native)
EXPECTED_EVALUATION = "native" if unavailable_reason() is None else "elementwise"
CHUNK = 4  # one chunk size everywhere: the batched code compiles once for this module


def test_axis_forms():
    assert parse_axis("field.k=2:8:4").values == (2.0, 4.0, 6.0, 8.0)
    assert parse_axis("field.Kc=1e-3:1e-1:3:log").values == pytest.approx((1e-3, 1e-2, 1e-1))
    assert parse_axis("agents.leader.start.2=-pi/2,0").values == pytest.approx((-np.pi / 2, 0))


@pytest.mark.parametrize(
    "spec",
    [
        "field.k",
        "field.k=",
        "=1:2:3",
        "field.k=1:2",
        "field.k=1:2:0",
        "field.k=a:b:3",
        "field.k=1:2:3:cubic",
        "law=1,2",
        "solver.method=1,2",
        "field.Kc=0:1:3:log",
    ],
)
def test_bad_axis_names_the_option(spec):
    with pytest.raises(ScenarioError) as err:
        parse_axis(spec)
    assert err.value.field == "--vary"


def test_grid_is_a_product_first_axis_slowest():
    rows = grid_rows([parse_axis("a=1,2"), parse_axis("b=3,4,5")])
    assert [(r["a"], r["b"]) for r in rows] == [(1, 3), (1, 4), (1, 5), (2, 3), (2, 4), (2, 5)]
    with pytest.raises(ScenarioError):
        grid_rows([parse_axis("a=1,2"), parse_axis("a=3,4")])


def test_random_starts_are_feasible_and_seeded():
    sc = load_scenario("fig5")
    rows = random_starts(sc, 50, seed=3)
    assert rows == random_starts(sc, 50, seed=3) and rows != random_starts(sc, 50, seed=4)
    for row in rows:
        load_scenario("fig5", row)  # validation rejects infeasible starts
        starts = np.array([row[f"agents.{a.name}.start"] for a in sc.agents])
        for o in sc.obstacles:
            assert np.all(np.hypot(*(starts[:, :2] - o.center).T) > o.radius)


@pytest.fixture(scope="module")
def k_sweep():
    return run_sweep(
        "fig4_first", ["field.k=4:8:3", "field.eps_nh=0.01,0.05"], overrides=CHEAP, chunk_size=CHUNK
    )


def test_each_row_equals_its_single_run(k_sweep):
    d = k_sweep.data
    assert d.sizes["run"] == 6 and d.attrs["chunks"] == 2
    assert set(d["reason"].values) <= {"converged", "time_limit"}
    assert d["converged"].values.any()
    for i in (0, 3, 5):  # rows of both chunks, including the padded one
        args = shlex.split(k_sweep.command(i))  # replay exactly what the table says
        sets = [args[j + 1] for j, a in enumerate(args) if a == "--set"]
        used = args[args.index("--evaluation") + 1]
        assert used == d["evaluation"].values[i] == EXPECTED_EVALUATION
        traj = simulate(load_scenario("fig4_first", sets), evaluation=used)
        s = traj.summary()
        assert s["reason"] == d["reason"].values[i]
        final = np.array([a["final"] for a in s["agents"]])
        # bit for bit: same steps (segments are pauses), same arithmetic (a batch of one)
        np.testing.assert_array_equal(d["final"].values[i], final)
        assert d["t_final"].values[i] == s["t_final"]
        assert d["min_clearance"].values[i] == pytest.approx(s["min_clearance"], rel=1e-6)
    # the default single run evaluates the arrays: equal to round-off per step, but the first
    # law's switching amplifies it (docs/sweeps.md, "Reproducibility")
    array_run = simulate(load_scenario("fig4_first", sets)).summary()
    assert array_run["reason"] == s["reason"]
    np.testing.assert_allclose(
        np.array([a["final"] for a in array_run["agents"]]), final, rtol=0, atol=1e-2
    )


@pytest.mark.slow  # cold: 5–11 s; the default suite's 5 minutes
def test_a_sweep_over_other_values_reuses_the_compiled_code():
    from dualarm.end_effectors.assemble import assemble_system
    from dualarm.fields.dipolar import split_structure

    structure = split_structure(assemble_system(load_scenario("fig4_first")))[1]
    runner = batched_runner("first", "dipole", "rk4", structure)
    sizes = [runner._cache_size()]
    for vary in (["field.Kc=1e-3:1e-2:3"], ["field.k=5,7,9"], ["agents.leader.start.0=0.5:0.9:3"]):
        run_sweep("fig4_first", vary, overrides=CHEAP, chunk_size=3, evaluation="elementwise")
        sizes.append(runner._cache_size())
    assert sizes[1] == sizes[0] + 1 and sizes[3] == sizes[2] == sizes[1]  # compiled once


@pytest.mark.skipif(unavailable_reason() is not None, reason="no C compiler or AVX2 here")
def test_a_native_sweep_generates_and_compiles_its_c_once(monkeypatch, tmp_path):
    from dualarm.native import build

    compiles = []
    real = build._start_compile
    monkeypatch.setattr(build, "_memory", {})
    monkeypatch.setattr(build, "_cache_dir", lambda: tmp_path)
    monkeypatch.setattr(
        build, "_start_compile", lambda k, t, m, p=None: (compiles.append(t), real(k, t, m, p))[1]
    )
    for vary in (["field.Kc=1e-3:1e-2:3"], ["field.k=5,7,9"], ["agents.leader.start.0=0.5:0.9:3"]):
        for chunk_size in (3, 2):  # the C is per run: any batch size
            run_sweep(
                "fig4_first", vary, overrides=CHEAP, chunk_size=chunk_size, evaluation="native"
            )
    assert len(compiles) == 1 and compiles[0].parent == tmp_path
    build._memory.clear()  # a new process: loaded from the disk cache, not generated again
    run_sweep("fig4_first", ["field.k=5,7"], overrides=CHEAP, evaluation="native")
    assert len(compiles) == 1


def test_invalid_rows_are_reported_not_run():
    # the leader's start slides through the object (radius 0.1 at the origin)
    r = run_sweep(
        "fig4_first",
        ["agents.leader.start.0=-0.05:0.25:4"],
        overrides=[*CHEAP, "agents.leader.start.1=0.0"],
        chunk_size=CHUNK,
    )
    reasons = r.data["reason"].values.tolist()
    assert reasons[:2] == ["invalid", "invalid"] and "invalid" not in reasons[2:]
    assert "inside or on obstacle" in r.data["message"].values[0]
    assert np.isnan(r.data["t_final"].values[0])
    assert r.summary()["valid"] == 2
    with pytest.raises(ScenarioError, match="every row is invalid"):
        run_sweep("fig4_first", ["field.k=0.5,0.9"], overrides=CHEAP, chunk_size=CHUNK)


def test_unknown_key_is_named():
    with pytest.raises(ScenarioError) as err:
        run_sweep("fig4_first", ["field.kk=1,2"], overrides=CHEAP)
    assert err.value.field == "--vary" and "field.kk" in str(err.value)


def test_command_replays_the_row(k_sweep):
    cmd = k_sweep.command(2)
    assert cmd.startswith("dualarm run fig4_first --set solver.dt=1e-3")
    assert "--set field.k=6.0" in cmd and "--set field.eps_nh=0.01" in cmd


def test_save_writes_table_and_summary(k_sweep, tmp_path):
    import xarray as xr

    paths = k_sweep.save(tmp_path)
    ds = xr.open_dataset(paths["netcdf"], engine="h5netcdf")
    np.testing.assert_array_equal(ds["final"].values, k_sweep.data["final"].values)
    assert json.loads(ds.attrs["rows"]) == k_sweep.rows
    back = SweepResult.load(tmp_path)
    assert back.rows == k_sweep.rows and back.command(4) == k_sweep.command(4)
    np.testing.assert_array_equal(back.converged, k_sweep.converged)
    summary = json.loads(paths["summary"].read_text())
    assert summary["runs"] == 6 and 0 < summary["success_rate"] <= 1
    assert "field.k" in paths["csv"].read_text().splitlines()[0]
    # the table carries its checksum: a table without one is read only when trusted
    ds = xr.open_dataset(paths["netcdf"], engine="h5netcdf").load()
    ds.attrs.pop("content_sha256")
    ds.to_netcdf(tmp_path / "unchecked.nc", engine="h5netcdf")
    with pytest.raises(ScenarioError, match="sweep: .*carries no checksum"):
        SweepResult.load(tmp_path / "unchecked.nc")
    assert SweepResult.load(tmp_path / "unchecked.nc", trust_unchecked=True).rows == k_sweep.rows


def test_fingers_sweep_keeps_every_margin_positive():
    r = run_sweep("fig11", ["field.k=2,3"], overrides=["solver.t_max=4"], chunk_size=2)
    mm = r.data["min_margin"].values
    assert mm.shape == (2, 3) and np.all(mm > 0)
    assert set(r.data["reason"].values) <= {"converged", "time_limit"}
    assert "min_margin" in r.summary()


runner = CliRunner()


def test_cli_sweep_json_and_table(tmp_path):
    res = runner.invoke(
        app,
        [
            "sweep",
            "fig4_first",
            "--vary",
            "field.k=4:8:3",
            "--vary",
            "field.eps_nh=0.01,0.05",
            *sum((["--set", c] for c in CHEAP), []),
            "--chunk-size",
            str(CHUNK),
            "--json",
            "--out",
            str(tmp_path),
        ],
    )
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["runs"] == 6 and summary["worst"][0]["command"].startswith("dualarm run")
    assert (tmp_path / "sweep.nc").stat().st_size > 0


def test_cli_map_writes_a_figure(tmp_path):
    png = tmp_path / "map.png"
    res = runner.invoke(
        app,
        [
            "map",
            "fig4_first",
            "--x",
            "agents.leader.start.0=0.3:0.9:2",
            "--y",
            "agents.leader.start.1=0.3:0.9:2",
            *sum((["--set", c] for c in CHEAP), []),
            "--chunk-size",
            str(CHUNK),
            "--out",
            str(png),
            "--json",
        ],
    )
    assert res.exit_code == 0, res.output
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads(res.stdout)["runs"] == 4


@pytest.mark.parametrize(
    "args, field",
    [
        (["sweep", "fig4_first"], "--vary"),
        (["sweep", "fig4_first", "--vary", "field.k=1:2"], "--vary"),
        (["sweep", "fig4_first", "--vary", "field.nope=1,2"], "--vary"),
        (["sweep", "fig4_first", "--vary", "field.k=2,3", "--chunk-size", "0"], "--chunk-size"),
        (["sweep", "fig4_first", "--vary", "field.k=2,3", "--workers", "0"], "--workers"),
        (["sweep", "fig4_first", "--vary", "field.k=2,3", "--law", "9"], "--law"),
        (["sweep", "fig4_first", "--random-starts", "0"], "--random-starts"),
        (["sweep", "grasp", "--vary", "field.k=2,3"], "scenario"),
        (["sweep", "fig4_first", "--vary", "field.k=2,3", "--evaluation", "bogus"], "--evaluation"),
        (
            ["map", "fig4_first", "--x", "field.k=2,3", "--y", "field.lam=1,2", "--out", "m.gif"],
            "--out",
        ),
    ],
)
def test_cli_bad_input_exits_2(args, field):
    res = runner.invoke(app, args)
    assert res.exit_code == 2, res.output
    assert field in res.output and "Traceback" not in res.output


def test_run_batch_rows_equal_single_runs():
    from dualarm.end_effectors.batch import run_batch

    # CHUNK runs of the sweep's shapes: the compiled batched runner is shared with the sweeps
    scs = [
        load_scenario("fig4_first", {"solver.dt": 1e-3, "solver.t_max": 3.0, "field.k": k})
        for k in (5.0, 6.0, 7.0, 8.0)
    ]
    rows = run_batch(scs)
    for sc, row in list(zip(scs, rows, strict=True))[::3]:  # the first and the last
        assert row["evaluation"] == EXPECTED_EVALUATION
        s = simulate(sc, evaluation=row["evaluation"]).summary()
        assert row["reason"] == s["reason"] and row["t_final"] == s["t_final"]
        np.testing.assert_array_equal(row["final"], [a["final"] for a in s["agents"]])


def test_stacked_assembly_equals_assembling_each_run():
    """Chunks and batches build their arrays in one pass (assemble_systems): the same
    arrays, dtypes and shapes as stacking every run's own system."""
    from dualarm.end_effectors.assemble import assemble_system, assemble_systems

    for name, rows in (
        ("fig4_first", [{"field.k": k, "field.Kc": 1e-3 * k} for k in (4.0, 5.0, 6.0)]),
        ("fig5", random_starts(load_scenario("fig5"), 3, seed=2)),
        ("swarm", [{"swarm.n": 4, "field.k": k} for k in (3.0, 4.0)]),  # sensing: per run
    ):
        scs = [load_scenario(name, row) for row in rows]
        got = assemble_systems(scs)
        want = jax.tree.map(lambda *xs: np.stack(xs), *[assemble_system(s) for s in scs])
        assert jax.tree.structure(got) == jax.tree.structure(want)
        for g, w in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
            assert np.asarray(g).dtype == np.asarray(w).dtype
            np.testing.assert_array_equal(g, w)


@pytest.mark.slow  # cold: 5–11 s; the default suite's 5 minutes
def test_network_sweep_rows_equal_their_single_runs():
    """Networks sweep through the same segment runner as their single runs (vmapped)."""
    res = run_sweep("consensus", ["field.K=0.005,0.01"], chunk_size=2)
    d = res.data
    assert list(d.constraint.values) == ["distance"] and d.sizes["edge"] > 0
    for i, K in enumerate((0.005, 0.01)):
        s = simulate(load_scenario("consensus", [f"field.K={K}"])).summary()
        assert d.reason.values[i] == s["reason"] == "converged"
        assert d.t_final.values[i] == pytest.approx(s["t_final"], abs=1e-12)
        assert int(d.steps.values[i]) == s["steps"]
        assert float(d.min_margin.values[i].min()) == pytest.approx(s["min_margin"]["distance"])
    assert "--evaluation" not in res.command(0)  # networks take no evaluation option


def test_grasp_sweep_row_is_its_single_run():
    res = run_sweep("grasp", ["grip_distance=0.001"], chunk_size=1)
    d = res.data
    s = simulate(load_scenario("grasp", ["grip_distance=0.001"])).summary()
    assert d.reason.values[0] == s["reason"]
    assert bool(d.held.values[0]) is s["grasp"]["held"] is False  # the gap exceeds 1 mm
    assert d.t_final.values[0] == pytest.approx(s["t_final"])
    hands = {a["name"]: a["position_error"] for a in s["agents"]}
    assert d.position_error.values[0].tolist() == pytest.approx([hands[a] for a in d.agent.values])


def test_map_axes_say_what_they_vary_in_units():
    from dualarm.sweep.maps import axis_label, axis_unit

    assert axis_label("agents.leader.start.0") == "leader's start x (m)  [agents.leader.start.0]"
    assert axis_label("agents.follower.goal.2") == (
        "follower's goal θ (rad)  [agents.follower.goal.2]"
    )
    assert axis_unit("obstacles.post.radius") == "m" and axis_unit("field.k") == ""
    assert axis_label("field.k").startswith("k, the field's exponent")
    assert axis_label("solver.dt") == "dt  [solver.dt]"  # a key not in words: its last part
