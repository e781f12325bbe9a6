"""The feedback laws of the end-effector agents, by name.

Each law is one module of :mod:`dualarm.laws` that calls :func:`register_law` with a
:class:`Law`: its name and command-line aliases, a title for figures, its branch codes and how
it is evaluated. Everything that names a law (the scenario's ``law`` key, ``--law``, the
branch shares of a summary, figure titles, the stall diagnosis) reads this registry, so a new
law is one new file.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import NamedTuple

import jax

from dualarm.errors import ScenarioError
from dualarm.fields.dipolar import DipolarSystem, OwnGradient
from dualarm.plugins import load_entry_points


class LawOutput(NamedTuple):
    u: jax.Array  # (N,) forward speed
    omega: jax.Array  # (N,) turn rate
    branch: jax.Array  # (N,) int branch code
    theta_nh: jax.Array  # (N,) desired heading
    field: OwnGradient  # the field the law steers on, at P


# (sys, P, reading of (4.7)) -> LawOutput, traced under jit with the law name static
Evaluate = Callable[[DipolarSystem, jax.Array, str], LawOutput]


@dataclass(frozen=True)
class Law:
    """One feedback law for unicycle agents.

    ``branches`` maps the law's branch codes (recorded per agent and step) to names; codes are
    unique across laws. ``switching``: the speed is ``−sgn(S_ii)·(a magnitude)``, which
    chatters on the sliding set ``S_ii = 0`` (what the stall diagnosis looks for).
    ``clipped``: its inputs are clipped to ``|u| ≤ u_max``, ``|ω| ≤ ω_max`` after evaluation
    (laws that saturate themselves set False). ``default_limits``: ``(u_max, ω_max)`` where the
    scenario sets none. ``steering_field``: the system whose field the law steers on, when it
    is not the scenario's own (the records' V and V̇ are of that field; None: the scenario's).
    """

    name: str
    title: str
    evaluate: Evaluate
    branches: Mapping[int, str]
    aliases: tuple[str, ...] = ()
    switching: bool = False
    clipped: bool = True
    default_limits: tuple[float, float] = (float("inf"), float("inf"))
    equation: str = ""
    steering_field: Callable[[DipolarSystem], DipolarSystem] | None = None
    extra: Mapping[str, object] = field(default_factory=dict)


_LAWS: dict[str, Law] = {}


def register_law(law: Law) -> Law:
    """Add ``law``; its name, aliases and branch codes must not clash with a registered one."""
    taken = {alias: name for name, other in _LAWS.items() for alias in (name, *other.aliases)}
    for alias in (law.name, *law.aliases):
        if alias in taken and taken[alias] != law.name:
            raise ValueError(f"law alias {alias!r} is already used by {taken[alias]!r}")
    codes = {code: name for name, other in _LAWS.items() for code in other.branches}
    for code in law.branches:
        if code in codes and codes[code] != law.name:
            raise ValueError(f"branch code {code} is already used by law {codes[code]!r}")
    _LAWS[law.name] = law
    return law


def unregister_law(name: str) -> None:
    """Remove a law registered at run time (tests, notebooks); unknown names are ignored."""
    _LAWS.pop(name, None)


def law_named(name: str) -> Law:
    """The registered law called ``name`` (a name, not an alias)."""
    if name not in _LAWS:
        load_entry_points()
    try:
        return _LAWS[name]
    except KeyError:
        raise ValueError(f"law must be one of {law_names()}, got {name!r}") from None


def law_names() -> tuple[str, ...]:
    """Every registered law's name, in registration order (the installed plugins' included)."""
    load_entry_points()
    return tuple(_LAWS)


def law_aliases() -> dict[str, str]:
    """Every spelling ``--law`` accepts (names and aliases) → the law's name."""
    load_entry_points()
    return {alias: name for name, law in _LAWS.items() for alias in (name, *law.aliases)}


def law_choices() -> str:
    """The registered laws as ``--law`` help shows them: ``"second (2), …, modulated (mod)"``
    (the installed plugins are not loaded for it: a help text must not fail)."""
    return ", ".join(
        f"{name} ({', '.join(law.aliases)})" if law.aliases else name for name, law in _LAWS.items()
    )


def law_name_of(law: str | Law | None) -> str | None:
    """What the Python API takes where it takes a law: a name (passed on as it is), None, or
    a :class:`Law` instance, which is registered (once) and named."""
    if isinstance(law, Law):
        if _LAWS.get(law.name) is not law:
            register_law(law)
        return law.name
    return law


def resolve_law(text: str | None, option: str = "--law") -> str | None:
    """The law a command-line spelling names (``"2"`` → ``"second"``); None stays None."""
    if text is None:
        return None
    aliases = law_aliases()
    if text not in aliases:
        raise ScenarioError(option, f"{text!r} is not one of {', '.join(aliases)}")
    return aliases[text]


def branch_name(code: int) -> str:
    """The name of a branch code of any registered law (``branch_<code>`` if none has it)."""
    for law in _LAWS.values():
        if code in law.branches:
            return law.branches[code]
    return f"branch_{code}"


def branch_legend() -> str:
    """``"0: name; 1: name; …"`` over every registered law (a trajectory attribute)."""
    codes = sorted((code, name) for law in _LAWS.values() for code, name in law.branches.items())
    return "; ".join(f"{code}: {name}" for code, name in codes)
