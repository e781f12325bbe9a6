"""Animations, field pictures and the interactive page: valid files, real content, bad input.

The page is opened in headless Chromium (Debian's ``chromium``, driven by Playwright): the
slider is moved, the page's state read back, a screenshot taken, no console errors. Without a
browser that test skips, unless ``DUALARM_REQUIRE_BROWSER=1`` (set by .ci/run) makes it fail.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from dualarm.cli import app
from dualarm.end_effectors.trajectory import Trajectory

runner = CliRunner()


def cli(*args: str):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def fig4_nc(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fig4")
    res = cli(
        "run",
        "--allow-unconverged",
        "fig4",
        "--set",
        "solver.t_max=0.4",
        "--set",
        "solver.segments=1",
        "--json",
        "--out",
        out,
    )
    assert res.exit_code == 0, res.output
    return out / "trajectory.nc"


@pytest.fixture(scope="module")
def fig11_nc(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fig11")
    res = cli(
        "run", "--allow-unconverged", "fig11", "--set", "solver.t_max=0.6", "--json", "--out", out
    )
    assert res.exit_code == 0, res.output
    return out / "trajectory.nc"


def _gif_frames(path: Path) -> list[np.ndarray]:
    im = Image.open(path)
    frames = []
    for k in range(im.n_frames):
        im.seek(k)
        frames.append(np.asarray(im.convert("RGB")))
    return frames


def test_load_returns_the_kind_the_file_holds(fig4_nc, fig11_nc):
    from dualarm.fingers.run import FingerTrajectory

    assert type(Trajectory.load(fig4_nc)) is Trajectory
    assert isinstance(Trajectory.load(fig11_nc), FingerTrajectory)


def test_animate_gif_has_the_asked_frames_and_size_and_moves(fig4_nc, tmp_path):
    out = tmp_path / "a.gif"
    res = cli("animate", fig4_nc, "--out", out, "--max-frames", 12, "--size", 320)
    assert res.exit_code == 0, res.output
    frames = _gif_frames(out)
    assert len(frames) == 12
    assert frames[0].shape[1] == 320
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).sum() > 0  # the agents moved
    # the thesis colours: the leader's red and the obstacle's blue are in the picture
    last = frames[-1].reshape(-1, 3).astype(int)
    assert np.any((last[:, 0] > 200) & (last[:, 1] < 60) & (last[:, 2] < 60))
    assert np.any((last[:, 2] > 200) & (last[:, 0] < 60) & (last[:, 1] < 60))


def test_blitted_frames_match_a_full_redraw(fig4_nc):
    from dualarm.viz.animate import build_scene
    from dualarm.viz.frames import dynamic_artists

    fig, update = build_scene(Trajectory.load(fig4_nc), size=320)
    dynamic = dynamic_artists(fig)
    assert len(dynamic) >= 8  # trails, dots, goals, arrows, cursor, clock
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    update(7)
    fig.canvas.restore_region(background)
    for artist in dynamic:
        fig.draw_artist(artist)
    blitted = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    for artist in dynamic:
        artist.set_animated(False)
    fig.canvas.draw()
    full = np.asarray(fig.canvas.buffer_rgba())[..., :3]
    differ = np.any(np.abs(blitted.astype(int) - full.astype(int)) > 8, axis=-1)
    assert differ.mean() < 0.002


def test_animate_mp4_decodes_to_its_frames(fig11_nc, tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    out = tmp_path / "a.mp4"
    res = cli("animate", fig11_nc, "--out", out, "--max-frames", 10, "--size", 400, "--fps", 10)
    assert res.exit_code == 0, res.output
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    frames = list(reader)
    assert meta["size"] == (400, 312) and len(frames) == 10


def test_python_api_animates_and_shows_inline(fig11_nc, tmp_path):
    traj = Trajectory.load(fig11_nc)
    anim = traj.animate(tmp_path / "f.gif", max_frames=4, size=240)
    assert anim.frames == 4 and anim._repr_html_().startswith('<img src="data:image/gif;base64,')


def test_field_png_of_a_follower_mid_run(fig4_nc, tmp_path):
    out = tmp_path / "f.png"
    res = cli(
        "field", fig4_nc, "--agent", "follower", "--time", 0.2, "--out", out, "--resolution", 48
    )
    assert res.exit_code == 0, res.output
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape[0] > 200 and img.shape[1] > 200
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50  # a heat map, not a blank page


def test_field_of_a_finger_at_the_start_needs_no_run(tmp_path):
    from dualarm.scenario_kind import load_scenario
    from dualarm.viz.field import slice_at

    out = tmp_path / "thumb.png"
    res = cli("field", "fig8", "--agent", "thumb", "--out", out, "--resolution", 40)
    assert res.exit_code == 0, res.output
    assert Image.open(out).size[0] > 200
    fsl = slice_at(load_scenario("fig8"), None, "thumb", 0.0, n=40)
    finite = np.isfinite(fsl.psi)
    assert 0.2 < finite.mean() < 0.95  # defined exactly inside the allowed sector
    g = np.unravel_index(np.nanargmax(fsl.psi), fsl.psi.shape)  # smallest φ: next to the goal
    assert np.hypot(fsl.u[g[1]] - fsl.goal[0], fsl.v[g[0]] - fsl.goal[1]) < 0.1 * np.ptp(fsl.u)


def test_psi_is_log10_of_minus_log_phi():
    from dualarm.viz.field import psi_from_parts

    gamma = np.array([0.01, 0.3, 0.9, 1.5])
    log_b = np.log(np.array([0.2, 0.05, 1.0, 3.0]))
    for k in (2.0, 6.0):
        phi = gamma / (gamma**k + np.exp(log_b)) ** (1 / k)
        np.testing.assert_allclose(psi_from_parts(gamma, log_b, k), np.log10(-np.log(phi)))
    # at k = 80 φ rounds to 1 but ψ still orders the points
    psi = psi_from_parts(np.array([1.5, 2.0, 3.0]), np.zeros(3), 80.0)
    assert np.all(np.isfinite(psi)) and np.all(np.diff(psi) < 0)


def test_field_unknown_agent_names_the_option_and_the_choices(fig4_nc, tmp_path):
    res = cli("field", fig4_nc, "--agent", "nobody", "--out", tmp_path / "x.png")
    assert res.exit_code == 2
    assert "--agent" in res.output and "leader" in res.output and "follower" in res.output


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["animate", "{nc}", "--out", "{tmp}/a.avi"], "--out"),
        (["field", "{nc}", "--agent", "leader", "--time", "99", "--out", "{tmp}/x.png"], "--time"),
        (["field", "fig4", "--agent", "leader", "--time", "-1", "--out", "{tmp}/x.png"], "--time"),
        (["view", "{tmp}/missing.nc", "--out", "{tmp}/v.html"], "trajectory"),
        (["animate", "{tmp}/corrupt.nc", "--out", "{tmp}/a.gif"], "trajectory"),
        (["view", "{nc}", "--out", "{tmp}/v.pdf"], "--out"),
    ],
)
def test_bad_input_exits_2_with_one_line(fig4_nc, tmp_path, args, words):
    (tmp_path / "corrupt.nc").write_bytes(b"not a netcdf file")
    res = cli(*(a.format(nc=fig4_nc, tmp=tmp_path) for a in args))
    assert res.exit_code == 2, res.output
    assert words in res.output and "Traceback" not in res.output
    assert len(res.output.strip().splitlines()) == 1


def _chromium() -> str | None:
    for name in (os.environ.get("DUALARM_CHROMIUM"), "chromium", "chromium-browser"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def test_view_page_plays_in_a_real_browser(fig4_nc, tmp_path):
    out = tmp_path / "v.html"
    res = cli(
        "view", fig4_nc, "--out", out, "--frames", 12, "--field-times", 3, "--agent", "follower"
    )
    assert res.exit_code == 0, res.output
    text = out.read_text()
    assert "<script src=" not in text and "plotly" in text.lower()  # self-contained
    required = os.environ.get("DUALARM_REQUIRE_BROWSER") == "1"
    exe = _chromium()
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        sync_playwright = None
    if exe is None or sync_playwright is None:
        missing = "chromium (apt-get install chromium)" if exe is None else "playwright (pip)"
        if required:
            pytest.fail(f"DUALARM_REQUIRE_BROWSER=1 but {missing} is not installed")
        pytest.skip(f"no browser test: {missing} is not installed")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1300, "height": 1000})
        errors: list[str] = []
        outside: list[str] = []
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))

        def route(r):
            if r.request.url.startswith("file:"):
                return r.continue_()
            outside.append(r.request.url)
            return r.abort()

        page.route("**/*", route)
        page.goto(out.as_uri())
        page.wait_for_function("document.body.dataset.ready === '1'", timeout=30_000)
        assert page.evaluate("document.body.dataset.frame") == "0"
        heat_before = page.evaluate(_HEAT_Z)
        rail = page.locator(".slider-rail-rect").bounding_box()
        page.mouse.click(rail["x"] + 0.95 * rail["width"], rail["y"] + rail["height"] / 2)
        page.wait_for_function("document.body.dataset.frame !== '0'", timeout=15_000)
        page.wait_for_timeout(300)
        state = page.evaluate(
            "() => { const gd = document.getElementById('dualarm-plot');"
            " return {active: gd.layout.sliders[0].active, frame: +document.body.dataset.frame,"
            " time: +document.body.dataset.time,"
            " fieldTime: +document.body.dataset.fieldTime,"
            " text: document.getElementById('readout').textContent}; }"
        )
        heat_after = page.evaluate(_HEAT_Z)
        shot = page.screenshot(path=str(tmp_path / "page.png"), full_page=False)
        browser.close()
    from dualarm.viz.common import frame_indices

    times = Trajectory.load(fig4_nc).data.time.values
    shown = times[frame_indices(times, 12)]
    k = state["frame"]
    assert k >= 9 and state["active"] == k  # the click near the end moved the slider there
    assert state["time"] == pytest.approx(shown[k], abs=1e-9)
    assert min(abs(state["fieldTime"] - shown[[0, 6, 11]])) < 1e-9  # one of the 3 field times
    assert f"t = {shown[k]:.3f} s" in state["text"]
    assert heat_before != heat_after and len(heat_after) > 1000  # the field moved on
    assert errors == [] and outside == []
    assert len(shot) > 10_000
    img = np.asarray(Image.open(tmp_path / "page.png").convert("RGB"))
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 100  # something was drawn


_HEAT_Z = (
    "() => { const gd = document.getElementById('dualarm-plot');"
    " const h = gd._fullData.find(t => t.type === 'heatmap');"
    " return JSON.stringify(Array.from(h.z, row => Array.from(row))); }"
)


def test_notebook_display_of_plot_animation_and_page(fig11_nc, tmp_path):
    from IPython.core.interactiveshell import InteractiveShell

    traj = Trajectory.load(fig11_nc)
    shell = InteractiveShell.instance()
    try:
        fig = traj.plot()
        data, _ = shell.display_formatter.format(fig)
        assert data["image/png"][:4] == b"\x89PNG"
        plt.close(fig)
        page = traj.view(tmp_path / "p.html", frames=4, field_times=2)
        html_data, _ = shell.display_formatter.format(page)
        assert html_data["text/html"].startswith("<iframe srcdoc=")
    finally:
        InteractiveShell.clear_instance()


def test_animation_frames_follow_the_motion():
    """A grasp's hands arrive in the first tenth of the run: frames evenly spaced in time would
    leave them still in all but a few; spaced by motion they move in a good share of them."""
    import numpy as np

    import dualarm as da
    from dualarm.viz.common import frame_indices, motion_progress

    traj = da.simulate("grasp")
    d = traj.data
    idx = frame_indices(d.time.values, 120, motion_progress(traj))
    hands = np.stack([d.x.values, d.y.values], -1)[idx]
    moving = np.linalg.norm(np.diff(hands, axis=0), axis=-1).max(axis=1) > 1e-3
    assert moving.sum() >= 0.4 * len(idx), (moving.sum(), len(idx))
    assert idx[0] == 0 and idx[-1] == d.sizes["time"] - 1  # start and end both shown


def test_the_paths_legend_covers_nothing_drawn():
    """ring4's legend once sat on a start arrow and a post (matplotlib's "best" sees no
    arrows): the legend goes to a corner that covers no drawn point, else below the axes."""
    import matplotlib.pyplot as plt

    from dualarm.viz.plot import drawn_points, legend_clear_of_data

    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 0.4], "-", label="low path")
    ax.quiver([0.9], [0.95], [0.1], [0.0], label="an arrow in the upper right")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    handles, labels = ax.get_legend_handles_labels()
    legend_clear_of_data(ax, handles, labels, fontsize=8)
    legend = ax.get_legend()
    assert legend._loc == 2  # "upper left": upper right holds the arrow, the path is low
    grid = np.stack(np.meshgrid(np.linspace(0, 1, 30), np.linspace(0, 1, 30)), -1).reshape(-1, 2)
    ax.scatter(grid[:, 0], grid[:, 1], s=2, label="everywhere")
    handles, labels = ax.get_legend_handles_labels()
    legend_clear_of_data(ax, handles, labels, fontsize=8)
    box = ax.get_legend().get_window_extent(fig.canvas.get_renderer())
    assert box.y1 < ax.get_window_extent().y0  # below the axes
    points = drawn_points(ax)
    assert len(points) > 50
    plt.close(fig)
