"""Scenario kinds as registered types, and loading a scenario of any kind.

A kind (end effectors, fingers, a neighbour network, a grasp, …) is one module of the
package :mod:`dualarm.kinds` that defines a :class:`ScenarioKind` subclass and calls
:func:`register_kind`: its scenario model, how it is validated and simulated, the trajectory
class of its runs, and how they are drawn and swept. Everything that dispatches on a kind asks
this registry. The kind called ``name`` lives in the module ``dualarm.kinds.<name>``, imported
the first time the kind is asked for (a summary of end effectors loads no finger code), and
:func:`registered_kinds` imports them all: a new kind is one new file there.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, NamedTuple

from dualarm.errors import ScenarioError
from dualarm.registry import Registry
from dualarm.scenario_files import (
    apply_overrides,
    check_nesting,
    load_raw,
    named_path,
    validate_model,
)
from dualarm.work import Work, choose_evaluation, estimate

# a run of the kind (a dualarm.trajectory.RunRecord; that module imports this one, so it is
# not named here)
Trajectory = Any
ProgressCallback = Callable[[float, float], None]


class ScenarioKind:
    """What one kind of scenario is and does. Subclasses set :attr:`name` and :attr:`model` and
    override the hooks their runs support; the defaults say plainly what a kind cannot do."""

    name: str = ""
    model: type = object
    # the attribute of a saved run holding its scenario as TOML
    scenario_attr: str = "scenario_toml"
    # variables every saved run of the kind holds (a file lacking one is damaged)
    required_variables: tuple[str, ...] = ()
    # options of simulate() the kind's runs take (others must be left at None / "auto")
    options: tuple[str, ...] = ()
    sweepable: bool = False
    draws_starts: bool = False  # its sweeps' random starts come from :meth:`random_starts`

    # ------------------------------------------------------------------ scenarios
    def expand(self, raw: dict[str, Any]) -> dict[str, Any]:
        """The raw table before validation (e.g. a ``[swarm]`` table into agents)."""
        return raw

    def check(self, scenario: Any) -> None:
        """Refuse what the model accepts but the kind's laws do not define."""

    def validate(self, raw: dict[str, Any]) -> Any:
        scenario = validate_model(self.model, self.expand(raw))
        self.check(scenario)
        return scenario

    def solver(self, scenario: Any) -> Any | None:
        """The run's ``[solver]`` settings (``t_max``, ``dt``, ``record_dt``, ``max_steps``), or
        None for a kind whose runs have none (its work is then not estimated)."""
        return getattr(scenario, "solver", None)

    def bodies(self, scenario: Any) -> tuple[int, int]:
        """``(agents, obstacles)``: what a step's cost grows with (:mod:`dualarm.work`)."""
        return 1, 0

    def work(self, scenario: Any, runs: int = 1) -> Work:
        """The size of ``runs`` runs, checked against the limits before any starts."""
        s = self.solver(scenario)
        if s is None:
            return Work(runs, 0.0, sum(self.bodies(scenario)), 0.0)
        return estimate(s, self.bodies(scenario), runs)

    def raw_work(self, raw: dict[str, Any]) -> Work | None:
        """The size of one run of a scenario table read but not yet validated (a large file's
        size is said before the seconds its validation takes), or None where this kind cannot
        tell; the validated scenario's :meth:`work` is the one checked."""
        return None

    def evaluation(self, scenario: Any, requested: str) -> str:
        """The evaluation a run of ``scenario`` uses when ``requested`` (``"auto"``: the array
        code for systems too large for the generated C)."""
        return choose_evaluation(self.bodies(scenario), requested)

    def t_max(self, scenario: Any) -> float | None:
        """The time limit the progress bar counts towards (None: no bar total)."""
        s = self.solver(scenario)
        return None if s is None else float(s.t_max)

    def summary_lines(self, summary: Mapping[str, Any]) -> list[str]:
        """The terminal's lines for a run's summary (``dualarm run``), the verdict first; by
        default ``scenario: reason at t = …`` and then every other plain value."""
        head = f"{summary.get('scenario', self.name)}: {summary.get('reason', 'finished')}"
        if isinstance(summary.get("t_final"), int | float):
            head += f" at t = {summary['t_final']:.4g} s"
        skip = {"scenario", "reason", "t_final"}
        return [head] + [
            f"{key}: {value}"
            for key, value in summary.items()
            if key not in skip and isinstance(value, str | int | float | bool | type(None))
        ]

    def end_effectors(self, scenario: Any) -> tuple[Any, str] | None:
        """The end-effector scenario a robot's arms follow and the key prefix of its fields
        in this kind's files (``"arms."`` in a grasp); None: no end effectors to drive."""
        return None

    def holds_object(self, scenario: Any) -> bool:
        """Whether the scenario's hands grasp an object (what the physics loops need)."""
        return False

    # ------------------------------------------------------------------ runs
    def check_options(self, options: Mapping[str, Any]) -> None:
        """Refuse a simulate() option this kind does not take (``evaluation`` may be auto)."""
        for option, value in options.items():
            if option in self.options or value is None or (option, value) == ("evaluation", "auto"):
                continue
            if option == "evaluation" and value == "array":
                continue  # every kind runs as XLA array code
            raise ScenarioError(option, f"applies to end-effector scenarios, not to {self.name}")

    def simulate(self, scenario: Any, progress: ProgressCallback | None = None, **options: Any):
        raise NotImplementedError(f"kind {self.name!r} does not simulate")

    def trajectory_class(self) -> type:
        raise NotImplementedError(f"kind {self.name!r} has no trajectory class")

    def owns(self, attrs: Mapping[str, Any]) -> bool:
        """Whether a saved run with these attributes is of this kind."""
        return attrs.get("kind") == self.name

    def drawing(self, traj: Trajectory) -> Any:
        """How the pictures draw a run of this kind: a :class:`dualarm.viz.drawings.Drawing`
        (the built-in kinds import theirs when a picture is asked for)."""
        raise ScenarioError("scenario", f"runs of kind {self.name!r} have no pictures")

    def scenario_drawing(self, scenario: Any) -> Any:
        """:meth:`drawing` for a scenario, before it runs."""
        raise ScenarioError("scenario", f"scenarios of kind {self.name!r} have no pictures")

    # ------------------------------------------------------------------ pictures
    def plot(self, traj: Trajectory, path: str | Path | None = None, **kwargs: Any):
        raise ScenarioError("--plot", f"runs of kind {self.name!r} have no figure")

    def animate(self, traj: Trajectory, path: str | Path, **kwargs: Any):
        raise ScenarioError("--animate", f"runs of kind {self.name!r} have no animation")

    def view(self, traj: Trajectory, path: str | Path, **kwargs: Any):
        raise ScenarioError("--view", f"runs of kind {self.name!r} have no interactive page")

    def check_drawable(self, scenario: Any) -> None:
        """Refuse, before any simulation, a scenario the pictures cannot draw."""

    # ------------------------------------------------------------------ sweeps
    def check_sweep(self, law: str | None, evaluation: str, random_starts: int | None) -> None:
        """Refuse sweep options the kind does not take, before any row runs."""
        if not self.sweepable:
            raise ScenarioError("scenario", f"kind {self.name!r} cannot be swept")
        if law is not None and "law" not in self.options:
            raise ScenarioError("law", f"applies to end-effector scenarios, not to {self.name}")
        if evaluation != "auto" and "evaluation" not in self.options:
            raise ScenarioError(
                "--evaluation", f"applies to end-effector scenarios, not to {self.name}"
            )
        if random_starts is not None and not self.draws_starts:
            raise ScenarioError(
                "--random-starts", f"draws end-effector starts; not for {self.name}"
            )

    def random_starts(self, scenario: Any, count: int, seed: int) -> list[dict[str, Any]] | None:
        """``count`` rows of overrides, each a random feasible start, for a kind that draws its
        own (:attr:`draws_starts`; :meth:`check_sweep` then admits them); None: the sweep draws
        end-effector starts (:func:`dualarm.sweep.axes.random_starts`)."""
        return None

    def sweep_rows(
        self, scenarios: list, chunk_size: int, law: str | None, options: Mapping[str, Any]
    ) -> dict[str, Any]:
        """The outcome of a chunk's rows (None: invalid) as arrays with a leading run axis:
        ``status``, ``t_final``, ``steps``, ``position_error`` (run, item) and the kind's own
        columns (:meth:`sweep_columns`)."""
        raise ScenarioError("scenario", f"kind {self.name!r} cannot be swept")

    def sweep_columns(self, base: Any, column: Callable[..., Any]) -> SweepColumns:
        """The sweep table's variables of this kind: ``column(key, fill_shape, fill)`` gives
        the rows' values of one key of :meth:`sweep_rows` (invalid chunks filled)."""
        raise ScenarioError("scenario", f"kind {self.name!r} cannot be swept")


