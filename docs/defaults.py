"""Print the default of every scenario key, read from the models themselves (docs/scenarios.md
holds this output between its `defaults` markers; tests/test_docs.py keeps them equal).

    python docs/defaults.py
"""

from __future__ import annotations

import types
import typing
from typing import Any

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

from dualarm.end_effectors.enclosure import EncloseSpec
from dualarm.end_effectors.swarm import SwarmSpec
from dualarm.fields.obstacles import DEFAULT_SHAPE, ObstacleShape, shape_class, shape_names
from dualarm.fingers.model import FingerScenario
from dualarm.grasp.model import GraspScenario
from dualarm.network.model import NetworkScenario
from dualarm.scenario import Scenario

KINDS: list[tuple[str, type[BaseModel]]] = [
    ('end effectors (`kind = "end_effectors"`, the default)', Scenario),
    ("`[swarm]` (generates the agents of an end-effector scenario)", SwarmSpec),
    ("`[enclose]` (the leader's goal and the formation, made from the object)", EncloseSpec),
    ('fingers of one hand (`kind = "fingers"`)', FingerScenario),
    ('networks (`kind = "network"`)', NetworkScenario),
    ('grasps (`kind = "grasp"`; `[arms]` is an end-effector scenario)', GraspScenario),
]


def _model_of(annotation: Any) -> tuple[type[BaseModel] | None, bool]:
    """The model a field holds (and whether as a list), looking through ``| None``."""
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:  # an obstacle of any registered shape
        return _model_of(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in typing.get_args(annotation) if a is not type(None)]
        return _model_of(inner[0]) if len(inner) == 1 else (None, False)
    if origin is list:
        model, _ = _model_of(typing.get_args(annotation)[0])
        return model, model is not None
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation, False
    return None, False


def _show(value: Any) -> str:
    if value is PydanticUndefined:
        return "required"
    if value is None:
        return "none"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def shape_rows(prefix: str) -> list[tuple[str, str]]:
    """The keys of every registered obstacle shape, the default (circle) first; a key that
    only some shapes have says which."""
    kinds = [DEFAULT_SHAPE] + [k for k in shape_names() if k != DEFAULT_SHAPE]
    out: dict[str, dict[str, list[str]]] = {}  # key → its default → the shapes with it
    for kind in kinds:
        for name, info in shape_class(kind).model_fields.items():
            default = f'"{DEFAULT_SHAPE}"' if name == "shape" else _show(info.default)
            out.setdefault(name, {}).setdefault(default, []).append(kind)
    out = {"name": out.pop("name"), **out}
    shown = {
        name: "; ".join(
            default if len(have) == len(kinds) else f"{default} ({', '.join(have)})"
            for default, have in defaults.items()
        )
        for name, defaults in out.items()
    }
    return [(f"{prefix}{name}", value) for name, value in shown.items()]


def rows(model: type[BaseModel], prefix: str, values: BaseModel | None) -> list[tuple[str, str]]:
    """(key, default) for every key of ``model``; ``values`` overrides the defaults (a
    section whose default is a configured instance, such as a finger run's solver)."""
    out: list[tuple[str, str]] = []
    nested: list[tuple[str, type[BaseModel], BaseModel | None]] = []
    for name, info in model.model_fields.items():
        sub, many = _model_of(info.annotation)
        if sub is not None and sub is not Scenario:
            default = info.default if isinstance(info.default, BaseModel) else None
            if values is not None:
                default = getattr(values, name)
            section = f"{prefix}{name}[i]." if many else f"{prefix}{name}."
            nested.append((section, sub, default if isinstance(default, BaseModel) else None))
            continue
        if sub is not None:  # a grasp's [arms]: a whole end-effector scenario
            out.append((f"{prefix}{name}", "required (an end-effector scenario)"))
            continue
        default = getattr(values, name) if values is not None else info.default
        out.append((f"{prefix}{name}", _show(default)))
    for section, sub, default in nested:
        out.extend(shape_rows(section) if sub is ObstacleShape else rows(sub, section, default))
    return out


def markdown() -> str:
    lines = []
    for title, model in KINDS:
        lines += [f"**{title}**", "", "| key | default |", "|---|---|"]
        prefix = "swarm." if model is SwarmSpec else ""
        lines += [f"| `{k}` | {v} |" for k, v in rows(model, prefix, None)]
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown(), end="")
