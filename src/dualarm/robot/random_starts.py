"""Random feasible start configurations of both arms for the closed loop.

Each arm's joint angles are drawn uniformly inside its limits (shrunk by ``MARGIN`` of each range,
so a start is not already on a limit). The planar pair's hands are then where those angles put
them. A Panda drawn that way almost never holds its hand in the task plane, level, as the task
needs, so its draw is the *seed* of the inverse kinematics (:func:`~dualarm.robot.reach.solve_ik`)
onto the task plane at the hand's own (x, y, heading): the redundant posture stays the random
one's neighbour. A start is accepted when

* each hand is on its arm's side (right x ≥ ``SIDE_GAP``, left x ≤ −``SIDE_GAP``), its TCP at least
  ``CLEARANCE`` from the object's surface (the open fingers reach 4 cm behind and beside it) and the
  hands ``HAND_GAP`` apart;
* the IK (Panda) converged (1 mm, 0.01 rad) inside the controller's soft limits (each range
  shrunk by ``LIMIT_MARGIN`` = 0.01 rad);
* MuJoCo finds no contact of the arms with each other, the object or its pedestal at the start.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from dualarm.config import computes_in_float64
from dualarm.robot.loop_mjcf import FINGER_RAISE
from dualarm.robot.loop_plant import COLLISION, import_mujoco
from dualarm.robot.physics_loop import LIMIT_MARGIN, LoopProblem
from dualarm.robot.reach import solve_ik

MARGIN = 0.05
SIDE_GAP = 0.02  # m
CLEARANCE = 0.06  # m from the object's surface
HAND_GAP = 0.15  # m between the hands
MAX_TRIES = 20000


def _planar_pose(prob: LoopProblem, side: str, q: np.ndarray) -> np.ndarray:
    T = np.asarray(prob.pair.arms[side].fk(q))
    fwd = T[:3, :3] @ (prob.pair.task.R0.T @ np.array([1.0, 0.0, 0.0]))
    return np.array([T[0, 3], T[1, 3], np.arctan2(fwd[1], fwd[0])])


def draw_arm(prob: LoopProblem, side: str, u: np.ndarray):
    """One arm's (q, planar pose) from ``u`` (uniform in [0, 1) per joint), or None when the
    draw is rejected."""
    chain = prob.pair.arms[side]
    lo, hi = chain.lower, chain.upper
    span = hi - lo
    q = lo + MARGIN * span + (1 - 2 * MARGIN) * span * u
    pose = _planar_pose(prob, side, q)
    if prob.pair.kind == "spatial":
        res = solve_ik(prob.pair, chain, pose, q)
        # inside the controller's soft limits (a start on a hard limit drifts past it at once)
        if not res.ok or np.any(res.q < lo + LIMIT_MARGIN) or np.any(res.q > hi - LIMIT_MARGIN):
            return None
        q = res.q
        pose = _planar_pose(prob, side, q)
    sign = 1.0 if side == "right" else -1.0
    if sign * pose[0] < SIDE_GAP:
        return None
    if prob.ob.clearance(np.asarray(pose[:2], float)) < CLEARANCE:
        return None
    return q, pose


Candidate = list[np.ndarray]  # per arm, its uniform draw (one per joint)
Drawn = list  # per arm, draw_arm's answer: (q, pose) or None


def candidates(prob: LoopProblem, seed: int):
    """The stream's candidates, in order: every candidate takes one uniform number per joint of
    each arm, accepted or not, so the k-th candidate depends only on ``seed`` and k."""
    rng = np.random.default_rng(seed)
    while True:
        yield [rng.random(prob.pair.arms[side].n) for side in prob.sides]


def drawn_arms(prob: LoopProblem, candidate: Candidate) -> Drawn:
    """:func:`draw_arm` for each arm of one candidate (the IK of the Panda's: ≈ 0.2 s each)."""
    return [draw_arm(prob, side, u) for side, u in zip(prob.sides, candidate, strict=True)]


BLOCK = 8  # candidates handed to a pool of workers at once (see iter_starts)


def iter_starts(prob: LoopProblem, seed: int = 0, evaluator: Callable | None = None):
    """Accepted starts ``(q (A, joints), poses (A, 3), draws so far)``, one after another, from
    one random stream (the k-th start depends only on ``seed``). ``evaluator()`` is read before
    each candidate: None, each candidate's arms are drawn here; else a function that draws the
    arms of a list of candidates (a pool's map: BLOCK at a time, in parallel, the same answers),
    and the candidates are accepted in order as here."""
    mujoco = import_mujoco()
    stream = candidates(prob, seed)
    lm = prob.lm
    data = mujoco.MjData(lm.model)
    draws = 0
    ready: list[Drawn] = []  # drawn ahead by a pool, not yet looked at
    while True:
        draws += 1
        if draws > MAX_TRIES:
            raise RuntimeError(f"no feasible start in {MAX_TRIES} draws")
        if not ready:
            pool_map = evaluator() if evaluator is not None else None
            if pool_map is None:
                ready = [drawn_arms(prob, next(stream))]
            else:
                ready = list(pool_map([next(stream) for _ in range(BLOCK)]))
        arms = ready.pop(0)
        if any(a is None for a in arms):
            continue
        q = np.stack([a[0] for a in arms])
        pose = np.stack([a[1] for a in arms])
        if np.hypot(*(pose[0, :2] - pose[1, :2])) < HAND_GAP:
            continue
        data.qpos[:] = lm.model.qpos0
        data.qpos[lm.qadr] = q
        data.qpos[lm.f_q] = prob.finger_start
        data.qpos[lm.f_z] = FINGER_RAISE
        mujoco.mj_forward(lm.model, data)
        nc = data.ncon
        g = data.contact.geom[:nc]
        if nc and (lm.contact_code[g[:, 0], g[:, 1]] & COLLISION).any():
            continue
        yield q, pose, draws


@computes_in_float64
def random_starts(prob: LoopProblem, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, int]:
    """``(q0 (n, A, joints), poses (n, A, 3), draws)``: n accepted starts and how many draws
    (pairs of arms) it took."""
    qs, poses, drawn = [], [], 0
    for q, pose, draws in iter_starts(prob, seed):
        qs.append(q)
        poses.append(pose)
        drawn = draws
        if len(qs) == n:
            break
    return np.stack(qs), np.stack(poses), drawn


__all__ = ["BLOCK", "candidates", "drawn_arms", "iter_starts", "random_starts"]
