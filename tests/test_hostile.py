"""Hostile and careless input (issue 16): every case ends in exit 2 and one line naming the
field or file (130 and the partial run for an interrupt), never a traceback, never lost work.

Root causes covered: rich markup in user text, nesting depth, huge integers, unwritable
outputs, damaged trajectory files, booleans as numbers, overflow of finite values, runaway
sizes, an interrupt (a subprocess sent SIGINT). Most cases stop at validation, before any
simulation, so the file runs in seconds.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from dualarm.cli import app
from dualarm.errors import ScenarioError
from dualarm.output_sets import claim_folder, output_set, release_folder
from dualarm.outputs import atomic_file, check_dir, check_file
from dualarm.scenario_files import parse_toml
from dualarm.scenario_kind import kind_of, load_scenario
from dualarm.work import check_size, choose_evaluation

runner = CliRunner()
SHORT = ["--set", "solver.t_max=0.2", "--set", "solver.record_dt=0.02"]


def one_line_error(result, code: int = 2) -> str:
    """The command failed with ``code`` and printed exactly one non-empty line, no traceback."""
    assert result.exit_code == code, (result.exit_code, result.output, result.exception)
    assert result.exception is None or isinstance(result.exception, SystemExit)
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1, lines
    assert "Traceback" not in result.output
    return lines[0]


def cli(*args: str):
    return runner.invoke(app, list(args))


# ------------------------------------------------------------------------------- markup
@pytest.mark.parametrize(
    "args",
    [
        ["run", "--allow-unconverged", "[/x]"],
        ["run", "--allow-unconverged", "fig4", "--set", "agents.[/x].start=1"],
        ["run", "--allow-unconverged", "fig4", "--set", "[/x]=1"],
        ["sweep", "fig4", "--vary", "[/x]=1:2:3"],
        ["run", "--allow-unconverged", "fig4", "--law", "[/bold]"],
    ],
)
def test_markup_in_user_text_is_shown_not_interpreted(args):
    line = one_line_error(cli(*args))
    assert "[/" in line  # the user's text survives


def test_a_message_keeps_its_brackets():
    raw = "[[agents]]\nname = 'a'\nstart = [0, 0, 0]\n"
    line = one_line_error(cli("run", "--allow-unconverged", _write(raw)))
    assert "[x, y, theta]" in line


def test_markup_in_a_finished_runs_name(tmp_path):
    result = cli("run", "--allow-unconverged", "fig4", *SHORT, "--set", "name=x[/b]y", "--json")
    assert result.exit_code == 0
    assert '"x[/b]y"' in result.output


# ---------------------------------------------------------------------- depth and digits
@pytest.mark.parametrize(
    "text",
    [
        "x = " + "[" * 1000 + "]" * 1000,
        "[" + ".".join(["t"] * 5000) + "]\n",
        "x = " + "{a = " * 500 + "1" + "}" * 500,
        "k = " + "9" * 5000,
        "k = " + "9" * 30,
    ],
)
def test_deep_or_huge_toml_is_one_line(text):
    line = one_line_error(cli("run", "--allow-unconverged", _write(text)))
    assert "deep" in line or "digits" in line or "too large" in line


@pytest.mark.parametrize(
    ("value", "word"),
    [("[" * 1000 + "]" * 1000, "deep"), ("9" * 5000, "digits"), ("[" * 20 + "]" * 20, "deep")],
)
def test_deep_or_huge_set_values_name_the_field(value, word):
    line = one_line_error(cli("run", "--allow-unconverged", "fig4", "--set", f"field.k={value}"))
    assert "field.k" in line and word in line


def test_deep_dict_from_python():
    raw: dict = {}
    node = raw
    for _ in range(5000):
        node["a"] = {}
        node = node["a"]
    with pytest.raises(ScenarioError, match="deep"):
        load_scenario(raw)


# ------------------------------------------------------------------ booleans and numbers
@pytest.mark.parametrize(
    ("key", "value", "scenario"),
    [
        ("field.Kc", "True", "fig4"),
        ("field.Kc", "true", "fig4"),
        ("field.cell_capacity", "true", "fig4"),
        ("solver.max_steps", "true", "fig4"),
        ("swarm.n", "true", "swarm"),
        ("fingers.thumb.d_min", "true", "fig8"),
        ("fingers.thumb.one_sided", "1", "fig8"),
    ],
)
def test_booleans_are_not_numbers(key, value, scenario):
    line = one_line_error(cli("run", "--allow-unconverged", scenario, "--set", f"{key}={value}"))
    assert key in line


def test_one_number_rule_for_finger_distances():
    sc = load_scenario("fig8", {"fingers.0.d_min": "pi/1000"})
    assert sc.fingers[0].d_min == pytest.approx(np.pi / 1000)


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("fingers.0.d_max", "1e308"),
        ("hand.rotation_vector", "[1e308, 0, 0]"),
        ("fingers.0.axis", "[1e308, 1e308, 1e308]"),
    ],
)
def test_huge_finite_finger_values(key, value):
    scenario = "fig12" if "rotation" in key or "axis" in key else "fig8"
    line = one_line_error(cli("run", "--allow-unconverged", scenario, "--set", f"{key}={value}"))
    assert key.split(".")[0] in line and "1e+06" in line


# ---------------------------------------------------------------------- output paths
@pytest.mark.parametrize(
    "args",
    [
        ["run", "--allow-unconverged", "fig4", "--out", "/proc/dualarm-x"],
        ["run", "--allow-unconverged", "fig4", "--plot", "/sys/x.png"],
        ["run", "--allow-unconverged", "fig4", "--out", "{file}/sub"],
        ["run", "--allow-unconverged", "fig4", "--out", "{nc_dir}"],
        ["sweep", "fig4", "--vary", "field.k=4,6", "--out", "/proc/x"],
        ["map", "fig4", "--x", "field.k=4:6:2", "--y", "field.Kc=0:1:2", "--out", "/proc/m.png"],
        ["field", "fig4", "--agent", "leader", "--out", "{file}/f.png"],
        ["animate", "fig4", "--out", "/sys/a.gif"],
        ["view", "fig4", "--out", "{file}/v.html"],
    ],
)
def test_unwritable_outputs_refused_before_any_run(args, tmp_path):
    file = tmp_path / "afile"
    file.write_text("x")
    (tmp_path / "out" / "trajectory.nc").mkdir(parents=True)
    args = [a.format(file=file, nc_dir=tmp_path / "out") for a in args]
    t0 = time.perf_counter()
    one_line_error(cli(*args))
    assert time.perf_counter() - t0 < 20  # refused at once, not after a simulation


def test_check_helpers(tmp_path):
    check_dir(tmp_path / "new" / "deeper")
    check_file(tmp_path / "new" / "x.png")
    assert not (tmp_path / "new").exists()  # checking creates nothing
    with pytest.raises(ScenarioError, match="--out"):
        check_file(tmp_path)


def test_atomic_file_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "result.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_file(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.txt"]


def test_an_output_set_is_written_whole_or_not_at_all(tmp_path):
    target = tmp_path / "a" / "b"
    with pytest.raises(OSError, match="disk full"), output_set(target) as staging:
        (staging / "summary.json").write_text("{}")
        raise OSError(28, "disk full")  # the second file of the set fails
    assert not target.exists() and sorted(p.name for p in (tmp_path / "a").iterdir()) == []
    target.mkdir()
    (target / "mine.txt").write_text("the user's")  # an existing folder keeps its other files
    with output_set(target) as staging:
        (staging / "summary.json").write_text("{}")
        assert not (target / "summary.json").exists()  # nothing shows before the set is done
    assert sorted(p.name for p in target.iterdir()) == ["mine.txt", "summary.json"]
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["b"]  # no lock, no staging


def test_a_folder_another_process_writes_is_refused_at_once(tmp_path):
    """Two processes with the same --out: the second is refused before it computes."""
    out = tmp_path / "run"
    claim_folder(out)
    try:
        res = subprocess.run(
            [sys.executable, "-m", "dualarm", "run", "fig4", "--out", str(out)],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
    finally:
        release_folder(out)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "being written by another dualarm process" in res.stderr, res.stderr
    assert not out.exists()


# -------------------------------------------------------------------- damaged files
@pytest.fixture(scope="module")
def saved_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run")
    result = cli("run", "--allow-unconverged", "fig4", *SHORT, "--out", str(out), "--json")
    assert result.exit_code == 0, result.output
    return out / "trajectory.nc"


def _damaged(saved: Path, tmp: Path, how: str) -> Path:
    import xarray as xr

    target = tmp / f"{how}.nc"
    if how == "flipped":
        data = bytearray(saved.read_bytes())
        for i in range(len(data) // 3, len(data) // 3 + 4096, 97):  # inside the arrays
            data[i] ^= 0xFF
        target.write_bytes(bytes(data))
        return target
    from dualarm.netcdf_files import with_checksum

    ds = xr.open_dataset(saved, engine="h5netcdf").load()
    ds.attrs.pop("content_sha256")
    if how == "unchecked":  # intact, but no checksum to check it by
        ds.to_netcdf(target, engine="h5netcdf")
        return target
    if how == "no_samples":
        ds = ds.isel(time=slice(0, 0))
    elif how == "missing_variable":
        ds = ds.drop_vars("x")
    elif how == "bad_scenario":
        ds.attrs["scenario_toml"] = "agents = [[[["
    elif how == "invalid_scenario":
        ds.attrs["scenario_toml"] = "name = 'x'"
    elif how == "not_netcdf":
        target.write_bytes(b"\x89HDF\r\n" + os.urandom(2000))
        return target
    with_checksum(ds).to_netcdf(target, engine="h5netcdf")  # stamped: the damage is what shows
    return target


@pytest.mark.parametrize(
    "how",
    [
        "flipped", "no_samples", "missing_variable", "bad_scenario", "invalid_scenario",
        "not_netcdf", "unchecked",
    ],
)  # fmt: skip
@pytest.mark.parametrize("command", ["view", "field", "animate"])
def test_damaged_trajectories(saved_run, tmp_path, how, command):
    bad = _damaged(saved_run, tmp_path, how)
    suffix = {"view": "html", "field": "png", "animate": "gif"}[command]
    extra = ["--agent", "leader"] if command == "field" else []
    line = one_line_error(cli(command, str(bad), *extra, "--out", str(tmp_path / f"o.{suffix}")))
    assert bad.name in line
    assert not (tmp_path / f"o.{suffix}").exists()
    if how == "unchecked":
        assert "no checksum" in line and "--trust-unchecked" in line


@pytest.mark.slow  # the refusal itself is in the default run (test_damaged_trajectories)
def test_an_unchecked_trajectory_is_read_when_trusted(saved_run, tmp_path):
    bad = _damaged(saved_run, tmp_path, "unchecked")
    out = tmp_path / "o.png"
    res = cli("field", str(bad), "--agent", "leader", "--out", str(out), "--trust-unchecked")
    assert res.exit_code == 0, res.output
    assert out.stat().st_size > 1000


# --------------------------------------------------------------------- runaway sizes
@pytest.mark.parametrize(
    "args",
    [
        ["sweep", "fig4", "--vary", "field.k=2:80:1000000"],
        ["map", "fig4", "--x", "field.k=2:80:10000", "--y", "field.Kc=0:1:1000"],
        ["sweep", "fig5", "--random-starts", "1000000"],
        [
            "run", "fig4", "--set", "solver.t_max=1e9", "--set", "solver.dt=1e-5",
            "--allow-unconverged",
            "--set", "solver.max_steps=1000000000000", "--set", "solver.record_dt=1e4",
        ],
        *(
            [command, "fig4", "--out", out, "--set", "solver.t_max=1e9", "--set",
             "solver.dt=1e-5", "--set", "solver.max_steps=1000000000000", "--set",
             "solver.record_dt=1e4", *extra]
            for command, out, extra in (
                ("animate", "x.gif", []),
                ("view", "x.html", []),
                ("field", "x.png", ["--agent", "leader", "--time", "1"]),
            )
        ),
    ],
)  # fmt: skip
def test_runaway_sizes_refused_without_yes(args):
    t0 = time.perf_counter()
    line = one_line_error(cli(*args))
    assert "--yes" in line
    assert time.perf_counter() - t0 < 20  # estimated, not built


def test_estimates():
    fig4 = load_scenario("fig4")
    kind = kind_of(fig4)
    work = kind.work(fig4, runs=10)
    assert work.steps == pytest.approx(fig4.solver.t_max / fig4.solver.dt)
    assert work.bodies == len(fig4.agents) + len(fig4.obstacles)
    check_size(work, yes=False)
    with pytest.raises(ScenarioError, match="--yes"):
        check_size(kind.work(fig4, runs=10**9), yes=False)
    check_size(kind.work(fig4, runs=10**9), yes=True)
    grasp = load_scenario("grasp")  # its end effectors carry their fingers
    fingers = sum(len(h.fingers) for h in grasp.hands)
    assert kind_of(grasp).work(grasp).bodies == len(grasp.arms.agents) + fingers + len(
        grasp.arms.obstacles
    )


def test_large_systems_choose_the_array_code():
    swarm = load_scenario("swarm", {"swarm.n": 25})
    kind = kind_of(swarm)
    assert kind.evaluation(swarm, "auto") == "array"
    assert kind.evaluation(swarm, "native") == "native"
    assert kind.evaluation(load_scenario("fig4"), "auto") == "auto"
    assert choose_evaluation((25, 0), "auto") == "array"


@pytest.mark.slow  # cold: 5–8 s; the default suite's 5 minutes
def test_a_large_sweep_runs_as_arrays():
    """Sweeps too: 24 agents are not unrolled into C (or entry by entry) under auto."""
    from dualarm.sweep import run_sweep

    over = ["swarm.n=24", "field.neighbours=dense", "solver.t_max=0.05"]
    result = run_sweep("swarm", ["field.k=6,8"], overrides=over)
    assert set(result.data["evaluation"].values.tolist()) == {"array"}
    assert set(result.data["reason"].values.tolist()) <= {"time_limit", "converged"}


def test_an_unexpected_exception_is_one_line(monkeypatch, capsys):
    import dualarm.cli as cli_module

    def broken():
        raise RuntimeError("something\nbroke")

    monkeypatch.setattr(cli_module.application, "app", broken)
    monkeypatch.delenv("DUALARM_DEBUG", raising=False)
    with pytest.raises(SystemExit) as exit_info:
        cli_module.application.main()
    assert exit_info.value.code == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "unexpected RuntimeError: something broke" in err[0]


# ---------------------------------------------------------------- accepted but doubtful
def test_formation_cycle_rejected():
    raw = {
        "agents": [
            {"name": "a", "start": [0, 0, 0], "goal": [1, 0, 0]},
            {"name": "b", "start": [0, 1, 0]},
            {"name": "c", "start": [0, 2, 0]},
        ],
        "formation": [
            {"source": "a", "target": "b", "kind": "offset", "offset": [0, 1, 0]},
            {"source": "b", "target": "c", "kind": "offset", "offset": [0, 1, 0]},
            {"source": "c", "target": "b", "kind": "offset", "offset": [0, -1, 0]},
        ],
    }
    with pytest.raises(ScenarioError, match="cycle b → c → b"):
        load_scenario(raw)


def test_overlapping_obstacles_rejected():
    raw = {
        "agents": [{"name": "a", "start": [0, 0, 0], "goal": [1, 0, 0]}],
        "obstacles": [
            {"name": "p", "center": [3, 0], "radius": 0.5},
            {"name": "q", "center": [3.6, 0], "radius": 0.2},
        ],
    }
    with pytest.raises(ScenarioError, match="obstacles.q: overlaps obstacle 'p'"):
        load_scenario(raw)


# ------------------------------------------------------------ TOML documents (Hypothesis)
toml_scalars = st.one_of(
    st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(alphabet="[]/=.\"'\\ab pi", max_size=12),
)
keys = st.sampled_from(["k", "Kc", "name", "start", "goal", "radius", "dt", "[/x]", "agents"])


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return {"nan": "nan", "inf": "inf", "-inf": "-inf"}.get(repr(value), repr(value))
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return "[" + ", ".join(_toml(v) for v in value) + "]"


documents = st.lists(
    st.tuples(
        st.sampled_from(["", "[field]", "[solver]", "[[agents]]", "[[obstacles]]"]),
        st.lists(st.tuples(keys, st.one_of(toml_scalars, st.lists(toml_scalars, max_size=3)))),
    ),
    max_size=4,
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(documents)
def test_random_toml_documents_fail_cleanly(doc):
    lines = []
    for header, pairs in doc:
        lines.append(header)
        seen = set()
        for key, value in pairs:
            if key not in seen:
                seen.add(key)
                lines.append(f'"{key}" = {_toml(value)}')
    try:
        load_scenario(parse_toml("\n".join(lines)))
    except ScenarioError as exc:  # anything else is a failure of this test
        assert "\n" not in str(exc).strip()


# ------------------------------------------------------------------------- interrupt
@pytest.mark.parametrize(
    "sent, status, label",
    [
        (signal.SIGINT, 130, "interrupted: "),
        # the same run ended as a scheduler or `timeout` ends it (slow: 15 s more)
        pytest.param(signal.SIGTERM, 143, "interrupted (SIGTERM): ", marks=pytest.mark.slow),
    ],
)
def test_sigint_keeps_the_partial_run(tmp_path, sent, status, label):
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable, "-m", "dualarm", "run", "fig4", "--out", str(out),
            "--allow-unconverged",
            "--set", "solver.t_max=2000", "--set", "stop.position_tol=1e-14",
            "--set", "stop.stall_window=1e6",
            "--set", "solver.record_dt=0.05",
        ],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    started = time.monotonic()
    while time.monotonic() - started < INTERRUPT_AFTER_S and proc.poll() is None:
        time.sleep(0.2)  # compile (cached after the first time) and integrate a few segments
    proc.send_signal(sent)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == status, err
    # (a machine without a C compiler adds one "warning: generated C cannot run here" line;
    # the work line announces a long run before it starts)
    lines = [
        line for line in err.splitlines()
        if line.strip() and not line.startswith(("warning:", "work:"))
    ]  # fmt: skip
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"{label}at t = ") and "trajectory.nc" in lines[0], err
    from dualarm.end_effectors.trajectory import Trajectory

    traj = Trajectory.load(out / "trajectory.nc")
    assert traj.reason == "interrupted"
    assert 0 < traj.summary()["t_final"] < 2000
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary files


INTERRUPT_AFTER_S = 12.0

TERMINATED = """
import os, signal, sys, time
import typer
from dualarm.console import Terminated, fail, handle_termination
handle_termination()
try:
    os.kill(os.getpid(), getattr(signal, sys.argv[1]))
    time.sleep(30)
    print("not interrupted")
