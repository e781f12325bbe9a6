"""Random feasible starts of a hand's fingertips (``dualarm sweep … --random-starts N``).

Each finger's start is drawn uniformly over its allowed region, kept ``inset`` (a fraction of
each range) from its edges: a two-link finger uniformly over its joints' box (the studies'
draw), a 2D sector uniformly by area (ρ² uniform over the band, ψ over the span), a 3D cone
segment uniformly by volume (ρ³ uniform, cos ψ uniform over the aperture, the azimuth about
the axis uniform). A draw inside the object or an obstacle is redrawn. Unicycle fingertips
get a heading uniform in [−π, π).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dualarm.errors import ScenarioError
from dualarm.fingers.model import Finger, FingerScenario

INSET = 0.01  # starts keep this fraction of each range from its ends


def region_draw(f: Finger, dim: int, u: np.ndarray) -> np.ndarray:
    """The point of finger ``f``'s region (hand frame) at unit-cube coordinates ``u`` (3,)."""
    u = INSET + (1 - 2 * INSET) * u
    if f.kinematics is not None:
        (a, b), (c, d) = f.kinematics.base, f.kinematics.middle
        return f.kinematics.tip(a + u[0] * (b - a), c + u[1] * (d - c))
    d_min, d_max, span, center = f.region
    if dim == 2:
        rho = math.sqrt(d_min**2 + u[0] * (d_max**2 - d_min**2))
        psi = center + (u[1] * span if f.one_sided else (2 * u[1] - 1) * span)
        return rho * np.array([math.cos(psi), math.sin(psi)])
    rho = (d_min**3 + u[0] * (d_max**3 - d_min**3)) ** (1 / 3)
    cos_psi = 1 - u[1] * (1 - math.cos(span))
    azimuth = 2 * math.pi * u[2]
    a = np.asarray(f.axis, float) / np.linalg.norm(f.axis)
    e1 = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    sin_psi = math.sqrt(max(1 - cos_psi**2, 0.0))
    side = math.cos(azimuth) * e1 + math.sin(azimuth) * e2
    return rho * (cos_psi * a + sin_psi * side)


def blocked(sc: FingerScenario, r_h: np.ndarray) -> bool:
    """Whether a start at ``r_h`` is inside (or on) the object or an obstacle."""
    if sc.object is not None and sc.object.gap(r_h) <= 0:
        return True
    return any(bool(o.contains(r_h)) for o in sc.obstacles)


def random_finger_starts(sc: FingerScenario, count: int, seed: int) -> list[dict[str, Any]]:
    """``count`` rows of overrides, each a random feasible start of every finger
    (``fingers.NAME.start`` and, for unicycles, ``fingers.NAME.heading``)."""
    rng = np.random.default_rng(seed)
    dim = sc.hand.dim
    rows: list[dict[str, Any]] = []
    attempts = 0
    while len(rows) < count:
        row: dict[str, Any] = {}
        for f in sc.fingers:
            r_h = region_draw(f, dim, rng.random(3))
            while blocked(sc, r_h) or np.any(f.factors(r_h) <= 0):
                attempts += 1
                if attempts > 100 * count + 1000:
                    raise ScenarioError(
                        "--random-starts",
                        f"could not draw feasible starts for finger {f.name!r}: its region is "
                        "taken up by the object or the obstacles",
                    )
                r_h = region_draw(f, dim, rng.random(3))
            row[f"fingers.{f.name}.start"] = [float(x) for x in r_h]
            if sc.agent == "unicycle":
                row[f"fingers.{f.name}.heading"] = float(rng.uniform(-math.pi, math.pi))
        rows.append(row)
    return rows
