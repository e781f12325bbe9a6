"""A full disk is one line: every command that writes, refused a write by the filesystem, exits
2 with one line naming the file, no traceback, no crash, and leaves nothing half-written.

The filesystem refuses writes past a file-size limit (``RLIMIT_FSIZE``, its signal ignored, so
a write fails with ``EFBIG`` as a full disk fails one with ``ENOSPC``): the same failed
``write`` of the same code, with no privileges or small filesystem needed. Before, HDF5
writing into it printed dozens of tracebacks and crashed (exit −11, a segmentation fault)."""

from __future__ import annotations

import resource
import signal
import subprocess
import sys
from pathlib import Path

import pytest

SHORT = ["--set", "solver.t_max=0.5"]


def _limited(size: int):
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)

    return limit


def _refused(args: list[str], size: int, target: Path) -> None:
    res = subprocess.run(
        [sys.executable, "-m", "dualarm", *args],
        preexec_fn=_limited(size),
        capture_output=True,
        text=True,
        timeout=300,
    )
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    errors = [line for line in lines if line.startswith("error:")]
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    assert len(errors) == 1 and "Traceback" not in res.stderr, res.stderr[-2000:]
    assert str(target) in errors[0] and "File too large" in errors[0], errors
    leftovers = [p for p in target.parent.rglob("*") if p.is_file()]
    assert leftovers == [], leftovers  # nothing half-written, no .part file


def test_run_out_on_a_full_disk_is_one_line(tmp_path):
    out = tmp_path / "run"
    _refused(["run", "fig4", *SHORT, "--allow-unconverged", "--out", str(out)], 20_000,
             out / "trajectory.nc")  # fmt: skip
    assert not out.exists()  # the folder made for the run is gone with it


@pytest.mark.slow
@pytest.mark.parametrize(
    ("args", "target", "size"),
    [
        (["run", "fig4", *SHORT, "--allow-unconverged", "--plot"], "fig.png", 20_000),
        (["sweep", "fig4", "--vary", "field.k=4:8:3", *SHORT, "--out"], "sweep/sweep.nc", 8_000),
        (["animate", "fig4", *SHORT, "--max-frames", "3", "--size", "200", "--out"], "a.gif",
         3_000),
        (["view", "fig4", *SHORT, "--frames", "3", "--out"], "v.html", 3_000),
        (["field", "fig4", "--agent", "leader", "--resolution", "30", "--out"], "f.png", 3_000),
    ],
)  # fmt: skip
def test_every_writer_on_a_full_disk_is_one_line(tmp_path, args, target, size):
    where = tmp_path / "o"
    path = where / target
    given = path.parent if target.startswith("sweep/") else path
    where.mkdir()
    _refused([*args, str(given)], size, path)
