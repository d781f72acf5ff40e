"""Taylor components of k-frames in R^d: exact derivatives (eq. 8) and segment polynomials.

A k-frame P = (p, ṗ, ..., p^(k)) at knot t_i defines the Taylor polynomial
x(t) = Σ_j p^(j) (t − t_i)^j / j! (Section 3). Segment i blends the left component l (frame i)
and the right component r (frame i+1) as s = l + φ(τ) (r − l) (eq. 10), so by Leibniz (eq. 8)

  s^(j)(t) = l^(j)(t) + Σ_{a=0}^{j} C(j, a) h^{−a} φ^(a)(τ) (r − l)^(j−a)(t),

with all derivatives in real time t (φ is a function of τ = (t − t_i)/h). Each segment is a
polynomial of degree 2m + k + 1 in τ (Remark 3.2).
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

__all__ = ["taylor_derivative", "leibniz_derivative", "segment_coefficients"]


def taylor_derivative(jet, dt, order: int):
    """q-th derivative of the Taylor polynomial of ``jet = (p, p', ..., p^(k))`` at ``dt``.

    ``jet`` entries share a shape ``(..., d)``; ``dt`` broadcasts against ``(...)`` with a
    trailing axis added. Returns zeros for order > k.
    """
    k = len(jet) - 1
    if order > k:
        return jnp.zeros_like(jet[0] * dt[..., None])
    dt = dt[..., None]
    out = jnp.zeros_like(jet[0] * dt)
    for j in range(k, order, -1):
        out = (out + jet[j] / math.factorial(j - order)) * dt
    return out + jet[order] * jnp.ones_like(dt)


def leibniz_derivative(phi, left_jet, right_jet, h, tau, order: int):
    """j-th real-time derivative of the two-step segment s = l + φ (r − l) by eq. (8).

    For τ > 1/2 the same derivative is taken of s = r + ψ(1 − τ) (l − r), ψ(σ) = 1 − φ(1 − σ)
    (from the nearer end, as in jaxspline/_two_step.py), so that the weights ψ^(a)(0) = 0 are
    exact at τ = 1 and s^(j)(1) = r^(j)(1) to the last digit.

    Args:
      phi: the smoothing function.
      left_jet, right_jet: tuples ``(p, p', ..., p^(k))`` of arrays ``(N, d)``.
      h, tau: arrays ``(N,)``.
      order: j >= 0.
    Returns ``(N, d)``.
    """
    far = tau > 0.5
    pick = lambda a, b: tuple(  # noqa: E731
        jnp.where(far[..., None], x, y) for x, y in zip(a, b, strict=True)
    )
    start, end = pick(right_jet, left_jet), pick(left_jet, right_jet)
    dt_start = jnp.where(far, tau - 1.0, tau) * h
    dt_end = jnp.where(far, tau, tau - 1.0) * h
    out = taylor_derivative(start, dt_start, order)
    for a in range(order + 1):
        diff = taylor_derivative(end, dt_end, order - a) - taylor_derivative(
            start, dt_start, order - a
        )
        if phi.symmetric:  # ψ = φ: one polynomial at min(τ, 1 − τ)
            u = jnp.where(far, 1.0 - tau, tau)
            w = jnp.where(far, (-1.0) ** a, 1.0) * phi(u, order=a) if a % 2 else phi(u, order=a)
        else:
            w = jnp.where(far, (-1.0) ** a * phi.reflected(1.0 - tau, order=a), phi(tau, order=a))
        out = out + (math.comb(order, a) * w * h ** (-a))[..., None] * diff
    return out


def _taylor_tau_coefficients(jet, h, shift: bool):
    """Monomial coefficients in τ of Σ_j p^(j) (h (τ − shift))^j / j!; shape (k+1, N, d)."""
    k = len(jet) - 1
    rows = [jnp.zeros_like(jet[0]) for _ in range(k + 1)]
    for j in range(k + 1):
        scaled = jet[j] * (h[..., None] ** j) / math.factorial(j)
        if not shift:
            rows[j] = rows[j] + scaled
            continue
        for a in range(j + 1):  # (τ − 1)^j = Σ_a C(j, a) τ^a (−1)^{j−a}
            rows[a] = rows[a] + math.comb(j, a) * (-1.0) ** (j - a) * scaled
    return jnp.stack(rows)


def segment_coefficients(phi_coefficients, left_jet, right_jet, h, *, real_time=True):
    """Monomial coefficients of each segment polynomial (Remark 3.2).

    Returns an array ``(N, deg + 1, d)`` in increasing powers of ``t − t_i`` (real time,
    default) or of τ (``real_time=False``), with deg = len(φ coefficients) − 1 + k.
    """
    lc = _taylor_tau_coefficients(left_jet, h, shift=False)
    rc = _taylor_tau_coefficients(right_jet, h, shift=True)
    diff = rc - lc  # (k+1, N, d)
    c_phi = jnp.asarray(phi_coefficients, dtype=diff.dtype)
    nphi, k1 = c_phi.shape[0], diff.shape[0]
    out = jnp.zeros((nphi + k1 - 1, *diff.shape[1:]), dtype=diff.dtype)
    out = out.at[:k1].add(lc)
    for a in range(nphi):
        out = out.at[a : a + k1].add(c_phi[a] * diff)
    out = jnp.moveaxis(out, 0, 1)  # (N, deg+1, d)
    if real_time:
        powers = np.arange(out.shape[1])
        out = out / (h[:, None, None] ** powers[None, :, None])
    return out