except KeyboardInterrupt as exc:  # where every command keeps its partial run
    assert isinstance(exc, Terminated), exc
    try:
        fail("at t = 1 s; the run so far is in out/trajectory.nc", 130, "interrupted")
    except typer.Exit as done:
        sys.exit(done.exit_code)
"""


@pytest.mark.parametrize("name, status", [("SIGTERM", 143), ("SIGHUP", 129)])
def test_termination_signals_take_the_ctrl_c_path_with_their_own_status(name, status):
    """SIGTERM and SIGHUP raise where Ctrl-C would (so every command keeps what Ctrl-C keeps),
    and the one line and the exit status say which signal it was."""
    out = subprocess.run(
        [sys.executable, "-c", TERMINATED, name], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == status, out.stderr
    assert f"interrupted ({name}): at t = 1 s" in out.stderr and "Traceback" not in out.stderr


def _write(text: str) -> str:
    import tempfile

    fd, name = tempfile.mkstemp(suffix=".toml")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    return name


def _interrupt_the_second_chunk(monkeypatch) -> None:
    """Ctrl-C, as a user presses it, while a sweep's second chunk runs."""
    import dualarm.sweep.executors as executors

    real, calls = executors.run_chunk, []

    def interrupt_second(task):
        calls.append(task.index)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(task)

    monkeypatch.setattr(executors, "run_chunk", interrupt_second)


