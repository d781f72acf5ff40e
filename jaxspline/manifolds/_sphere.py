"""The unit sphere S^d ⊂ R^{d+1} with the round metric (Section 4.2 of the paper)."""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import jax
import jax.numpy as jnp

from .._numerics import (
    antipode_tol,
    chord_angle_sq,
    cos_sinc_sqrt,
    safe_norm,
    safe_normalize,
    sinc_sqrt,
    sincos,
)
from ._base import Manifold
from ._so3 import unstack

__all__ = ["Sphere"]

_CONVENTIONS = ("ambient", "covariant")


@dataclasses.dataclass(frozen=True)
class Sphere(Manifold):
    """The unit sphere S^d = {p ∈ R^{d+1} : ‖p‖ = 1}, d >= 1, with the induced metric.

    Points are arrays of shape ``(d + 1,)``. Tangent vectors at p are *ambient* vectors of
    shape ``(d + 1,)`` with ⟨p, v⟩ = 0 (so :meth:`to_ambient` is the identity). Geodesics are
    great circles: :meth:`exp` is eq. (29), :meth:`geodesic` is the slerp eq. (30), and the
    default :meth:`component` ``exp(p, dt v)`` is eq. (32), which makes the two-step segment
    eq. (33).

    Numerics (see ``_numerics.py``):

    * Angles come from Kahan's θ = 2·atan2(‖q − p‖, ‖q + p‖) (accurate at θ ≈ 0 *and* θ ≈ π;
      never arccos, so p·q = 1 + 1e-7 after rounding is harmless). Every even function of θ
      (cos θ, sin θ/θ, θ²) is evaluated as a function of θ² with double-``where`` Taylor
      branches, so values and derivatives of every order are exact at v = 0 and at p = q.
    * ``log`` and ``geodesic`` normalise their point arguments, and ``exp`` and ``geodesic``
      renormalise their outputs, so points that drifted off the sphere by rounding are pulled
      back and outputs satisfy ``point_error <= a few ulps``. The two-step blend
      (:meth:`blend`) takes the components, unit already, without normalising them again.

    Cut locus (antipodal points). When ``‖p̂ + q̂‖ < antipode_tol`` (1e-7 in float64, 1e-3 in
    float32), the minimising geodesic is not unique and its direction cannot be computed
    accurately from the data. The policy, deterministic and NaN-free (values and gradients):
    the direction is ``e(p)``, the unit vector along the coordinate axis ``e_k`` least aligned
    with p (k = argmin |p_k|, first index on ties), made orthogonal to p:
    ``e(p) = normalize(e_k − p_k p)``. Then

    * ``log(p, q) = θ e(p)`` with θ = 2·atan2(‖q − p‖, ‖q + p‖) ≈ π; so ``exp(p, log(p, q))``
      equals q only to within ~‖p + q‖ < antipode_tol;
    * ``geodesic(p, q, w) = normalize(cos(πw) p + sin(πw) e(p) + w (p + q))``: the half great
      circle from p through e(p) to −p, plus a linear correction of size < antipode_tol that
      makes the endpoints exact (w = 0 gives p, w = 1 gives q).

    The policy is discontinuous across ``‖p + q‖ = antipode_tol`` (as any choice must be: the
    cut locus is where the geodesic jumps). Just outside it the slerp weights are ~1/‖p + q‖,
    so interior points carry an error of ~eps/‖p + q‖ (≤ 2e-9 in float64, ≤ 1e-4 in float32).

    k-frames (issue 13). A frame at a knot is the point p, the velocity v and, for k >= 2,
    derivatives of orders 2..k in one of two conventions (``convention``):

    * ``"ambient"`` (default): x_n = d^n s/dt^n in R^{d+1}, as embedded users have them. Only
      their tangential parts are free: |s| = 1 fixes the normal parts,
      ``p·x_n = −½ Σ_{i=1}^{n−1} C(n, i) x_i·x_{n−i}`` (the n-th derivative of s·s = 1 at the
      knot). Tangential data are completed with these normal parts; data whose normal parts
      are neither zero nor these are rejected by :func:`~jaxspline.interpolate`.
    * ``"covariant"``: the covariant derivatives D ṡ/dt, D² ṡ/dt² (tangent vectors; k <= 3),
      what ``spline.covariant_acceleration`` and ``covariant_jerk`` report. (The orders
      k < n <= m that the engine adds are zeros: D²ṡ = 0 at n = 3, zero tangential ambient
      parts above.) They are the
      ambient data of tangential parts D ṡ and D²ṡ − |v|² v: for a tangent field W along s,
      dW/dt = DW − ⟨W, ṡ⟩ s (differentiate ⟨W, s⟩ = 0), so s̈ = D ṡ − |v|² s and
      s⃛ = D²ṡ − |v|² v − 3 (v·D ṡ) s (:meth:`ambient_jet`).

    The component through a k-frame (k >= 2) is the normalised Taylor polynomial
    ``P(dt)/|P(dt)|``, P(dt) = p + Σ_{n=1}^{m} x_n dt^n / n!, with the completed x_n of the data
    for n <= k and of zero tangential parts for k < n <= m (the engine passes the frame
    extended with zeros to order m, ``full_jet_component``). Since |P|² = 1 + O(dt^{m+1}),
    the component's derivatives at the knot are the x_n for n <= m: the data, and tangential
    parts 0 above k (the analogue of Theorem 3.1's vanishing derivatives). P stays away from
    0 on a segment unless the data turn it around within one segment length (|x_n| h^n/n! ~ 1
    against p); ``safe_normalize`` keeps values finite even there. A 1-frame keeps the
    geodesic ``exp(p, dt v)`` of eq. (32), whatever m.

    Example:
        >>> import jax.numpy as jnp
        >>> S2 = Sphere(2)
        >>> p, q = jnp.array([1.0, 0.0, 0.0]), jnp.array([0.0, 1.0, 0.0])
        >>> bool(jnp.allclose(S2.geodesic(p, q, 0.5), jnp.array([1.0, 1.0, 0.0]) / jnp.sqrt(2.0)))
        True
        >>> bool(jnp.allclose(S2.log(p, q), jnp.array([0.0, jnp.pi / 2, 0.0])))
        True
    """

    d: int
    convention: str = "ambient"

    #: k-frames (k >= 2) take their derivatives up to order m, zeros above k (class docstring).
    full_jet_component: ClassVar[bool] = True

    def __post_init__(self):
        if not isinstance(self.d, int) or isinstance(self.d, bool) or self.d < 1:
            raise ValueError(f"Sphere: `d` must be a positive integer; got {self.d!r}")
        if self.convention not in _CONVENTIONS:
            raise ValueError(
                f"Sphere: `convention` must be one of {_CONVENTIONS}; got {self.convention!r}"
            )

    def __repr__(self):
        extra = "" if self.convention == "ambient" else f", convention={self.convention!r}"
        return f"Sphere(d={self.d}{extra})"

    @property
    def max_order(self):  # type: ignore[override]
        """Any order in the ambient convention; 3 (v, D ṡ, D²ṡ) in the covariant one."""
        return 10**9 if self.convention == "ambient" else 3

    # --- shapes -------------------------------------------------------------------------
    @property
    def point_shape(self):
        return (self.d + 1,)

    @property
    def tangent_shape(self):
        return (self.d + 1,)

    @property
    def dim(self):
        return self.d

    # --- geometry: the formulas on columns (tuples of d + 1 arrays), and one-point wrappers --
    def exp_columns(self, p, v):
        """Eq. (29) at time 1 on columns: ``cos‖v‖ p + (sin‖v‖/‖v‖) v``, renormalised.

        p: unit vectors; v: tangents (⟨p, v⟩ = 0); each a tuple of d + 1 arrays. Exact (with
        the identity Jacobian in v) at v = 0."""
        cos, sinc = cos_sinc_sqrt(_dot(v, v))
        return _normalize(tuple(cos * a + sinc * b for a, b in zip(p, v, strict=True)))

    def _angle(self, p, q):
        """q − p, θ² and the cut-locus mask for two unit vectors (columns)."""
        diff = tuple(b - a for a, b in zip(p, q, strict=True))
        b2 = sum((a + b) ** 2 for a, b in zip(p, q, strict=True))
        theta2 = chord_angle_sq(_dot(diff, diff), b2)
        cut = b2 < antipode_tol(p[0]) ** 2
        return diff, theta2, cut

    def _cut_direction(self, p):
        """e(p): the unit vector orthogonal to p built from the axis e_k least aligned with p
        (k = argmin |p_k|, the first index on ties): normalize(e_k − p_k p)."""
        best, pk = jnp.abs(p[0]), p[0]
        k = jnp.zeros(jnp.shape(p[0]), jnp.int32)
        for i in range(1, len(p)):
            better = jnp.abs(p[i]) < best
            best = jnp.where(better, jnp.abs(p[i]), best)
            pk = jnp.where(better, p[i], pk)
            k = jnp.where(better, i, k)
        return _normalize(tuple(jnp.where(k == i, 1.0, 0.0) - pk * a for i, a in enumerate(p)))

    def log_columns(self, p, q):
        """Inverse of :meth:`exp_columns`: ``θ (q − (p·q) p) / sin θ`` (principal branch,
        ‖log‖ <= π). The ratio θ/sin θ is evaluated as 1/sinc(θ) from θ² (no division by a
        norm), and the tangent part is formed as ``(q − p) − ⟨p, q − p⟩ p`` to keep its
        relative accuracy when q ≈ p. Antipodal inputs follow the cut-locus policy of the
        class docstring."""
        p, q = _normalize(p), _normalize(q)
        diff, theta2, cut = self._angle(p, q)
        pd = _dot(p, diff)
        sinc = sinc_sqrt(jnp.where(cut, 0.0, theta2))
        theta = jnp.sqrt(jnp.where(cut, theta2, 1.0))
        e = self._cut_direction(p)
        out = tuple(
            jnp.where(cut, theta * ei, (di - pd * pi) / sinc)
            for pi, di, ei in zip(p, diff, e, strict=True)
        )
        # A second Gram-Schmidt pass: 1/sinc θ amplifies the rounding of u up to ~20x near π.
        po = _dot(p, out)
        return tuple(oi - po * pi for oi, pi in zip(out, p, strict=True))

    def geodesic_columns(self, p, q, w):
        """Slerp, eq. (30), on columns: ``sin((1−w)θ)/sin θ · p + sin(wθ)/sin θ · q``,
        renormalised (w = 0 gives p, w = 1 gives q exactly; other w extrapolate along the
        great circle). The weights are b = sin(wθ)/sin θ = ``w sinc(wθ)/sinc(θ)`` and, by
        sin((1−w)θ) = sin θ cos(wθ) − cos θ sin(wθ), a = ``cos(wθ) − cos(θ) b``: functions of
        θ² only, from two :func:`cos_sinc_sqrt` (no third sine), so p = q, points 1e-7 apart
        and float32 inputs give exact, finite values and gradients. Near θ = π, a and b grow
        like 1/sin θ and a's absolute error is ~eps/sin θ, the conditioning of the geodesic
        there. Antipodal inputs follow the cut-locus policy of the class docstring."""
        return self.blend_columns(_normalize(p), _normalize(q), w)

    def blend_columns(self, p, q, w):
        """:meth:`geodesic_columns` of unit p and q (the two-step blend's components,
        normalised by :meth:`exp_columns`), without normalising them again: 10% of the
        program of an S^2 energy gradient."""
        _, theta2, cut = self._angle(p, q)
        theta2_safe = jnp.where(cut, 0.0, theta2)
        cos_full, sinc_full = cos_sinc_sqrt(theta2_safe)
        cos_part, sinc_part = cos_sinc_sqrt(w * w * theta2_safe)
        b = w * sinc_part / sinc_full
        a = cos_part - cos_full * b
        sin_pw, cos_pw = sincos(math.pi * w)
        e = self._cut_direction(p)
        return _normalize(
            tuple(
                jnp.where(cut, cos_pw * pi + sin_pw * ei + w * (pi + qi), a * pi + b * qi)
                for pi, qi, ei in zip(p, q, e, strict=True)
            )
        )

    def ambient_jet_columns(self, p, derivatives):
        """The ambient derivatives (x_1, ..., x_K) at p of the curves on the sphere with the
        frame data ``derivatives`` (orders 1..K, in the sphere's ``convention``), on columns.

        The tangential parts are the data's (covariant: D ṡ and D²ṡ − |v|² v, class
        docstring); the normal parts follow from |s| = 1, order by order:
        ``p·x_n = −½ Σ_{i=1}^{n−1} C(n, i) x_i·x_{n−i}``. p: unit-vector columns."""
        tangential = [self._tangential(p, x) for x in derivatives]
        if self.convention == "covariant" and len(tangential) >= 3:
            v, speed2 = tangential[0], _dot(tangential[0], tangential[0])
            tangential[2] = tuple(a - speed2 * b for a, b in zip(tangential[2], v, strict=True))
        out = []
        for n, t in enumerate(tangential, start=1):
            normal = 0.0
            for i in range(1, n // 2 + 1):  # the sum is symmetric in i <-> n − i
                term = math.comb(n, i) * _dot(out[i - 1], out[n - i - 1])
                normal = normal + (term if 2 * i == n else 2.0 * term)
            out.append(tuple(a - 0.5 * normal * b for a, b in zip(t, p, strict=True)))
        return tuple(out)

    def _tangential(self, p, x):
        """x − (p·x) p on columns."""
        px = _dot(p, x)
        return tuple(a - px * b for a, b in zip(x, p, strict=True))

    def component_columns(self, p, derivatives, dt):
        """The component on columns: eq. (32), ``exp(p, dt v)``, for a 1-frame; the normalised
        Taylor polynomial ``P(dt)/|P(dt)|`` of :meth:`ambient_jet_columns` for k >= 2 (class
        docstring)."""
        if len(derivatives) == 1:
            return self.exp_columns(p, tuple(dt * v for v in derivatives[0]))
        x = self.ambient_jet_columns(p, derivatives)
        # Σ_{n=1}^{K} x_n dt^n / n! = dt (x_1 + dt/2 (x_2 + dt/3 (x_3 + ...)))
        acc = x[-1]
        for n in range(len(x) - 1, 0, -1):
            acc = tuple(a + (dt / (n + 1)) * b for a, b in zip(x[n - 1], acc, strict=True))
        return _normalize(tuple(a + dt * b for a, b in zip(p, acc, strict=True)))

    def component(self, p, derivatives, dt):
        """:meth:`component_columns` for one point: p (d+1,), derivatives a tuple of (d+1,)
        arrays, dt a scalar; returns (d+1,)."""
        if len(derivatives) == 1:
            return self.exp(p, dt * derivatives[0])
        cols = self.component_columns(unstack(p), tuple(unstack(x) for x in derivatives), dt)
        return jnp.stack(cols, axis=-1)

    def component_jet(self, p, derivatives, dt, order):
        """For a 1-frame, the great circle l(dt) = cos(θ) p + (sin θ/|v|) v, θ = dt |v|
        (eq. 32), and its derivatives: l' = cos(θ) v − |v|² (sin θ/|v|) p, then
        l^(n+2) = −|v|² l^(n) (a great circle at speed |v|). ``None`` for k >= 2."""
        if len(derivatives) != 1:
            return None
        v = derivatives[0]
        speed2 = jnp.dot(v, v)
        cos, sinc = cos_sinc_sqrt(dt * dt * speed2)
        out = [self.component(p, derivatives, dt), cos * v - (speed2 * dt * sinc) * p]
        for n in range(2, order + 1):
            out.append(-speed2 * out[n - 2])
        return out[: order + 1]

    def ambient_jet(self, p, derivatives):
        """:meth:`ambient_jet_columns` for one point: (x_1, ..., x_K), each (d+1,) — what
        ``spline.derivative(t_i, n)`` reports at a knot with these data (n <= K)."""
        cols = self.ambient_jet_columns(unstack(p), tuple(unstack(x) for x in derivatives))
        return tuple(jnp.stack(c, axis=-1) for c in cols)

    def derivatives_error(self, p, derivatives):
        """A scalar measuring how far the frame data of orders 2..K at p are from what
        :func:`~jaxspline.interpolate` accepts (0 where accepted exactly): in the ambient
        convention, for each order the smaller of |p·x_n| (tangential data) and
        |p·x_n − p·x̂_n| (x̂_n completed, :meth:`ambient_jet`), relative to 1 + |x_n| +
        |p·x̂_n|; in the covariant convention the tangent errors |p·x_n| / (1 + |x_n|)."""
        err = jnp.zeros((), jnp.result_type(p))
        if self.convention == "covariant":
            for x in derivatives[1:]:
                err = jnp.maximum(err, jnp.abs(jnp.dot(p, x)) / (1.0 + safe_norm(x)))
            return err
        full = self.ambient_jet(p, derivatives)
        for x, y in zip(derivatives[1:], full[1:], strict=True):
            given, implied = jnp.dot(p, x), jnp.dot(p, y)
            bad = jnp.minimum(jnp.abs(given), jnp.abs(given - implied))
            err = jnp.maximum(err, bad / (1.0 + safe_norm(x) + jnp.abs(implied)))
        return err

    def from_normal_coordinates(self, a):
        """Frame data (orders 1..K, K <= 3, this sphere's convention) of the curve
        exp_p(c(t)) whose normal coordinates c (tangent at p) have the derivatives
        ``a`` = (ċ, c̈, c⃛) at the knot. In normal coordinates the Christoffel symbols
        vanish at p and their first derivatives contract to zero against ċ⊗ċ⊗ċ (their
        symmetrised part is a curvature term, antisymmetric in two slots), so D ṡ = c̈ and
        D²ṡ = c⃛ at the knot: the covariant data are ``a``, and the ambient ones
        (ċ, c̈, c⃛ − |ċ|² ċ) in tangential parts."""
        if len(a) > 3:
            raise ValueError("Sphere.from_normal_coordinates: orders up to 3")
        if self.convention == "covariant" or len(a) < 3:
            return tuple(a)
        return (a[0], a[1], a[2] - jnp.sum(a[0] * a[0], axis=-1, keepdims=True) * a[0])

    def exp(self, p, v):
        """Eq. (29) at time 1 (:meth:`exp_columns`): p, v of shape (d+1,); returns (d+1,)."""
        return jnp.stack(self.exp_columns(unstack(p), unstack(v)), axis=-1)

    def log(self, p, q):
        """Inverse of :meth:`exp` (:meth:`log_columns`); p, q: (d+1,) unit vectors."""
        return jnp.stack(self.log_columns(unstack(p), unstack(q)), axis=-1)

    def geodesic(self, p, q, w):
        """Slerp, eq. (30) (:meth:`geodesic_columns`); p, q: (d+1,); w: scalar."""
        return _one_point(self.geodesic_columns, p, q, w)

    def blend(self, p, q, w):
        """:meth:`blend_columns` for one point."""
        return _one_point(self.blend_columns, p, q, w)

    def to_ambient(self, p, v):
        """Tangents are already ambient vectors: returns v."""
        del p
        return v

    def project(self, p, a):
        """Orthogonal projection ``a − ⟨a, p⟩ p`` onto T_p S^d (p a unit vector)."""
        return a - jnp.dot(a, p) * p

    # --- sampling and checks ----------------------------------------------------------------
    def random_point(self, key, shape=(), dtype=None):
        """Uniform points on S^d: normalised standard normals, shape ``(*shape, d+1)``."""
        x = jax.random.normal(key, (*shape, self.d + 1), dtype=dtype or jnp.result_type(float))
        return safe_normalize(x)

    def random_tangent(self, key, p, scale=1.0):
        """A standard normal ambient vector times ``scale``, projected onto T_p S^d."""
        v = scale * jax.random.normal(key, self.tangent_shape, dtype=jnp.result_type(p))
        return self.project(p, v)

    def project_point(self, p):
        """p / ‖p‖."""
        return p / jnp.sqrt(jnp.sum(p * p))

    def point_error(self, p):
        """|‖p‖ − 1|."""
        return jnp.abs(jnp.sqrt(jnp.sum(p * p)) - 1.0)

    def tangent_error(self, p, v):
        """|⟨p, v⟩|."""
        return jnp.abs(jnp.dot(p, v))

    def project_tangent(self, p, v):
        """``v − ⟨v, p⟩ p`` (tangent coordinates are ambient: :meth:`project`)."""
        return self.project(p, v)


def _one_point(columns, p, q, w):
    """A two-point formula on columns (``geodesic_columns``, ``blend_columns``) for one pair
    p, q (d+1,) and a scalar w."""
    w = jnp.asarray(w, dtype=jnp.result_type(p, w))
    return jnp.stack(columns(unstack(p), unstack(q), w), axis=-1)


def _dot(a: tuple, b: tuple):
    """⟨a, b⟩ of vectors given as columns."""
    return sum(x * y for x, y in zip(a, b, strict=True))


def _normalize(x: tuple) -> tuple:
    """x / ‖x‖ on columns; 0 (with finite derivatives) where x = 0 (as ``safe_normalize``)."""
    sq = _dot(x, x)
    root = jnp.sqrt(jnp.where(sq > 0, sq, 1.0))
    return tuple(c / root for c in x)
