"""The working tree against a git ref, side by side on this machine, in one run.

    python benchmarks/bench_against_ref.py [--ref 3cc24e7] [--rounds 5] [--batch 1024]
                                           [--law LAW] [--name against_ref]

A slowdown is a regression even when every test passes: this is how one is caught by the
person who makes it. The ref's ``src/`` is exported (``git archive``) to a temporary folder;
each round starts one fresh process per tree, in alternating order (so that a change of the
machine's load falls on both), each with its own persistent compilation cache. In each process
the probe warms up (the compile is not timed) and then times

* a single run, ``dualarm.simulate("fig4")`` (the thesis's Figure 4, 134 428 RK4 steps): the
  simulation's own wall time (the trajectory's ``wall_s``) and µs per step;
* a batch, ``run_batch`` of ``--batch`` copies of fig4 to t = 2 s: agent-steps
  per second of the batched computation (``batch_wall_s``), under fig4's own law or ``--law``.

The probe uses only the API both trees have. Writes ``results/NAME.json`` (every round of both
trees, the medians and the ratios working tree / ref) and prints a table.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
from io import BytesIO
from pathlib import Path

from _common import write

ROOT = Path(__file__).resolve().parents[1]

PROBE = r"""
import json, sys
import dualarm
try:  # the module of run_batch before the end effectors became a package (older refs)
    from dualarm.end_effectors.batch import run_batch
except ImportError:
    from dualarm.batch import run_batch
if hasattr(dualarm, "configure"):
    dualarm.configure(compilation_cache=True)
batch = int(sys.argv[1])
law = {"law": sys.argv[2]} if sys.argv[2] else {}
dualarm.simulate("fig4")  # warm-up: compile (or load) everything
single = []
for _ in range(3):
    traj = dualarm.simulate("fig4")
    single.append((float(traj.data.attrs["wall_s"]), int(traj.data.attrs["steps"])))
sc = dualarm.load_scenario("fig4", {"solver.t_max": 2.0})
run_batch([sc] * batch, **law)  # warm-up
rates = []
for _ in range(3):
    out = run_batch([sc] * batch, **law)
    agent_steps = sum(r["steps"] for r in out) * len(sc.agents)
    rates.append(agent_steps / out[0]["batch_wall_s"])
print(json.dumps({"single": single, "batch_rates": rates}))
"""


def export(ref: str, into: Path) -> Path:
    """``src/`` of ``ref`` under ``into`` (``git archive``; the repository is not touched)."""
    tar = subprocess.run(
        ["git", "-C", str(ROOT), "archive", ref, "src"], capture_output=True, check=True
    ).stdout
    with tarfile.open(fileobj=BytesIO(tar)) as t:
        t.extractall(into, filter="data")
    return into / "src"


def probe(src: Path, cache: Path, batch: int, law: str = "") -> dict:
    env = {**os.environ, "PYTHONPATH": str(src), "DUALARM_CACHE_DIR": str(cache)}
    env.pop("XLA_FLAGS", None)
    out = subprocess.run(
        [sys.executable, "-c", PROBE, str(batch), law],
        capture_output=True,
        text=True,
        env=env,
        cwd=tempfile.gettempdir(),  # not the repository: its src/ must not shadow PYTHONPATH
        check=False,
    )
    if out.returncode != 0:
        raise SystemExit(f"the probe failed on {src}:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def summary(rounds: list[dict]) -> dict:
    single = [w for r in rounds for w, _ in r["single"]]
    steps = rounds[0]["single"][0][1]
    rates = [x for r in rounds for x in r["batch_rates"]]
    return {
        "single_wall_s_median": statistics.median(single),
        "single_wall_s_min": min(single),
        "us_per_step_median": 1e6 * statistics.median(single) / steps,
        "steps": steps,
        "batch_agent_steps_per_s_median": statistics.median(rates),
        "batch_agent_steps_per_s_max": max(rates),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ref", default="3cc24e7")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--law", default="", help="the batch's law (default: fig4's own)")
    parser.add_argument("--name", default="against_ref")
    args = parser.parse_args()
    sha = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", args.ref], capture_output=True, text=True, check=True
    ).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="dualarm-ref-") as tmp:
        trees = {"working tree": ROOT / "src", f"ref {args.ref}": export(sha, Path(tmp) / "ref")}
        rounds: dict[str, list[dict]] = {name: [] for name in trees}
        for k in range(args.rounds):
            order = list(trees) if k % 2 == 0 else list(reversed(trees))
            for name in order:
                cache = Path(tmp) / f"cache-{'ref' if name.startswith('ref') else 'tree'}"
                load = os.getloadavg()[0]
                row = probe(trees[name], cache, args.batch, args.law)
                rounds[name].append({**row, "loadavg_1min": load})
                print(f"round {k + 1} {name}: {rounds[name][-1]}", flush=True)
    result = {name: summary(r) for name, r in rounds.items()}
    tree, ref = result["working tree"], result[f"ref {args.ref}"]
    ratios = {
        "single_wall_tree_over_ref": tree["single_wall_s_median"] / ref["single_wall_s_median"],
        "batch_rate_tree_over_ref": tree["batch_agent_steps_per_s_median"]
        / ref["batch_agent_steps_per_s_median"],
    }
    print(
        f"| | fig4 single run (s, median) | µs per step | batch of {args.batch} (agent-steps/s) |"
    )
    print("|---|---|---|---|")
    for name, s in result.items():
        print(
            f"| {name} | {s['single_wall_s_median']:.3f} | {s['us_per_step_median']:.2f} | "
            f"{s['batch_agent_steps_per_s_median']:.3g} |"
        )
    print(ratios)
    write(
        args.name,
        {
            "ref": args.ref,
            "ref_sha": sha,
            "batch_law": args.law or "fig4's own (second)",
            "rounds": rounds,
            "summary": result,
            "ratios": ratios,
        },
    )


if __name__ == "__main__":
    main()
