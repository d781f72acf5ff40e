"""R^d: the flat case, where geodesics are straight lines and components are Taylor polynomials."""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import jax
import jax.numpy as jnp

from ._base import Manifold

__all__ = ["Euclidean"]


@dataclasses.dataclass(frozen=True)
class Euclidean(Manifold):
    """The Euclidean space R^d. Points and tangents are arrays of shape ``(d,)``.

    ``geodesic(p, q, w) = (1 − w) p + w q`` makes the two-step segment eq. (10), and
    :meth:`component` is the Taylor polynomial of a k-frame (Section 3), so k-frames of any
    order are accepted.

    Examples:
        >>> import jax.numpy as jnp
        >>> from jaxspline.manifolds import Euclidean
        >>> E = Euclidean(2)
        >>> E.point_shape, E.geodesic(jnp.zeros(2), jnp.ones(2), 0.25).tolist()
        ((2,), [0.25, 0.25])
    """

    d: int
    max_order: ClassVar[int] = 10**9

    def __post_init__(self):
        if not isinstance(self.d, int) or self.d < 1:
            raise ValueError(f"Euclidean: `d` must be a positive integer; got {self.d!r}")

    @property
    def point_shape(self):
        return (self.d,)

    @property
    def tangent_shape(self):
        return (self.d,)

    @property
    def dim(self):
        return self.d

    def exp(self, p, v):
        return p + v

    def log(self, p, q):
        return q - p

    def geodesic(self, p, q, w):
        return p + w * (q - p)

    def to_ambient(self, p, v):
        del p
        return v

    def project(self, p, a):
        del p
        return a

    def component(self, p, derivatives, dt):
        """Taylor polynomial p + Σ_j p^(j) dt^j / j! (Section 3), by Horner's rule."""
        out = jnp.zeros_like(p)
        for j in range(len(derivatives), 0, -1):
            out = (out + derivatives[j - 1] / math.factorial(j)) * dt
        return p + out

    def component_jet(self, p, derivatives, dt, order):
        """d^n c/dt^n = Σ_{j>=n} p^(j) dt^(j−n)/(j−n)! (p^(0) = p): the Taylor polynomial of
        the frame shifted by n orders, so :meth:`component` of it; zero above k."""
        jet = (p, *derivatives)
        zero = jnp.zeros_like(p)
        return [
            self.component(jet[n], jet[n + 1 :], dt) if n < len(jet) else zero
            for n in range(order + 1)
        ]

    # --- columns: every formula above is elementwise, so it runs on each coordinate column
    coordinatewise: ClassVar[bool] = True

    def component_columns(self, p, derivatives, dt):
        return tuple(
            self.component(pc, tuple(d[c] for d in derivatives), dt) for c, pc in enumerate(p)
        )

    def geodesic_columns(self, p, q, w):
        return tuple(self.geodesic(a, b, w) for a, b in zip(p, q, strict=True))

    def random_point(self, key, shape=(), dtype=None):
        return jax.random.normal(key, (*shape, self.d), dtype=dtype or jnp.result_type(float))

    def point_error(self, p):
        return jnp.zeros((), dtype=jnp.result_type(p))
