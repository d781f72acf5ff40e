"""Matrix Lie groups: the group operations of Section 4.1, written once for both conventions.

A subclass of :class:`MatrixLieGroup` supplies the group itself: ``hat``/``vee`` (Lie-algebra
coordinates ξ ↔ matrices), ``group_exp``/``group_log`` (the exponential at the identity and
its principal inverse), ``compose``, ``inverse``, ``identity`` and the projection of an
ambient vector at the identity onto the Lie algebra (``project_algebra``). This base class
turns them into the :class:`~jaxspline.manifolds.Manifold` interface, in one of two
conventions for tangent coordinates (DESIGN.md, "Tangent conventions"):

* spatial (default): ṡ = hat(ξ) s (eq. 15); exp(p, ξ) = E(ξ) p; log(p, q) = L(q p⁻¹);
  to_ambient(p, ξ) = hat(ξ) p; project(p, a) = P(a p⁻¹).
* body: ṡ = s hat(ξ); exp(p, ξ) = p E(ξ); log(p, q) = L(p⁻¹ q); to_ambient(p, ξ) = p hat(ξ);
  project(p, a) = P(p⁻¹ a).

with E = ``group_exp``, L = ``group_log`` and P = ``project_algebra``. So in the spatial
convention ``geodesic(p, q, w) = e^{w B} p`` with ``B = Log(q p⁻¹)``, which is eq. (16)–(17)
of the paper, and the left component of a 1-frame is ``l(t) = e^{t V} p`` (eq. 15).

Frames of order k = 2 are accepted (``max_order = 2``; DESIGN.md): the component
``l(dt) = E(dt V + dt² W / 2) p`` (body: ``p E(dt V + dt² W / 2)``) passes through p with
velocity V and with dΞ/dt = W at dt = 0, where Ξ = ṡ s⁻¹ (body: s⁻¹ ṡ) is the velocity in
tangent coordinates. (With A(t) = t V + t² W/2, Ξ = dexp_A(Ȧ) = Ȧ + [A, Ȧ]/2 + ..., so
Ξ(0) = V and Ξ'(0) = Ä(0) + [Ȧ(0), Ȧ(0)]/2 = W.)

Matrix products use ``precision="highest"`` so that float32 results do not depend on the
accelerator's default (TF32 on recent GPUs).
"""

from __future__ import annotations

import abc
import dataclasses
from typing import ClassVar

import jax
import jax.numpy as jnp

from .._numerics import safe_norm
from ._base import Array, Manifold

__all__ = ["MatrixLieGroup", "matmul", "rotation_error"]

_CONVENTIONS = ("spatial", "body")


def matmul(a: Array, b: Array) -> Array:
    """``a @ b`` at full float32 precision on every backend (no TF32)."""
    return jnp.matmul(a, b, precision="highest")


def rotation_error(r: Array) -> Array:
    """‖rᵀ r − I‖_F + |det r − 1| for a square matrix r (0 exactly on SO(d))."""
    eye = jnp.eye(r.shape[-1], dtype=r.dtype)
    gram = matmul(r.T, r) - eye
    return safe_norm(gram.ravel()) + jnp.abs(jnp.linalg.det(r) - 1.0)