def test_an_interrupted_sweep_keeps_the_chunks_that_finished(monkeypatch):
    """Ctrl-C during the second chunk: the first chunk's rows are kept, the rest are marked."""
    from dualarm.sweep import run_sweep

    _interrupt_the_second_chunk(monkeypatch)
    result = run_sweep("fig4", ["field.k=4:8:4"], overrides=["solver.t_max=0.05"], chunk_size=2)
    reasons = result.data["reason"].values.tolist()
    assert reasons[2:] == ["interrupted", "interrupted"]
    assert all(r != "interrupted" for r in reasons[:2])
    assert result.summary()["interrupted"] == 2


def _interrupt_a_batch_at_its_third_pause(monkeypatch) -> None:
    """Ctrl-C, as a user presses it, while a batch runs its third segment."""
    import dualarm.end_effectors.batch as batch

    real = batch.end_effector_runner

    def runner_interrupted_later(*args, **kwargs):
        used, run = real(*args, **kwargs)
        calls = []

        def run_until_third(*a):
            calls.append(1)
            if len(calls) == 3:
                raise KeyboardInterrupt
            return run(*a)

        return used, run_until_third

    monkeypatch.setattr(batch, "end_effector_runner", runner_interrupted_later)


def test_an_interrupted_one_chunk_sweep_keeps_the_runs_that_ended(monkeypatch, tmp_path):
    """Ctrl-C in the only chunk of a sweep: the runs that had ended (stalls at t = 3 s, before
    the second pause at 7.5 s of fig4's 30 s) are kept, as the uninterrupted sweep has them; the
    others are marked interrupted, never counted as results; exit 130 and one line."""
    from dualarm.sweep import run_sweep

    options = ["--random-starts", "12", "--seed", "1"]
    whole = run_sweep("fig4", [], random_start_count=12, seed=1)
    _interrupt_a_batch_at_its_third_pause(monkeypatch)
    part = run_sweep("fig4", [], random_start_count=12, seed=1)
    reasons = part.data["reason"].values.tolist()
    kept = [i for i, r in enumerate(reasons) if r != "interrupted"]
    assert 0 < len(kept) < 12, reasons
    for i in kept:  # bit for bit the uninterrupted rows
        assert reasons[i] == whole.data["reason"].values[i]
        assert part.data["t_final"].values[i] == whole.data["t_final"].values[i]
        assert part.data["steps"].values[i] == whole.data["steps"].values[i]
    assert all(whole.data["t_final"].values[i] > 7.5 for i in range(12) if i not in kept)
    assert part.summary()["interrupted"] == 12 - len(kept)
    res = cli("sweep", "fig4", *options, "--out", str(tmp_path / "table"))
    lines = [x for x in res.output.splitlines() if x.strip() and not x.startswith("work:")]
    assert res.exit_code == 130 and len(lines) == 1, res.output
    assert lines[0].startswith(f"interrupted: after {len(kept)} of 12 runs;"), lines
    assert (tmp_path / "table" / "sweep.nc").exists()


