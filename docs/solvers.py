"""Fixed-step RK4 against adaptive DOPRI5 on the built-ins: steps, refused steps, outcome and
wall time of each `dualarm run NAME --solver S --json`. Prints the table of
docs/reproduction.md (*Which solver*); wall times are this machine's.

    python docs/solvers.py
"""

from __future__ import annotations

import json
import subprocess
import sys

CASES = [
    ["fig4"],
    ["fig4", "--set", "field.k=4", "--set", "field.eps_nh=1", "--set", "solver.t_max=3"],
    ["fig5"],
    ["fig6"],
    ["fig7"],
    ["ring3", "--law", "2"],
    ["robust"],
]


def run(args: list[str], solver: str) -> dict:
    out = subprocess.run(
        [sys.executable, "-m", "dualarm", "run", "--allow-unconverged", *args]
        + ["--solver", solver, "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout)


def cell(s: dict) -> str:
    outcome = f"{s['reason']} at {s['t_final']:.3g} s"
    return f"{s['steps']:,} / {s['rejected_steps']:,} | {outcome} | {s['wall_s']:.2f} s"


def main() -> None:
    print("| run | RK4 steps / refused | RK4 outcome | RK4 loop | DOPRI5 steps / refused "
          "| DOPRI5 outcome | DOPRI5 loop |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for args in CASES:
        rk4, dopri5 = run(args, "rk4"), run(args, "dopri5")
        print(f"| `{' '.join(args)}` | {cell(rk4)} | {cell(dopri5)} |")


if __name__ == "__main__":
    main()
