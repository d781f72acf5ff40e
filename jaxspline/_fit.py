"""Fitting a spline to dense, noisy samples (issue 16, item 1).

Given samples (t_j, y_j), j = 1..N, on a manifold and knot times T_0 < ... < T_{n−1} (given, or
about every ``knot_spacing``: :func:`knot_grid`), find the frames (points p_i and derivatives
of orders 1..k) of the C^m two-step spline s minimising

    F = Σ_j w_j ρ(‖log(s(t_j), y_j)‖²) / Σ_j w_j  +  λ E_2(s) / (T_{n−1} − T_0)

with ``log`` the manifold's (tangent coordinates at s(t_j); on SO3 the rotation vector of
s(t_j)⁻¹ y_j, spatial or body; on spheres the geodesic), ‖·‖ its ``inner``, E_2 the energy of
the covariant acceleration (``js.energy(s, 2)``) and ρ the identity, Huber
(ρ(r²) = r² for r <= δ, 2δr − δ² beyond) or Cauchy (δ² log(1 + r²/δ²)). Both terms are means
(per sample, per unit time), so λ does not depend on the number of samples or the duration.

Parameters: the knot points move along the manifold (p_i = exp(p_i⁰, δ_i), δ_i in tangent
coordinates, projected onto the tangent space on spheres) and the derivatives are free
(on spheres projected onto T_{p_i}). The start is the interpolation of the samples nearest the
knots, with derivatives by :func:`~jaxspline.estimate_derivatives` (``"central"``). The sample
times fall in fixed segments, so the residuals evaluate each segment formula at its fixed τ
(no knot search inside the loss). The optimiser is the L-BFGS loop of :func:`~jaxspline.tune`
(one ``value_and_grad`` compiled once).

Default λ (``smoothness=None``): :data:`DEFAULT_SMOOTHNESS` = 1e-5 (time units⁴; λ is
independent of the spatial units, since both terms scale with their square). It is a mild
regulariser, measured on motion-capture-like data (benchmarks/fit.py: 200 Hz, noise 5 mm and
0.5°, knots every 0.1-0.2 s) where λ from 1e-5 to 1e-4 came within 15% of scipy's GCV
smoothing spline and λ >= 1e-3 over-smoothed; the best λ depends on the noise and the motion,
so pass ``smoothness`` for other data.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._compile import LOOP_COMPILER_OPTIONS, jit
from ._estimate import estimate_derivatives
from ._minimize import LBFGS, minimize
from ._objectives import energy
from ._spline import Spline, as_arrays, interpolate
from ._two_step import segment_point
from ._typing import Data, Tree
from .manifolds import Euclidean, Product, Sphere
from .manifolds._base import Manifold

__all__ = ["fit", "FitInfo", "ROBUST_LOSSES", "knot_grid"]

#: λ when ``smoothness=None`` (module docstring).
DEFAULT_SMOOTHNESS = 1e-5
#: The robust losses ρ of :func:`fit`.
ROBUST_LOSSES = (None, "huber", "cauchy")


class FitInfo(NamedTuple):
    """What :func:`fit` did.

    Attributes:
      rms_before, rms_after: per channel (the factors of a product, else one), the RMS of the
        residual norms ‖log(s(t_j), y_j)‖ of the starting and of the fitted spline.
      loss: the objective at every L-BFGS step, (steps + 1,).
      converged: the gradient criterion held (or no further decrease was possible).
      num_steps: accepted L-BFGS steps.
      smoothness: the λ used.
    """

    rms_before: tuple
    rms_after: tuple
    loss: np.ndarray
    converged: bool
    num_steps: int
    smoothness: float


def knot_grid(t0: float, t1: float, spacing: float) -> np.ndarray:
    """Equally spaced knot times from t0 to t1: round((t1 − t0)/spacing) segments (at least
    one), so the spacing used is the nearest one that ends exactly at t1."""
    if not spacing > 0:
        raise ValueError(f"fit: `knot_spacing` must be > 0; got {spacing!r}")
    n = max(1, int(np.floor((t1 - t0) / spacing + 0.5)))
    return np.linspace(t0, t1, n + 1)


def _tangent(man, p, v):
    """v made a tangent at p (spheres: projected; elsewhere tangent coordinates already)."""
    if isinstance(man, Product):
        return tuple(_tangent(f, a, b) for f, a, b in zip(man.factors, p, v, strict=True))
    if isinstance(man, Sphere):
        return man.project(p, v)
    return v


def _channels(man, p, r):
    """Per channel ‖r‖² at p: (C,)."""
    if isinstance(man, Product):
        return jnp.stack([f.inner(a, b, b) for f, a, b in zip(man.factors, p, r, strict=True)])
    return jnp.stack([man.inner(p, r, r)])


def _rho(kind, sq, delta):
    if kind is None:
        return sq
    pos = sq > 0
    r = jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)
    if kind == "huber":
        return jnp.where(r <= delta, sq, 2.0 * delta * r - delta**2)
    return delta**2 * jnp.log1p(sq / delta**2)


@functools.partial(
    jit,
    compiler_options=LOOP_COMPILER_OPTIONS,
    static_argnames=("m", "manifold", "robust", "steps", "smooth", "periodic", "auto_delta"),
)
def _run(
    points0,
    derivs0,
    knots,
    seg,
    tau,
    ys,
    w,
    lam,
    delta,
    rtol,
    *,
    m,
    manifold,
    robust,
    steps,
    smooth=True,
    periodic=False,
    auto_delta=False,
):
    man = manifold
    h = knots[1:] - knots[:-1]
    # Preconditioning: the derivative of order q is optimised as D_q Δ^q (Δ the mean knot
    # spacing), the displacement it makes over a segment, so every parameter moves the curve
    # by comparable amounts.
    spacing = (knots[-1] - knots[0]) / h.shape[0]

    def build(params):
        deltas, scaled = params
        pts = jax.vmap(lambda p, d: man.exp(p, _tangent(man, p, d)))(points0, deltas)
        derivs = tuple(
            jax.vmap(lambda p, d, q=q: _tangent(man, p, jax.tree.map(lambda x: x / spacing**q, d)))(
                pts, d
            )
            for q, d in enumerate(scaled, start=1)
        )
        if periodic:  # the parameters are the distinct knots; the last is the first again
            again = lambda tree: jax.tree.map(lambda a: jnp.concatenate([a, a[:1]]), tree)  # noqa: E731
            pts, derivs = again(pts), tuple(again(d) for d in derivs)
        return interpolate(knots, pts, *derivs, m=m, manifold=man, periodic=periodic)

    def residual_sq(s):
        p0, d0, p1, d1 = s._frames(seg)
        vals = jax.vmap(
            lambda a, b, c, d, hh, x: segment_point(man, s.smoothing, a, b, c, d, hh, x)
        )(p0, d0, p1, d1, h[seg], tau)
        res = jax.vmap(man.log)(vals, ys)
        return jax.vmap(lambda p, r: _channels(man, p, r))(vals, res)  # (N, C)

    def loss(params):
        s = build(params)
        sq = jnp.sum(residual_sq(s), axis=1)
        data = jnp.sum(w * _rho(robust, sq, delta)) / jnp.sum(w)
        if not smooth:  # λ = 0: no energy term (and none compiled)
            return data
        return data + lam * energy(s, 2) / (knots[-1] - knots[0])

    p0_tangent = jax.vmap(lambda p: jax.tree.map(jnp.zeros_like, man.log(p, p)))(points0)
    params0 = (
        p0_tangent,
        tuple(
            jax.tree.map(lambda x, q=q: x * spacing**q, d) for q, d in enumerate(derivs0, start=1)
        ),
    )
    if auto_delta:  # δ from the starting residuals: 1.345 × the MAD-consistent scale
        start = jnp.sqrt(jnp.sum(residual_sq(build(params0)), axis=1))
        delta = jnp.maximum(1.345 * 1.4826 * jnp.median(start), jnp.finfo(start.dtype).tiny)
    x, history = minimize(
        loss,
        params0,
        LBFGS(),
        steps,
        rtol,
        jnp.zeros((), knots.dtype),
        jnp.asarray(np.sqrt(np.finfo(np.float64).eps), knots.dtype),
    )
    s0, s1 = build(params0), build(x)
    return s1, history.loss, history.converged, history.num_steps, residual_sq(s0), residual_sq(s1)


def fit(
    times: Data,
    samples: Tree,
    knot_times: Data | None = None,
    *,
    knot_spacing: float | None = None,
    manifold: Manifold | None = None,
    k: int = 1,
    m: int | None = None,
    weights: Data | None = None,
    smoothness: float | None = None,
    robust: str | None = None,
    robust_scale: float | None = None,
    steps: int = 500,
    rtol: float = 1e-10,
    periodic: bool = False,
    info: bool = False,
) -> Spline | tuple[Spline, FitInfo]:
    """The spline of the module docstring fitted to ``samples``; ``(spline, FitInfo)`` with
    ``info=True``.

    Args:
      times: ``(N,)`` strictly increasing sample times.
      samples: ``(N, *point_shape)`` points on ``manifold`` (tuples on products).
      knot_times: ``(n,)`` knot times inside [t_1, t_N] (n >= 2), or None with
        ``knot_spacing`` (:func:`knot_grid` from the first to the last sample time).
      manifold: default ``Euclidean(samples.shape[-1])``.
      k: derivative orders per knot (1 velocities, 2 accelerations too, ...).
      m: smoothness order (default max(2, k)).
      weights: ``(N,)`` sample weights w_j > 0 (default 1).
      smoothness: λ (default: the module docstring).
      robust: None, ``"huber"`` or ``"cauchy"``.
      robust_scale: δ of the robust loss (default 1.345 × 1.4826 × the median residual norm of
        the starting spline).
      steps: L-BFGS steps (the loop stops earlier when converged).
      rtol: gradient tolerance relative to the initial gradient.
      periodic: a closed spline (``interpolate(..., periodic=True)``): the last knot's frame is
        the first's, so the fit is C^m across the wrap (for samples of a loop).

    Examples:
        >>> import jax.numpy as jnp, jaxspline as js
        >>> t = jnp.linspace(0.0, 2.0, 21)
        >>> y = jnp.stack([t, t**2], axis=1)                      # samples of (t, t²)
        >>> s = js.fit(t, y, knot_spacing=0.5, k=2, smoothness=0.0)   # no energy term
        >>> bool(jnp.abs(s(t) - y).max() < 1e-9)   # a 2-frame spline holds t² exactly
        True
        >>> s = js.fit(t, y, knot_spacing=0.5, k=2)   # the default λ smooths a little
        >>> bool(jnp.abs(s(t) - y).max() < 1e-2)
        True
    """
    if robust not in ROBUST_LOSSES:
        raise ValueError(f"fit: `robust` must be one of {ROBUST_LOSSES}; got {robust!r}")
    t = np.asarray(times, np.float64).reshape(-1)
    if t.size < 2 or not np.all(np.diff(t) > 0):
        raise ValueError("fit: `times` must be strictly increasing, with at least 2 samples")
    if knot_times is None:
        if knot_spacing is None:
            raise ValueError("fit: give `knot_times` or `knot_spacing`")
        knots = knot_grid(t[0], t[-1], float(knot_spacing))
    else:
        knots = np.asarray(knot_times, np.float64).reshape(-1)
    if knots.size < 2 or not np.all(np.diff(knots) > 0):
        raise ValueError("fit: knot times must be strictly increasing, at least 2")
    dtype = jnp.result_type(float)
    ys = jax.tree.map(lambda a: jnp.asarray(a, dtype), as_arrays("samples", samples, manifold))
    if manifold is None:
        manifold = Euclidean(jax.tree.leaves(ys)[0].shape[-1])
    m = max(2, k) if m is None else m
    if k > manifold.max_order:
        raise ValueError(
            f"fit: {manifold} takes frames up to order {manifold.max_order}; got k={k}"
        )
    seg = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, knots.size - 2)
    tau = (t - knots[seg]) / (knots[seg + 1] - knots[seg])
    nearest = np.clip(np.searchsorted(t, knots), 0, t.size - 1)
    better = np.clip(nearest - 1, 0, t.size - 1)
    nearest = np.where(np.abs(t[better] - knots) < np.abs(t[nearest] - knots), better, nearest)
    points0 = jax.tree.map(lambda a: a[jnp.asarray(nearest)], ys)
    kj = jnp.asarray(knots, dtype)
    if periodic:
        if knots.size < 4:
            raise ValueError("fit: a closed spline needs at least 4 knots")
        points0 = jax.tree.map(lambda a: a.at[-1].set(a[0]), points0)
    derivs0 = (
        tuple(estimate_derivatives(kj, points0, manifold, order=k, periodic=periodic)) if k else ()
    )
    if periodic:  # the distinct knots only
        points0 = jax.tree.map(lambda a: a[:-1], points0)
        derivs0 = tuple(jax.tree.map(lambda a: a[:-1], d) for d in derivs0)
    w = jnp.ones(t.size, dtype) if weights is None else jnp.asarray(weights, dtype)
    lam = DEFAULT_SMOOTHNESS if smoothness is None else float(smoothness)
    delta = 1.0 if robust_scale is None else float(robust_scale)
    args = (
        points0,
        derivs0,
        kj,
        jnp.asarray(seg),
        jnp.asarray(tau, dtype),
        ys,
        w,
        jnp.asarray(lam, dtype),
    )
    s, loss, converged, k_steps, sq0, sq1 = _run(
        *args,
        jnp.asarray(delta, dtype),
        jnp.asarray(rtol, dtype),
        m=m,
        manifold=manifold,
        robust=robust,
        steps=int(steps),
        smooth=lam != 0,
        periodic=periodic,
        auto_delta=robust is not None and robust_scale is None,
    )
    if not info:
        return s
    rms = lambda sq: tuple(float(x) for x in np.sqrt(np.mean(np.asarray(sq), axis=0)))  # noqa: E731
    return s, FitInfo(
        rms_before=rms(sq0),
        rms_after=rms(sq1),
        loss=np.asarray(loss),
        converged=bool(converged),
        num_steps=int(k_steps),
        smoothness=lam,
    )
