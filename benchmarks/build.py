"""Construction at scale (issue 17, item 2): ``js.interpolate`` plus the first evaluation
(1000 random queries) against the knot count, every manifold, next to scipy's build plus
first evaluation (``CubicHermiteSpline`` for R^3 with the same velocities, ``RotationSpline``
for rotations, which computes its own rates). One measurement per cell, compile included: the
first build of a shape is what a user waits for (a new knot count is a new shape). Random
data; knot spacing 1. The value checks (sorted knots, finite data, points on the manifold,
tangent velocities) run in every jaxspline build.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.interpolate import CubicHermiteSpline
from scipy.spatial.transform import Rotation, RotationSpline

import jaxspline as js
from jaxspline.manifolds import SE3, SO3, Sphere

from ._common import Config, Row

#: Largest knot count per case (memory: 10^7 SE3 poses are 1.3 GB) and for scipy's
#: RotationSpline (10^6 takes ~20 s on 2 cores).
SIZES = (10**3, 10**4, 10**5, 10**6, 10**7)
MAX_MANIFOLD, MAX_ROTATION_SPLINE = 10**6, 10**6


def _frames(name, n, rng):
    """(points, velocities, manifold or None, scipy Rotation or None) for n knots."""
    v3 = 0.5 * rng.normal(size=(n, 3))
    if name == "R^3":
        return rng.normal(size=(n, 3)), v3, None, None
    if name.startswith("SO3"):
        rot = Rotation.random(n, random_state=int(rng.integers(1 << 31)))
        if name == "SO3 quaternion":
            return rot.as_quat()[:, [3, 0, 1, 2]], v3, SO3(representation="quaternion"), rot
        return rot.as_matrix(), v3, SO3(), rot
    if name == "SE3":
        g = np.zeros((n, 4, 4))
        g[:, :3, :3] = Rotation.random(n, random_state=1).as_matrix()
        g[:, :3, 3] = rng.normal(size=(n, 3))
        g[:, 3, 3] = 1.0
        return g, 0.5 * rng.normal(size=(n, 6)), SE3(), None
    p = rng.normal(size=(n, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    v = v3 - np.sum(v3 * p, axis=1, keepdims=True) * p
    return p, v, Sphere(2), None


def _ours(times, points, vel, manifold, q):
    t0 = time.perf_counter()
    s = js.interpolate(times, points, vel, m=2, manifold=manifold)
    jax.block_until_ready(s(q))
    return time.perf_counter() - t0


def _scipy(times, points, vel, rot, q):
    t0 = time.perf_counter()
    if rot is None:
        CubicHermiteSpline(times, points, vel)(q)
    else:
        RotationSpline(times, rot)(q)
    return time.perf_counter() - t0


def run(cfg: Config) -> list[Row]:
    rng = np.random.default_rng(17)
    sizes = (10**3,) if cfg.smoke else SIZES
    names = (
        ("R^3", "SO3 matrix")
        if cfg.smoke
        else ("R^3", "SO3 matrix", "SO3 quaternion", "SE3", "S^2")
    )
    rows = []
    for name in names:
        for n in sizes:
            if name != "R^3" and n > MAX_MANIFOLD:
                continue
            points, vel, manifold, rot = _frames(name, n, rng)
            times = np.arange(n, dtype=np.float64)
            q = jnp.asarray(rng.uniform(0, n - 1, 1000))
            ours = _ours(times, points, vel, manifold, q)
            base, baseline = None, ""
            if name == "R^3":
                base, baseline = (
                    _scipy(times, points, vel, None, np.asarray(q)),
                    "CubicHermiteSpline",
                )
            elif rot is not None and n <= MAX_ROTATION_SPLINE:
                base, baseline = _scipy(times, None, None, rot, np.asarray(q)), "RotationSpline"
            rows.append(
                Row(
                    topic="build + first evaluation",
                    name=f"{name}, {n:.0e} knots",
                    n=n,
                    ours=ours,
                    base=base,
                    baseline=baseline,
                    unit="s compile",
                    note="interpolate (value checks) + first spline(t), 1000 queries",
                )
            )
    return rows
