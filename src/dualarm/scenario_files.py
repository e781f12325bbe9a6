"""Scenario files: the built-ins, TOML in and out, `--set` overrides, and validation errors as one
line that names the field (`agents.leader.start: expected [x, y, θ]`). The models themselves
live in :mod:`dualarm.scenario`; loading a file of any kind is :mod:`dualarm.scenario_kind`."""

from __future__ import annotations

import copy
import math
from importlib import resources
from pathlib import Path
from typing import Any

import tomli
from pydantic import BaseModel, ValidationError

from dualarm.errors import ScenarioError
from dualarm.names import MAX_NAME
from dualarm.scenario import EDGE_KEYS, EDGE_KEYS_BY_KIND, StrictModel


def builtin_names() -> list[str]:
    files = resources.files("dualarm.scenarios")
    return sorted(p.name[: -len(".toml")] for p in files.iterdir() if p.name.endswith(".toml"))


def builtin_hint(name: str) -> str:
    """``did you mean fig4? (dualarm list: 21 built-ins)``: the close names, not all of them
    (the whole list made the error a 300-character line)."""
    import difflib

    names = builtin_names()
    close = difflib.get_close_matches(name, names, n=3, cutoff=0.6)
    listing = f"dualarm list shows all {len(names)} built-ins"
    return f"did you mean {' or '.join(close)}? ({listing})" if close else listing


def builtin_path(name: str) -> Path:
    return Path(str(resources.files("dualarm.scenarios").joinpath(f"{name}.toml")))


def load_raw(source: str | Path) -> dict[str, Any]:
    """The scenario's TOML table, from a built-in name or a file path."""
    text_source = str(source)
    path = Path(text_source)
    if text_source in builtin_names():
        path = builtin_path(text_source)
    elif not path.is_file():  # also rejects directories
        raise ScenarioError(
            "scenario",
            f"{text_source!r} is neither a built-in scenario nor a TOML file; "
            + builtin_hint(text_source),
        )
    try:
        if path.stat().st_size > MAX_TOML_BYTES:
            raise ScenarioError("scenario", f"{path} is larger than {MAX_TOML_BYTES} bytes")
        raw = parse_toml(path.read_bytes().decode("utf-8"), str(path))
    except UnicodeDecodeError as exc:
        raise ScenarioError("scenario", f"{path} is not valid TOML: {exc}") from exc
    except OSError as exc:
        raise ScenarioError("scenario", f"cannot read {path}: {exc.strerror}") from exc
    raw.setdefault("name", path.stem)
    return raw


MAX_TOML_BYTES = 16 * 2**20


MAX_DEPTH = 16  # tables and arrays inside each other; the deepest scenario format uses 5


MAX_INTEGER = 2**63  # integers beyond this are typos (and Python refuses > 4300 digits)


def parse_toml(text: str, where: str = "scenario") -> dict[str, Any]:
    """``tomli.loads`` (the standard library's tomllib, compiled: 1.2 s instead of 3.0 s for
    100 000 obstacles) whose every failure (syntax, nesting too deep for the parser, an
    integer of thousands of digits) is a :class:`ScenarioError`; the result passes
    :func:`check_nesting`."""
    try:
        raw = tomli.loads(text)
    except RecursionError:
        raise ScenarioError(where, f"nested more than {MAX_DEPTH} levels deep") from None
    except tomli.TOMLDecodeError as exc:
        raise ScenarioError(where, f"is not valid TOML: {exc}") from None
    except ValueError:  # int()'s limit of 4300 digits
        raise ScenarioError(where, "holds an integer of more than 4300 digits") from None
    check_nesting(raw, "")
    return raw


