"""Frame derivatives estimated from points: velocities (and accelerations) for data that has none.

``js.interpolate(times, points, m=2)`` with no derivatives is a 0-frame spline: it stops at every
knot. Recorded trajectories (TUM, EuRoC, KITTI files) often store poses only, so the velocities,
and for k = 2 the accelerations, have to come from the points.

Method ``"central"``: finite differences in the tangent space at each knot. The stencil of
knot i is the w knots nearest to it (w = 3 for velocities, 5 for orders 2 and 3; centred
where possible, shifted inside at the ends). Its other points p_j are mapped to tangent
coordinates at p_i by ``manifold.log`` (R^d: q − p; Lie groups: the algebra coordinates of
L(q p⁻¹), spatial, or L(p⁻¹ q), body; spheres: the ambient tangent vector),
u_j = log(p_i, p_j) at offsets x_j = t_j − t_i, and the polynomial c(x) = Σ_{a=1}^{w−1} c_a x^a
through (0, 0) and every (x_j, u_j) (a Vandermonde solve in x / max|x_j|) gives the
derivatives c^(q)(0) = q! c_q. So polynomials of degree w − 1 are exact: velocities from 3
points are O(h²), orders 2 and 3 from 5 points O(h⁴), O(h³), O(h²) (uneven spacing and the
ends included). With fewer knots than w, all of them.

These are the derivatives (ċ, c̈, c⃛) of the log coordinates c(t) of p(t) at p_i; the frame
data in the manifold's convention follow from them by ``manifold.from_normal_coordinates``: in
R^d they are the same; on a Lie group, of the velocity ξ = dexp_c(ċ), ξ = ċ, ξ' = c̈ and
ξ'' = c⃛ + ½[ċ, c̈] (body: − ½); on a sphere the covariant derivatives are (ċ, c̈, c⃛) and the
ambient data have the tangential parts (ċ, c̈, c⃛ − |ċ|² ċ) (``Sphere``'s docstrings).

Method ``"min-energy"``: the central estimate, then the velocities (and accelerations) at every
knot, the ends included, tuned with the points fixed to minimise the acceleration energy (the
jerk energy with accelerations, the snap energy with jerks) — the analogue of a natural spline
(``js.tune``, default L-BFGS, ``steps`` steps).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from ._spline import as_arrays, check_times_resolved, interpolate
from ._tune import tune
from ._typing import Data, Tree
from .manifolds import Euclidean
from .manifolds._base import Manifold

__all__ = ["estimate_derivatives", "METHODS"]

#: The estimators of :func:`estimate_derivatives`.
METHODS = ("central", "min-energy")


def _stencils(n: int, width: int):
    """Per knot, the indices of its ``width − 1`` stencil neighbours: the ``width`` knots nearest
    to it, centred where possible and shifted inside at the ends (n, width − 1)."""
    width = min(width, n)
    r = width // 2
    out = []
    for i in range(n):
        lo = min(max(i - r, 0), n - width)
        out.append([j for j in range(lo, lo + width) if j != i])
    return jnp.asarray(out)


def _periodic_stencils(n: int, width: int):
    """For a closed curve (knot n − 1 is knot 0 again): per knot, the ``width − 1`` nearest
    knots around the loop, as (index among the n − 1 distinct knots, whole periods to add)."""
    distinct = n - 1
    width = min(width, distinct if distinct % 2 else distinct - 1)
    r = width // 2
    idx, wraps = [], []
    for i in range(n):
        base = i % distinct
        offsets = [o for o in range(-r, r + 1) if o != 0]
        idx.append([(base + o) % distinct for o in offsets])
        wraps.append([(base + o) // distinct for o in offsets])
    return jnp.asarray(idx), jnp.asarray(wraps)


def _central(times, points, manifold, order, periodic=False):
    """Derivatives of orders 1..``order`` at every knot of the polynomial through its
    stencil's log coordinates (module docstring)."""
    n = times.shape[0]
    width = 3 if order == 1 else 5
    if periodic:  # the stencils wrap around the loop (the last knot is the first again)
        nb, wraps = _periodic_stencils(n, width)
        period = times[-1] - times[0]
        base = times[jnp.arange(n) % (n - 1)]
        x = times[nb] + wraps * period - base[:, None]
    else:
        nb = _stencils(n, width)  # (n, w − 1)
        x = times[nb] - times[:, None]  # offsets (n, w − 1)
    scale = jnp.max(jnp.abs(x), axis=1, keepdims=True)  # conditions the Vandermonde matrix
    powers = jnp.arange(1, nb.shape[1] + 1)
    vander = (x / scale)[:, :, None] ** powers  # u(x) = Σ_{a>=1} c_a (x / scale)^a

    def leaf(u):  # u: (n, w − 1, *tangent) -> [order-j derivative (n, *tangent)]
        c = jnp.linalg.solve(vander, u.reshape(n, nb.shape[1], -1))
        out = []
        for j in range(1, order + 1):
            cj = c[:, j - 1] if j - 1 < c.shape[1] else jnp.zeros_like(c[:, 0])
            out.append((math.factorial(j) * cj / scale**j).reshape((n,) + u.shape[2:]))
        return out

    at = points
    if periodic:  # the last knot is the first: the same base point, bit for bit
        at = jax.tree.map(lambda a: a[jnp.arange(n) % (n - 1)], points)
    logs = jax.vmap(lambda p, q: jax.vmap(lambda b: manifold.log(p, b))(q))(
        at, jax.tree.map(lambda a: a[nb], points)
    )
    leaves, tree = jax.tree.flatten(logs)
    per_leaf = [leaf(u) for u in leaves]
    derivs = [jax.tree.unflatten(tree, [d[j] for d in per_leaf]) for j in range(order)]
    # the frame data in the manifold's convention (Manifold.from_normal_coordinates)
    return jax.vmap(manifold.from_normal_coordinates)(tuple(derivs))


