"""Compiled executables on disk: a warm call neither traces nor lowers; bad entries recompile."""

from __future__ import annotations

import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dualarm import executables


@pytest.fixture
def disk_cache(tmp_path, monkeypatch):
    """A fresh executable cache in ``tmp_path``, with JAX's own persistent cache off (an earlier
    in-process `dualarm run` of the suite switches it on for the whole process)."""
    folder = tmp_path / "dualarm-executables"
    monkeypatch.setattr(executables, "_disk_dir", lambda: folder)
    monkeypatch.setattr(executables, "_memory", {})
    before = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", None)
    yield folder
    jax.config.update("jax_compilation_cache_dir", before)


def _twice(x, k):
    return x * k + jnp.sin(x)


PROCESS = """
import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import dualarm
from dualarm import executables

dualarm.configure()
folder, lowering = Path(sys.argv[1]), sys.argv[2] == "compile"
executables._disk_dir = lambda: folder


class NoLowering:
    def lower(self, *args):
        raise AssertionError("traced and lowered although the executable was on disk")


fn = jax.jit(lambda x, k: x * k + jnp.sin(x)) if lowering else NoLowering()
out = executables.call("twice", fn, ("v1",), np.linspace(0, 1, 5), np.array(2.0))
print(json.dumps(np.asarray(out).tolist()))
"""


def _process(folder, mode: str) -> list:
    run = subprocess.run(
        [sys.executable, "-c", PROCESS, str(folder), mode],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


def test_a_second_process_loads_instead_of_lowering(disk_cache):
    """What two `dualarm run`s do: one process compiles and writes, the next loads and runs.
    (Both are fresh processes: an executable serialized in a process that has already compiled
    many others, as the test session has, can fail to run elsewhere inside XLA; the loader then
    recompiles, as test_a_corrupt_entry_is_recompiled checks.)"""
    first = _process(disk_cache, "compile")
    assert len(list(disk_cache.glob("twice-*.bin"))) == 1
    again = _process(disk_cache, "load")
    np.testing.assert_array_equal(np.array(again), np.array(first))
    x = np.linspace(0, 1, 5)
    np.testing.assert_allclose(np.array(first), x * 2.0 + np.sin(x), rtol=1e-15)


def test_the_key_covers_shapes_dtypes_and_the_static_configuration(disk_cache):
    f = jax.jit(_twice)
    executables.call("twice", f, ("v1",), np.zeros(5), np.array(2.0))
    executables.call("twice", f, ("v1",), np.zeros(6), np.array(2.0))
    executables.call("twice", f, ("v1",), np.zeros(6, np.float32), np.array(2.0, np.float32))
    executables.call("twice", f, ("v2",), np.zeros(5), np.array(2.0))
    executables.call("twice", f, ("v2",), np.zeros(5), 2.0)  # a Python number is an array too
    assert len(list(disk_cache.glob("twice-*.bin"))) == 4


def test_a_corrupt_entry_is_recompiled(disk_cache, monkeypatch):
    f = jax.jit(_twice)
    x, k = np.ones(3), np.array(3.0)
    want = np.asarray(executables.call("twice", f, (), x, k))
    (path,) = disk_cache.glob("twice-*.bin")
    path.write_bytes(b"not an executable")
    monkeypatch.setattr(executables, "_memory", {})
    np.testing.assert_array_equal(np.asarray(executables.call("twice", f, (), x, k)), want)
    assert path.stat().st_size > 100  # replaced by a good entry


def test_without_a_cache_directory_nothing_is_written(tmp_path, monkeypatch):
    monkeypatch.setattr(executables, "_disk_dir", lambda: None)
    monkeypatch.setattr(executables, "_memory", {})
    out = executables.call("twice", jax.jit(_twice), (), np.ones(2), np.array(1.0))
    np.testing.assert_allclose(np.asarray(out), 1.0 + np.sin(1.0))
    assert not list(tmp_path.iterdir())


SCRIPT = """
import sys, jax, jax.numpy as jnp, numpy as np
from dualarm.config import configure
from dualarm import executables
configure(compilation_cache=sys.argv[1])
compiles = []
fresh = executables._compile_fresh
executables._compile_fresh = lambda *a: compiles.append(1) or fresh(*a)

def g(x):
    def body(c):
        i, y = c
        y = jnp.where(jnp.arange(9) == i % 9, jnp.sin(y) + jnp.log1p(y * y), y[::-1] / (1 + y))
        return i + 1, y
    return jax.lax.while_loop(lambda c: c[0] < 50, body, (0, x))[1]

f, x = jax.jit(g), np.linspace(0.0, 1.0, 9)
if sys.argv[2] == "fill-jax-cache":
    f(x).block_until_ready()
else:
    print(float(executables.call("probe", f, (), x)[-1]), len(compiles))
"""


@pytest.mark.slow  # cold: 5–11 s; the default suite's 5 minutes
def test_entries_written_after_a_jax_cache_hit_still_run(tmp_path):
    """An executable that JAX loaded from its persistent cache re-serializes incompletely
    (reloaded: "Function call_kernel not found"); entries must come from a fresh compile."""
    import subprocess
    import sys

    def run(mode):
        out = subprocess.run(
            [sys.executable, "-c", SCRIPT, str(tmp_path), mode], capture_output=True, text=True
        )
        assert out.returncode == 0, out.stderr[-2000:]
        return out.stdout.split()

    run("fill-jax-cache")
    value, compiled_count = run("store")  # JAX's cache holds the program; dualarm compiles
    assert compiled_count == "1"
    assert run("load") == [value, "0"]  # loaded from disk, ran, no compile


def test_an_unwritable_cache_only_costs_the_entry(tmp_path, monkeypatch):
    blocked = tmp_path / "file-not-dir"
    blocked.write_text("")
    monkeypatch.setattr(executables, "_disk_dir", lambda: blocked / "dualarm-executables")
    monkeypatch.setattr(executables, "_memory", {})
    out = executables.call("twice", jax.jit(_twice), (), np.ones(2), np.array(1.0))
    np.testing.assert_allclose(np.asarray(out), 1.0 + np.sin(1.0))
