"""Names in scenarios (agents, obstacles, fingers, scenarios): what the terminal, figures and
replay commands print, so printable and bounded — a name with an escape code could rewrite the
screen, one with a newline breaks the summary's table, a 100 000-character one makes a 300 kB
line."""

from __future__ import annotations

from typing import Annotated

from pydantic import AfterValidator, Field

MAX_NAME = 64


def printable_name(value: str) -> str:
    if not value.isprintable():
        raise ValueError(
            "must be printable: no control characters, newlines, tabs or terminal escape codes"
        )
    return value


# 1–64 printable characters
Name = Annotated[str, Field(min_length=1, max_length=MAX_NAME), AfterValidator(printable_name)]
