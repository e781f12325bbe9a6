"""The documentation holds: generated tables equal what their scripts print now."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _block(text: str, name: str) -> str:
    match = re.search(rf"<!-- {name}: [^>]*-->\n(.*?)<!-- /{name} -->", text, re.S)
    assert match, f"no {name} block"
    return match.group(1)


def test_scenario_defaults_in_the_docs_are_the_models_defaults():
    out = subprocess.run(
        [sys.executable, str(ROOT / "docs" / "defaults.py")],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert _block((ROOT / "docs" / "scenarios.md").read_text(), "defaults") == out, (
        "docs/scenarios.md is stale: paste the output of `python docs/defaults.py`"
    )


def test_docs_cite_no_file_users_do_not_have():
    for path in [ROOT / "README.md", *(ROOT / "docs").glob("*.md")]:
        assert "SPEC §" not in path.read_text(), path