@pytest.mark.parametrize(
    "args, field",
    [
        (["sweep", "fig4", "--random-starts", "4", "--seed", "-1"], "--seed"),
        (["run", "fig4", "--set", "agents.leader.start.-1=1"], "agents.leader.start.-1"),
        (["run", "fig4", "--set", "agents.-1.start=[0, 1, 0]"], "agents.-1"),
    ],
)
def test_negative_seeds_and_list_indices_are_refused(args, field):
    """A negative list index would silently count from the end (θ for ``start.-1``)."""
    line = one_line_error(cli(*args))
    assert line.startswith(f"error: {field}:"), line


def test_an_interrupted_map_exits_130_and_draws_unfinished_cells_as_not_run(tmp_path, monkeypatch):
    """Ctrl-C during the second chunk of a map: exit 130 with one line; the map says how many
    cells were not run and counts only the finished ones."""
    from dualarm.sweep.maps import OUTCOMES, outcome_class

    _interrupt_the_second_chunk(monkeypatch)
    picture, data = tmp_path / "map.png", tmp_path / "table"
    res = cli("map", "fig4", "--x", "field.k=4:8:2", "--y", "field.lam=0.01,0.02",
              "--set", "solver.t_max=0.05", "--chunk-size", "2", "--out", str(picture),
              "--data", str(data))  # fmt: skip
    assert res.exit_code == 130 and "Traceback" not in res.output, res.output
    lines = [x for x in res.output.splitlines() if x.strip() and not x.startswith("work:")]
    assert len(lines) == 1 and lines[0].startswith("interrupted: after 2 of 4 runs;"), lines
    assert picture.stat().st_size > 10_000 and (data / "sweep.nc").exists()
    assert OUTCOMES[outcome_class("interrupted")] == "not run"
    assert OUTCOMES[outcome_class("stalled")] == "stalled"  # not "fault"


