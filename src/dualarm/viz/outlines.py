"""Polylines the figures, animations and pages draw: outlines joined into one line with NaN
gaps, a sphere's meridians and parallels, a 3D capsule's rings and meridians, a 3D cone
segment's rims and meridians, equal 3D axes."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def nan_joined(pieces: Sequence[tuple[np.ndarray, ...]]) -> tuple[np.ndarray, ...]:
    """Polylines joined into one, NaN between them (one artist per region set)."""
    if not pieces:
        return (np.array([]), np.array([]))
    dims = len(pieces[0])
    return tuple(
        np.concatenate([np.append(np.asarray(p[a], float), np.nan) for p in pieces])
        for a in range(dims)
    )


def sphere_lines(centre, radius, n: int = 10):
    """Meridians and parallels of a sphere as 3D polylines."""
    a = np.linspace(0, 2 * np.pi, 40)
    pieces = []
    for lat in np.linspace(-np.pi / 2, np.pi / 2, n)[1:-1]:
        pieces.append(
            (
                centre[0] + radius * np.cos(lat) * np.cos(a),
                centre[1] + radius * np.cos(lat) * np.sin(a),
                centre[2] + radius * np.sin(lat) * np.ones_like(a),
            )
        )
    b = np.linspace(-np.pi / 2, np.pi / 2, 20)
    for lon in np.linspace(0, np.pi, n // 2, endpoint=False):
        for s in (1, -1):
            pieces.append(
                (
                    centre[0] + s * radius * np.cos(b) * np.cos(lon),
                    centre[1] + s * radius * np.cos(b) * np.sin(lon),
                    centre[2] + radius * np.sin(b),
                )
            )
    return pieces


def capsule_grid(a, b, radius, n: int = 10) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 3D capsule (the points within ``radius`` of the segment a–b, a ≠ b) as a surface grid
    (X, Y, Z), each (rings, 2n + 1): rows are rings about its axis (over the cap at a, along the
    side, over the cap at b), columns meridians from pole to pole."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    length = float(np.linalg.norm(b - a))
    u = (b - a) / length
    v = np.cross(u, [0.0, 0.0, 1.0] if abs(u[2]) < 0.9 else [1.0, 0.0, 0.0])
    v /= np.linalg.norm(v)
    w = np.cross(u, v)
    # the profile, pole to pole: distance along the axis from a, distance from the axis
    cap = np.linspace(0.0, np.pi / 2, max(n // 2, 3))
    side = np.linspace(0.0, length, max(n // 2, 2))[1:-1]
    along = np.concatenate([-radius * np.cos(cap), side, length + radius * np.sin(cap[::-1])])
    off = np.concatenate(
        [radius * np.sin(cap), np.full_like(side, radius), radius * np.cos(cap[::-1])]
    )
    phi = np.linspace(0.0, 2 * np.pi, 2 * n + 1)
    grid = (
        a
        + np.multiply.outer(np.multiply.outer(along, np.ones_like(phi)), u)
        + np.multiply.outer(np.multiply.outer(off, np.cos(phi)), v)
        + np.multiply.outer(np.multiply.outer(off, np.sin(phi)), w)
    )
    return grid[..., 0], grid[..., 1], grid[..., 2]


def capsule_lines(a, b, radius, n: int = 10):
    """A 3D capsule as 3D polylines, its grid's rings and meridians (:func:`capsule_grid`);
    a sphere's :func:`sphere_lines` where a = b."""
    if np.array_equal(np.asarray(a, float), np.asarray(b, float)):
        return sphere_lines(np.asarray(a, float), radius, n)
    X, Y, Z = capsule_grid(a, b, radius, n)
    rings = [(X[i], Y[i], Z[i]) for i in range(1, len(X) - 1)]  # the poles: points
    meridians = [(X[:, j], Y[:, j], Z[:, j]) for j in range(0, X.shape[1] - 1, 2)]
    return rings + meridians


def cone_pieces(q0, R, f):
    xs, ys, zs = (np.array([np.nan if v is None else v for v in c]) for c in cone_lines(q0, R, f))
    return xs, ys, zs


def nan_joined_f32(pieces) -> list[np.ndarray]:
    """Polylines (tuples of coordinate arrays) as one, NaN between them."""
    dims = len(pieces[0])
    return [
        np.concatenate([np.append(np.asarray(p[a], float), np.nan) for p in pieces]).astype(
            np.float32
        )
        for a in range(dims)
    ]


def cone_lines(q0, R0, f):
    """The cone segment's rims, caps and meridians as one polyline (None between pieces)."""
    a = np.asarray(f.axis, float) / np.linalg.norm(f.axis)
    u = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(a, u)
    az = np.linspace(0, 2 * np.pi, 33)
    pieces = []
    for rad in (f.d_min, f.d_max):
        for psi in np.linspace(0, f.span, 4)[1:]:
            pts = rad * (
                np.cos(psi) * a[:, None]
                + np.sin(psi) * (np.outer(u, np.cos(az)) + np.outer(v, np.sin(az)))
            )
            pieces.append(q0[:, None] + R0 @ pts)
    for phi in az[:-1:4]:
        dvec = np.cos(f.span) * a + np.sin(f.span) * (np.cos(phi) * u + np.sin(phi) * v)
        pieces.append(q0[:, None] + R0 @ np.outer(dvec, [f.d_min, f.d_max]))
    out: list[list[float | None]] = [[], [], []]
    for p in pieces:
        for axis in range(3):
            out[axis] += [*p[axis].tolist(), None]
    return out


def equal_axes(ax, lo, hi):
    """Limits ``lo``..``hi`` per axis on one common scale (cones and spheres keep their shape)."""
    for setter, a, b in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), lo, hi, strict=True):
        setter(a, b)
    ax.set_box_aspect(np.subtract(hi, lo))