def check_nesting(value: Any, where: str) -> None:
    """Refuse values nested deeper than :data:`MAX_DEPTH` or integers beyond ±2⁶³, naming
    the dotted path (iterative: no recursion limit to hit; the path is written only for the
    node refused: formatting one per node cost 0.6 s for 100 000 obstacles)."""
    stack: list[tuple[Any, int, Any, int]] = [(value, -1, None, 0)]  # node, parent, key, depth
    seen: list[tuple[int, Any]] = []  # (parent, key) of every node taken off the stack

    def path_of(parent: int, key: Any) -> str:
        parts = []
        while key is not None:
            parts.append(str(key))
            parent, key = seen[parent] if parent >= 0 else (-1, None)
        return ".".join([where] * bool(where) + parts[::-1])

    while stack:
        node, parent, key, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise ScenarioError(
                path_of(parent, key) or "scenario", f"nested more than {MAX_DEPTH} levels deep"
            )
        if isinstance(node, dict):
            seen.append((parent, key))
            me = len(seen) - 1
            stack.extend((v, me, k, depth + 1) for k, v in node.items())
        elif isinstance(node, list | tuple):
            seen.append((parent, key))
            me = len(seen) - 1
            stack.extend((v, me, i, depth + 1) for i, v in enumerate(node))
        elif isinstance(node, int) and not isinstance(node, bool) and abs(node) >= MAX_INTEGER:
            raise ScenarioError(
                path_of(parent, key) or "scenario", "integer too large (at most 2^63)"
            )


def _parse_value(text: str) -> Any:
    """A TOML value; failing that, a list of numbers in ``pi`` (``[0.6, 0.9, -pi/2]``); failing
    that, the bare string (``dopri5``, ``-pi/2``). Nesting too deep for the parser and
    integers of thousands of digits raise ValueError."""
    try:
        return tomli.loads(f"v = {text}")["v"]
    except tomli.TOMLDecodeError:
        pass
    except RecursionError:
        raise ValueError(f"nested more than {MAX_DEPTH} levels deep") from None
    except ValueError:  # int()'s limit of 4300 digits
        raise ValueError("an integer of more than 4300 digits is not a usable value") from None
    inner = text.strip()
    if inner.startswith("[") and inner.endswith("]"):
        items = [item.strip().strip('"').strip("'") for item in inner[1:-1].split(",")]
        if all(items):
            return items  # validated (and evaluated) by the model
    return text


def apply_overrides(raw: dict[str, Any], overrides: list[str] | dict[str, Any]) -> dict[str, Any]:
    """Set fields by dotted path: ``field.k=4``, ``agents.leader.start=[0.5, 0.8, -pi/2]``.

    List items are addressed by index or, for agents and obstacles, by name.
    """
    raw = copy.deepcopy(raw)
    items = overrides.items() if isinstance(overrides, dict) else [_split(o) for o in overrides]
    for key, value in items:
        if isinstance(value, str) and not isinstance(overrides, dict):
            try:
                value = _parse_value(value)
            except ValueError as exc:
                raise ScenarioError(key, str(exc)) from None
        check_nesting(value, key)
        parts = key.split(".")
        node: Any = raw
        for depth, part in enumerate(parts[:-1]):
            node = _descend(node, part, ".".join(parts[: depth + 1]))
        last = parts[-1]
        if isinstance(node, list):
            node[_list_index(node, last, key)] = value
        elif isinstance(node, dict):
            node[last] = value
        else:
            raise ScenarioError(".".join(parts[:-1]), "is a value, not a table")
    return raw


def _split(item: str) -> tuple[str, str]:
    if "=" not in item:
        raise ScenarioError("--set", f"expected key=value, got {item!r}")
    key, value = item.split("=", 1)
    if not key.strip():
        raise ScenarioError("--set", f"empty key in {item!r}")
    return key.strip(), value.strip()


def _list_index(node: list, part: str, path: str) -> int:
    if part.lstrip("-").isdigit():
        idx = int(part)
        if not 0 <= idx < len(node):  # a negative index would silently count from the end
            raise ScenarioError(path, f"index {idx} out of range (0..{len(node) - 1})")
        return idx
    names = [item.get("name") for item in node if isinstance(item, dict)]
    if part in names:
        return names.index(part)
    raise ScenarioError(path, f"no item named {part!r} (have {names})")


def _descend(node: Any, part: str, path: str) -> Any:
    if isinstance(node, list):
        return node[_list_index(node, part, path)]
    if isinstance(node, dict):
        return node.setdefault(part, {})  # an unknown table is reported by validation
    raise ScenarioError(path.rsplit(".", 1)[0], "is a value, not a table")


SHAPES = {
    "start": "[x, y, θ]",
    "goal": "[x, y, θ]",
    "offset": "[x, y, θ]",
    "center": "[x, y]",
    "axis": "[x, y, z]",
    "rotation_vector": "[x, y, z]",
}


SHAPE_ERRORS = ("missing", "too_long", "too_short", "tuple_type")


