"""Shared by the benchmarks: machine description, load, timing, result files."""

from __future__ import annotations

import json
import os
import platform
import re
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def lscpu() -> dict:
    """Model, frequency, vector width and FMA of this machine's cores (from lscpu)."""
    try:
        text = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return {}
    info = dict(re.findall(r"^([^:\n]+):\s*(.*)$", text, flags=re.M))
    flags = set(info.get("Flags", "").split())
    width = 8 if "avx512f" in flags else 4 if "avx2" in flags or "avx" in flags else 2
    return {
        "model": info.get("Model name"),
        "cpus": int(info.get("CPU(s)", os.cpu_count() or 1)),
        "mhz": float(info["CPU max MHz"]) if "CPU max MHz" in info else None,
        "bogomips": float(info.get("BogoMIPS", "nan")),
        "f64_lanes": width,
        "fma": "fma" in flags,
        "avx512f": "avx512f" in flags,
    }


def machine() -> dict:
    import jax

    return {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "devices": [str(d) for d in jax.devices()],
        "lscpu": lscpu(),
    }


def best_of(fn: Callable[[], object], repeats: int = 3) -> dict:
    """Min wall and min process (CPU) time over repeats, with the load average at each."""
    walls, cpus, loads = [], [], []
    for _ in range(repeats):
        loads.append(os.getloadavg()[0])
        w, c = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return {"wall_s": min(walls), "cpu_s": min(cpus), "walls_s": walls, "loadavg_1min": loads}


def write(name: str, result: dict) -> Path:
    result = {
        "command": "python " + " ".join([f"benchmarks/{Path(sys.argv[0]).name}", *sys.argv[1:]]),
        "date_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
        "machine": machine(),
        **result,
    }
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps(result, indent=2) + "\n")
    return path
