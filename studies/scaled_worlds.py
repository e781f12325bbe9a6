"""The same scenario with every length ×s: random-start sweeps of the default law (issue 23's
scale check). Writes the scaled scenario files to a folder and prints the sweep command of each.

    python studies/scaled_worlds.py cluttered 10 0.1 --out /tmp/scaled
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dualarm.scenario_files import load_raw, scenario_to_toml
from dualarm.scenario_kind import load_scenario

LENGTH_KEYS = {"center", "radius", "a", "b", "size", "axis_x", "offset"}


def scaled(raw: dict, s: float) -> dict:
    """``raw`` with every length ×s: poses' positions, obstacles, formation offsets/axes."""
    out = dict(raw)
    out["agents"] = []
    for agent in raw["agents"]:
        a = dict(agent)
        for key in ("start", "goal"):
            if key in a:
                x, y, th = a[key]
                a[key] = [float(x) * s, float(y) * s, th]
        if "radius" in a:
            a["radius"] = a["radius"] * s
        out["agents"].append(a)
    out["obstacles"] = [
        {k: (_scale(v, s) if k in LENGTH_KEYS else v) for k, v in o.items()}
        for o in raw.get("obstacles", [])
    ]
    out["formation"] = [
        {k: (_scale(v, s) if k in ("axis_x", "center") else v) for k, v in e.items()}
        for e in raw.get("formation", [])
    ]
    return out


def _scale(v, s):
    if isinstance(v, list):
        return [float(x) * s for x in v]
    return float(v) * s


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
