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
from dualarm.registry import Registry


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

    ``branches`` maps the law's branch codes (recorded per agent and step) to names; the codes
    are the law's own (two laws may use the same integers). ``switching``: the speed is
    ``−sgn(S_ii)·(a magnitude)``, which chatters on the sliding set ``S_ii = 0`` (what the stall
    diagnosis looks for).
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


LAWS: Registry[Law] = Registry("law", "dualarm.laws", replaces=lambda old, new: True)


def register_law(law: Law) -> Law:
    """Add ``law`` (a law of the same name is replaced); its aliases must not be another's."""
    return LAWS.register(law.name, law, law.aliases)


def unregister_law(name: str) -> None:
    """Remove a law registered at run time (tests, notebooks); unknown names are ignored."""
    LAWS.unregister(name)


def law_named(name: str) -> Law:
    """The registered law called ``name`` (a name or an alias)."""
    return LAWS.get(name)


def law_names() -> tuple[str, ...]:
    """Every registered law's name, sorted (the installed plugins' included)."""
    return LAWS.names()


def law_aliases() -> dict[str, str]:
    """Every spelling ``--law`` accepts (names and aliases) → the law's name."""
    return LAWS.aliases()


def law_choices() -> str:
    """The registered laws as ``--law`` help shows them: ``"second (2), …, modulated (mod)"``."""
    return LAWS.choices()


def law_name_of(law: str | Law | None) -> str | None:
    """What the Python API takes where it takes a law: a name (passed on as it is), None, or
    a :class:`Law` instance, which is registered (once) and named."""
    if isinstance(law, Law):
        if law.name not in LAWS or LAWS.get(law.name) is not law:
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


def branch_name(law: str, code: int) -> str:
    """The name of ``law``'s branch ``code`` (``branch_<code>`` where the law has none)."""
    return law_named(law).branches.get(code, f"branch_{code}") if law in LAWS else f"branch_{code}"


def branch_legend(law: str) -> str:
    """``"0: name; 1: name; …"``: ``law``'s branch codes (a trajectory attribute)."""
    codes = sorted(law_named(law).branches.items()) if law in LAWS else []
    return "; ".join(f"{code}: {name}" for code, name in codes)
