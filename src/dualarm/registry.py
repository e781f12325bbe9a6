"""One registry for everything that registers itself by name: laws, obstacle shapes, scenario
kinds (and whatever comes next).

A :class:`Registry` holds named items with their aliases. It finds its built-in items lazily:
asked for a name it does not hold, it imports ``<package>.<name>`` when that module exists (a
summary of end effectors loads no finger code), and asked for every name, it imports every
module of ``<package>`` (:func:`dualarm.plugins.import_all`) and the installed plugins' entry
points (:func:`dualarm.plugins.load_entry_points`). So adding a law, a shape or a kind is one
new file in its package, or one module outside the package (docs/extending.md); help texts,
error messages and ``dualarm list`` read the registry rather than a list of names.
"""

from __future__ import annotations

import importlib
import importlib.util
import threading
from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

from dualarm.plugins import import_all, load_entry_points

T = TypeVar("T")


class Registry(Generic[T]):
    """Items of one sort (``what``: "law", "obstacle shape", …) by name.

    ``package``: where the built-in items' modules live. ``replaces(old, new)``: whether
    registering ``new`` under a name ``old`` holds is a replacement (True: a law re-registered
    from a notebook) rather than a clash (an error naming both)."""

    def __init__(
        self,
        what: str,
        package: str,
        replaces: Callable[[T, T], bool] = lambda old, new: old is new,
    ) -> None:
        self.what = what
        self.package = package
        self._replaces = replaces
        self._items: dict[str, T] = {}
        self._aliases: dict[str, str] = {}  # every spelling → name
        self._discovered = False
        self._lock = threading.RLock()

    # ------------------------------------------------------------------ registering
    def register(self, name: str, item: T, aliases: tuple[str, ...] = ()) -> T:
        """Add ``item`` as ``name`` (and ``aliases``); a name or alias another item holds is
        a ValueError."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"a {self.what} needs a name")
        with self._lock:
            old = self._items.get(name)
            if old is not None and not self._replaces(old, item):
                raise ValueError(f"{self.what} {name!r} is already registered")
            for alias in (name, *aliases):
                holder = self._aliases.get(alias)
                if holder is not None and holder != name:
                    raise ValueError(f"{self.what} alias {alias!r} is already used by {holder!r}")
            if old is not None:
                self._drop_aliases(name)
            self._items[name] = item
            for alias in (name, *aliases):
                self._aliases[alias] = name
        return item

    def unregister(self, name: str) -> None:
        """Remove ``name`` (tests, notebooks); an unknown name is ignored."""
        with self._lock:
            if self._items.pop(name, None) is not None:
                self._drop_aliases(name)

    def _drop_aliases(self, name: str) -> None:
        for alias in [a for a, n in self._aliases.items() if n == name]:
            del self._aliases[alias]

    # ------------------------------------------------------------------ finding
    def discover(self) -> None:
        """Import every built-in module of the package and the installed plugins, once."""
        with self._lock:
            if not self._discovered:
                self._discovered = True  # first: a module may ask the registry itself
                import_all(importlib.import_module(self.package))
        load_entry_points()

    def _find(self, name: str) -> None:
        """Make ``name`` known if any module can: its own module, then every one."""
        if name in self._aliases:
            return
        module = f"{self.package}.{name}"
        if name.isidentifier() and importlib.util.find_spec(module) is not None:
            importlib.import_module(module)
        if name not in self._aliases:
            self.discover()

    def get(self, name: str) -> T:
        """The item called ``name`` (a name or an alias); a ValueError naming the known ones
        otherwise."""
        if not isinstance(name, str):
            raise ValueError(f"a {self.what} is named by a string, got {name!r}")
        self._find(name)
        if name not in self._aliases:
            raise ValueError(f"unknown {self.what} {name!r}: use one of {', '.join(self.names())}")
        return self._items[self._aliases[name]]

    def __contains__(self, name: object) -> bool:
        if not isinstance(name, str):
            return False
        self._find(name)
        return name in self._aliases

    def canonical(self, spelling: str) -> str:
        """The name an alias (or the name itself) stands for."""
        self.get(spelling)
        return self._aliases[spelling]

    def names(self) -> tuple[str, ...]:
        """Every name, the built-in ones and the plugins' included, sorted."""
        self.discover()
        return tuple(sorted(self._items))

    def items(self) -> Iterator[tuple[str, T]]:
        """``(name, item)`` for every item (built-in and plugins')."""
        self.discover()
        return iter(sorted(self._items.items(), key=lambda pair: pair[0]))

    def aliases(self) -> dict[str, str]:
        """Every accepted spelling → its name."""
        self.discover()
        return dict(self._aliases)

    def aliases_of(self, name: str) -> tuple[str, ...]:
        return tuple(a for a, n in self._aliases.items() if n == name and a != name)

    def choices(self) -> str:
        """The built-in items as a help text shows them, ``"second (2), …, modulated (mod)"``
        (the installed plugins are not loaded for it: a help text must not fail)."""
        with self._lock:
            if not self._discovered:
                self._discovered = True
                import_all(importlib.import_module(self.package))
        return ", ".join(
            f"{name} ({', '.join(self.aliases_of(name))})" if self.aliases_of(name) else name
            for name in sorted(self._items)
        )


__all__ = ["Registry"]