@dataclasses.dataclass(frozen=True)
class MatrixLieGroup(Manifold):
    """Abstract matrix Lie group G with Lie-algebra coordinates ξ as tangent coordinates.

    Attributes:
      convention: ``"spatial"`` (default; ṡ = hat(ξ) s, as in the paper, eq. 15) or
        ``"body"`` (ṡ = s hat(ξ)). Keyword-only.

    Subclasses implement the group operations below on single points in their point
    representation (a matrix, or a unit quaternion for ``SO3(representation="quaternion")``).
    """

    convention: str = dataclasses.field(default="spatial", kw_only=True)

    #: Frames with velocities and accelerations (k = 2) are accepted; see :meth:`component`.
    max_order: ClassVar[int] = 2

    def __post_init__(self):
        if self.convention not in _CONVENTIONS:
            raise ValueError(
                f"{type(self).__name__}: `convention` must be 'spatial' or 'body'; "
                f"got {self.convention!r}"
            )

    # --- the group (supplied by subclasses) ------------------------------------------------
    @abc.abstractmethod
    def hat(self, xi: Array) -> Array:
        """Lie-algebra matrix of coordinates ξ, shape ``tangent_shape -> (n, n)``."""

    @abc.abstractmethod
    def vee(self, x: Array) -> Array:
        """Coordinates of a Lie-algebra matrix (inverse of :meth:`hat`), ``(n, n) -> (dim,)``."""

    @abc.abstractmethod
    def group_exp(self, xi: Array) -> Array:
        """exp(hat(ξ)) as a point (the group exponential at the identity)."""

    @abc.abstractmethod
    def group_log(self, g: Array) -> Array:
        """Principal logarithm of a point g, as coordinates ξ with ``group_exp(ξ) = g``."""

    @abc.abstractmethod
    def compose(self, a: Array, b: Array) -> Array:
        """The product a·b (bilinear, so it also multiplies ambient tangent vectors)."""

    @abc.abstractmethod
    def inverse(self, g: Array) -> Array:
        """g⁻¹."""

    @abc.abstractmethod
    def identity(self, dtype=None) -> Array:
        """The identity element as a point."""

    @abc.abstractmethod
    def project_algebra(self, a: Array) -> Array:
        """Coordinates ξ of the orthogonal projection of an ambient vector a at the identity
        onto the Lie algebra (``project_algebra(algebra_to_ambient(ξ)) = ξ``)."""

    def algebra_to_ambient(self, xi: Array) -> Array:
        """The ambient vector of ξ at the identity (``hat(ξ)`` for matrix points)."""
        return self.hat(xi)

    # --- the Manifold interface, in the chosen convention ------------------------------------
    @property
    def _spatial(self) -> bool:
        return self.convention == "spatial"

    def _act(self, g: Array, p: Array) -> Array:
        """g·p (spatial) or p·g (body): the translation by a group or algebra element."""
        return self.compose(g, p) if self._spatial else self.compose(p, g)

    def _relative(self, p: Array, q: Array) -> Array:
        """q p⁻¹ (spatial) or p⁻¹ q (body)."""
        if self._spatial:
            return self.compose(q, self.inverse(p))
        return self.compose(self.inverse(p), q)

    def exp(self, p, v):
        """exp(p, ξ) = E(ξ) p (spatial) or p E(ξ) (body): the geodesic of the bi-invariant
        metric (a one-parameter subgroup translate) through p with velocity ξ, at time 1."""
        return self._act(self.group_exp(v), p)

    def log(self, p, q):
        """log(p, q) = L(q p⁻¹) (spatial, the B of eq. 17) or L(p⁻¹ q) (body), principal."""
        return self.group_log(self._relative(p, q))

    def to_ambient(self, p, v):
        """ṡ = hat(ξ) p (spatial) or p hat(ξ) (body), in the point representation."""
        return self._act(self.algebra_to_ambient(v), p)

    def project(self, p, a):
        """Coordinates ξ of the tangent-space projection of an ambient a at p: P(a p⁻¹)
        (spatial) or P(p⁻¹ a) (body). ``project(p, to_ambient(p, ξ)) = ξ``."""
        if self._spatial:
            return self.project_algebra(self.compose(a, self.inverse(p)))
        return self.project_algebra(self.compose(self.inverse(p), a))

    def component(self, p, derivatives, dt):
        """Left/right component of a k-frame, k = 1 or 2 (eq. 15; DESIGN.md for k = 2).

        k = 1: ``exp(p, dt V)``. k = 2: ``E(dt V + dt² W / 2) p`` (body:
        ``p E(dt V + dt² W / 2)``), whose velocity Ξ (= ṡ s⁻¹, body s⁻¹ ṡ) is V and whose
        dΞ/dt is W at dt = 0.

        Args:
          p: the knot point, ``point_shape``.
          derivatives: ``(V,)`` or ``(V, W)``, each of ``tangent_shape``.
          dt: real time since the knot (scalar; negative for the right component).
        """
        return self.exp(p, self.algebra_argument(derivatives, dt))

    def algebra_argument(self, derivatives, dt):
        """The Lie-algebra argument of a component: dt V (k = 1) or dt V + dt² W / 2 (k = 2).

        ``derivatives`` holds arrays (one point) or tuples of columns (the batched layout);
        ``dt`` broadcasts against them."""
        k = len(derivatives)
        if k == 1:
            return jax.tree.map(lambda v: dt * v, derivatives[0])
        if k == 2:
            half = 0.5 * dt * dt
            return jax.tree.map(lambda v, w: dt * v + half * w, *derivatives)
        raise ValueError(
            f"{type(self).__name__} accepts frames with velocities and accelerations "
            f"(k <= {self.max_order}); got {k} derivative arrays"
        )