@pytest.mark.parametrize(
    "name, why",
    [("a\x1b[2J", "printable"), ("two\nlines", "printable"), ("x" * 65, "at most 64")],
)
def test_names_are_printable_and_bounded(tmp_path, name, why):
    """An escape code in a name could rewrite the terminal, a newline break the table; the
    error names the item by its index (the name itself is never echoed raw)."""
    path = tmp_path / "s.toml"
    path.write_text(
        f"[[agents]]\nname = {json.dumps(name)}\nstart = [0.5, 0.5, 0]\ngoal = [0, 0, 0]\n"
    )
    line = one_line_error(cli("run", str(path)))
    assert line.startswith("error: agents.0.name:") and why in line, line
    assert "\x1b" not in line


@pytest.mark.parametrize(
    ("option", "value"), [("--fps", "100"), ("--max-frames", "1"), ("--size", "10"), ("--dpi", "5")]
)
def test_animation_options_are_checked_before_any_simulation(tmp_path, option, value):
    # t_max = 1e6 s would simulate for hours: the refusal must come first
    line = one_line_error(
        cli(
            "animate",
            "fig4",
            "--set",
            "solver.t_max=1e6",
            "--out",
            str(tmp_path / "a.gif"),
            option,
            value,
        )  # fmt: skip
    )
    assert option in line


