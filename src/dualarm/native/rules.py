"""The table of C rules for one entry of a primitive, filled by decorators.

``@rule("add", "sub", kinds=...)`` files a function under those primitives' names for operands
of the given C kinds (:attr:`~dualarm.native.symbols.Sym.kind`); it receives the operands as C
expressions of that one kind. ``@entry_rule(...)`` files a function that takes the operands as
entries, for primitives whose operands differ in kind (a select's index, a conversion's input).
:mod:`~dualarm.native.arithmetic` and :mod:`~dualarm.native.math_functions` hold the rules;
:meth:`Emitter.operation <dualarm.native.codegen.Emitter.operation>` looks them up.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from dualarm.native.codegen import Emitter
    from dualarm.native.symbols import Sym

ANY_KIND = "dlb"
FLOATS = "d"
INTEGERS = "lb"  # booleans are integers here: −1/0 masks in int64 lanes


@dataclass(frozen=True)
class Operation:
    """One entry of an equation: the primitive, its operands (as entries and as C expressions
    of one kind) and its parameters."""

    name: str
    args: list
    refs: list[str]
    kind: str
    params: dict


Rule = Callable[["Emitter", Operation], "Sym"]
EntryRule = Callable[["Emitter", list, dict], "Sym"]

RULES: dict[tuple[str, str], Rule] = {}  # (primitive name, operand kind) → rule
ENTRY_RULES: dict[str, EntryRule] = {}


def rule(*names: str, kinds: str = ANY_KIND) -> Callable[[Rule], Rule]:
    """Files the decorated function as the C rule of ``names`` on operands of ``kinds``."""

    def register(fn: Rule) -> Rule:
        for name in names:
            for kind in kinds:
                if (name, kind) in RULES:
                    raise ValueError(f"two C rules for {name!r} on kind {kind!r}")
                RULES[name, kind] = fn
        return fn

    return register


def entry_rule(*names: str) -> Callable[[EntryRule], EntryRule]:
    """Files the decorated function as the C rule of ``names``, given the operands as entries."""

    def register(fn: EntryRule) -> EntryRule:
        for name in names:
            if name in ENTRY_RULES:
                raise ValueError(f"two C rules for {name!r}")
            ENTRY_RULES[name] = fn
        return fn

    return register
