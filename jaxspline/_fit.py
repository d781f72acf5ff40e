"""Fitting a spline to dense, noisy samples (issue 16, item 1).

Given samples (t_j, y_j), j = 1..N, on a manifold and knot times T_0 < ... < T_{n−1} (given, or
about every ``knot_spacing``: :func:`knot_grid`), find the frames (points p_i and derivatives
of orders 1..k) of the C^m two-step spline s minimising

    F = Σ_j w_j ρ(‖log(s(t_j), y_j)‖²) / Σ_j w_j  +  Σ_c λ_c E_j(s_c) / (T_{n−1} − T_0)

with ``log`` the manifold's (tangent coordinates at s(t_j); on SO3 the rotation vector of
s(t_j)⁻¹ y_j, spatial or body; on spheres the geodesic), ‖·‖ its ``inner``, E_j the energy of
the covariant derivative of order j (``js.energy(s, j)``; ``penalty``: j = 2, the covariant
acceleration, by default; 3, the jerk, suits smooth motions better) of the spline s_c of each
channel c (the factors of a product, each with its own λ_c; else one) and ρ the identity, Huber
(ρ(r²) = r² for r <= δ, 2δr − δ² beyond) or Cauchy (δ² log(1 + r²/δ²)). Both terms are means
(per sample, per unit time), so λ does not depend on the number of samples or the duration,
nor on the spatial units (both terms scale with their square); its unit is time^(2j−2).

Parameters: the knot points move along the manifold (p_i = exp(p_i⁰, δ_i), δ_i in tangent
coordinates, projected onto the tangent space on spheres) and the derivatives are free
(on spheres projected onto T_{p_i}). The start is the interpolation of the samples nearest the
knots, with derivatives by :func:`~jaxspline.estimate_derivatives` (``"central"``). The sample
times fall in fixed segments, so the residuals evaluate each segment formula at its fixed τ
(no knot search inside the loss). The optimiser is the L-BFGS loop of :func:`~jaxspline.tune`
(one ``value_and_grad`` compiled once).

Default λ (``smoothness=None``): generalised cross-validation (GCV, jaxspline/_gcv.py), channel
by channel. GCV(λ) = RSS(λ)/(1 − dof(λ)/N)² is evaluated on the quadratic model of F around
a fit (Gauss–Newton for the data term, the penalty's Hessian without its curvature terms, both
block tridiagonal, O(n) per λ) for a grid of λ; the minimiser is refitted, and the model is
re-expanded at the new fit until λ moves by less than :data:`GCV_RTOL` decades (at most
:data:`GCV_ROUNDS` rounds; the first fit uses λ = tr A / tr B, where the curvatures of the two
terms balance). In R^d the model is exact, so this is the GCV choice of the linear smoother;
on a manifold it is the GCV of the fit's linearisation. With a robust loss the data term is
weighted as in iteratively reweighted least squares (ω_j ∝ w_j ρ'(‖r_j‖²)). For a closed fit
the model is the open one on the same knots (the tie of the last knot to the first is
neglected). Measured on motion-capture-like data (benchmarks/fit.py: 200 Hz for 20 s, noise
5 mm and 0.5°, knots every 0.2 s, k = 2), the GCV λ came within 1% of the best λ of a grid in
error against the clean motion, on positions and rotations.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._compile import LOOP_COMPILER_OPTIONS, jit
from ._estimate import estimate_derivatives
from ._gcv import gcv_weight
from ._minimize import LBFGS, minimize
from ._objectives import energy
from ._spline import Spline, as_arrays, check_times_resolved, interpolate
from ._two_step import segment_point
from ._typing import Data, Tree
from .manifolds import Euclidean, Product, Sphere
from .manifolds._base import Manifold

__all__ = ["fit", "FitInfo", "ROBUST_LOSSES", "knot_grid"]

#: With ``smoothness=None``: after the fit with λ chosen at the start, at most this many rounds
#: of GCV at the fit and a refit, until λ moves by less than GCV_RTOL decades.
GCV_ROUNDS = 3
GCV_RTOL = 0.05
#: The penalties of :func:`fit`: the energy E_j of the covariant derivative of order j.
PENALTIES = {"velocity": 1, "acceleration": 2, "jerk": 3, "snap": 4}
#: The robust losses ρ of :func:`fit`.
ROBUST_LOSSES = (None, "huber", "cauchy")


class FitInfo(NamedTuple):
    """What :func:`fit` did.

    Attributes:
      rms_before, rms_after: per channel (the factors of a product, else one), the RMS of the
        residual norms ‖log(s(t_j), y_j)‖ of the starting and of the fitted spline.
      loss: the objective at every L-BFGS step, (steps + 1,).
      converged: the gradient criterion held (or no further decrease was possible).
      num_steps: accepted L-BFGS steps (of all the fits, with ``smoothness=None``).
      smoothness: the λ of each channel, chosen by GCV or given.
      penalty: the name of the energy E_j weighted by λ (``"acceleration"``, ``"jerk"``, ...).
    """

    rms_before: tuple
    rms_after: tuple
    loss: np.ndarray
    converged: bool
    num_steps: int
    smoothness: tuple
    penalty: str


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


def _factor_splines(s: Spline) -> tuple:
    """The splines of the factors of a spline on a product (one per channel), else ``(s,)``."""
    man = s.manifold
    if not isinstance(man, Product):
        return (s,)
    return tuple(
        Spline(
            s.times,
            s.points[c],
            tuple(d[c] for d in s.derivatives),
            s.smoothing,
            s.m,
            f,
            s.extrapolate,
        )
        for c, f in enumerate(man.factors)
    )


def _problem(points0, derivs0, knots, seg, tau, ys, *, m, manifold, periodic, order):
    """The fit of the module docstring as functions of its parameters.

    Returns (params0, build, residuals, residual_sq, penalty): ``build(params)`` the spline,
    ``residuals(spline)`` the values s(t_j) and residuals log(s(t_j), y_j), ``residual_sq``
    (N, C) the squared residual norms per channel and ``penalty(spline)`` (C,) the energies
    E_order of the channels per unit time."""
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

    def residuals(s):
        """(s(t_j), log(s(t_j), y_j)): each sample's segment formula at its fixed τ."""
        p0, d0, p1, d1 = s._frames(seg)
        vals = jax.vmap(
            lambda a, b, c, d, hh, x: segment_point(man, s.smoothing, a, b, c, d, hh, x)
        )(p0, d0, p1, d1, h[seg], tau)
        return vals, jax.vmap(man.log)(vals, ys)

    def residual_sq(s):
        vals, res = residuals(s)
        return jax.vmap(lambda p, r: _channels(man, p, r))(vals, res)  # (N, C)

    def penalty(s):
        duration = knots[-1] - knots[0]
        return jnp.stack([energy(f, order) for f in _factor_splines(s)]) / duration

    p0_tangent = jax.vmap(lambda p: jax.tree.map(jnp.zeros_like, man.log(p, p)))(points0)
    params0 = (
        p0_tangent,
        tuple(
            jax.tree.map(lambda x, q=q: x * spacing**q, d) for q, d in enumerate(derivs0, start=1)
        ),
    )
    return params0, build, residuals, residual_sq, penalty