class SweepColumns(NamedTuple):
    """A kind's part of the sweep table: per-row items (``agent``, ``finger`` …) and their
    names, the kind's own variables (name → (dims, values)) and coordinates."""

    per: str
    names: list[str]
    variables: dict[str, Any]
    coords: dict[str, Any]


KINDS: Registry[ScenarioKind] = Registry(
    "scenario kind", "dualarm.kinds", replaces=lambda old, new: type(old) is type(new)
)
DEFAULT_KIND = "end_effectors"  # a file without `kind`


def register_kind(kind: ScenarioKind) -> ScenarioKind:
    return KINDS.register(kind.name, kind)


def unregister_kind(name: str) -> None:
    """Remove a kind registered at run time (tests, notebooks); unknown names are ignored."""
    KINDS.unregister(name)


def registered_kinds() -> dict[str, ScenarioKind]:
    """Every kind, the built-in modules of :mod:`dualarm.kinds` imported on first use."""
    return dict(KINDS.items())


def kind_names() -> tuple[str, ...]:
    """Every registered scenario kind's name (the plugins' included)."""
    return KINDS.names()


def kind_named(name: str) -> ScenarioKind:
    try:
        return KINDS.get(name)
    except ValueError as exc:
        raise ScenarioError("kind", str(exc)) from None


