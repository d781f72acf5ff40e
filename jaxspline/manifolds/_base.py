"""The manifold interface the two-step engine is written against.

A manifold is a small immutable (frozen, hashable) object; it is *static* configuration in
every pytree that holds it. All geometric methods act on **one** point and **one** tangent
vector (no batch axes); the engine and the users ``jax.vmap`` over batches. The exceptions are
:meth:`Manifold.random_point` (which draws a batch) and the eager checks.

Conventions
-----------
* A *point* is an array of shape ``point_shape`` (a tuple of arrays for :class:`Product`).
* A *tangent* is given in the manifold's tangent coordinates, shape ``tangent_shape``:
  ordinary vectors in R^d, Lie-algebra coordinates ξ on Lie groups (``convention="spatial"``
  means ṡ = hat(ξ) s as in the paper, eq. 15; ``"body"`` means ṡ = s hat(ξ)), ambient vectors
  orthogonal to p on spheres.
* ``exp(p, v)`` is the geodesic from p with initial velocity v at time 1; ``log`` its inverse;
  ``geodesic(p, q, w)`` the point at fraction w of the way from p to q.
* ``to_ambient(p, v)`` is the embedded velocity ṡ in the ambient space (R^{3x3} for SO3, ...);
  ``project(p, a)`` the orthogonal projection of an ambient vector onto T_p M, returned in
  tangent coordinates. So the velocity in tangent coordinates is ``project(s, ṡ)`` and the
  covariant acceleration (Section 4.1) is ``project(s, s̈)``.

Columns (structure of arrays)
-----------------------------
Batched evaluation runs on *columns*: a batch of N points is a tuple of 1-D arrays of length
N (one per scalar field of the manifold's internal representation, e.g. the four quaternion
components on SO3), and the formulas of ``component`` and ``geodesic`` act on such tuples
elementwise. On XLA's CPU backend this layout is several times faster than vmapping the
single-point formulas over ``(N, *point_shape)`` arrays, whose small minor axis does not
vectorise. The interface:

* ``to_columns(points)``: ``(..., *point_shape)`` -> a pytree of arrays of shape ``(...)``;
  ``from_columns(columns)`` is its inverse (a right inverse where the internal representation
  differs from the point's, e.g. quaternions for SO3 matrix points);
  ``tangent_to_columns(v)``: ``(..., *tangent_shape)`` -> a pytree of ``(...)`` arrays.
* ``component_columns(p, derivatives, dt)`` and ``geodesic_columns(p, q, w)``: the
  formulas of ``component`` and ``geodesic`` on columns (``dt``, ``w`` broadcastable arrays).

A manifold that writes these gets the fast path of every evaluator (``spline(t)``,
``sample_uniform``, ``evaluate_chunked``, ...) with no edit elsewhere. The defaults here
vmap the single-point methods over the columns, so a new manifold works before it has
column formulas.
"""

from __future__ import annotations

import abc
import dataclasses
from typing import Any, ClassVar

import jax
import jax.numpy as jnp

__all__ = ["Manifold"]

Array = Any


