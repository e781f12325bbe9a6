"""Angle helpers shared by the fields and the laws."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def wrap_angle(a: jax.Array) -> jax.Array:
    """Wrap to (−π, π]."""
    w = jnp.pi - jnp.mod(jnp.pi - a, 2.0 * jnp.pi)
    return jnp.where(w <= -jnp.pi, w + 2.0 * jnp.pi, w)  # mod may round up to 2π


def wrap_angle_np(a: np.ndarray) -> np.ndarray:
    """:func:`wrap_angle` in NumPy, bit for bit: for summaries of recorded runs, where JAX's
    op-by-op dispatch would compile each operation for each new shape (50–300 ms)."""
    w = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    return np.where(w <= -np.pi, w + 2.0 * np.pi, w)


def thesis_sign(x: jax.Array) -> jax.Array:
    """sgn of (4.3): +1 for x ≥ 0, −1 for x < 0 (so sgn(0) = +1, unlike ``numpy.sign``)."""
    return jnp.where(x >= 0, 1.0, -1.0)


def safe_atan2(y: jax.Array, x: jax.Array) -> jax.Array:
    """atan2 that returns 0 when both arguments are exactly zero (IEEE gives ±π for −0.0)."""
    both_zero = (x == 0) & (y == 0)
    return jnp.where(both_zero, 0.0, fast_atan2(y, jnp.where(both_zero, 1.0, x)))


# Cody–Waite reduction by π/2 in three parts and the fdlibm kernels (k_sin.c, k_cos.c, |r| ≤
# π/4): pure multiply-adds that XLA vectorises and fuses, where its own f64 sin/cos cost
# ~20 ns each and get duplicated into every fusion that uses them (docs/scale.md).
_INV_PIO2 = 6.36619772367581382433e-01
_PIO2 = (1.57079632673412561417e00, 6.07710050630396597660e-11, 2.02226624871116645580e-21)
_S = (
    -1.66666666666666324348e-01,
    8.33333333332248946124e-03,
    -1.98412698298579493134e-04,
    2.75573137070700676789e-06,
    -2.50507602534068634195e-08,
    1.58969099521155010221e-10,
)
_C = (
    4.16666666666666019037e-02,
    -1.38888888888741095749e-03,
    2.48015872894767294178e-05,
    -2.75573143513906633035e-07,
    2.08757232129817482790e-09,
    -1.13596475577881948265e-11,
)


def _horner(z, coeffs):
    acc = coeffs[-1]
    for c in coeffs[-2::-1]:
        acc = acc * z + c
    return acc


def cos_sin(a: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(cos a, sin a)`` to within 1–2 ulp for ``|a| ≲ 1e6`` (beyond, the error grows like
    ``|a|·2⁻⁵³``, the argument's own rounding); NaN stays NaN."""
    n = jnp.round(a * _INV_PIO2)
    r = ((a - n * _PIO2[0]) - n * _PIO2[1]) - n * _PIO2[2]
    z = r * r
    s = r + r * z * _horner(z, _S)
    c = 1.0 - 0.5 * z + z * z * _horner(z, _C)
    q = n - 4.0 * jnp.floor(0.25 * n)  # n mod 4, exact for integral n
    cos_a = jnp.where(q == 0, c, jnp.where(q == 1, -s, jnp.where(q == 2, -c, s)))
    sin_a = jnp.where(q == 0, s, jnp.where(q == 1, c, jnp.where(q == 2, -s, -c)))
    return cos_a, sin_a


# fdlibm s_atan.c: atan on [0, 1] in three ranges (atan(½), atan(1) offsets, hi + lo parts).
_AT = (
    3.33333333333329318027e-01,
    -1.99999999998764832476e-01,
    1.42857142725034663711e-01,
    -1.11111104054623557880e-01,
    9.09088713343650656196e-02,
    -7.69187620504482999495e-02,
    6.66107313738753120669e-02,
    -5.83357013379057348645e-02,
    4.97687799461593236017e-02,
    -3.65315727442169155270e-02,
    1.62858201153657823623e-02,
)
_ATAN_HI = (4.63647609000806093515e-01, 7.85398163397448278999e-01)
_ATAN_LO = (2.26987774529616870924e-17, 3.06161699786838301793e-17)
_PIO2_HI, _PIO2_LO = 1.57079632679489655800e00, 6.12323399573676603587e-17
_PI_HI, _PI_LO = 3.1415926535897931160e00, 1.2246467991473531772e-16


def _atan_unit(t: jax.Array) -> jax.Array:
    """atan(t) for 0 ≤ t ≤ 1."""
    mid, high = t >= 7.0 / 16.0, t >= 11.0 / 16.0
    x = jnp.where(high, (t - 1.0) / (t + 1.0), jnp.where(mid, (2.0 * t - 1.0) / (2.0 + t), t))
    z = x * x
    w = z * z
    s1 = z * _horner(w, _AT[0::2])
    s2 = w * _horner(w, _AT[1::2])
    hi = jnp.where(high, _ATAN_HI[1], _ATAN_HI[0])
    lo = jnp.where(high, _ATAN_LO[1], _ATAN_LO[0])
    offset = hi - ((x * (s1 + s2) - lo) - x)
    return jnp.where(mid, offset, x - x * (s1 + s2))


def fast_atan2(y: jax.Array, x: jax.Array) -> jax.Array:
    """``atan2(y, x)`` within 1–2 ulp from multiply-adds and one division (``x``, ``y`` not both
    zero; the IEEE signed-zero and infinity cases are not reproduced)."""
    ax, ay = jnp.abs(x), jnp.abs(y)
    swap = ay > ax
    t = jnp.where(swap, ax, ay) / jnp.where(swap, ay, ax)
    a = _atan_unit(t)
    a = jnp.where(swap, _PIO2_HI - (a - _PIO2_LO), a)  # π/2 − atan(1/t)
    a = jnp.where(x < 0, _PI_HI - (a - _PI_LO), a)
    return jnp.where(jnp.signbit(y), -a, a)
