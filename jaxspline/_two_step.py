"""The two-step engine: one segment point from two frames, on any manifold.

On segment i with knots t_i < t_{i+1}, h = t_{i+1} − t_i and τ = (t − t_i)/h ∈ [0, 1]:

  step 1:  l(τ) = component(p_i,     D_i,     τ h)         left component  (eq. 15, 32)
           r(τ) = component(p_{i+1}, D_{i+1}, (τ − 1) h)   right component
  step 2:  s(τ) = geodesic(l(τ), r(τ), φ(τ))                (eq. 10, 16–17, 33)

``D`` is the tuple of prescribed derivatives in real time (velocity, acceleration, ...), so
the component's argument is the real time elapsed since its knot: the τ-derivatives scale by
h^j (DESIGN.md, "Real time"). In R^d, ``component`` is the Taylor polynomial and ``geodesic``
the affine blend, which is eq. (10) exactly; on a Lie group or sphere the components are
geodesics and the blend is the geodesic from l(τ) to r(τ) at fraction φ(τ). Since the blend
keeps the j-jet of l at τ = 0 and of r at τ = 1 for all j <= m, the same code serves every
manifold; it never asks which manifold it holds.

**From the nearer end.** The blend is evaluated as geodesic(l, r, φ(τ)) for τ <= 1/2 and as
geodesic(r, l, ψ(1 − τ)) for τ > 1/2, with ψ(σ) = 1 − φ(1 − σ) (jaxspline/_smoothing.py): the
same point, since geodesic(p, q, w) = geodesic(q, p, 1 − w), but now the weight and its
derivatives up to order m are exactly zero at *both* ends. From the left, φ^(j)(1) are
rounding residues of the monomial form that h^(−j) amplifies, and l + (r − l) loses the digits
of r when the extrapolated l is long. So s(1) = r(1) and its jet are as exact as at τ = 0
(Theorem 3.1 at the right end, C^m continuity from the left). On a double cover the
right-end result is mapped to the representative nearest l (``nearest_representative``), so
quaternion outputs do not change sign at τ = 1/2.

Two layouts of the same steps: :func:`segment_point` for one query on single points (the
*row* layout, vmapped over gathered frames), and :func:`segment_columns` for a batch of
queries on columns (tuples of 1-D arrays, the manifold's ``*_columns`` methods; the default
layout of every evaluator, see jaxspline/_fast.py).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = [
    "segment_point",
    "segment_columns",
    "blend_point",
    "left_component",
    "right_component",
    "component_time",
]


def component_time(side: str, h, tau):
    """The real time since its knot at which the ``side`` ("left" or "right") component is
    evaluated: τ h for the left one, (τ − 1) h (negative) for the right one."""
    return tau * h if side == "left" else (tau - 1.0) * h


def left_component(manifold, p0, d0, h, tau):
    """l(τ): the component defined by the frame (p0, d0) at the segment's left knot."""
    return manifold.component(p0, d0, component_time("left", h, tau))


def right_component(manifold, p1, d1, h, tau):
    """r(τ): the component defined by the frame (p1, d1) at the segment's right knot."""
    return manifold.component(p1, d1, component_time("right", h, tau))


def segment_point(manifold, phi, p0, d0, p1, d1, h, tau):
    """s(τ) = geodesic(l(τ), r(τ), φ(τ)) for one query (single point, scalar τ and h).

    Args:
      manifold: a :class:`~jaxspline.manifolds.Manifold`.
      phi: a :class:`~jaxspline.Smoothing` (φ, and its reflection ψ for τ > 1/2).
      p0, p1: the points at the left and right knots, each of ``manifold.point_shape``.
      d0, d1: tuples of derivatives (orders 1..k) at those knots, tangent coordinates.
      h: the segment length t_{i+1} − t_i (scalar).
      tau: the local parameter (scalar), 0 at the left knot and 1 at the right.
    """
    left = left_component(manifold, p0, d0, h, tau)
    right = right_component(manifold, p1, d1, h, tau)
    return blend_point(manifold, phi, left, right, tau)


def blend_point(manifold, phi, left, right, tau):
    """Step 2 for one query: s(τ) = geodesic(l, r, φ(τ)), evaluated from the nearer end
    (module docstring), given the component values ``left`` = l(τ) and ``right`` = r(τ)
    (single points) and the scalar τ. The time jets (jaxspline/_jets.py) propagate the
    components' derivatives through it."""
    far, start, end, w = _from_nearer_end(phi, left, right, tau)
    out = manifold.blend(start, end, w)
    return _select(far, manifold.nearest_representative(out, left), out)


def segment_columns(manifold, phi, p0, d0, p1, d1, h, tau):
    """s(τ) = geodesic(l(τ), r(τ), φ(τ)) for a batch of queries, on columns.

    Args:
      manifold: a :class:`~jaxspline.manifolds.Manifold`.
      phi: a :class:`~jaxspline.Smoothing` (elementwise in τ).
      p0, p1: the knot points as columns (``manifold.to_columns``), arrays of shape (N,).
      d0, d1: tuples (orders 1..k) of tangent columns (``manifold.tangent_to_columns``).
      h, tau: segment lengths and local parameters, shape (N,).

    Returns:
      The point columns of s(τ) (``manifold.from_columns`` turns them into points).
    """
    left = manifold.component_columns(p0, d0, component_time("left", h, tau))
    right = manifold.component_columns(p1, d1, component_time("right", h, tau))
    far, start, end, w = _from_nearer_end(phi, left, right, tau)
    out = manifold.blend_columns(start, end, w)
    return _select(far, manifold.nearest_representative_columns(out, left), out)


def _select(far, a, b):
    """``a`` where ``far`` else ``b``, leaf by leaf (points, columns or tuples of them)."""
    return jax.tree.map(lambda x, y: jnp.where(far, x, y), a, b)


def _from_nearer_end(phi, left, right, tau):
    """The blend's geodesic from the nearer end (module docstring): returns
    ``(far, start, end, w)`` with far = τ > 1/2 and s = geodesic(start, end, w), w = φ(τ) from
    l to r, or ψ(1 − τ) from r to l (1 − τ is exact for τ >= 1/2)."""
    far = tau > 0.5
    if phi.symmetric:  # ψ = φ: one polynomial at min(τ, 1 − τ)
        w = phi(jnp.where(far, 1.0 - tau, tau))
    else:
        w = jnp.where(far, phi.reflected(1.0 - tau), phi(tau))
    return far, _select(far, right, left), _select(far, left, right), w
