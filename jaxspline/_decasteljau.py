"""The generalized de Casteljau algorithm: the baseline the paper compares against.

Park & Ravani (1995) and Crouch, Kun & Silva Leite (1999) replace the straight lines of the
Euclidean de Casteljau algorithm with geodesics. For a C^m-compatible segment between the
1-frames (p0, v0) and (p1, v1) the Bézier curve has degree n = 2m + 1 and control points

    b_j         = exp(p0,  j h v0 / n),   j = 0..m,
    b_{n − j}   = exp(p1, −j h v1 / n),   j = 0..m,

so b_0 .. b_m lie on the geodesic through p0 with velocity v0 (and likewise at p1). The point
at τ is the apex of the de Casteljau triangle, b_j^{(r)} = geodesic(b_j^{(r−1)},
b_{j+1}^{(r−1)}, τ) for r = 1..n: n(n+1)/2 = (2m+1)(m+1) geodesics per point, against the
single geodesic (plus two component exps) of the two-step algorithm (paper, Section 5).

Time: the segment covers real times t ∈ [t0, t0 + h] with τ = (t − t0)/h. The curve meets
s(0) = p0, s(1) = p1, ds/dτ(0) = h v0 and ds/dτ(1) = h v1, so the real-time velocity
ds/dt = (ds/dτ)/h equals v0 and v1 at the ends.
"""

from __future__ import annotations

import dataclasses

import jax

__all__ = [
    "EvaluationCount",
    "decasteljau_control_points",
    "decasteljau_segment",
    "evaluation_counts",
]


def _scale(c, v):
    return jax.tree.map(lambda x: c * x, v)


def _check_m(m):
    if not isinstance(m, int) or isinstance(m, bool) or m < 1:
        raise ValueError(f"`m` must be a positive integer (static); got {m!r}")


def decasteljau_control_points(manifold, p0, v0, p1, v1, h, m: int) -> list:
    """The 2m + 2 control points ``[b_0, ..., b_{2m+1}]`` of the degree-(2m+1) geodesic
    Bézier segment (module docstring): b_j = exp(p0, j h v0/(2m+1)) and
    b_{2m+1−j} = exp(p1, −j h v1/(2m+1)) for j = 0..m.

    Args:
        manifold: any :class:`~jaxspline.manifolds.Manifold`.
        p0, p1: points (``manifold.point_shape``) at the left and right knots.
        v0, v1: velocities there, in the manifold's tangent coordinates (real time).
        h: the segment's duration t1 − t0 (scalar).
        m: smoothness order (static int >= 1).

    Returns:
        A Python list of 2m + 2 points; b_0 = p0 and b_{2m+1} = p1 exactly (no exp is spent
        on them).
    """
    _check_m(m)
    n = 2 * m + 1
    left = [p0] + [manifold.exp(p0, _scale(j * h / n, v0)) for j in range(1, m + 1)]
    right = [p1] + [manifold.exp(p1, _scale(-j * h / n, v1)) for j in range(1, m + 1)]
    return left + right[::-1]


def decasteljau_segment(manifold, p0, v0, p1, v1, h, m: int, tau):
    """Point at τ of the generalized de Casteljau segment of degree 2m + 1.

    Args:
        manifold: any :class:`~jaxspline.manifolds.Manifold` (geodesics by
            ``manifold.geodesic``).
        p0, v0: point and real-time velocity at the left knot (tangent coordinates).
        p1, v1: point and real-time velocity at the right knot.
        h: segment duration (scalar); the control points use the τ-velocities h v0, h v1.
        m: smoothness order (static int >= 1); the curve has degree 2m + 1.
        tau: a scalar in [0, 1] (``jax.vmap`` over τ for many points).

    Returns:
        The point s(τ), shaped like p0. In R^d it is the Bernstein polynomial
        Σ_j C(n, j) τ^j (1 − τ)^{n−j} b_j with n = 2m + 1. It satisfies s(0) = p0, s(1) = p1,
        ds/dτ(0) = h v0, ds/dτ(1) = h v1 (ambient velocities ``manifold.to_ambient``), so
        ds/dt = (ds/dτ)/h = v0, v1 at the ends.

    Example:
        >>> import jax.numpy as jnp
        >>> from jaxspline.manifolds import Euclidean
        >>> E = Euclidean(1)
        >>> s = decasteljau_segment(E, jnp.zeros(1), jnp.ones(1), jnp.ones(1), jnp.ones(1),
        ...                         1.0, 1, 0.5)
        >>> round(float(s[0]), 6)
        0.5
    """
    level = decasteljau_control_points(manifold, p0, v0, p1, v1, h, m)
    while len(level) > 1:
        level = [manifold.geodesic(a, b, tau) for a, b in zip(level[:-1], level[1:], strict=True)]
    return level[0]


@dataclasses.dataclass(frozen=True)
class EvaluationCount:
    """Numbers of manifold exp and log evaluations, and of geodesics, for one curve point."""

    exp: int
    log: int
    geodesic: int


def evaluation_counts(m: int, *, include_control_points: bool = False) -> dict:
    """exp/log evaluations needed per evaluated point by each algorithm, for smoothness m.

    A geodesic between two points costs one log and one exp (``exp(p, w log(p, q))``).

    * ``"two_step"``: the left and right components (eq. 15 / 32) cost one exp each, and the
      geodesic from l(τ) to r(τ) costs one log and one exp: 3 exps, 1 log, 1 geodesic,
      independent of m.
    * ``"decasteljau"``: the triangle has (2m+1)(2m+2)/2 geodesics, each one log and one exp.
      The 2m control points other than p0, p1 cost one exp each but depend on the segment
      only; they are counted when ``include_control_points`` (e.g. for a single point).

    Returns:
        ``{"two_step": EvaluationCount, "decasteljau": EvaluationCount}``.

    Example:
        >>> evaluation_counts(2)["decasteljau"]
        EvaluationCount(exp=15, log=15, geodesic=15)
    """
    _check_m(m)
    n = 2 * m + 1
    triangle = n * (n + 1) // 2
    control = 2 * m if include_control_points else 0
    return {
        "two_step": EvaluationCount(exp=3, log=1, geodesic=1),
        "decasteljau": EvaluationCount(exp=triangle + control, log=triangle, geodesic=triangle),
    }
