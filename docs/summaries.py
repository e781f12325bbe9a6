"""The JSON summaries behind the docs' tables (docs/figures/*.json): regenerate them, compare
them with what the code gives now, and check the numbers the docs quote from them.

    python docs/summaries.py --check [NAME ...]   # rerun, exit 1 on drift (CI runs this)
    python docs/summaries.py --write [NAME ...]   # rerun and rewrite the JSON files
    python docs/summaries.py --claims             # only the docs' quoted numbers (no runs)

Each run is the `dualarm run` command that docs/make_figures.sh gives (without --plot), with
the evaluation recorded in the JSON (a run recorded as generated C is compared with generated
C; where no C compiler is found it is skipped and said so).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"

BUILTINS = [
    *("fig4", "fig5", "fig6", "fig7", "fig4_first", "robust", "ring3"),
    *("fig8", "fig9", "fig10", "fig11", "fig12", "fig13"),
    *("grasp", "grasp3d", "consensus", "neighbours"),
]
RUNS: dict[str, list[str]] = {
    **{name: [name] for name in BUILTINS},
    "fig4_first_law_k80": ["fig4", "--law", "1", "--set", "solver.t_max=5"],
    "fig7_k72": [
        "fig7",
        "--set",
        "field.k=72",
        "--set",
        "field.eps_nh=0.1",
        "--set",
        "solver.t_max=20",
    ],  # fmt: skip
}

# (doc, summary, phrase): the phrase, filled from the summary, must appear in the doc
CLAIMS: list[tuple[str, str, str]] = [
    ("reproduction.md", "fig4", "converged at t = {t_final:.1f} s"),
    ("reproduction.md", "fig4", "errors {err0:.1e} / {err1:.1e} m"),
    ("reproduction.md", "fig5", "converged at {t_final:.3g} s (k = 6)"),
    ("reproduction.md", "fig6", "converged at {t_final:.3g} s (k = 6)"),
    ("reproduction.md", "fig7", "converge at {t_final:.3g} s (k = 6)"),
    ("reproduction.md", "fig7_k72", "stalls {err0:.2f} m short"),
    ("reproduction.md", "fig4_first", "converges at {t_final:.2f} s"),
    ("reproduction.md", "ring3", "hybrid law by default ({t_final:.2f} s"),
    ("reproduction.md", "robust", "clearance {min_clearance:.1e}"),
    ("fingers.md", "fig8", "converge ({t_final:.1f} s)"),
    ("fingers.md", "fig11", "converges ({t_final:.1f} s)"),
    ("fingers.md", "consensus", "meet in {t_final:.1f} s"),
    ("fingers.md", "neighbours", "converges in {t_final:.1f} s"),
]

TOLERANCES = {  # key: (relative, absolute); keys not listed are compared exactly
    "t_final": (1e-3, 1e-9),
    "steps": (1e-3, 0),
    "min_clearance": (1e-2, 1e-6),
    "position_error": (2e-2, 2e-5),
    "min_margin": (1e-2, 1e-6),
}
COMPARED = ("converged", "reason", "t_final", "steps", "rejected_steps", "min_clearance")


def load(name: str) -> dict[str, Any]:
    return json.loads((FIGURES / f"{name}.json").read_text())


def run(name: str, evaluation: str | None) -> dict[str, Any]:
    """The summary of the docs' command for ``name``, as ``dualarm run --json`` prints it."""
    extra = ["--evaluation", evaluation] if evaluation else []
    out = subprocess.run(
        [sys.executable, "-m", "dualarm", "run", "--allow-unconverged", *RUNS[name], *extra]
        + ["--json"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    if out.returncode != 0:
        raise RuntimeError(f"{name}: exit {out.returncode}: {out.stderr.strip()}")
    return json.loads(out.stdout)


def _close(key: str, old: Any, new: Any) -> bool:
    if isinstance(old, float | int) and isinstance(new, float | int) and key in TOLERANCES:
        rel, abs_ = TOLERANCES[key]
        return math.isclose(old, new, rel_tol=rel, abs_tol=abs_)
    return old == new


def drift(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """What differs, beyond round-off, in the quantities the docs quote."""
    out = [
        f"{k}: {old.get(k)!r} → {new.get(k)!r}"
        for k in COMPARED
        if not _close(k, old.get(k), new.get(k))
    ]
    for a, b in zip(old.get("agents", []), new.get("agents", []), strict=False):
        if not _close("position_error", a["position_error"], b["position_error"]):
            out.append(
                f"{a['name']}.position_error: {a['position_error']:.4g} → {b['position_error']:.4g}"
            )
    for kind, value in (old.get("min_margin") or {}).items():
        now = (new.get("min_margin") or {}).get(kind)
        if value is not None and (now is None or not _close("min_margin", value, now)):
            out.append(f"min_margin.{kind}: {value!r} → {now!r}")
    if "grasp" in old and old["grasp"].get("held") != new.get("grasp", {}).get("held"):
        out.append("grasp.held changed")
    return out


def phrase(template: str, s: dict[str, Any]) -> str:
    """``template`` filled from summary ``s`` (``err0``, ``err1``: the agents' position
    errors), exponents written as the docs write them (6.5e-4, not 6.5e-04)."""
    errors = {f"err{i}": a["position_error"] for i, a in enumerate(s["agents"])}
    text = template.format(**s, **errors)
    return re.sub(r"e([+-])0*(\d)", lambda m: "e" + m[1].strip("+") + m[2], text)


def missing_claims() -> list[str]:
    out = []
    for doc, name, template in CLAIMS:
        text = " ".join((ROOT / "docs" / doc).read_text().split())
        wanted = phrase(template, load(name))
        if wanted not in text:
            out.append(f"docs/{doc}: expected “{wanted}” (from docs/figures/{name}.json)")
    return out


def native_available() -> bool:
    from dualarm.native.build import unavailable_reason

    return unavailable_reason() is None


def check(names: list[str], write: bool) -> list[str]:
    problems = []
    native = native_available()
    for name in names:
        old = load(name)
        evaluation = old.get("evaluation")
        if evaluation == "native" and not native:
            print(f"{name}: skipped (recorded with generated C; no C compiler here)")
            continue
        # only end-effector runs take --evaluation; a grasp's arms choose it as `auto` does
        chosen = evaluation if old.get("kind") not in ("grasp", "fingers", "network") else None
        new = run(name, chosen if chosen in ("native", "array") else None)
        found = drift(old, new)
        print(f"{name}: {'ok' if not found else '; '.join(found)}")
        if write:
            (FIGURES / f"{name}.json").write_text(json.dumps(new) + "\n")
        elif found:
            problems.append(f"docs/figures/{name}.json drifted: {'; '.join(found)}")
    return problems


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--check", action="store_true")
    mode.add_argument("--write", action="store_true")
    mode.add_argument("--claims", action="store_true")
    parser.add_argument("names", nargs="*", help=f"default: all of {', '.join(RUNS)}")
    args = parser.parse_args()
    unknown = set(args.names) - set(RUNS)
    if unknown:
        parser.error(f"unknown summaries: {', '.join(sorted(unknown))}")
    problems = [] if args.claims else check(args.names or list(RUNS), args.write)
    problems += missing_claims()
    for p in problems:
        print(p, file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
