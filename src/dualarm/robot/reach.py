"""Reachability as input validation: every start and goal pose must be reachable by its arm
within the joint limits, checked by inverse kinematics before any simulation."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, cast

import numpy as np

from dualarm.errors import ScenarioError
from dualarm.robot.chains import SerialArm
from dualarm.robot.models import ArmPair
from dualarm.robot.resolved_rate import track

IK_ITERATIONS = 1500
POSITION_TOL = 1e-3  # m
ORIENTATION_TOL = 1e-2  # rad


@dataclass(frozen=True)
class IKResult:
    q: np.ndarray
    position_error: float
    orientation_error: float

    @property
    def ok(self) -> bool:
        return self.position_error <= POSITION_TOL and self.orientation_error <= ORIENTATION_TOL


_UNLIMITED: dict[int, SerialArm] = {}


def unlimited(chain: SerialArm) -> SerialArm:
    """The same chain with its joint limits lifted (to tell 'beyond limits' from 'out of reach')."""
    if id(chain) not in _UNLIMITED:
        joints = tuple(replace(j, lower=-1e3, upper=1e3) for j in chain.joints)
        _UNLIMITED[id(chain)] = replace(cast(Any, chain), joints=joints)  # a dataclass
    return _UNLIMITED[id(chain)]


def solve_ik(pair: ArmPair, chain: SerialArm, pose, q_init: np.ndarray) -> IKResult:
    """Resolved-rate iterations towards a fixed planar pose (x, y, θ) from ``q_init``."""
    params = replace(pair.params, gain=25.0, null_gain=0.5)
    poses = np.tile(np.asarray(pose, float), (IK_ITERATIONS, 1))
    out = track(chain, pair.task, params, q_init, poses, np.zeros((IK_ITERATIONS, 2)))
    return IKResult(out.q[-1], float(out.position_error[-1]), float(out.orientation_error[-1]))


def _describe(pair: ArmPair, side: str, chain: SerialArm, pose, q_init) -> str:
    shoulder = pair.shoulders[side]
    dist = float(np.hypot(pose[0] - shoulder[0], pose[1] - shoulder[1]))
    where = f"({pose[0]:.3g}, {pose[1]:.3g}, θ = {pose[2]:.3g})"
    if dist > pair.reach:
        return (
            f"{where} is outside the {side} {pair.name} arm's reach ({dist:.3f} m from its "
            f"shoulder at ({shoulder[0]:.3g}, {shoulder[1]:.3g}); reach {pair.reach:.3f} m)"
        )
    free = next(
        (
            r
            for s in seeds(chain, q_init, pair.home[side])
            if (r := solve_ik(pair, unlimited(chain), pose, s)).ok
        ),
        None,
    )
    if free is not None:
        over = np.maximum(chain.lower - free.q, free.q - chain.upper)
        j = int(np.argmax(over))
        return (
            f"{where} needs joint values beyond the {side} {pair.name} arm's limits (joint "
            f"{j + 1} at {free.q[j]:.3f} rad, allowed [{chain.lower[j]:.3f}, "
            f"{chain.upper[j]:.3f}])"
        )
    return f"{where} is not reachable by the {side} {pair.name} arm with its hand at that heading"


SEEDS = 6  # IK is local: besides the given start, try the home posture and fixed random ones


def seeds(chain: SerialArm, q_init: np.ndarray, home: np.ndarray) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    lo, hi = np.maximum(chain.lower, -np.pi), np.minimum(chain.upper, np.pi)
    return [q_init, home] + [lo + (hi - lo) * rng.random(chain.n) for _ in range(SEEDS - 2)]


def check_pose(pair: ArmPair, side: str, pose, q_init: np.ndarray, field: str) -> np.ndarray:
    """Joint values that put the ``side`` arm's tool at ``pose``, or ScenarioError(field)."""
    chain = pair.arms[side]
    for seed in seeds(chain, q_init, pair.home[side]):
        res = solve_ik(pair, chain, pose, seed)
        if res.ok:
            return res.q
    raise ScenarioError(field, _describe(pair, side, chain, pose, q_init) + "; move it")


__all__ = ["IKResult", "check_pose", "solve_ik"]
