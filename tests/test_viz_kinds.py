"""animate, field and view for every built-in scenario, whatever its kind (end effectors,
fingers, grasp, grasp3d, network), from short runs saved as trajectory.nc and shared by the
module; and the combinations not drawn exit 2 with one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from dualarm.cli import app
from dualarm.end_effectors.trajectory import Trajectory
from dualarm.scenario_files import builtin_names
from dualarm.scenario_kind import kind_named, load_scenario
from dualarm.viz.common import drawing_of, scenario_drawing

runner = CliRunner()
BUILTINS = builtin_names()
# one built-in of every kind and drawing path in the default run (2D and 3D fingers, a hybrid
# formation, a network with and without its hand); the rest draw through the same code and
# each costs its own compile: `python -m pytest -m slow tests/test_viz_kinds.py` runs them
DRAWN_BY_DEFAULT = {"fig4", "fig8", "fig11", "consensus", "grasp", "grasp3d"}  # one per drawing
EVERY_BUILTIN = [
    name if name in DRAWN_BY_DEFAULT else pytest.param(name, marks=pytest.mark.slow)
    for name in BUILTINS
]
# ring3 draws as fig4 does (one kind, one path), and costs 5–9 s cold: in the slow set
ANIMATED_BY_DEFAULT = DRAWN_BY_DEFAULT
EVERY_BUILTIN_ANIMATED = [
    name if name in ANIMATED_BY_DEFAULT else pytest.param(name, marks=pytest.mark.slow)
    for name in BUILTINS
]
# a few records of each run: enough for the pictures, cheap to simulate. The overrides are those
# of the suite's other short runs of the same built-ins (test_output: ring3, fig8, consensus,
# grasp; test_viz: fig4, fig11): the same shapes, so the session compiles each solver once
SHORT = {
    "end_effectors": ["solver.t_max=0.3"],
    "fingers": ["solver.t_max=0.3"],
    "network": ["solver.t_max=0.3"],
    "grasp": ["arms.solver.t_max=0.3", "finger_solver.t_max=0.3"],
}
AS_IN_TEST_VIZ = {"fig4": ["solver.t_max=0.4", "solver.segments=1"], "fig11": ["solver.t_max=0.6"]}


def cli(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """``saved(name)``: the path of a short run of built-in ``name``, simulated once."""
    from dualarm.config import enable_compilation_cache
    from dualarm.simulation import simulate

    enable_compilation_cache()  # as the command line does
    root = tmp_path_factory.mktemp("runs")
    cache: dict[str, Path] = {}

    def get(name: str) -> Path:
        if name not in cache:
            sc = load_scenario(name)
            sc = load_scenario(name, AS_IN_TEST_VIZ.get(name) or SHORT[sc.kind])
            cache[name] = simulate(sc, evaluation=kind_named(sc.kind).evaluation(sc, "auto")).save(
                root / f"{name}.nc"
            )  # the evaluation the command line picks (the array code for large systems)
        return cache[name]

    return get


def _agent(name: str) -> str:
    from dualarm.viz.field import agent_names

    return agent_names(load_scenario(name))[0]


@pytest.mark.parametrize("name", EVERY_BUILTIN_ANIMATED)
def test_animate_every_builtin(saved, name, tmp_path):
    nc = saved(name)
    # the run's drawing is the one its scenario chose before it ran
    assert type(drawing_of(Trajectory.load(nc))) is type(scenario_drawing(load_scenario(name)))
    out = tmp_path / "a.gif"
    res = cli("animate", nc, "--out", out, "--max-frames", 3, "--size", 200, "--dpi", 40)
    assert res.exit_code == 0, res.output
    im = Image.open(out)
    assert im.n_frames == 3 and im.size[0] == 200
    frames = []
    for k in (0, 2):
        im.seek(k)
        frames.append(np.asarray(im.convert("RGB")).astype(int))
    assert len(np.unique(frames[1].reshape(-1, 3), axis=0)) > 8  # a scene, not a blank
    assert np.abs(frames[0] - frames[1]).sum() > 0  # time moved on (the cursor at least)


@pytest.mark.parametrize("name", EVERY_BUILTIN)
def test_field_every_builtin(saved, name, tmp_path):
    nc = saved(name)
    t_mid = float(np.median(Trajectory.load(nc).data.time.values))
    out = tmp_path / "f.png"
    agent = _agent(name)
    res = cli("field", nc, "--agent", agent, "--time", t_mid, "--out", out, "--resolution", 16)
    assert res.exit_code == 0, res.output
    assert f"φ of {agent}" in res.output
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape[0] > 200 and img.shape[1] > 200
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50  # a heat map, not a blank page


def test_network_field_is_defined_inside_the_edges_regions_and_least_at_the_goal(saved):
    from dualarm.viz.field import slice_at

    traj = Trajectory.load(saved("consensus"))
    sc = load_scenario("consensus")
    fsl = slice_at(sc, traj, "a", 0.0, n=41)
    q = traj.data.position.isel(time=0).values
    U, V = np.meshgrid(fsl.u, fsl.v)
    # a's only neighbour is b: (3.10) with c = 0 allows the disc of radius d about b
    inside = np.hypot(U - q[1, 0], V - q[1, 1]) < 0.02
    finite = np.isfinite(fsl.psi)
    ring = np.abs(np.hypot(U - q[1, 0], V - q[1, 1]) - 0.02) < 0.6 * np.ptp(fsl.u) / 40
    assert np.array_equal(finite[~ring], inside[~ring])
    np.testing.assert_allclose(fsl.goal, q[1])  # the (3.9) minimiser: b itself
    g = np.unravel_index(np.nanargmax(fsl.psi), fsl.psi.shape)  # smallest φ
    assert np.hypot(fsl.u[g[1]] - q[1, 0], fsl.v[g[0]] - q[1, 1]) < 2 * np.ptp(fsl.u) / 40
    names = [o[3] for o in fsl.others]
    assert "b, neighbour" in names and "c" in names  # everyone else frozen, b marked


def _frames_of(page: str) -> list:
    start = page.index("Plotly.addFrames(")
    start = page.index("[", start)
    frames, _ = json.JSONDecoder().raw_decode(page[start:])
    return frames


@pytest.mark.parametrize(
    ("name", "agent", "trace"),
    [("consensus", "c", "scatter"), ("grasp3d", "leader.top", "scatter3d")],
)
def test_view_of_a_network_and_a_3d_grasp(saved, name, agent, trace, tmp_path):
    out = tmp_path / "v.html"
    res = cli(
        "view", saved(name), "--out", out, "--frames", 6, "--field-times", 2, "--agent", agent
    )
    assert res.exit_code == 0, res.output
    page = out.read_text()
    frames = _frames_of(page)
    assert len(frames) == 6
    types = {d["type"] for d in frames[0]["data"]}
    assert trace in types and "heatmap" in types
    heat = [
        np.array(d["z"]["bdata"] if isinstance(d["z"], dict) else d["z"])
        for f in frames
        for d in f["data"]
        if d["type"] == "heatmap"
    ]
    assert len(heat) == 6


NETWORK_3D = """
kind = "network"
constraint = "extended"
[hand]
position = [0.0, 0.0, 0.0]
[[agents]]
name = "a"
start = [0.02, 0.0, 0.0]
[[agents]]
name = "b"
start = [0.0, 0.02, 0.0]
[[edges]]
agent = "a"
neighbour = "hand"
offset = [0.0, 0.0, 0.02]
d_min = 0.01
d_max = 0.03
[[edges]]
agent = "b"
neighbour = "a"
d_max = 0.05
"""


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["animate", "{net3}", "--out", "{tmp}/a.gif"], "2D networks"),
        (["field", "{net3}", "--agent", "a", "--out", "{tmp}/f.png"], "2D networks"),
        (["view", "{net3}", "--out", "{tmp}/v.html"], "2D networks"),
        (["field", "neighbours", "--agent", "hand", "--out", "{tmp}/f.png"], "thumb"),
        (["view", "{consensus}", "--agent", "hand", "--out", "{tmp}/v.html"], "--agent"),
    ],
)
def test_what_is_not_drawn_exits_2_with_one_line(saved, tmp_path, args, words):
    net3 = tmp_path / "net3.toml"
    net3.write_text(NETWORK_3D)
    load_scenario(net3)  # a valid scenario: only the pictures refuse it
    res = cli(*(a.format(net3=net3, tmp=tmp_path, consensus=saved("consensus")) for a in args))
    assert res.exit_code == 2, res.output
    assert words in res.output and "Traceback" not in res.output
    assert len(res.output.strip().splitlines()) == 1


@pytest.mark.parametrize(("name", "three_d"), [("grasp3d", 2), ("grasp", 0), ("neighbours", 0)])
def test_scene_is_3d_exactly_for_3d_hands(saved, name, three_d):
    import matplotlib.pyplot as plt

    from dualarm.viz.animate import build_scene

    fig, update = build_scene(Trajectory.load(saved(name)), size=200, dpi=40)
    update(1)
    assert sum(ax.name == "3d" for ax in fig.axes) == three_d
    plt.close(fig)
