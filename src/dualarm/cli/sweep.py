"""``dualarm sweep`` and ``dualarm map``: many runs of one scenario, as a table or a picture."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer

from dualarm.cli.options import Json, Law, Loop, Scenario, Set, Yes, say_reading
from dualarm.console import err_console, fail, plain, progress_bar
from dualarm.errors import ScenarioError
from dualarm.laws.registry import resolve_law
from dualarm.output_sets import claim_folder
from dualarm.outputs import FIGURE_SUFFIXES, check_dir, check_file

Vary = Annotated[
    list[str] | None,
    typer.Option("--vary", help="key=start:stop:count[:log] or key=a,b,c (repeatable)"),
]
Workers = Annotated[
    int | None,
    typer.Option(
        help="Run on a local Dask cluster of N processes (extra: cluster); with --robot, the "
        "grasps on N processes (default: one per core when the runs take over ≈ 20 s)"
    ),
]
Scheduler = Annotated[
    str | None, typer.Option(help="Run on a Dask scheduler, e.g. tcp://host:8786 (extra: cluster)")
]
ChunkSize = Annotated[int, typer.Option(help="Runs per batched computation (bounds memory)")]
Evaluation = Annotated[
    str,
    typer.Option(
        help="auto (the array code for large systems, else generated C where it can run, else "
        "XLA entry by entry), native, elementwise or array"
    ),
]


def _fail(message: str) -> None:
    fail(message)


def _run(
    scenario, vary, set_, law, random_starts, seed, chunk_size, workers, scheduler, quiet,
    evaluation="auto", yes=False,
):  # fmt: skip
    from dualarm.config import enable_compilation_cache
    from dualarm.sweep.run import run_sweep

    say_reading(scenario, quiet)
    cache = enable_compilation_cache()
    kwargs = dict(
        cache_dir=str(cache),
        overrides=set_ or [],
        random_start_count=random_starts,
        seed=seed,
        law=resolve_law(law),
        chunk_size=chunk_size,
        workers=workers,
        scheduler=scheduler,
        evaluation=evaluation,
        yes=yes,
        on_estimate=None if quiet else _say_work,
    )
    if quiet:
        return run_sweep(scenario, vary or [], **kwargs)
    with progress_bar("m/n", "runs") as bar:
        task = bar.add_task("sweep", total=None)
        return run_sweep(
            scenario,
            vary or [],
            progress=lambda done, total: bar.update(task, completed=done, total=total),
            **kwargs,
        )


def _say_work(work) -> None:
    err_console().print(f"work: {plain(work.describe())}", highlight=False, soft_wrap=True)


def _save(result, out: Path) -> None:
    try:
        result.save(out)
    except OSError as exc:
        _fail(f"cannot write {exc.filename or out}: {exc.strerror or exc}")


SWEEP_FILES = ("sweep.nc", "sweep.csv", "summary.json")


def _check_dir(out: Path | None, option: str = "--out") -> None:
    check_dir(out, option, files=SWEEP_FILES)
    claim_folder(out, option)


def sweep(
    scenario: Scenario,
    vary: Vary = None,
    random_starts: Annotated[
        int | None,
        typer.Option(
            help="Also draw N random feasible starts for every agent (with --robot: N random "
            "arm starts)"
        ),
    ] = None,
    seed: Annotated[int, typer.Option(help="Seed of --random-starts")] = 0,
    set_: Set = None,
    law: Law = None,
    chunk_size: ChunkSize = 64,
    workers: Workers = None,
    scheduler: Scheduler = None,
    out: Annotated[
        Path | None, typer.Option(help="Write sweep.nc, sweep.csv and summary.json here")
    ] = None,
    evaluation: Evaluation = "auto",
    robot: Annotated[
        str | None,
        typer.Option(
            help="mujoco, mujoco-panda or a published robot (mujoco-baxter, mujoco-ur5, …): "
            "the closed-loop grasp from --random-starts N random "
            "arm starts (docs/robot.md)"
        ),
    ] = None,
    loop: Loop = None,
    json_: Json = False,
    yes: Yes = False,
) -> None:
    """Run every combination of the varied keys as batched runs; one table row per run."""
    if robot is not None:
        agent_only = {"--vary": bool(vary), "--chunk-size": chunk_size != 64,
                      "--evaluation": evaluation != "auto"}  # fmt: skip
        for option, given in agent_only.items():
            if given:
                _fail(f"{option}: not with --robot (a sweep of random arm starts; its settings "
                      "are --loop KEY=VALUE)")  # fmt: skip
        from dualarm.robot.sweep_command import run_start_sweep_command

        run_start_sweep_command(
            scenario, robot=robot, count=random_starts, seed=seed, law=law,
            set_=set_, loop=loop, out=out, json_=json_, yes=yes, workers=workers,
            scheduler=scheduler,
        )  # fmt: skip
        return
    if loop:
        _fail(
            "--loop: needs --robot mujoco, mujoco-panda or another closed-loop robot "
            "(dualarm list robots)"
        )
    try:
        if not vary and random_starts is None:
            raise ScenarioError("--vary", "give at least one --vary key=… or --random-starts N")
        _check_dir(out)
        result = _run(
            scenario, vary, set_, law, random_starts, seed, chunk_size, workers, scheduler, json_,
            evaluation, yes,
        )  # fmt: skip
    except ScenarioError as exc:
        _fail(str(exc))
        return
    except KeyboardInterrupt:  # during the first chunk: nothing finished to keep
        fail("before the first chunk finished; nothing written", 130, "interrupted")
    summary = result.summary()
    if out is not None:
        _save(result, out)
    if summary.get("interrupted"):
        where = f"the table so far is in {out}" if out is not None else "give --out DIR to keep it"
        done = summary["runs"] - summary["interrupted"]
        fail(f"after {done} of {summary['runs']} runs; {where}", 130, "interrupted")
    if json_:
        sys.stdout.write(json.dumps(summary) + "\n")
    else:
        print_summary(summary, out)


def map_(
    scenario: Scenario,
    x: Annotated[
        str,
        typer.Option(
            "--x",
            help="Horizontal axis: key=start:stop:count, key=start:stop:count:log "
            "(log-spaced) or key=a,b,c",
        ),
    ],
    y: Annotated[
        str, typer.Option("--y", help="Vertical axis: the same forms as --x, :log included")
    ],
    out: Annotated[Path, typer.Option(help="The map figure (.png, .pdf or .svg)")] = Path(
        "map.png"
    ),
    data: Annotated[
        Path | None, typer.Option(help="Also write the sweep table (sweep.nc, …) here")
    ] = None,
    set_: Set = None,
    law: Law = None,
    chunk_size: ChunkSize = 64,
    workers: Workers = None,
    scheduler: Scheduler = None,
    evaluation: Evaluation = "auto",
    json_: Json = False,
    yes: Yes = False,
) -> None:
    """A convergence map: outcome and time to goal over a grid of two keys."""
    try:
        if out.suffix.lower() not in FIGURE_SUFFIXES:
            raise ScenarioError("--out", f"file name must end in {', '.join(FIGURE_SUFFIXES)}")
        check_file(out, "--out")
        _check_dir(data, "--data")
        axes = {"--x": _map_axis(x, "--x"), "--y": _map_axis(y, "--y")}
        try:
            result = _run(
                scenario, list(axes.values()), set_, law, None, 0, chunk_size, workers,
                scheduler, json_, evaluation, yes,
            )  # fmt: skip
        except ScenarioError as exc:
            raise _axis_error(exc, axes) from None
        from dualarm.sweep.maps import plot_map

        keys = [k for k in result.rows[0]]
        plot_map(result, keys[0], keys[1], out)  # interrupted cells drawn as "not run"
    except ScenarioError as exc:
        _fail(str(exc))
        return
    except KeyboardInterrupt:  # during the first chunk: nothing finished to draw
        fail("before the first chunk finished; nothing written", 130, "interrupted")
    summary = result.summary()
    summary["figure"] = str(out)
    if data is not None:
        _save(result, data)
    if summary.get("interrupted"):
        done = summary["runs"] - summary["interrupted"]
        kept = f"the map of those is {out}" + (f", the table {data}" if data is not None else "")
        fail(f"after {done} of {summary['runs']} runs; {kept}", 130, "interrupted")
    if json_:
        sys.stdout.write(json.dumps(summary) + "\n")
    else:
        from rich.console import Console

        print_summary(summary, data)
        Console().print(f"map: {plain(out)}", highlight=False)


def _map_axis(spec: str, option: str):
    """``spec`` parsed as an axis; its errors name ``option`` (``--x`` / ``--y``)."""
    from dualarm.sweep.axes import parse_axis

    try:
        return parse_axis(spec)
    except ScenarioError as exc:
        raise ScenarioError(option, exc.message) from None


def _axis_error(exc: ScenarioError, axes: dict) -> ScenarioError:
    """A sweep's ``--vary`` error re-labelled with the map option whose key it is about."""
    if exc.field != "--vary":
        return exc
    detail = exc.message.removeprefix("every row is invalid; the first: ")
    for option, axis in axes.items():
        if detail.startswith(axis.key + ":") or detail.startswith(axis.key + "."):
            return ScenarioError(option, detail)
    return exc