@dataclasses.dataclass(frozen=True)
class Manifold(abc.ABC):
    """Abstract manifold. Subclasses are frozen dataclasses (hashable, static)."""

    #: Highest derivative order accepted in a frame (any, except the covariant convention of
    #: spheres: 3; a manifold without k-frame components: 1).
    max_order: ClassVar[int] = 1
    #: True when the component of a k-frame depends on the derivatives of orders k+1..m
    #: being zero (Lie groups: the velocity's derivatives vanish there); the engine then
    #: passes frames extended with zeros to order m (``Spline._engine_derivatives``). In R^d
    #: zeros add nothing to the Taylor polynomial, so it is False.
    full_jet_component: ClassVar[bool] = False

    # --- shapes -------------------------------------------------------------------------
    @property
    @abc.abstractmethod
    def point_shape(self) -> tuple:
        """Shape of one point (a tuple of shapes for a product)."""

    @property
    @abc.abstractmethod
    def tangent_shape(self) -> tuple:
        """Shape of one tangent vector in tangent coordinates."""

    @property
    @abc.abstractmethod
    def dim(self) -> int:
        """Intrinsic dimension."""

    # --- geometry (single point, single tangent) ---------------------------------------
    @abc.abstractmethod
    def exp(self, p: Array, v: Array) -> Array:
        """Riemannian/group exponential: the geodesic through p with velocity v, at time 1."""

    @abc.abstractmethod
    def log(self, p: Array, q: Array) -> Array:
        """Inverse of :meth:`exp`: the tangent v at p with exp(p, v) = q (principal branch)."""

    def geodesic(self, p: Array, q: Array, w: Array) -> Array:
        """Point at fraction ``w`` (a scalar) along the geodesic from p (w=0) to q (w=1)."""
        return self.exp(p, w * self.log(p, q))

    def blend(self, p: Array, q: Array, w: Array) -> Array:
        """:meth:`geodesic` as the two-step blend takes it (jaxspline/_two_step.py): p and q
        are values of :meth:`component`, on the manifold to rounding, so a manifold may skip
        what only other inputs need (:class:`~jaxspline.manifolds.Sphere`: the normalisation
        of p and q). The same point as ``geodesic(p, q, w)`` for such inputs."""
        return self.geodesic(p, q, w)

    def nearest_representative(self, p: Array, ref: Array) -> Array:
        """The array representing the same point as ``p`` that lies nearest ``ref``: ``p``
        itself, except on a double cover (unit quaternions: ±p). The two-step engine uses it
        when it evaluates a segment from its right end (jaxspline/_two_step.py), so that the
        representation stays continuous where the evaluation switches ends."""
        del ref
        return p

    @abc.abstractmethod
    def to_ambient(self, p: Array, v: Array) -> Array:
        """Embedded velocity (ambient array shaped like a point) of tangent coordinates v."""

    @abc.abstractmethod
    def project(self, p: Array, a: Array) -> Array:
        """Orthogonal projection of an ambient vector a onto T_p M, in tangent coordinates."""

    def inner(self, p: Array, u: Array, v: Array) -> Array:
        """Riemannian inner product of tangent coordinates u, v at p (scalar)."""
        del p
        return jnp.sum(u * v)

    def component(self, p: Array, derivatives: tuple, dt: Array) -> Array:
        """Left/right component of a two-step segment (eq. 15, 32): the curve through ``p``
        at dt = 0 with the given jet (velocity, acceleration, ...), evaluated at ``dt``
        (real time elapsed since the knot; negative for the right component).

        For k = 1 this is the geodesic ``exp(p, dt * v)``. Manifolds that support k >= 2
        override it (see DESIGN.md).
        """
        if len(derivatives) != 1:
            raise ValueError(
                f"{type(self).__name__} accepts frames with velocities only (k = 1); "
                f"got {len(derivatives)} derivative arrays"
            )
        return self.exp(p, dt * derivatives[0])

    def component_jet(self, p: Array, derivatives: tuple, dt: Array, order: int):
        """The component and its first K = ``order`` derivatives in dt, in closed form:
        ``[c, dc/dt, ..., d^K c/dt^K]`` of c(dt) = :meth:`component` ``(p, derivatives, dt)``,
        each an ambient array shaped like a point (one point; dt a scalar). ``None`` (the
        default) where the manifold has no closed form for these frames: the time jets then
        run the Taylor arithmetic through :meth:`component` (jaxspline/_jets.py)."""
        del p, derivatives, dt, order
        return None

    #: True when every primitive of the single-point formulas has a Taylor-mode rule
    #: (``jax.experimental.jet``), so time jets take one pass (jaxspline/_jets.py). False:
    #: the jets fall back to nested forward mode (same values; programs grow like 2^K).
    taylor_mode: ClassVar[bool] = True

    # --- columns (structure of arrays; see the module docstring) --------------------------
    #: True when output column c of ``component_columns``/``geodesic_columns`` depends only
    #: on input column c (R^d). The evaluation layer then stacks the columns inside each
    #: block instead of buffering them (a layout choice only; the values are the same).
    coordinatewise: ClassVar[bool] = False

    def to_columns(self, points: Array):
        """``(..., *point_shape)`` -> a tuple of arrays of shape ``(...)``."""
        return _split(points, self.point_shape)

    def from_columns(self, columns) -> Array:
        """Inverse of :meth:`to_columns`: a tuple of ``(...)`` arrays -> ``(..., *point_shape)``."""
        out = jnp.stack(columns, axis=-1)
        return out.reshape(*out.shape[:-1], *self.point_shape)

    def tangent_to_columns(self, v: Array):
        """``(..., *tangent_shape)`` -> a tuple of arrays of shape ``(...)``."""
        return _split(v, self.tangent_shape)

    def _tangent_from_columns(self, columns) -> Array:
        out = jnp.stack(columns, axis=-1)
        return out.reshape(*out.shape[:-1], *self.tangent_shape)

    def _vmap_columns(self, fn, points, tangents, scalar):
        """Default column method: vmap the single-point ``fn`` over the broadcast batch."""
        batch = jnp.broadcast_shapes(
            *(jnp.shape(x) for x in jax.tree.leaves((points, tangents, scalar)))
        )
        flat = lambda x: jnp.broadcast_to(x, batch).reshape(-1)  # noqa: E731
        points = tuple(self.from_columns(jax.tree.map(flat, p)) for p in points)
        tangents = tuple(self._tangent_from_columns(jax.tree.map(flat, d)) for d in tangents)
        out = jax.vmap(fn)(points, tangents, flat(scalar))
        return jax.tree.map(lambda x: x.reshape(batch), self.to_columns(out))

    def component_columns(self, p, derivatives, dt):
        """:meth:`component` on columns: ``p`` the point columns, ``derivatives`` a tuple
        (orders 1..k) of tangent columns, ``dt`` an array broadcastable against them."""
        return self._vmap_columns(
            lambda ps, ds, x: self.component(ps[0], ds, x), (p,), tuple(derivatives), dt
        )

    def geodesic_columns(self, p, q, w):
        """:meth:`geodesic` on columns (``w`` broadcastable against the columns)."""
        return self._vmap_columns(lambda ps, _, x: self.geodesic(ps[0], ps[1], x), (p, q), (), w)

    def blend_columns(self, p, q, w):
        """:meth:`blend` on columns (``w`` broadcastable against the columns)."""
        return self.geodesic_columns(p, q, w)

    def nearest_representative_columns(self, p, ref):
        """:meth:`nearest_representative` on columns."""
        del ref
        return p

    # --- sampling and checks -------------------------------------------------------------
    @abc.abstractmethod
    def random_point(self, key: Array, shape: tuple = (), dtype=None) -> Array:
        """A batch of random points, shape ``(*shape, *point_shape)``."""

    def random_tangent(self, key: Array, p: Array, scale: float = 1.0) -> Array:
        """A random tangent vector at one point p (standard normal in tangent coordinates)."""
        v = scale * jax.random.normal(key, self.tangent_shape, dtype=jnp.result_type(p))
        return self.project(p, self.to_ambient(p, v))

    @abc.abstractmethod
    def point_error(self, p: Array) -> Array:
        """A scalar measuring how far p is from the manifold (0 on it)."""

    def project_point(self, p: Array) -> Array:
        """The point of the manifold nearest to a p slightly off it (rounded data: a
        quaternion stored to 6 decimals, a rotation matrix to 7 digits); p itself where
        points are unconstrained (R^d). One point."""
        return p

    def tangent_error(self, p: Array, v: Array) -> Array:
        """A scalar measuring how far v is from T_p M in tangent coordinates (0 if tangent)."""
        del p, v
        return jnp.zeros(())

    def project_tangent(self, p: Array, v: Array) -> Array:
        """The tangent vector at p nearest to v, both in tangent coordinates: v itself where
        every tangent coordinate is tangent (R^d, Lie groups); spheres remove the normal part
        of rounded data. One point."""
        del p
        return v

    def from_normal_coordinates(self, a: tuple) -> tuple:
        """Frame data (orders 1..K, K <= 3) of a curve s through a knot p from the derivatives
        ``a`` = (ċ, c̈, c⃛) at the knot of its log coordinates c(t) = log(p, s(t)) (tangent
        coordinates at p; one point). R^d: the same. Lie groups and spheres override it."""
        return tuple(a)

    def derivatives_error(self, p: Array, derivatives: tuple) -> Array:
        """A scalar measuring how far the frame data of orders 2..k at p are from what
        :func:`~jaxspline.interpolate` accepts (0 where accepted; tangent coordinates are
        unconstrained except on spheres, whose ambient data have fixed normal parts)."""
        del derivatives
        return jnp.zeros((), jnp.result_type(*jax.tree.leaves(p)))

    def check_point(self, p: Array, atol: float | None = None) -> Array:
        """True where p lies on the manifold to within ``atol`` (dtype-aware default)."""
        if atol is None:
            atol = default_atol(p)
        return self.point_error(p) <= atol


def default_atol(x) -> float:
    """Default tolerance of the eager input checks: 1e-4 in float32, 1e-9 in float64."""
    leaves = jax.tree.leaves(x)
    dt = jnp.result_type(*leaves) if leaves else jnp.float64
    return 1e-4 if dt in (jnp.float32, jnp.float16, jnp.bfloat16) else 1e-9


def _split(x: Array, shape: tuple) -> tuple:
    """``(..., *shape)`` -> the tuple of its ``prod(shape)`` scalar fields, each ``(...)``."""
    flat = x.reshape(*x.shape[: x.ndim - len(shape)], -1)
    return tuple(flat[..., c] for c in range(flat.shape[-1]))
