"""The documentation holds: generated tables equal what their scripts print now."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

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


def _summaries():
    import importlib.util

    spec = importlib.util.spec_from_file_location("summaries", ROOT / "docs" / "summaries.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_numbers_the_docs_quote_are_those_of_the_committed_summaries():
    s = _summaries()
    assert s.missing_claims() == []
    committed = {p.stem for p in (ROOT / "docs" / "figures").glob("*.json")}
    assert {n for n in committed if not n.startswith("robot_")} == set(s.RUNS)


@pytest.mark.slow  # CI runs every one (`python docs/summaries.py --check`); 7 s cold here
def test_committed_summaries_are_what_the_code_gives_now():
    """A cheap sample here (one end-effector run, fingers, a network); CI runs every one with
    `python docs/summaries.py --check`."""
    s = _summaries()
    names = ["fig6", "fig11", "consensus"]
    if not s.native_available():
        names.remove("fig6")  # recorded with generated C
    assert s.check(names, write=False) == []