def _stats(s: dict) -> list[str]:
    """The sweep's extremes as sentences (no Python dicts)."""
    lines = []
    if s.get("stall_causes"):
        causes = ", ".join(f"{k} {v}" for k, v in s["stall_causes"].items())
        lines.append(f"stall causes: {causes}")
    if "min_clearance" in s:
        lines.append(f"min clearance over every run: {s['min_clearance']:.4g} m")
    if "min_margin" in s:
        margins = ", ".join(f"{k} {v:.4g}" for k, v in s["min_margin"].items())
        lines.append(f"min margins over every run: {margins}")
    if "t_final_converged" in s:
        t = s["t_final_converged"]
        lines.append(
            f"time to converge: min {t['min']:.4g} s, median {t['median']:.4g} s, "
            f"max {t['max']:.4g} s"
        )
    return lines


def print_summary(s: dict, out: Path | None) -> None:
    """The sweep's summary; replay commands each on one unwrapped line, ready to paste."""
    from rich.console import Console

    Console().print(
        f"[bold]{plain(s['scenario'])}[/]: {s.get('arrived', s['converged'])} of {s['valid']} "
        f"valid runs arrived ({100 * s['success_rate']:.1f} %; {s['converged']} converged), "
        f"{s['runs'] - s['valid']} invalid; "
        f"{s['wall_s']:.1f} s wall",
        soft_wrap=True,
    )
    print("reasons: " + ", ".join(f"{k} {v}" for k, v in s["reasons"].items()))
    for line in _stats(s):
        print(line)
    if s["worst"]:
        print("worst runs (replay one with its command):")
        for w in s["worst"]:
            reason = w["reason"] + (f" ({w['cause']})" if w.get("cause") else "")
            print(f"  run {w['run']}: {reason}, error {w.get('max_position_error', 0):.3g} m")
            print(f"    {w['command']}")
    if "invalid_example" in s:
        print(
            f"invalid, e.g. run {s['invalid_example']['run']}: "
            f"{s['invalid_example'].get('message', '')}"
        )
    if out is not None:
        print(f"table: {out}")
