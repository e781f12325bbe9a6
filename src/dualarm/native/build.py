"""Compile generated C (:mod:`dualarm.native.codegen`) with the system C compiler, keep the
shared library on disk, and call it on batches from Python threads.

The library is keyed like :mod:`dualarm.executables`: the function's name and static
configuration, its argument shapes, this package's source, the CPU, the compiler and its
flags; a warm process loads it without generating or compiling anything. ``ctypes`` releases
the GIL during the call, so blocks of runs are shared among one thread per core.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import threading
import time
import weakref
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import jax
import numpy as np

from dualarm.native.codegen import LANES, PRELUDE, Kernel, c_kernel
from dualarm.native.elementwise import NotUnrollableError

# IEEE arithmetic exactly as written: no contraction into FMA, no fast-math reassociation.
# -fwrapv: integer overflow wraps as in XLA (C leaves it undefined).
CFLAGS = (
    "-O2", "-mavx2", "-mno-fma", "-ffp-contract=off", "-fno-math-errno", "-fwrapv", "-fPIC",
    "-shared",
)  # fmt: skip
LIBS = ("-lmvec", "-lm")


class NativeUnavailableError(RuntimeError):
    """No C compiler, no AVX2, or no vector math library: the caller uses the XLA code."""


def compiler() -> str | None:
    return os.environ.get("DUALARM_CC") or shutil.which("gcc") or shutil.which("cc")


@functools.lru_cache(maxsize=1)
def _compiler_version(cc: str) -> str:
    """What identifies the compiler: its resolved file, size and time (a stat, not a process:
    a warm run must not pay for starting gcc); empty when it is not an executable file."""
    path = shutil.which(cc) or cc
    try:
        real = os.path.realpath(path)
        st = os.stat(real)
    except OSError:
        return ""
    if not os.access(real, os.X_OK):
        return ""
    return f"{real}|{st.st_size}|{st.st_mtime_ns}"


def unavailable_reason() -> str | None:
    """Why compiled C cannot run here (``None`` when it can)."""
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        return f"needs Linux on x86-64 (this is {platform.system()} on {platform.machine()})"
    try:
        flags = next(
            line
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("flags")
        )
    except (OSError, StopIteration):
        return "cannot read the CPU's flags from /proc/cpuinfo"
    if " avx2" not in flags:
        return "the CPU has no AVX2"
    cc = compiler()
    if cc is None:
        return "no C compiler (install gcc, or point DUALARM_CC at one)"
    if not _compiler_version(cc):
        return f"the C compiler {cc!r} is not an executable file (DUALARM_CC, PATH)"
    return None


def preferred() -> bool:
    """Whether ``"auto"`` should pick generated C: where JAX computes on the CPU (on a GPU
    the XLA code is the fast one)."""
    return jax.default_backend() == "cpu"


def _cache_dir() -> Path:
    base = jax.config.jax_compilation_cache_dir  # type: ignore[attr-defined]  # set at run time
    if base:
        return Path(base) / "dualarm-native"
    return Path(_process_dir())


@functools.lru_cache(maxsize=1)
def _process_dir() -> str:  # without the persistent cache: this process only
    return tempfile.mkdtemp(prefix="dualarm-native-")


def _key(name: str, static: tuple, shapes: tuple) -> str:
    from dualarm.executables import environment_digest

    cc = compiler() or ""
    text = repr((name, static, shapes, CFLAGS, LIBS, cc, _compiler_version(cc)))
    # the prelude is source too, but a .h: the environment's digest covers the .py files only
    prelude = hashlib.sha256(PRELUDE.encode()).hexdigest()
    return hashlib.sha256((environment_digest() + prelude + text).encode()).hexdigest()[:40]


class _CompileJob:
    """The C compiler running in the background (a process: it needs no GIL, so a caller can
    trace and compile JAX code meanwhile); :meth:`wait` returns the library or raises."""

    def __init__(self, kernel: Kernel, target: Path, meta: dict, meta_path: Path | None = None):
        cc = compiler()
        if cc is None:
            raise NativeUnavailableError(unavailable_reason() or "no C compiler")
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            remove_stale_builds(target.parent)
            self._tmp = Path(tempfile.mkdtemp(prefix=BUILD_PREFIX, dir=target.parent))
            self.meta_path: Path | None = meta_path or target.with_suffix(".meta")
        except OSError:  # an unwritable cache: compile into this process's directory
            target = Path(_process_dir()) / target.name
            self._tmp = Path(tempfile.mkdtemp(prefix=BUILD_PREFIX, dir=target.parent))
            self.meta_path = None
        self.target, self.meta = target, meta
        src = self._tmp / "kernel.c"
        self._lib = self._tmp / "kernel.so"
        try:
            src.write_text(kernel.source)
            self._proc = subprocess.Popen(
                [cc, *CFLAGS, str(src), "-o", str(self._lib), *LIBS],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
            )
        except OSError as exc:  # a full disk, a compiler that cannot start
            shutil.rmtree(self._tmp, ignore_errors=True)
            raise NativeUnavailableError(f"cannot run the C compiler: {exc}") from None
        # an interrupted or abandoned job (Ctrl-C, an exception before wait): compiler
        # stopped and its folder removed when the job is collected or the process exits
        self._abandon = weakref.finalize(self, _abandon, self._proc, self._tmp)

    def wait(self) -> Path:
        _, err = self._proc.communicate()
        try:
            if self._proc.returncode != 0:
                raise NativeUnavailableError(f"the C compiler failed: {err.strip()[:2000]}")
            os.replace(self._lib, self.target)  # atomic: no reader sees half a library
            if self.meta_path is not None:
                with contextlib.suppress(OSError):  # the library still serves this process
                    _write_pickle(self.meta_path, self.meta)
        finally:
            self._abandon()  # the folder, whatever happened (KeyboardInterrupt included)
        return self.target


BUILD_PREFIX = "build-"
STALE_BUILD_S = 3600.0  # a build folder this old belongs to a process that was killed


def _abandon(proc: subprocess.Popen, folder: Path) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait()
    shutil.rmtree(folder, ignore_errors=True)


def remove_stale_builds(cache: Path) -> None:
    """Remove build folders left by processes killed mid-compile (SIGKILL runs no cleanup)."""
    now = time.time()
    for folder in cache.glob(f"{BUILD_PREFIX}*"):
        with contextlib.suppress(OSError):
            if folder.is_dir() and now - folder.stat().st_mtime > STALE_BUILD_S:
                shutil.rmtree(folder, ignore_errors=True)


def _start_compile(
    kernel: Kernel, target: Path, meta: dict, meta_path: Path | None = None
) -> _CompileJob:
    return _CompileJob(kernel, target, meta, meta_path)


def _source_key(kernel: Kernel) -> str:
    cc = compiler() or ""
    text = repr((kernel.source, CFLAGS, LIBS, cc, _compiler_version(cc)))
    return hashlib.sha256(text.encode()).hexdigest()[:40]


class NativeFunction:
    """A compiled kernel called on batches: arguments with a leading run axis."""

    _fn: Any  # the kernel's ctypes function; None until ready() loads it

    def __init__(self, kernel_meta: dict, library: Path | _CompileJob, signature: tuple = ()):
        self.meta = kernel_meta
        self._library, self._signature, self._fn = library, signature, None
        self._lock = threading.Lock()
        self._inputs = [
            (shape, np.dtype(d).kind if np.dtype(d) != np.bool_ else "b", int(np.prod(shape)))
            for shape, d in kernel_meta["inputs"]
        ]
        self._out_buffers = [
            (int(np.prod(shape)), np.float64 if np.dtype(d).kind == "f" else np.int64)
            for shape, d in kernel_meta["outputs"]
        ]

    def ready(self) -> NativeFunction:
        """Wait for the compiler (if it still runs) and load the library; raises
        :class:`NativeUnavailableError` if the compiler failed."""
        with self._lock:
            if self._fn is None:
                self._load()
        return self

    def _load(self) -> None:
        if isinstance(self._library, _CompileJob):
            try:
                self._library = self._library.wait()
            except NativeUnavailableError as exc:
                _memory.pop(self._signature, None)
                _failed[self._signature] = exc
                raise
        fn = ctypes.CDLL(str(self._library)).kernel
        fn.restype = None
        fn.argtypes = [ctypes.c_longlong] * 3 + [ctypes.c_void_p, ctypes.c_void_p]
        self._fn = fn

    def __call__(self, *args):
        self.ready()
        leaves, tree = jax.tree.flatten(args)
        if tree != self.meta["in_tree"]:
            raise ValueError("arguments do not match the compiled kernel's tree")
        runs = int(np.shape(leaves[0])[0])
        padded = -(-runs // LANES) * LANES
        ins = []
        for x, (shape, kind, size) in zip(leaves, self._inputs, strict=True):
            x = np.asarray(x)
            if x.shape[1:] != shape:
                raise ValueError(f"an argument has run shape {x.shape[1:]}, the kernel {shape}")
            flat = x.reshape(runs, size)
            if kind == "b":
                flat = np.where(flat, -1, 0)
            buf = np.empty((size, padded), np.float64 if kind == "f" else np.int64)
            buf[:, :runs] = flat.T
            buf[:, runs:] = flat[-1:].T  # padding: copies of the last run
            ins.append(buf)
        outs = [np.empty((size, padded), dtype) for size, dtype in self._out_buffers]
        in_ptrs = (ctypes.c_void_p * len(ins))(*(a.ctypes.data for a in ins))
        out_ptrs = (ctypes.c_void_p * len(outs))(*(a.ctypes.data for a in outs))
        self._run_blocks(padded, in_ptrs, out_ptrs)
        results = []
        for a, (shape, dtype) in zip(outs, self.meta["outputs"], strict=True):
            a = a[:, :runs].T.reshape((runs, *shape))
            results.append(a.astype(np.dtype(dtype)) if np.dtype(dtype) != a.dtype else a)
        return jax.tree.unflatten(self.meta["out_tree"], results)

    def _run_blocks(self, padded: int, in_ptrs, out_ptrs) -> None:
        workers = _threads()
        # many small pieces pulled by the threads: runs that stop early leave no core idle
        piece = max(LANES, (padded // (workers * 8)) // LANES * LANES)
        starts = range(0, padded, piece)
        if workers == 1 or len(starts) == 1:
            self._fn(0, padded, padded, in_ptrs, out_ptrs)
            return
        list(
            _pool().map(
                lambda s: self._fn(s, min(s + piece, padded), padded, in_ptrs, out_ptrs), starts
            )
        )

    def repeated_run(self) -> RepeatedRun:
        """A callable for ONE run called again and again with its pytree of arguments (the
        segments of a simulation): the buffers are allocated once and an argument that is the
        same object as in the previous call is not copied again."""
        self.ready()
        return RepeatedRun(self)

    def single_run(self) -> SingleRun:
        """Buffers for calling the kernel on ONE run again and again (a control loop's tick):
        allocated once, so a call costs the kernel and no conversions."""
        self.ready()
        return SingleRun(self)


class SingleRun:
    """One run's input and output buffers for a :class:`NativeFunction`, allocated once.

    The kernel computes ``LANES`` runs at once; here every lane computes the same run and the
    first one is read. :meth:`set` writes a leaf into every lane; :meth:`lane` is a writable
    vector for an input that changes every call, copied into every lane by :meth:`__call__`
    (lanes left with other inputs would cost time, not results: a ``while`` loop runs until
    its slowest lane stops — a tick's QP iterated 3× longer with zeros beside it); ``__call__``
    runs the kernel and returns the first lane of every output as views, overwritten by the
    next call.
    """

    def __init__(self, fn: NativeFunction):
        self._fn, self._kinds = fn._fn, [kind for _, kind, _ in fn._inputs]
        self._ins = [
            np.zeros((size, LANES), np.float64 if kind == "f" else np.int64)
            for _, kind, size in fn._inputs
        ]
        self._outs = [np.zeros((size, LANES), dtype) for size, dtype in fn._out_buffers]
        self._in_ptrs = (ctypes.c_void_p * len(self._ins))(*(a.ctypes.data for a in self._ins))
        self._out_ptrs = (ctypes.c_void_p * len(self._outs))(*(a.ctypes.data for a in self._outs))
        self.outputs = [a[:, 0] for a in self._outs]
        self._per_call: dict[int, np.ndarray] = {}  # input → the vector copied into its lanes

    def set(self, k: int, value) -> None:
        flat = np.asarray(value).reshape(-1)
        if self._kinds[k] == "b":
            flat = np.where(flat, -1, 0)
        self._ins[k][...] = flat[:, None]

    def lane(self, k: int) -> np.ndarray:
        if self._kinds[k] != "f":
            raise ValueError(f"input {k} is not floating point: write it with set()")
        if k not in self._per_call:
            self._per_call[k] = self._ins[k][:, 0].copy()
        return self._per_call[k]

    def inputs(self, k: int) -> np.ndarray:
        """Input ``k`` as the kernel last read it, every lane: (size, LANES), read-only."""
        view = self._ins[k].view()
        view.flags.writeable = False
        return view

    def __call__(self) -> list[np.ndarray]:
        for k, vector in self._per_call.items():
            self._ins[k][...] = vector[:, None]
        self._fn(0, LANES, LANES, self._in_ptrs, self._out_ptrs)
        return self.outputs


class RepeatedRun:
    """:meth:`NativeFunction.__call__` for one run, without its per-call conversions: the
    arguments' leaves are written into :class:`SingleRun`'s lanes (those that are the same
    objects as in the previous call are skipped: a run's constants), and the outputs come back
    as a copy, shaped as the kernel's outputs. A call of a short segment cost about as much
    Python as kernel time through ``__call__`` (fig4: 0.25 ms each, 1 681 segments)."""

    def __init__(self, fn: NativeFunction):
        self._meta = fn.meta
        self._single = SingleRun(fn)
        self._last: list = []

    def __call__(self, *args):
        leaves, tree = jax.tree.flatten(args)
        if tree != self._meta["in_tree"]:
            raise ValueError("arguments do not match the compiled kernel's tree")
        last = self._last
        for k, leaf in enumerate(leaves):
            if k >= len(last) or leaf is not last[k]:
                self._single.set(k, leaf)
        self._last = leaves
        outputs = self._single()
        results = [
            np.array(a, dtype=np.dtype(dtype)).reshape(shape)
            for a, (shape, dtype) in zip(outputs, self._meta["outputs"], strict=True)
        ]
        return jax.tree.unflatten(self._meta["out_tree"], results)


@functools.lru_cache(maxsize=1)
def _threads() -> int:
    return max(1, int(os.environ.get("DUALARM_NATIVE_THREADS", os.cpu_count() or 1)))


_pool_lock = threading.Lock()
_pool_instance: ThreadPoolExecutor | None = None


def _pool() -> ThreadPoolExecutor:
    global _pool_instance
    with _pool_lock:
        if _pool_instance is None:
            _pool_instance = ThreadPoolExecutor(_threads(), thread_name_prefix="dualarm-native")
        return _pool_instance


_memory: dict[tuple, NativeFunction] = {}
_failed: dict[tuple, Exception] = {}


def native(
    name: str,
    fn: Callable,
    static: tuple,
    *example_args,
    wait: bool = True,
    functions: bool = False,
) -> NativeFunction:
    """``fn`` (one run) compiled to C, for batches; from memory, from disk, or generated.

    ``name`` and ``static`` must determine ``fn`` completely (they key the disk cache).
    Raises :class:`NativeUnavailableError` when no C can run here, and
    :class:`~dualarm.native.elementwise.NotUnrollableError` when ``fn`` has no C translation.
    ``wait=False`` returns while the compiler still runs (its failure is raised by
    :meth:`NativeFunction.ready` or the first call). ``functions``: see
    :func:`~dualarm.native.codegen.c_kernel` (same results, smaller and slower code).
    """
    leaves, in_tree = jax.tree.flatten(example_args)
    shapes = tuple((np.shape(x), np.dtype(jax.numpy.result_type(x)).str) for x in leaves)
    signature = (name, static, str(in_tree), shapes, functions)
    if signature in _memory:
        return _memory[signature]
    if signature in _failed:  # tried in this process already: fail fast, the same way
        raise _failed[signature]
    reason = unavailable_reason()
    if reason is not None:
        raise NativeUnavailableError(reason)
    try:
        function = _generate_or_load(
            name, fn, (*static, functions), example_args, in_tree, shapes, signature
        )
    except (NativeUnavailableError, NotUnrollableError) as exc:
        _failed[signature] = exc
        raise
    _memory[signature] = function
    return function.ready() if wait else function


def _generate_or_load(name, fn, static, example_args, in_tree, shapes, signature) -> NativeFunction:
    """From the cache by the function's key (its name, arguments and the package's source),
    or generated: then a library compiled from the very same C before (an edit elsewhere in
    the package changes the key, not the C) is reused, so only new C meets the compiler."""
    key = _key(name, static, (str(in_tree), shapes))
    meta_path = _cache_dir() / f"{key}.meta"
    meta = _read_meta(meta_path, in_tree)
    if meta is not None:
        library = _cache_dir() / meta.get("library", f"{key}.so")
        if library.exists():
            return NativeFunction(meta, library, signature)
    kernel = c_kernel(fn, *example_args, functions=static[-1])
    library = _cache_dir() / f"c-{_source_key(kernel)}.so"
    meta = {
        "inputs": kernel.inputs,
        "outputs": kernel.outputs,
        "in_tree": kernel.in_tree,
        "out_tree": kernel.out_tree,
        "library": library.name,
    }
    if library.exists():
        with contextlib.suppress(OSError):
            _write_pickle(meta_path, meta)
        return NativeFunction(meta, library, signature)
    return NativeFunction(meta, _start_compile(kernel, library, meta, meta_path), signature)


def _read_meta(path: Path, in_tree) -> dict | None:
    import pickle

    try:
        with path.open("rb") as fh:
            meta = pickle.load(fh)
    except Exception:  # missing or stale: regenerate
        return None
    return meta if meta.get("in_tree") == in_tree else None


def _write_pickle(path: Path, value: Any) -> None:
    import pickle

    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "wb") as fh:
        pickle.dump(value, fh)
    os.replace(tmp, path)


def output_shapes(name: str, fn: Callable, static: tuple, *example_args) -> Any:
    """``jax.eval_shape(fn, *example_args)``, kept on disk beside the kernels and keyed as they
    are (``name`` and ``static`` must determine ``fn``; the arguments' shapes; the package's
    source): a warm process learns a large function's outputs without tracing it (the Panda's
    closed-loop tick: 3.4 s of a 10 s command)."""
    import pickle

    leaves, in_tree = jax.tree.flatten(example_args)
    shapes = tuple((np.shape(x), np.dtype(jax.numpy.result_type(x)).str) for x in leaves)
    path = _cache_dir() / f"{_key(name + ':outputs', static, (str(in_tree), shapes))}.shapes"
    try:
        with path.open("rb") as fh:
            return pickle.load(fh)
    except Exception:  # missing or unreadable: traced again
        pass
    out = jax.eval_shape(fn, *example_args)
    with contextlib.suppress(OSError):
        path.parent.mkdir(parents=True, exist_ok=True)
        _write_pickle(path, out)
    return out