def estimate_derivatives(
    times: Data,
    points: Tree,
    manifold: Manifold | None = None,
    order: int = 1,
    method: str = "central",
    *,
    m: int | None = None,
    steps: int = 100,
    periodic: bool = False,
) -> tuple[Tree, ...]:
    """Velocities (``order=1``) or velocities and accelerations (``order=2``) at the knots,
    from the points alone (module docstring for the formulas).

    Args:
      times: ``(n,)`` strictly increasing knot times, n >= 2.
      points: ``(n, *point_shape)`` points on ``manifold`` (tuples on products).
      manifold: default ``Euclidean(points.shape[-1])``.
      order: 1, 2 or 3.
      method: ``"central"`` or ``"min-energy"``.
      m: the smoothness order of the spline tuned by ``"min-energy"`` (default max(2, order)).
      steps: L-BFGS steps of ``"min-energy"``.
      periodic: a closed curve (the last point is the first again, as for
        ``interpolate(..., periodic=True)``): the stencils wrap around the loop, so the first
        and last knots get the same, centred, estimate (``"min-energy"`` then tunes the other
        knots and keeps that one).

    Returns:
      A tuple of ``order`` arrays (velocities, accelerations, jerks), each ``(n, *tangent_shape)``
      in the manifold's tangent coordinates, ready for ``js.interpolate(times, points, *d)``.

    Examples:
        >>> import jax.numpy as jnp, jaxspline as js
        >>> t = jnp.array([0.0, 0.5, 1.5, 2.0])
        >>> p = (t**2)[:, None]                       # x(t) = t²: ẋ = 2t, ẍ = 2
        >>> v, a = js.estimate_derivatives(t, p, order=2)
        >>> [round(float(x), 12) for x in v[:, 0]], [round(float(x), 12) for x in a[:, 0]]
        ([0.0, 1.0, 3.0, 4.0], [2.0, 2.0, 2.0, 2.0])
    """
    if method not in METHODS:
        raise ValueError(f"estimate_derivatives: `method` must be one of {METHODS}; got {method!r}")
    if order not in (1, 2, 3):
        raise ValueError(f"estimate_derivatives: `order` must be 1, 2 or 3; got {order!r}")
    raw_times, times = times, as_arrays("times", times)
    points = as_arrays("points", points, manifold)
    dtype = jnp.result_type(times, *jax.tree.leaves(points), float)  # interpolate's rule
    check_times_resolved("estimate_derivatives: `times`", raw_times, dtype)
    times = times.astype(dtype)
    points = jax.tree.map(lambda x: jnp.asarray(x, dtype), points)
    if manifold is None:
        manifold = Euclidean(jax.tree.leaves(points)[0].shape[-1])
    if times.ndim != 1 or times.shape[0] < 2:
        raise ValueError(
            f"estimate_derivatives: `times` must have shape (n,), n >= 2; got {times.shape}"
        )
    if order > manifold.max_order:
        raise ValueError(
            f"estimate_derivatives: {manifold} takes frames up to order {manifold.max_order}; "
            f"got order={order}"
        )
    if periodic and times.shape[0] < 4:
        raise ValueError(
            "estimate_derivatives: a closed curve needs at least 4 knots (3 distinct points)"
        )
    derivatives = _central(times, points, manifold, order, periodic)
    if method == "central":
        return derivatives
    spline = interpolate(
        times,
        points,
        *derivatives,
        m=max(2, order) if m is None else m,
        manifold=manifold,
        periodic=periodic,
    )
    free = ("velocities", "accelerations", "derivatives_3")[:order]
    objective = ("acceleration", "jerk", "snap")[order - 1]
    # A closed curve keeps its wrap knot (first = last) at the central estimate: tuning the
    # two ends separately would open it.
    tuned, _ = tune(
        spline, objective, free=free, steps=steps, free_end_velocities=not periodic, progress=False
    )
    return tuple(tuned.derivatives)
