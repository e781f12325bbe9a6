"""The files one command writes into its ``--out`` folder, as one set.

Each file was already atomic (:func:`~dualarm.outputs.atomic_file`); the set was not: two
processes given the same ``--out`` left one run's ``summary.json`` beside the other's
``trajectory.nc`` (1 of 4 trials, both exit 0), and a disk that filled between two files left
half a set. So a command

* **claims** its folder before it computes anything (:func:`claim_folder`): an exclusive lock
  on ``.<name>.lock`` beside the folder, held until the process ends; a second dualarm process
  asking for the same folder is refused with one line at once, not after its simulation;
* **stages** its files in a folder beside the target and moves them in when all are written
  (:func:`output_set`): into a folder that did not exist, by one ``rename``; into one that does
  (a user's folder may hold other files), file by file, each a ``rename`` on the same file
  system. A set that fails to be written (a full disk, an error) never reaches the target.
"""

from __future__ import annotations

import atexit
import contextlib
import fcntl
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from dualarm.errors import ScenarioError

_claims: dict[Path, IO[bytes]] = {}  # folder → its open, locked lock file (this process's)


def _lock_path(folder: Path) -> Path:
    return folder.parent / f".{folder.name}.lock"


def claim_folder(folder: Path | None, option: str = "--out") -> None:
    """Hold ``folder`` for this process, or refuse (a ScenarioError naming ``option``) when
    another process holds it. Its parent is created if needed."""
    if folder is None:
        return
    folder = Path(os.path.abspath(folder))
    if folder in _claims:
        return
    folder.parent.mkdir(parents=True, exist_ok=True)
    handle = open(_lock_path(folder), "ab")  # noqa: SIM115 (held open: the lock lives with it)
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        raise ScenarioError(
            option,
            f"{folder} is being written by another dualarm process; wait for it to finish "
            "or choose another folder",
        ) from None
    _claims[folder] = handle


def release_folder(folder: Path) -> None:
    """Give ``folder`` back (its lock file removed); a folder not held is ignored."""
    folder = Path(os.path.abspath(folder))
    handle = _claims.pop(folder, None)
    if handle is not None:
        with contextlib.suppress(OSError):
            _lock_path(folder).unlink()
        handle.close()


@contextlib.contextmanager
def output_set(folder: Path) -> Iterator[Path]:
    """A staging folder for the files of ``folder``; when the block succeeds they are moved
    into ``folder`` (see the module), otherwise nothing reaches it. The folder is claimed for
    the block (if the command has not claimed it already) and given back after."""
    folder = Path(os.path.abspath(folder))
    claim_folder(folder)
    staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".part", dir=folder.parent))
    try:
        yield staging
        _publish(staging, folder)
    except OSError as exc:  # name the file the user asked for, not its staged copy
        staged = Path(str(exc.filename or ""))
        if staging not in staged.parents:
            raise
        target = folder / staged.relative_to(staging)
        raise OSError(exc.errno, exc.strerror or str(exc), str(target)) from exc
    finally:
        shutil.rmtree(staging, ignore_errors=True)
        release_folder(folder)


@atexit.register
def _release_all() -> None:
    """A command that claimed a folder and failed before writing leaves no lock file."""
    for folder in list(_claims):
        release_folder(folder)


def _publish(staging: Path, folder: Path) -> None:
    os.chmod(staging, 0o777 & ~_umask())  # mkdtemp's 0700 is for secrets, not results
    if not folder.exists():
        os.rename(staging, folder)
        return
    for item in sorted(staging.iterdir()):
        os.replace(item, folder / item.name)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def published(paths: dict[str, Path], staging: Path, folder: Path) -> dict[str, Path]:
    """``paths`` written into ``staging``, as they are named once moved into ``folder``."""
    return {key: Path(folder) / Path(p).relative_to(staging) for key, p in paths.items()}


__all__ = ["claim_folder", "output_set", "published", "release_folder"]
