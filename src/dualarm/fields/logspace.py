"""The shared log-space evaluation of every navigation function of the thesis.

All fields have the form ``φ = γ / (γ^k + B)^(1/k)`` with ``B > 0`` a product of
obstacle / constraint factors: (3.2) with ``B = H_nh · G``, (3.8) with ``B = G``.
With ``k = 80`` the direct formula overflows for γ ≳ 7e3 and underflows for γ ≲ 1.4e-4, so
everything here works with ``ℓ = log B`` and ``L = logaddexp(k log γ, ℓ)``:

    φ  = γ · exp(−L/k)
    ∇φ = exp(−L/k + ℓ − L) · [∇γ − (γ/k) ∇ℓ]          (exact; SPEC §3)

The bracket ``∇γ − (γ/k)∇ℓ`` carries the *direction* of ∇φ and stays well scaled where
φ is flat; the positive factor ``exp(−L/k + ℓ − L)`` carries its size.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _safe_log(x: jax.Array) -> jax.Array:
    """log(x) with log(0) = −inf and a NaN-free derivative (double-where idiom)."""
    positive = x > 0
    return jnp.where(positive, jnp.log(jnp.where(positive, x, 1.0)), -jnp.inf)


def log_denominator(gamma: jax.Array, log_b: jax.Array, k: jax.Array) -> jax.Array:
    """``L = log(γ^k + B)`` computed as ``logaddexp(k log γ, log B)``; finite at γ = 0."""
    positive = gamma > 0
    k_log_gamma = jnp.where(positive, k * jnp.log(jnp.where(positive, gamma, 1.0)), -jnp.inf)
    return _logaddexp(k_log_gamma, log_b)  # the where keeps d/dk finite at γ = 0


def _logaddexp(a: jax.Array, b: jax.Array) -> jax.Array:
    """``log(eᵃ + eᵇ) = max + log(1 + e^{−|a−b|})``. ``log(1 + y)`` instead of ``log1p(y)``
    (XLA's f64 log1p costs 1.5 logs) has an *absolute* error ≤ 2⁻⁵³; L only ever enters
    through ``exp(−L/k)`` and ``exp(ℓ − L)``, where an absolute error in the exponent is a
    relative error of the result, so this is round-off (measured: ≤ 2 ulp of max(|a|, |b|))."""
    top = jnp.maximum(a, b)
    delta = a - b
    soft = jnp.log(1.0 + jnp.exp(-jnp.abs(delta)))
    return jnp.where(jnp.isnan(delta), top, top + soft)  # both −inf: −inf; NaN stays NaN


def gradient_scale_log(gamma: jax.Array, log_b: jax.Array, k: jax.Array) -> jax.Array:
    """``log`` of the positive factor that turns the bracket into ∇φ: ``−L/k + ℓ − L``."""
    L = log_denominator(gamma, log_b, k)
    return -L / k + log_b - L


@jax.custom_jvp
def navigation_value(gamma: jax.Array, log_b: jax.Array, k: jax.Array) -> jax.Array:
    """``φ = γ / (γ^k + exp(log_b))^(1/k)`` (3.2)/(3.8), evaluated in log space.

    Differentiable (custom JVP implementing the exact formula above), NaN-free at γ = 0.
    """
    return gamma * jnp.exp(-log_denominator(gamma, log_b, k) / k)


@navigation_value.defjvp
def _navigation_value_jvp(primals, tangents):
    gamma, log_b, k = primals
    d_gamma, d_log_b, d_k = tangents
    L = log_denominator(gamma, log_b, k)
    phi = gamma * jnp.exp(-L / k)
    scale = jnp.exp(-L / k + log_b - L)
    # ∂φ/∂k = φ (L/k² − (γ^k log γ)/(k (γ^k + B))); the γ^k log γ term vanishes at γ = 0.
    log_gamma = _safe_log(gamma)
    weight = jnp.exp(jnp.where(gamma > 0, k * jnp.where(gamma > 0, log_gamma, 0.0) - L, -jnp.inf))
    dphi_dk = phi * (L / k**2 - weight * jnp.where(gamma > 0, log_gamma, 0.0) / k)
    return phi, scale * (d_gamma - gamma / k * d_log_b) + dphi_dk * d_k


def navigation_value_direct(gamma, b, k):
    """The direct formula ``γ / (γ^k + B)^(1/k)``: overflows; kept only as a test oracle."""
    return gamma / (gamma**k + b) ** (1.0 / k)