@functools.partial(
    jit,
    compiler_options=LOOP_COMPILER_OPTIONS,
    static_argnames=(
        "m",
        "manifold",
        "robust",
        "steps",
        "smooth",
        "periodic",
        "order",
    ),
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
    order=2,
):
    params0, build, _, residual_sq, penalty = _problem(
        points0,
        derivs0,
        knots,
        seg,
        tau,
        ys,
        m=m,
        manifold=manifold,
        periodic=periodic,
        order=order,
    )

    def loss(params):
        s = build(params)
        sq = jnp.sum(residual_sq(s), axis=1)
        data = jnp.sum(w * _rho(robust, sq, delta)) / jnp.sum(w)
        if not smooth:  # λ = 0: no energy term (and none compiled)
            return data
        return data + jnp.sum(lam * penalty(s))

    if robust is not None:  # δ <= 0: from the starting residuals, 1.345 × the MAD scale
        start = jnp.sqrt(jnp.sum(residual_sq(build(params0)), axis=1))
        auto = jnp.maximum(1.345 * 1.4826 * jnp.median(start), jnp.finfo(start.dtype).tiny)
        delta = jnp.where(delta > 0, delta, auto)
    x, history, grad = minimize(
        loss,
        params0,
        LBFGS(),
        steps,
        rtol,
        jnp.zeros((), knots.dtype),
        jnp.asarray(np.sqrt(np.finfo(np.float64).eps), knots.dtype),
    )
    s0, s1 = build(params0), build(x)
    return (
        s1,
        history.loss,
        history.converged,
        history.num_steps,
        residual_sq(s0),
        residual_sq(s1),
        delta,
        grad,
    )