def test_an_unknown_scenario_suggests_the_close_names_in_one_short_line():
    line = one_line_error(cli("run", "fig44"))
    assert "did you mean fig4" in line and "dualarm list shows all" in line
    assert len(line) < 160 and "grasp3d" not in line  # not every built-in's name


def test_a_reader_that_leaves_early_changes_nothing(tmp_path):
    """``dualarm run … | head -1``: the reader closes the pipe before the summary is printed;
    the run still writes its outputs and exits with its own status (click's 1 ended it at the
    first write, perhaps before --out was written)."""
    out = tmp_path / "run"
    read, write = os.pipe()
    os.close(read)  # the reader has left before the first line
    proc = subprocess.run(
        [sys.executable, "-m", "dualarm", "run", "fig4", "--set", "solver.t_max=0.5",
         "--allow-unconverged", "--out", str(out)],
        stdout=write, stderr=subprocess.PIPE, text=True, timeout=120,
    )  # fmt: skip
    os.close(write)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and "Broken pipe" not in proc.stderr, proc.stderr
    assert (out / "trajectory.nc").exists() and (out / "summary.json").exists()


@pytest.mark.parametrize(
    "delay, name, status",
    [
        (0.4, "SIGINT", 130),
        (0.8, "SIGTERM", 143),
        pytest.param(0.1, "SIGINT", 130, marks=pytest.mark.slow),  # each case a process
        pytest.param(0.8, "SIGINT", 130, marks=pytest.mark.slow),
        pytest.param(0.1, "SIGTERM", 143, marks=pytest.mark.slow),
        pytest.param(0.4, "SIGTERM", 143, marks=pytest.mark.slow),
    ],
)
def test_a_signal_while_starting_is_one_line(delay, name, status):
    """Ctrl-C or SIGTERM during the command line's imports (a second or two): one line and the
    signal's status, never a traceback (nor an ImportError from an interrupted extension)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "dualarm", "run", "fig4", "--set", "solver.t_max=1"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    time.sleep(delay)
    proc.send_signal(getattr(signal, name))
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.skip("the run finished before the signal")  # a fast machine
    lines = [x for x in err.splitlines() if x.strip() and not x.startswith(("warning:", "work:"))]
    assert proc.returncode == status and len(lines) == 1, err
    assert "Traceback" not in err and "Error" not in err, err


def test_a_large_files_work_is_said_before_its_validation(tmp_path):
    """A file of 20 000 obstacles (1.3 MB): "reading …" and its size come before the seconds
    its validation takes — a refusal of runaway work even before a bad entry at its end."""
    base = cli("show", "fig4").output
    posts = "".join(
        f'[[obstacles]]\nname = "p{k}"\ncenter = [{3 + 0.1 * (k % 200):.1f}, '
        f"{3 + 0.1 * (k // 200):.1f}]\nradius = 0.02\n"
        for k in range(20_000)
    )
    bad = '[[obstacles]]\nname = "bad"\ncenter = [9, 9]\nradius = -1.0\n'
    path = tmp_path / "many.toml"
    path.write_text(base + posts + bad)
    assert path.stat().st_size > 2**20
    res = cli("run", str(path), "--set", "solver.t_max=1e4")
    lines = [x for x in res.output.splitlines() if x.strip()]
    assert res.exit_code == 2 and lines[0].startswith("reading "), res.output
    assert lines[1].startswith("error: work:") and "exceeds" in lines[1], lines
    res = cli("run", str(path))  # within the limits: validation runs and names the bad entry
    assert res.exit_code == 2 and "radius" in res.output, res.output
