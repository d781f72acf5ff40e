"""The unit sphere S^d ⊂ R^{d+1} with the round metric (Section 4.2 of the paper)."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp

from .._numerics import (
    antipode_tol,
    chord_angle_sq,
    cos_sqrt,
    safe_normalize,
    sinc_sqrt,
)
from ._base import Manifold

__all__ = ["Sphere"]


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
      back and outputs satisfy ``point_error <= a few ulps``.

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

    def __post_init__(self):
        if not isinstance(self.d, int) or isinstance(self.d, bool) or self.d < 1:
            raise ValueError(f"Sphere: `d` must be a positive integer; got {self.d!r}")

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

    # --- geometry -------------------------------------------------------------------------
    def exp(self, p, v):
        """Eq. (29) at time 1: ``cos‖v‖ p + (sin‖v‖/‖v‖) v``, renormalised.

        p: (d+1,) unit vector; v: (d+1,) with ⟨p, v⟩ = 0. Returns (d+1,). Exact (with the
        identity Jacobian in v) at v = 0.
        """
        theta2 = jnp.sum(v * v)
        return safe_normalize(cos_sqrt(theta2) * p + sinc_sqrt(theta2) * v)

    def _angle(self, p, q):
        """Unit p̂, q̂, θ² and the cut-locus mask for two points."""
        p, q = safe_normalize(p), safe_normalize(q)
        diff = q - p
        a2 = jnp.sum(diff * diff)
        b2 = jnp.sum((q + p) ** 2)
        theta2 = chord_angle_sq(a2, b2)
        cut = b2 < antipode_tol(p) ** 2
        return p, q, diff, theta2, cut

    def _cut_direction(self, p):
        """e(p): the unit vector orthogonal to p built from the axis least aligned with p."""
        k = jnp.argmin(jnp.abs(p))
        axis = jax.nn.one_hot(k, p.shape[-1], dtype=p.dtype)
        return safe_normalize(axis - p[k] * p)

    def log(self, p, q):
        """Inverse of :meth:`exp`: ``θ (q − (p·q) p) / sin θ`` (principal branch, ‖log‖ <= π).

        p, q: (d+1,) unit vectors. Returns the tangent (d+1,) at p. The ratio θ/sin θ is
        evaluated as 1/sinc(θ) from θ² (no division by a norm), and the tangent part is formed
        as ``(q − p) − ⟨p, q − p⟩ p`` to keep its relative accuracy when q ≈ p. Antipodal
        inputs follow the cut-locus policy of the class docstring.
        """
        p, q, diff, theta2, cut = self._angle(p, q)
        u = diff - jnp.dot(p, diff) * p
        regular = u / sinc_sqrt(jnp.where(cut, 0.0, theta2))
        theta = jnp.sqrt(jnp.where(cut, theta2, 1.0))
        out = jnp.where(cut, theta * self._cut_direction(p), regular)
        # A second Gram-Schmidt pass: 1/sinc θ amplifies the rounding of u up to ~20x near π.
        return out - jnp.dot(p, out) * p

    def geodesic(self, p, q, w):
        """Slerp, eq. (30): ``sin((1−w)θ)/sin θ · p + sin(wθ)/sin θ · q``, renormalised.

        p, q: (d+1,) unit vectors; w: scalar (w = 0 gives p, w = 1 gives q exactly; other w
        extrapolate along the great circle). The weights are written as
        ``(1−w) sinc((1−w)θ)/sinc(θ)`` and ``w sinc(wθ)/sinc(θ)``, functions of θ² only, so
        p = q, points 1e-7 apart and float32 inputs give exact, finite values and gradients.
        Antipodal inputs follow the cut-locus policy of the class docstring.
        """
        p, q, _, theta2, cut = self._angle(p, q)
        w = jnp.asarray(w, dtype=jnp.result_type(p, w))
        theta2_safe = jnp.where(cut, 0.0, theta2)
        denom = sinc_sqrt(theta2_safe)
        u = 1.0 - w
        a = u * sinc_sqrt(u * u * theta2_safe) / denom
        b = w * sinc_sqrt(w * w * theta2_safe) / denom
        regular = a * p + b * q
        policy = (
            jnp.cos(math.pi * w) * p + jnp.sin(math.pi * w) * self._cut_direction(p) + w * (p + q)
        )
        return safe_normalize(jnp.where(cut, policy, regular))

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

    def point_error(self, p):
        """|‖p‖ − 1|."""
        return jnp.abs(jnp.sqrt(jnp.sum(p * p)) - 1.0)

    def tangent_error(self, p, v):
        """|⟨p, v⟩|."""
        return jnp.abs(jnp.dot(p, v))
