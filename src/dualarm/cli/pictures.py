"""``dualarm animate``, ``dualarm field`` and ``dualarm view``. Bad input exits with status 2
and one line, like ``dualarm run``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dualarm.console import fail, progress_bar
from dualarm.errors import ScenarioError
from dualarm.extras import require

Source = Annotated[
    str, typer.Argument(help="Built-in name, a scenario TOML file or a saved trajectory.nc")
]
SetOpt = Annotated[list[str] | None, typer.Option("--set", help="Override a field: key=value")]
Yes = Annotated[bool, typer.Option("--yes", help="Run even past the work limits (docs/sweeps.md)")]
Trust = Annotated[
    bool,
    typer.Option(
        "--trust-unchecked",
        help="Read a trajectory.nc that carries no checksum (an older dualarm's, another tool's)",
    ),
]


def _fail(message: str) -> None:
    fail(message)


def animate_cmd(
    scenario: Source,
    out: Annotated[Path, typer.Option(help="FILE.gif or FILE.mp4")],
    fps: Annotated[float, typer.Option(help="Frames per second")] = 20.0,
    max_frames: Annotated[int, typer.Option(help="At most this many frames")] = 120,
    size: Annotated[int, typer.Option(help="Width in pixels")] = 800,
    dpi: Annotated[int, typer.Option(help="Dots per inch (text size)")] = 100,
    set_: SetOpt = None,
    yes: Yes = False,
    trust_unchecked: Trust = False,
) -> None:
    """Write the run as an animated GIF or MP4."""

    from dualarm.viz.animate import animate, check_settings
    from dualarm.viz.common import check_drawable
    from dualarm.viz.sources import obtain

    try:  # every option checked before any simulation time is spent
        check_settings(out, fps, size, dpi, max_frames=max_frames)
        traj = obtain(
            scenario, set_, check=check_drawable, yes=yes, trust_unchecked=trust_unchecked
        )
        with progress_bar("m/n") as bar:
            task = bar.add_task("render", total=max_frames)
            anim = animate(
                traj,
                out,
                fps=fps,
                max_frames=max_frames,
                size=size,
                dpi=dpi,
                progress=lambda n, total: bar.update(task, completed=n, total=total),
            )
    except ScenarioError as exc:
        _fail(str(exc))
        return
    w, h = anim.size
    print(f"{out}: {anim.frames} frames, {w}×{h} px, {fps:g} fps")


def field_cmd(
    scenario: Source,
    agent: Annotated[str, typer.Option(help="Whose φ to draw (an agent or finger name)")],
    out: Annotated[Path, typer.Option(help="FILE.png (or .pdf, .svg)")],
    time: Annotated[float, typer.Option(help="The instant, in s (0: the start)")] = 0.0,
    resolution: Annotated[int, typer.Option(help="Grid points across")] = 160,
    set_: SetOpt = None,
    yes: Yes = False,
    trust_unchecked: Trust = False,
) -> None:
    """Draw one agent's navigation function over the plane at one instant, others frozen."""
    from dualarm.viz.sources import field_picture

    try:
        fsl = field_picture(
            scenario, agent, time, out, set_, resolution, yes=yes, trust_unchecked=trust_unchecked
        )
    except ScenarioError as exc:
        _fail(str(exc))
        return
    print(f"{out}: φ of {fsl.agent} at t = {fsl.time:.4g} s")


def view_cmd(
    scenario: Source,
    out: Annotated[Path, typer.Option(help="FILE.html")],
    agent: Annotated[
        str | None, typer.Option(help="Whose field to show (default: the first agent)")
    ] = None,
    frames: Annotated[int, typer.Option(help="Slider positions")] = 80,
    field_times: Annotated[int, typer.Option(help="Instants at which the field is drawn")] = 12,
    set_: SetOpt = None,
    yes: Yes = False,
    trust_unchecked: Trust = False,
) -> None:
    """Write one self-contained interactive HTML page (plotly, works offline)."""
    from dualarm.viz.common import check_drawable, check_output
    from dualarm.viz.field import check_agent
    from dualarm.viz.sources import obtain
    from dualarm.viz.view import SUFFIXES, write_view

    def check(sc) -> None:
        check_drawable(sc)
        if agent is not None:
            check_agent(sc, agent)

    try:
        check_output(out, SUFFIXES)
        require("plotly", "view")
        traj = obtain(scenario, set_, check=check, yes=yes, trust_unchecked=trust_unchecked)
        page = write_view(traj, out, agent=agent, frames=frames, field_times=field_times)
    except ScenarioError as exc:
        _fail(str(exc))
        return
    print(f"{out}: {page.frames} frames, field of {page.agent}, {page.size_mb:.1f} MB")