def _is_nan(value: Any) -> bool:
    return isinstance(value, float) and math.isnan(value)


def format_validation_error(exc: ValidationError) -> ScenarioError:
    err = exc.errors()[0]
    parts = list(err["loc"])
    msg = err["msg"].removeprefix("Value error, ")
    if parts and isinstance(parts[-1], int) and err["type"] == "missing":
        parts = parts[:-1]  # a list too short: its first missing item is reported
    key = parts[-1] if parts else None
    loc = ".".join(str(p) for p in parts)
    head, sep, rest = msg.partition(": ")
    if sep and " " not in head and not loc:  # a model-level check that names its own field
        loc, msg = head, rest
    loc = loc or "scenario"
    if err["type"] == "extra_forbidden":
        msg = "unknown field (check the spelling; see docs/scenarios.md for the allowed keys)"
    elif err["type"] in SHAPE_ERRORS and key in SHAPES:
        msg = f"expected {SHAPES[key]}, got {_show(err.get('input'))}"
    elif err["type"] == "missing":
        msg = "required field is missing"
    elif _is_nan(err.get("input")):
        msg = "is NaN (not a number); give a finite value"
    return ScenarioError(loc, msg)


def _show(value: Any) -> str:
    """A user's value as they would write it in TOML (lists with brackets, no Python quotes
    around numbers)."""
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    return repr(value) if isinstance(value, str) else str(value)


def named_path(raw: dict[str, Any], field: str) -> str:
    """``field`` with list indices replaced by the items' names where they have unique ones
    (``obstacles.1.radius`` → ``obstacles.post_right.radius``); ``--set`` accepts either."""
    node: Any = raw
    out: list[str] = []
    for part in field.split("."):
        if isinstance(node, list) and part.isdigit() and int(part) < len(node):
            item = node[int(part)]
            name = item.get("name") if isinstance(item, dict) else None
            names = [i.get("name") for i in node if isinstance(i, dict)]
            ok = (
                isinstance(name, str)
                and 0 < len(name) <= MAX_NAME
                and name.isprintable()  # an invalid name is shown by its index, never raw
                and "." not in name
                and not name.isdigit()
            )
            # ok holds isinstance(name, str): the checker does not narrow through the flag
            out.append(name if ok and names.count(name) == 1 else part)  # type: ignore[arg-type]
            node = item
        else:
            out.append(part)
            node = node.get(part) if isinstance(node, dict) else None
    return ".".join(out)


def validate_model(model: type[BaseModel], raw: dict[str, Any]) -> Any:
    """``model`` validated from ``raw``, a failure as one :class:`ScenarioError` line."""
    try:
        return model.model_validate(raw)
    except ValidationError as exc:
        raise format_validation_error(exc) from None


def scenario_to_toml(scenario: StrictModel) -> str:
    """A TOML text that loads back to the same scenario (stored with every trajectory)."""
    data = scenario.model_dump(exclude_none=True)
    _keep_own_edge_keys(data)
    return _dump_toml(data)


def _keep_own_edge_keys(data: dict[str, Any]) -> None:
    """Drop, in every formation table (nested ones too), the keys of other edge kinds."""
    for edge in data.get("formation", []):
        for key in set(EDGE_KEYS) - set(EDGE_KEYS_BY_KIND[edge["kind"]]):
            edge.pop(key, None)
    for value in data.values():
        if isinstance(value, dict):
            _keep_own_edge_keys(value)


def _dump_toml(data: dict[str, Any], prefix: str = "") -> str:
    lines: list[str] = []
    tables: list[tuple[str, Any]] = []
    for key, value in data.items():
        if (
            isinstance(value, dict)
            or isinstance(value, list)
            and value
            and isinstance(value[0], dict)
        ):
            tables.append((key, value))
        else:
            lines.append(f"{key} = {_toml_value(value)}")
    out = "\n".join(lines)
    for key, value in tables:
        full = f"{prefix}{key}"
        if isinstance(value, dict):
            out += f"\n\n[{full}]\n" + _dump_toml(value, prefix=f"{full}.")
        else:
            for item in value:
                out += f"\n\n[[{full}]]\n" + _dump_toml(item, prefix=f"{full}.")
    return out.strip() + "\n"


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(float(value)) if isinstance(value, float) else str(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")