def _leaf_channels(man, tangent):
    """The channel of each leaf of a tangent tree (the factor on products, else 0)."""
    if isinstance(man, Product):
        return [c for c, x in enumerate(tangent) for _ in jax.tree.leaves(x)]
    return [0] * len(jax.tree.leaves(tangent))


def _rho_slope(kind, sq, delta):
    """dρ/d(r²): the weight of each residual in the robust loss's gradient (1 for squares)."""
    if kind is None:
        return jnp.ones_like(sq)
    if kind == "huber":
        r = jnp.sqrt(jnp.maximum(sq, 0.0))
        return jnp.where(r <= delta, 1.0, delta / jnp.where(r <= delta, 1.0, r))
    return 1.0 / (1.0 + sq / delta**2)


def _rows(tree, n):
    """A tree of (n, ...) leaves as one (n, b) array (leaves flattened, concatenated)."""
    return jnp.concatenate([x.reshape(n, -1) for x in jax.tree.leaves(tree)], axis=1)


@functools.partial(
    jit,
    compiler_options=LOOP_COMPILER_OPTIONS,
    static_argnames=("m", "manifold", "order", "robust"),
)
def _gcv_model(points0, derivs0, knots, seg, tau, ys, w, delta, *, m, manifold, order, robust):
    """The quadratic model of jaxspline/_gcv.py for the fit at the frames (points0, derivs0),
    the parameters of a knot flattened to one row of b.

    The data term is Gauss–Newton: with r_j the residual's tangent coordinates and J_j their
    Jacobian, A = 2 Σ_j ω_j J_jᵀ J_j and g_D = 2 Σ_j ω_j J_jᵀ r_j, ω_j = w_j ρ'(‖r_j‖²)/Σw (the
    weights of iteratively reweighted least squares; 1/Σw without a robust loss, or while δ <= 0
    is not known yet). Sample j in
    segment i depends on the frames of knots i and i + 1 only, so J_j comes from 2b JVPs, one
    per parameter a and knot parity. B is the Hessian of the penalty with the curvature terms
    dropped (``flat_penalty``), from 3b Hessian-vector products with probes e_a at the knots
    i ≡ c (mod 3) (B is block tridiagonal: row i of the product holds column a of its block
    (i, j) for the one neighbour j ≡ c).

    Returns (D₀ (C,) per channel, g_D (n, b), A and B as (diag (n, b, b), lower (n − 1, b, b)),
    the channel of each column (b,))."""
    man = manifold
    params0, build, residuals_of, _, _ = _problem(
        points0, derivs0, knots, seg, tau, ys, m=m, manifold=man, periodic=False, order=order
    )
    n = knots.shape[0]
    leaves, treedef = jax.tree.flatten(params0)
    sizes = [int(np.prod(x.shape[1:])) for x in leaves]
    leaf_channel = _leaf_channels(man, params0[0]) * (1 + len(derivs0))
    columns = np.repeat(np.asarray(leaf_channel), sizes)
    flat0 = _rows(params0, n)
    b = flat0.shape[1]

    def unravel(flat):
        parts = jnp.split(flat, np.cumsum(sizes)[:-1], axis=1)
        return treedef.unflatten([p.reshape(x.shape) for p, x in zip(parts, leaves, strict=True)])

    def residuals(flat):  # (N, r): the tangent coordinates of log(s(t_j), y_j)
        return _rows(residuals_of(build(unravel(flat)))[1], seg.shape[0])

    eye = jnp.eye(b, dtype=flat0.dtype)
    parity = (jnp.arange(n) % 2)[None, None, :, None] == jnp.arange(2)[:, None, None, None]
    probes2 = (parity * eye[None, :, None, :]).reshape(2 * b, n, b).astype(flat0.dtype)
    r0, jv = jax.vmap(lambda v: jax.jvp(residuals, (flat0,), (v,)))(probes2)
    r0 = r0[0]  # (N, r)
    jv = jv.reshape(2, b, *r0.shape)  # [parity, a, j, :] = ∂r_j/∂x_{knot of that parity, a}
    samples = jnp.arange(seg.shape[0])
    left = jnp.swapaxes(jv[seg % 2, :, samples, :], 1, 2)  # (N, r, b): ∂r_j/∂x_{seg_j}
    right = jnp.swapaxes(jv[(seg + 1) % 2, :, samples, :], 1, 2)  # ∂r_j/∂x_{seg_j + 1}
    # The channel of each residual coordinate (a residual is a tangent, like a knot's δ).
    tangent_leaves = jax.tree.leaves(params0[0])
    res_channel = np.repeat(
        np.asarray(_leaf_channels(man, params0[0])),
        [int(np.prod(x.shape[1:])) for x in tangent_leaves],
    )
    num_channels = int(columns.max()) + 1
    sq = jnp.stack([jnp.sum(r0[:, res_channel == c] ** 2, axis=1) for c in range(num_channels)], 1)
    # δ <= 0 (not known yet, before the first fit): the weights of the squared loss.
    slope = jnp.where(delta > 0, _rho_slope(robust, jnp.sum(sq, axis=1), delta), 1.0)
    omega = w * slope / jnp.sum(w)
    d0 = jnp.sum(omega[:, None] * sq, axis=0)
    seg_sum = lambda x, ids: jax.ops.segment_sum(x, ids, num_segments=n)  # noqa: E731
    ll = jnp.einsum("j,jra,jrc->jac", 2 * omega, left, left)
    rr = jnp.einsum("j,jra,jrc->jac", 2 * omega, right, right)
    a_diag = seg_sum(ll, seg) + seg_sum(rr, seg + 1)
    a_lower = seg_sum(jnp.einsum("j,jra,jrc->jac", 2 * omega, right, left), seg)[: n - 1]
    g_d = seg_sum(jnp.einsum("j,jra,jr->ja", 2 * omega, left, r0), seg) + seg_sum(
        jnp.einsum("j,jra,jr->ja", 2 * omega, right, r0), seg + 1
    )

    def flat_penalty(flat):
        """Σ_c E_c per unit time of Euclidean splines of the tangent coordinates, channel by
        channel: manifold.inner is the sum of products of tangent coordinates on every
        manifold, so this is P with the curvature terms dropped, a positive semi-definite
        quadratic (P itself in R^d)."""
        params = unravel(flat)
        duration = knots[-1] - knots[0]
        spacing = duration / (n - 1)
        total = 0.0
        for c in range(num_channels):
            rows = [
                jnp.concatenate(
                    [
                        x.reshape(n, -1)
                        for x, xc in zip(
                            jax.tree.leaves(part), _leaf_channels(man, part), strict=True
                        )
                        if xc == c
                    ],
                    axis=1,
                )
                for part in (params[0], *params[1])
            ]
            derivs = [d / spacing**q for q, d in enumerate(rows[1:], start=1)]
            total = total + energy(interpolate(knots, rows[0], *derivs, m=m), order) / duration
        return total

    colour = (jnp.arange(n) % 3)[None, None, :, None] == jnp.arange(3)[:, None, None, None]
    probes3 = (colour * eye[None, :, None, :]).reshape(3 * b, n, b).astype(flat0.dtype)
    hp = jax.vmap(lambda v: jax.jvp(jax.grad(flat_penalty), (flat0,), (v,))[1])(probes3)
    hp = hp.reshape(3, b, n, b)  # [c, a, i, :] = column a of block (i, j ≡ c)
    i = jnp.arange(n)
    b_diag = jnp.swapaxes(hp[i % 3, :, i, :], 1, 2)
    b_lower = jnp.swapaxes(hp[i[:-1] % 3, :, i[:-1] + 1, :], 1, 2)  # blocks (i + 1, i)
    return d0, g_d, (a_diag, a_lower), (b_diag, b_lower), jnp.asarray(columns)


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
    smoothness: float | tuple | None = None,
    penalty: str = "acceleration",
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
      smoothness: λ, one for every channel or a tuple with one per factor of a product
        (default None: GCV, the module docstring).
      penalty: the energy weighted by λ, the covariant ``"velocity"``, ``"acceleration"``
        (E_2, the default), ``"jerk"`` or ``"snap"``.
      robust: None, ``"huber"`` or ``"cauchy"``.
      robust_scale: δ of the robust loss (default 1.345 × 1.4826 × the median residual norm of
        the starting spline).
      steps: L-BFGS steps (the loop stops earlier when converged).
      rtol: gradient tolerance relative to the initial gradient.
      periodic: a closed spline (``interpolate(..., periodic=True)``): the last knot's frame is
        the first's, so the fit is C^m across the wrap (for samples of a loop).

    Examples:
        >>> import jax, jax.numpy as jnp, jaxspline as js
        >>> t = jnp.linspace(0.0, 2.0, 21)
        >>> y = jnp.stack([t, t**2], axis=1)                      # samples of (t, t²)
        >>> s = js.fit(t, y, knot_spacing=0.5, k=2, smoothness=0.0)   # no energy term
        >>> bool(jnp.abs(s(t) - y).max() < 1e-9)   # a 2-frame spline holds t² exactly
        True
        >>> t = jnp.linspace(0.0, 2.0, 201)
        >>> y = jnp.stack([t, t**2], axis=1)
        >>> noisy = y + 0.01 * jax.random.normal(jax.random.key(0), y.shape)   # σ = 0.01
        >>> s, info = js.fit(t, noisy, knot_spacing=0.5, k=2, info=True)   # λ by GCV
        >>> rms = jnp.sqrt(jnp.mean((s(t) - y) ** 2))   # against the clean curve
        >>> info.smoothness[0] > 0, bool(rms < 0.01 / 3)
        (True, True)
    """
    if penalty not in PENALTIES:
        raise ValueError(f"fit: `penalty` must be one of {tuple(PENALTIES)}; got {penalty!r}")
    order = PENALTIES[penalty]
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
    check_times_resolved(
        "fit: the knot times" + (" (from `knot_spacing`)" if knot_times is None else ""),
        knots,
        dtype,
    )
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
    num_channels = len(manifold.factors) if isinstance(manifold, Product) else 1
    automatic = smoothness is None
    if automatic:
        lam = None
    else:
        lam = np.broadcast_to(np.asarray(smoothness, np.float64), (num_channels,))
        if not np.all(lam >= 0):
            raise ValueError(f"fit: `smoothness` must be >= 0; got {smoothness!r}")
        lam = tuple(float(x) for x in lam)
    data = (kj, jnp.asarray(seg), jnp.asarray(tau, dtype), ys, w)
    statics = dict(m=m, manifold=manifold, order=order)
    # δ <= 0: _run takes 1.345 × 1.4826 × the median starting residual norm.
    delta = jnp.asarray(0.0 if robust_scale is None else float(robust_scale), dtype)

    def unrolled(points, derivs):  # a closed fit's distinct frames, the first one again
        again = lambda tree: jax.tree.map(lambda a: jnp.concatenate([a, a[:1]]), tree)  # noqa: E731
        return (again(points), tuple(again(d) for d in derivs)) if periodic else (points, derivs)

    def run(points, derivs, lam):
        return _run(
            points,
            derivs,
            *data,
            jnp.asarray(lam, dtype),
            delta,
            jnp.asarray(rtol, dtype),
            robust=robust,
            steps=int(steps),
            smooth=automatic or any(x != 0 for x in lam),
            periodic=periodic,
            **statics,
        )

    def model(points, derivs):
        d0, g_d, a, b, cols = _gcv_model(
            *unrolled(points, derivs), *data, delta, robust=robust, **statics
        )
        return (
            np.asarray(d0),
            np.asarray(g_d),
            [np.asarray(x) for x in a],
            [np.asarray(x) for x in b],
            np.asarray(cols),
        )

    total_steps = 0
    if automatic:  # GCV (module docstring): fits until λ settles
        start_model = model(points0, derivs0)
        lam = _balance(start_model)
        s, loss, converged, num, sq0, sq1, delta, grad = run(points0, derivs0, lam)
        total_steps = int(num)
        for _ in range(GCV_ROUNDS):
            frames = _distinct_frames(s, periodic)
            new = _gcv_choice(model(*frames), _knot_rows(grad, periodic), lam, t.size, manifold)
            if np.allclose(
                np.log10(np.maximum(new, 1e-300)),
                np.log10(np.maximum(lam, 1e-300)),
                rtol=0,
                atol=GCV_RTOL,
            ):
                break
            lam = new
            s, loss, converged, num, _, sq1, _, grad = run(*frames, lam)
            total_steps += int(num)
    else:
        s, loss, converged, num, sq0, sq1, _, _ = run(points0, derivs0, lam)
        total_steps = int(num)
    if not info:
        return s
    rms = lambda sq: tuple(float(x) for x in np.sqrt(np.mean(np.asarray(sq), axis=0)))  # noqa: E731
    return s, FitInfo(
        rms_before=rms(sq0),
        rms_after=rms(sq1),
        loss=np.asarray(loss),
        converged=bool(converged),
        num_steps=total_steps,
        smoothness=lam,
        penalty=penalty,
    )


def _distinct_frames(s: Spline, periodic: bool) -> tuple:
    """The knot frames of a fitted spline as a start for :func:`_run` (a closed spline's
    distinct ones)."""
    cut = (lambda tree: jax.tree.map(lambda a: a[:-1], tree)) if periodic else (lambda x: x)
    return cut(s.points), tuple(cut(d) for d in s.derivatives)


def _knot_rows(grad, periodic: bool) -> np.ndarray:
    """The gradient of :func:`_run`'s loss as (n, b) rows like :func:`_gcv_model`'s parameters.
    A closed fit ties the last knot to the first: its row 0 is split evenly between the two
    (an approximation; GCV of a closed fit treats it as the open one on the same knots)."""
    rows = np.asarray(_rows(grad, jax.tree.leaves(grad)[0].shape[0]))
    if periodic:
        rows = (
            np.concatenate([rows, rows[:1]]) * np.r_[0.5, np.ones(rows.shape[0] - 1), 0.5][:, None]
        )
    return rows


def _balance(model) -> tuple:
    """tr A / tr B per channel: the λ at which the two curvatures balance (the first fit's)."""
    _, _, (a_diag, _), (b_diag, _), cols = model
    out = []
    for c in range(int(cols.max()) + 1):
        j = np.flatnonzero(cols == c)
        tr = lambda d, j=j: float(np.einsum("nii->", d[:, j][:, :, j]))  # noqa: E731
        out.append(tr(a_diag) / tr(b_diag) if tr(b_diag) > 0 else 0.0)
    return tuple(out)


def _gcv_choice(model, grad, lam, num_samples, manifold) -> tuple:
    """λ per channel by GCV (jaxspline/_gcv.py) of the model from :func:`_gcv_model` at a fit
    with weights ``lam``. The penalty's gradient there is (∇F − g_D)/λ_c on channel c, with ∇F
    ``grad`` (n, b), the fit's final gradient (≈ 0 when converged; taken in the fit's chart,
    which differs from the model's by the fit's small steps from its start)."""
    d0, g_d, (a_diag, a_lower), (b_diag, b_lower), cols = model
    factors = manifold.factors if isinstance(manifold, Product) else (manifold,)
    out = []
    for c, (factor, lam_c) in enumerate(zip(factors, lam, strict=True)):
        j = np.flatnonzero(cols == c)
        sub = lambda x, j=j: x[:, j][:, :, j]  # noqa: E731
        out.append(
            gcv_weight(
                float(d0[c]),
                g_d[:, j],
                sub(a_diag),
                sub(a_lower),
                (grad[:, j] - g_d[:, j]) / lam_c if lam_c > 0 else np.zeros_like(g_d[:, j]),
                sub(b_diag),
                sub(b_lower),
                num_samples * factor.dim,
            )
        )
    return tuple(out)
