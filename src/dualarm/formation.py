"""Formation vectors c_ij(p) of (3.5)–(3.6), written as affine maps of the source's pose.

An edge ``source → target`` says where the target agent should be, given the source's pose:

    T(p) = [A q + b,  σ θ + c]

The formation vector of (3.6) is ``c_21(p_1) = T(p_1) − p_1`` and the follower's goal is
``p_d2 = p_1 + c_21 = T(p_1)``. Every formation of the thesis and its N-agent generalisations
is such a map:

* the enclosing mirror of Section 4.3 about the vertical line ``x = x0``:
  ``T(x, y, θ) = [2 x0 − x, y, −θ − π]`` (``c_21 = [−2x_1, 0, −(2θ_1 + π)]`` for x0 = 0);
* the reflection about the line through ``o`` of direction α (a mirror at any angle; the two
  hands of a grasp about the object's symmetry line): ``T(q, θ) = [S(α)(q − o) + o, 2α − θ]``
  with ``S(α) = [[cos 2α, sin 2α], [sin 2α, −cos 2α]]``;
* a rotation by α about a centre ``o`` (N agents spaced around an object):
  ``T(q, θ) = [R(α)(q − o) + o, θ + α]``, optionally scaled and turned,
  ``[s R(α)(q − o) + o, θ + α + τ]`` (around a shape that is not a circle);
* a constant relative pose ``c``: ``T(p) = p + c``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class AffinePoseMap:
    """``T(q, θ) = [A q + b, σ θ + c]``; the one representation every formation edge uses."""

    A: np.ndarray  # (2, 2)
    b: np.ndarray  # (2,)
    sigma: float  # ±1
    c: float

    def apply(self, pose: np.ndarray) -> np.ndarray:
        pose = np.asarray(pose, dtype=float)
        q = self.A @ pose[:2] + self.b
        return np.array([q[0], q[1], self.sigma * pose[2] + self.c])


def mirror_map(axis_x: float = 0.0) -> AffinePoseMap:
    """Section 4.3: the follower is the leader's mirror image about ``x = axis_x``."""
    return AffinePoseMap(
        A=np.diag([-1.0, 1.0]), b=np.array([2.0 * axis_x, 0.0]), sigma=-1.0, c=-np.pi
    )


def reflection_map(angle: float, center: tuple[float, float] = (0.0, 0.0)) -> AffinePoseMap:
    """The target is the source reflected about the line through ``center`` of direction
    ``angle`` (rad), its heading reflected too: at ``angle = π/2`` the mirror of Section 4.3
    about ``x = center[0]`` (the heading offset ``2α − 2π`` is that mirror's ``−π`` there)."""
    c2, s2 = np.cos(2.0 * angle), np.sin(2.0 * angle)
    S = np.array([[c2, s2], [s2, -c2]])
    o = np.asarray(center, dtype=float)
    return AffinePoseMap(A=S, b=o - S @ o, sigma=-1.0, c=2.0 * float(angle) - 2.0 * np.pi)


def rotation_map(
    angle: float, center: tuple[float, float] = (0.0, 0.0), scale: float = 1.0, turn: float = 0.0
) -> AffinePoseMap:
    """The target is the source rotated by ``angle`` (rad) about ``center``, heading included;
    ``scale`` stretches its distance from the centre and ``turn`` adds to its heading (a
    similarity: agents round a shape that is not a circle, ``end_effectors.enclosure``)."""
    ca, sa = np.cos(angle), np.sin(angle)
    R = np.array([[ca, -sa], [sa, ca]])
    if scale != 1.0:
        R = scale * R
    o = np.asarray(center, dtype=float)
    return AffinePoseMap(A=R, b=o - R @ o, sigma=1.0, c=float(angle) + float(turn))


def offset_map(offset: tuple[float, float, float]) -> AffinePoseMap:
    """A constant relative pose: ``p_target = p_source + offset`` (``c_ji = offset``)."""
    dx, dy, dth = offset
    return AffinePoseMap(A=np.eye(2), b=np.array([dx, dy]), sigma=1.0, c=float(dth))
