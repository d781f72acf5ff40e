"""Cartesian products of manifolds, e.g. the rigid-body space SO(3) x R^3 of Section 4.1."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp

from ._base import Manifold

__all__ = ["Product"]


@dataclasses.dataclass(frozen=True, init=False)
class Product(Manifold):
    """The product M_1 x ... x M_n of manifolds with the product metric.

    ``Product(SO3(), Euclidean(3))`` is the paper's rigid-body configuration space
    SO(3) x R^3 (Section 4.1, Fig. 2): a point is ``(R, x)``, a velocity ``(ω, ẋ)``.

    Conventions:

    * A **point** is a tuple ``(p_1, ..., p_n)`` with ``p_i`` of shape ``factors[i].point_shape``;
      a **tangent** is a tuple ``(v_1, ..., v_n)`` in each factor's tangent coordinates. A batch
      of points is a tuple of batched arrays (a pytree), so ``jax.vmap`` maps over it directly.
    * ``point_shape`` and ``tangent_shape`` are tuples of the factors' shapes; ``dim`` is the sum.
    * Every geometric method applies the factor's method entry by entry; ``geodesic`` uses the
      same fraction ``w`` in every factor (a product geodesic). ``inner`` is the sum of the
      factors' inner products; ``point_error`` and ``tangent_error`` are the maxima.
    * :meth:`component` takes ``derivatives`` as a tuple over derivative *orders* of tuples over
      *factors*: ``((v_1, ..., v_n), (a_1, ..., a_n), ...)`` for velocities, accelerations, ...
      Factor i receives ``(v_i, a_i, ...)``; each factor enforces its own ``max_order``.

    Example:
        >>> import jax.numpy as jnp
        >>> from jaxspline.manifolds._euclidean import Euclidean
        >>> from jaxspline.manifolds._sphere import Sphere
        >>> M = Product(Sphere(2), Euclidean(3))
        >>> M.point_shape, M.dim
        (((3,), (3,)), 5)
        >>> p = (jnp.array([1.0, 0.0, 0.0]), jnp.zeros(3))
        >>> v = (jnp.array([0.0, jnp.pi / 2, 0.0]), jnp.ones(3))
        >>> s, x = M.exp(p, v)
        >>> bool(jnp.allclose(s, jnp.array([0.0, 1.0, 0.0]), atol=1e-6)), bool(jnp.allclose(x, 1.0))
        (True, True)
    """

    factors: tuple

    def __init__(self, *factors: Manifold):
        if not factors:
            raise ValueError("Product: `factors` must contain at least one manifold")
        for i, f in enumerate(factors):
            if not isinstance(f, Manifold):
                raise ValueError(f"Product: factor {i} must be a Manifold; got {f!r}")
        object.__setattr__(self, "factors", tuple(factors))

    def __repr__(self):
        return f"Product({', '.join(map(repr, self.factors))})"

    # --- helpers ------------------------------------------------------------------------
    def _check(self, x, name):
        if not isinstance(x, (tuple, list)) or len(x) != len(self.factors):
            raise ValueError(
                f"Product: `{name}` must be a tuple with one entry per factor "
                f"({len(self.factors)}); got {type(x).__name__}"
                + (f" of length {len(x)}" if isinstance(x, (tuple, list)) else "")
            )
        return x

    def _map(self, method, *args):
        return tuple(getattr(f, method)(*a) for f, *a in zip(self.factors, *args, strict=True))

    # --- shapes -------------------------------------------------------------------------
    @property
    def point_shape(self):
        return tuple(f.point_shape for f in self.factors)

    @property
    def tangent_shape(self):
        return tuple(f.tangent_shape for f in self.factors)

    @property
    def dim(self):
        return sum(f.dim for f in self.factors)

    @property
    def taylor_mode(self):  # type: ignore[override]
        return all(f.taylor_mode for f in self.factors)

    @property
    def max_order(self):  # type: ignore[override]
        """The smallest ``max_order`` of the factors."""
        return min(f.max_order for f in self.factors)

    @property
    def full_jet_component(self):  # type: ignore[override]
        """True when any factor's component uses the zero derivatives up to order m."""
        return any(f.full_jet_component for f in self.factors)

    # --- geometry -------------------------------------------------------------------------
    def exp(self, p, v):
        """Factorwise exp: ``(M_i.exp(p_i, v_i))_i``."""
        return self._map("exp", self._check(p, "p"), self._check(v, "v"))

    def log(self, p, q):
        """Factorwise log: ``(M_i.log(p_i, q_i))_i``."""
        return self._map("log", self._check(p, "p"), self._check(q, "q"))

    def geodesic(self, p, q, w):
        """Factorwise geodesic with the same scalar fraction ``w`` in every factor."""
        p, q = self._check(p, "p"), self._check(q, "q")
        return tuple(f.geodesic(pi, qi, w) for f, pi, qi in zip(self.factors, p, q, strict=True))

    def blend(self, p, q, w):
        """Factorwise :meth:`~jaxspline.manifolds.Manifold.blend`, one fraction ``w``."""
        return tuple(f.blend(pi, qi, w) for f, pi, qi in zip(self.factors, p, q, strict=True))

    def nearest_representative(self, p, ref):
        """Factorwise nearest representatives."""
        return self._map("nearest_representative", self._check(p, "p"), self._check(ref, "ref"))

    def to_ambient(self, p, v):
        """Factorwise embedded velocities (a tuple of ambient arrays)."""
        return self._map("to_ambient", self._check(p, "p"), self._check(v, "v"))

    def project(self, p, a):
        """Factorwise projection of a tuple of ambient arrays."""
        return self._map("project", self._check(p, "p"), self._check(a, "a"))

    def inner(self, p, u, v):
        """Sum of the factors' inner products (the product metric)."""
        terms = self._map("inner", self._check(p, "p"), self._check(u, "u"), self._check(v, "v"))
        return functools.reduce(jnp.add, terms)

    def component(self, p, derivatives, dt):
        """Factorwise component; ``derivatives[j][i]`` is the order-(j+1) derivative of
        factor i (a tuple over orders of tuples over factors, see the class docstring)."""
        p = self._check(p, "p")
        derivatives = tuple(self._check(d, f"derivatives[{j}]") for j, d in enumerate(derivatives))
        return tuple(
            f.component(pi, tuple(d[i] for d in derivatives), dt)
            for i, (f, pi) in enumerate(zip(self.factors, p, strict=True))
        )

    def component_jet(self, p, derivatives, dt, order):
        """Factorwise closed-form component jets, as a list over orders of tuples over
        factors; ``None`` unless every factor has one for its frames."""
        p = self._check(p, "p")
        jets = [
            f.component_jet(pi, tuple(d[i] for d in derivatives), dt, order)
            for i, (f, pi) in enumerate(zip(self.factors, p, strict=True))
        ]
        if any(j is None for j in jets):
            return None
        return [tuple(j[n] for j in jets) for n in range(order + 1)]

    # --- columns: factor by factor (a tuple with one entry of columns per factor) ----------
    def to_columns(self, points):
        return self._map("to_columns", self._check(points, "points"))

    def from_columns(self, columns):
        return self._map("from_columns", columns)

    def tangent_to_columns(self, v):
        return self._map("tangent_to_columns", self._check(v, "v"))

    def component_columns(self, p, derivatives, dt):
        return tuple(
            f.component_columns(pi, tuple(d[i] for d in derivatives), dt)
            for i, (f, pi) in enumerate(zip(self.factors, p, strict=True))
        )

    def geodesic_columns(self, p, q, w):
        return tuple(
            f.geodesic_columns(pi, qi, w) for f, pi, qi in zip(self.factors, p, q, strict=True)
        )

    def blend_columns(self, p, q, w):
        return tuple(
            f.blend_columns(pi, qi, w) for f, pi, qi in zip(self.factors, p, q, strict=True)
        )

    def nearest_representative_columns(self, p, ref):
        return self._map("nearest_representative_columns", p, ref)

    # --- sampling and checks ----------------------------------------------------------------
    def random_point(self, key, shape=(), dtype=None):
        """A tuple of independent batches, entry i of shape ``(*shape, *point_shape[i])``."""
        keys = jax.random.split(key, len(self.factors))
        return tuple(
            f.random_point(k, shape, dtype) for f, k in zip(self.factors, keys, strict=True)
        )

    def random_tangent(self, key, p, scale=1.0):
        """A tuple of independent random tangents, one per factor."""
        keys = jax.random.split(key, len(self.factors))
        p = self._check(p, "p")
        return tuple(
            f.random_tangent(k, pi, scale) for f, k, pi in zip(self.factors, keys, p, strict=True)
        )

    def project_point(self, p):
        """Factor by factor."""
        return self._map("project_point", self._check(p, "p"))

    def point_error(self, p):
        """The largest of the factors' point errors."""
        return functools.reduce(jnp.maximum, self._map("point_error", self._check(p, "p")))

    def from_normal_coordinates(self, a):
        """Factor by factor (``a[j][i]``: order j + 1, factor i)."""
        per = [
            f.from_normal_coordinates(tuple(x[i] for x in a)) for i, f in enumerate(self.factors)
        ]
        return tuple(tuple(d[j] for d in per) for j in range(len(a)))

    def derivatives_error(self, p, derivatives):
        """The largest of the factors' errors of their frame data."""
        p = self._check(p, "p")
        errors = [
            f.derivatives_error(pi, tuple(d[i] for d in derivatives))
            for i, (f, pi) in enumerate(zip(self.factors, p, strict=True))
        ]
        return functools.reduce(jnp.maximum, errors)

    def tangent_error(self, p, v):
        """The largest of the factors' tangent errors."""
        errors = self._map("tangent_error", self._check(p, "p"), self._check(v, "v"))
        return functools.reduce(jnp.maximum, errors)

    def project_tangent(self, p, v):
        """Factor by factor."""
        return self._map("project_tangent", self._check(p, "p"), self._check(v, "v"))
