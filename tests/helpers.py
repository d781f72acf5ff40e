"""Shared test helpers: one table of manifolds, random frames per manifold, comparisons.

Test modules import from here (never from each other). Everything is float64 unless a test
casts it; tolerances are stated by the callers.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

import jaxspline as js
from jaxspline.manifolds import SE3, SO, SO3, Euclidean, Product, Sphere
from jaxspline.manifolds._so3 import quaternion_to_matrix

#: One entry per manifold and representation the library supports (name -> manifold).
MANIFOLDS = {
    "R3": Euclidean(3),
    "SO3": SO3(),
    "SO3_body": SO3(convention="body"),
    "SO3_quat": SO3(representation="quaternion"),
    "SO3_quat_body": SO3(representation="quaternion", convention="body"),
    "SO4": SO(4),
    "SE3": SE3(),
    "SE3_body": SE3(convention="body"),
    "S2": Sphere(2),
    "S3": Sphere(3),
    "SO3xR3": Product(SO3(), Euclidean(3)),
    "S2xR3": Product(Sphere(2), Euclidean(3)),
}


@functools.partial(jax.jit, static_argnums=2)
def derivatives(s, t, orders):
    """``[s.derivative(t, order=j) for j in orders]`` as one compiled program: the public
    method, inlined once per (spline shape, query shape, orders) instead of one program per
    order (order 0 is ``s(t)``: both run the same evaluation). It shortens R^d tests, whose
    programs are small; on manifolds one program for orders 1..m compiles about as long as m
    of them."""
    return [s.derivative(t, order=j) for j in orders]


def knot_times(rng, n, lo=0.3, hi=2.0):
    """n strictly increasing knot times with gaps in [lo, hi] and a random start."""
    return np.cumsum(np.concatenate([[rng.uniform(-1, 1)], rng.uniform(lo, hi, n - 1)]))


def _stack(trees):
    return jax.tree.map(lambda *x: jnp.stack(x), *trees)


def random_frames(manifold, seed, n=6, k=1, scale=1.0):
    """Random knot times ``(n,)``, points ``(n, *point_shape)`` and k derivative arrays
    (tangent coordinates; orders above 1 standard normal times ``scale``) on ``manifold``."""
    rng = np.random.default_rng(seed)
    times = jnp.asarray(knot_times(rng, n))
    key_p, key_v = jax.random.split(jax.random.key(seed))
    points = manifold.random_point(key_p, (n,))
    keys = jax.random.split(key_v, n * k).reshape(k, n)
    derivatives = []
    for j in range(k):
        derivatives.append(
            _stack(
                [
                    manifold.random_tangent(
                        keys[j, i], jax.tree.map(lambda x, i=i: x[i], points), scale
                    )
                    for i in range(n)
                ]
            )
        )
    return times, points, tuple(derivatives)


def random_spline(manifold, seed, n=6, k=1, m=2, scale=1.0, **kwargs):
    times, points, derivatives = random_frames(manifold, seed, n, k, scale)
    return js.interpolate(times, points, *derivatives, m=m, manifold=manifold, **kwargs)


def max_abs_diff(a, b):
    """max |a − b| over the leaves of two pytrees of the same structure and shapes; raises if
    any value is not finite (a NaN must never pass as 'close')."""
    out = 0.0
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        x, y = np.asarray(x), np.asarray(y)
        assert x.shape == y.shape, (x.shape, y.shape)
        assert np.all(np.isfinite(x)) and np.all(np.isfinite(y)), "non-finite values"
        out = max(out, float(np.max(np.abs(x - y), initial=0.0)))
    return out


def assert_close(a, b, tol, relative_to=None):
    """|a − b| <= tol · max(1, max |relative_to|) leafwise (relative_to defaults to b);
    NaN or inf anywhere fails."""
    ref = b if relative_to is None else relative_to
    scale = max(
        [1.0] + [float(np.max(np.abs(np.asarray(x)), initial=0.0)) for x in jax.tree.leaves(ref)]
    )
    err = max_abs_diff(a, b)
    assert err <= tol * scale, f"error {err:.3e} > {tol:.1e} x {scale:.3g}"


def rotation_angle(mats):
    """Largest rotation angle of each (..., d, d) rotation matrix (numpy eigenvalues)."""
    return np.max(np.abs(np.angle(np.linalg.eigvals(mats))), axis=-1)


def geodesic_angle(man, left, right):
    """The angle of the geodesic from ``left`` to ``right`` (batches of points, numpy;
    the rotation part on Lie groups, the largest factor on products, 0 in R^d), computed
    independently of the library's log. It decides the conditioning of the log near the cut
    locus. Shape: the batch shape of the points."""
    if isinstance(man, Product):
        return np.max(
            np.stack(
                [geodesic_angle(f, a, b) for f, a, b in zip(man.factors, left, right, strict=True)]
            ),
            0,
        )
    left, right = np.asarray(left, np.float64), np.asarray(right, np.float64)
    if isinstance(man, Euclidean):
        return np.zeros(left.shape[:-1])
    if isinstance(man, Sphere):
        c = np.sum(left * right, -1)
        return np.arctan2(np.linalg.norm(right - c[..., None] * left, axis=-1), c)
    if isinstance(man, SO3) and man.representation == "quaternion":
        left, right = (np.asarray(quaternion_to_matrix(jnp.asarray(x))) for x in (left, right))
    k = 3 if isinstance(man, SE3) else left.shape[-1]
    a, b = left[..., :k, :k], right[..., :k, :k]
    return rotation_angle(b @ np.swapaxes(a, -1, -2))