def kind_of(scenario: Any) -> ScenarioKind:
    """The kind of a validated scenario (its ``kind`` field)."""
    return kind_named(getattr(scenario, "kind", DEFAULT_KIND))


def kind_of_data(attrs: Mapping[str, Any]) -> ScenarioKind:
    """The kind of a run from its Dataset's attributes: the ``kind`` it records, else (files
    written before runs recorded it) the first kind that claims it, else end effectors."""
    name = attrs.get("kind")
    if isinstance(name, str):
        return kind_named(name)
    for kind in registered_kinds().values():
        if kind.owns(attrs):
            return kind
    return kind_named(DEFAULT_KIND)


# ---------------------------------------------------------------------- loading
def build_scenario(raw: dict[str, Any]) -> Any:
    """The validated scenario of a raw table, of the kind its ``kind`` key names."""
    name = raw.get("kind", DEFAULT_KIND)
    kind = kind_named(name) if isinstance(name, str) else None
    if kind is None:
        raise ScenarioError("kind", f"expected a kind name, got {name!r}")
    try:
        return kind.validate(raw)
    except ScenarioError as exc:
        raise ScenarioError(named_path(raw, exc.field), exc.message) from None


def raw_scenario(
    source: str | Path | dict[str, Any], overrides: list[str] | dict[str, Any] | None = None
) -> dict[str, Any]:
    """A scenario's table (a built-in name, a TOML path or a dict), overridden, not validated."""
    if isinstance(source, dict):
        check_nesting(source, "")
    raw = copy.deepcopy(source) if isinstance(source, dict) else load_raw(source)
    if overrides:
        raw = apply_overrides(raw, overrides)
    return raw


def raw_kind(raw: dict[str, Any]) -> ScenarioKind | None:
    """The kind a raw table names (None: not a kind's name; validation will say so)."""
    name = raw.get("kind", DEFAULT_KIND)
    return kind_named(name) if isinstance(name, str) and name in kind_names() else None


def load_scenario(
    source: str | Path | dict[str, Any], overrides: list[str] | dict[str, Any] | None = None
) -> Any:
    """Load, override and validate a scenario (a built-in name, a TOML path or a dict)."""
    return build_scenario(raw_scenario(source, overrides))
