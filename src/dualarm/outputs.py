"""Output paths: checked before any simulation starts, written atomically.

``check_file`` / ``check_dir`` refuse, with the option's name, an output that could not be
written (a parent that is a file, a folder with no write permission, ``/proc`` or ``/sys``, a
file name taken by a directory), so no run is lost to its output. ``atomic_file`` yields a
temporary name in the same folder (same suffix: writers choose the format by it) and renames it
over the target only when the writer succeeded. A command's files as one set:
:mod:`dualarm.output_sets`.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from dualarm.errors import ScenarioError

# pseudo file systems: writable-looking, but not a place for results
FORBIDDEN_ROOTS = (Path("/proc"), Path("/sys"), Path("/dev"))

FIGURE_SUFFIXES = (".png", ".pdf", ".svg")  # what --plot and map --out write


def nearest_existing(path: Path) -> Path:
    """``path`` itself or its closest ancestor that exists."""
    path = Path(os.path.abspath(path))
    return next((p for p in (path, *path.parents) if p.exists()), Path("/"))


def _forbidden(path: Path) -> bool:
    absolute = Path(os.path.abspath(path))
    return any(absolute == root or root in absolute.parents for root in FORBIDDEN_ROOTS)


def _probe(folder: Path, option: str) -> None:
    """Create and remove a file in ``folder``: the only check that every file system answers."""
    try:
        fd, name = tempfile.mkstemp(prefix=".dualarm-probe-", dir=folder)
    except OSError as exc:
        raise ScenarioError(option, f"cannot write in {folder}: {exc.strerror}") from None
    os.close(fd)
    os.unlink(name)


def check_dir(path: Path | None, option: str = "--out", files: tuple[str, ...] = ()) -> None:
    """An output folder that can be created (or exists) and written; ``files`` inside it must
    not be directories."""
    if path is None:
        return
    if _forbidden(path):
        raise ScenarioError(option, f"{path} is on a system file system; choose another folder")
    existing = nearest_existing(path)
    if not existing.is_dir():
        raise ScenarioError(option, f"{existing} exists and is not a directory")
    for name in files:
        if (Path(path) / name).is_dir():
            raise ScenarioError(option, f"{Path(path) / name} is a directory; remove or rename it")
    _probe(existing, option)


def check_file(path: Path | None, option: str = "--out") -> None:
    """An output file whose folder can be created (or exists) and written."""
    if path is None:
        return
    if _forbidden(path):
        raise ScenarioError(option, f"{path} is on a system file system; choose another folder")
    if Path(path).is_dir():
        raise ScenarioError(option, f"{path} is a directory")
    existing = nearest_existing(Path(path).parent)
    if not existing.is_dir():
        raise ScenarioError(option, f"{existing} exists and is not a directory")
    if Path(path).exists() and not os.access(path, os.W_OK):
        raise ScenarioError(option, f"{path} exists and is not writable")
    _probe(existing, option)


def _file_mode(path: Path) -> int:
    """The target's mode if it exists, else what ``open(path, "w")`` would give (umask)."""
    with contextlib.suppress(OSError):
        return path.stat().st_mode & 0o777
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


@contextlib.contextmanager
def atomic_file(path: str | Path) -> Iterator[Path]:
    """A temporary path next to ``path`` (same suffix); renamed to ``path`` if the block
    succeeds, removed if it fails (an ``OSError`` that names no file then names ``path``). The
    folder is created if needed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(
        prefix=f".{path.stem}.", suffix=f".part{path.suffix}", dir=path.parent
    )
    os.close(fd)
    tmp = Path(name)
    try:
        os.chmod(tmp, _file_mode(path))  # mkstemp's 0600 is for secrets, not results
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        if exc.filename is not None:
            raise
        # a failed write (a full disk) names no file: name the one being written, and say why
        # even where the library's error kept no text (PIL, plotly)
        why = exc.strerror or (os.strerror(exc.errno) if exc.errno else "") or str(exc)
        raise OSError(exc.errno, why or "the write failed", str(path)) from exc
    finally:
        tmp.unlink(missing_ok=True)


def write_text_atomic(path: str | Path, text: str) -> Path:
    """``Path(path).write_text(text)`` (UTF-8) through :func:`atomic_file`."""
    with atomic_file(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)
