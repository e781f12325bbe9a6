"""Discovery of what registers itself (laws, scenario kinds, obstacle shapes), inside the package
and from outside it.

Inside: a package that holds registered types calls :func:`import_all` from its ``__init__``:
every module in it is imported once, in name order, so adding a law, a kind or a shape is one
new file in its package, with no list to extend elsewhere.

Outside (docs/extending.md): a module that registers laws, shapes or kinds with the functions of
:mod:`dualarm.extend` is loaded

* from an installed package, through the entry-point group ``dualarm.plugins``
  (``[project.entry-points."dualarm.plugins"] mine = "my_package.my_module"``): every such
  module is imported the first time a registry is asked for a name it does not know
  (:func:`load_entry_points`), and by every command line;
* from a file, ``dualarm --plugin FILE.py …`` (repeatable) or :func:`load_plugin_file`.

The files loaded in this process are remembered (:func:`plugin_files`) so that a sweep's
workers load them too.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import pkgutil
import sys
import threading
from pathlib import Path
from types import ModuleType

from dualarm.errors import ScenarioError

ENTRY_POINT_GROUP = "dualarm.plugins"

_lock = threading.RLock()
_entry_points_loaded = False
_files: dict[Path, ModuleType] = {}


def import_all(package: ModuleType) -> list[str]:
    """Import every module of ``package`` (not sub-packages); returns their names."""
    names = sorted(
        info.name
        for info in pkgutil.iter_modules(package.__path__)
        if not info.ispkg and not info.name.startswith("_")
    )
    for name in names:
        importlib.import_module(f"{package.__name__}.{name}")
    return names


def load_entry_points() -> list[str]:
    """Import every module the installed packages name in the group ``dualarm.plugins``, once
    per process; returns the entry points' names. A plugin that fails to import is a
    :class:`~dualarm.errors.ScenarioError` naming it (its own traceback is chained)."""
    global _entry_points_loaded
    with _lock:
        if _entry_points_loaded:
            return []
        _entry_points_loaded = True  # before loading: a plugin may ask a registry itself
        names = []
        for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
            try:
                target = ep.load()
            except Exception as exc:
                raise ScenarioError(
                    f"plugin {ep.name!r}",
                    f"the entry point {ep.value!r} (group {ENTRY_POINT_GROUP}) failed to "
                    f"load: {type(exc).__name__}: {exc}",
                ) from exc
            if callable(target) and not isinstance(target, type):
                target()  # an entry point may name a function that registers
            names.append(ep.name)
        return names


def load_plugin_file(path: str | Path) -> ModuleType:
    """Import the Python file ``path`` (a module that registers laws, shapes or kinds) once;
    refuses a missing file, one that is not ``.py`` and one that fails to import, with a
    message naming ``--plugin``."""
    file = Path(path).expanduser()
    if file.suffix != ".py":
        raise ScenarioError("--plugin", f"{str(path)!r} is not a Python file (FILE.py)")
    if not file.is_file():
        raise ScenarioError("--plugin", f"{str(path)!r}: no such file")
    key = file.resolve()
    with _lock:
        if key in _files:
            return _files[key]
        name = f"dualarm_plugin_{key.stem}_{abs(hash(str(key))):x}"
        spec = importlib.util.spec_from_file_location(name, key)
        if spec is None or spec.loader is None:
            raise ScenarioError("--plugin", f"{str(path)!r} cannot be imported")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except ScenarioError:
            sys.modules.pop(name, None)
            raise
        except Exception as exc:
            sys.modules.pop(name, None)
            raise ScenarioError(
                "--plugin", f"{str(path)!r} failed to import: {type(exc).__name__}: {exc}"
            ) from exc
        _files[key] = module
        return module


def unload_plugin_files() -> None:
    """Forget the plugin files loaded in this process, so the next :func:`load_plugin_file`
    executes them again (tests and notebooks; what they registered stays registered)."""
    with _lock:
        for module in _files.values():
            sys.modules.pop(module.__name__, None)
        _files.clear()


def plugin_files() -> list[str]:
    """The plugin files loaded in this process (absolute paths), in load order."""
    return [str(p) for p in _files]
