"""The same scenario with every length ×s: random-start sweeps of the default law (issue 23's
scale check). Writes the scaled scenario files to a folder and prints the sweep command of each.

    python studies/scaled_worlds.py cluttered 10 0.1 --out /tmp/scaled
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mixed_worlds import scaled  # a sibling script: run as `python studies/scaled_worlds.py`

from dualarm.scenario_files import load_raw, scenario_to_toml
from dualarm.scenario_kind import load_scenario


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("scenario")
    parser.add_argument("factors", nargs="+", type=float)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    raw = load_raw(args.scenario)
    for s in args.factors:
        path = args.out / f"{args.scenario}_x{s:g}.toml"
        path.write_text(scenario_to_toml(load_scenario(scaled(raw, s))))
        print(path)


if __name__ == "__main__":
    main()
