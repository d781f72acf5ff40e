"""Tests of the generalized de Casteljau baseline (jaxspline/_decasteljau.py).

Tolerances (float64): 1e-12 against the closed-form Bernstein polynomial in R^3; 1e-10 for the
boundary conditions s(0) = p0, s(1) = p1, ds/dτ = h v at both ends (via jax.jvp).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxspline import smoothing
from jaxspline._decasteljau import (
    EvaluationCount,
    decasteljau_control_points,
    decasteljau_segment,
    evaluation_counts,
)
from jaxspline.manifolds import Euclidean, Manifold, Product, Sphere


def _frames(manifold, seed):
    k0, k1, k2, k3 = jax.random.split(jax.random.PRNGKey(seed), 4)
    points = manifold.random_point(k0, (2,))
    p0, p1 = (jax.tree.map(lambda x, i=i: x[i], points) for i in range(2))
    v0 = manifold.random_tangent(k1, p0, scale=0.7)
    v1 = manifold.random_tangent(k2, p1, scale=0.7)
    return p0, v0, p1, v1


def _bernstein(ctrl, tau):
    n = len(ctrl) - 1
    return sum(math.comb(n, j) * tau**j * (1 - tau) ** (n - j) * ctrl[j] for j in range(n + 1))


@pytest.mark.parametrize("m", [1, 2, 3])
def test_euclidean_equals_bernstein_polynomial(m):
    E = Euclidean(3)
    p0, v0, p1, v1 = (np.asarray(x) for x in _frames(E, m))
    h = 0.8
    n = 2 * m + 1
    ctrl = [p0 + j * h * v0 / n for j in range(m + 1)]
    ctrl += [p1 - j * h * v1 / n for j in range(m, -1, -1)]
    taus = np.linspace(0.0, 1.0, 7)
    ours = jax.vmap(lambda t: decasteljau_segment(E, p0, v0, p1, v1, h, m, t))(taus)
    ref = np.stack([_bernstein(ctrl, t) for t in taus])
    np.testing.assert_allclose(ours, ref, atol=1e-12)
    cp = decasteljau_control_points(E, p0, v0, p1, v1, h, m)
    assert len(cp) == 2 * m + 2
    np.testing.assert_allclose(np.stack(cp), np.stack(ctrl), atol=1e-15)


def _manifolds():
    out = [("euclidean", Euclidean(3)), ("sphere", Sphere(2))]
    out.append(("sphere x R^3", Product(Sphere(2), Euclidean(3))))
    try:
        from jaxspline.manifolds._so3 import SO3
    except ImportError:
        pass
    else:
        out.append(("so3", SO3()))
        out.append(("so3 body", SO3(convention="body")))
        out.append(("so3 quaternion", SO3(representation="quaternion")))
        out.append(("so3 x R^3", Product(SO3(), Euclidean(3))))
    return out


@pytest.mark.parametrize("m", [1, 2])
@pytest.mark.parametrize(
    "name, manifold", _manifolds(), ids=lambda x: x if isinstance(x, str) else ""
)
def test_boundary_conditions(name, manifold, m):
    """s(0) = p0, s(1) = p1, ds/dτ(0) = h v0, ds/dτ(1) = h v1 (ambient, via jax.jvp), so the
    real-time velocity (ds/dτ)/h is v0 and v1 at the ends; tolerance 1e-10."""
    p0, v0, p1, v1 = _frames(manifold, 11 + m)
    h = 0.6

    def curve(t):
        return decasteljau_segment(manifold, p0, v0, p1, v1, h, m, t)

    def value_and_velocity(t):
        return jax.jvp(curve, (t,), (jnp.ones_like(t),))

    vals, vels = jax.vmap(value_and_velocity)(jnp.array([0.0, 1.0]))
    s0, s1 = (jax.tree.map(lambda x, i=i: x[i], vals) for i in (0, 1))
    ds0, ds1 = (jax.tree.map(lambda x, i=i: x[i], vels) for i in (0, 1))

    def close(a, b):
        jax.tree.map(lambda x, y: np.testing.assert_allclose(x, y, atol=1e-10), a, b)

    close(s0, p0)
    close(s1, p1)
    close(ds0, manifold.to_ambient(p0, jax.tree.map(lambda x: h * x, v0)))
    close(ds1, manifold.to_ambient(p1, jax.tree.map(lambda x: h * x, v1)))
    # real-time velocity in tangent coordinates
    close(manifold.project(p0, jax.tree.map(lambda x: x / h, ds0)), v0)
    # interior points lie on the manifold
    mid = curve(jnp.asarray(0.37))
    assert float(manifold.point_error(mid)) < 1e-12


def test_sphere_covariant_acceleration_vanishes_at_ends_for_m2():
    """With m = 2 the control points b0, b1, b2 lie on one geodesic, so the covariant
    acceleration project(s, d²s/dτ²) vanishes at τ = 0 and 1 (as for the two-step spline,
    Theorem 4.2); tolerance 1e-9. With m = 1 it does not."""
    S = Sphere(2)
    p0, v0, p1, v1 = _frames(S, 5)

    def cov_acc(m, t):
        f = lambda u: decasteljau_segment(S, p0, v0, p1, v1, 1.0, m, u)  # noqa: E731
        acc = jax.jvp(lambda u: jax.jvp(f, (u,), (1.0,))[1], (t,), (1.0,))[1]
        return S.project(f(t), acc)

    for t in (0.0, 1.0):
        np.testing.assert_allclose(cov_acc(2, jnp.asarray(t)), 0.0, atol=1e-9)
    assert float(jnp.linalg.norm(cov_acc(1, jnp.asarray(0.0)))) > 1e-3


def test_evaluation_counts():
    for m in range(1, 6):
        c = evaluation_counts(m)
        g = (2 * m + 1) * (2 * m + 2) // 2
        assert c["decasteljau"] == EvaluationCount(exp=g, log=g, geodesic=g)
        assert c["two_step"] == EvaluationCount(exp=3, log=1, geodesic=1)
        cc = evaluation_counts(m, include_control_points=True)["decasteljau"]
        assert cc.exp == g + 2 * m and cc.log == g
    with pytest.raises(ValueError, match="`m`"):
        evaluation_counts(0)


class _Counting(Manifold):
    """Euclidean(2) that counts its exp/log/geodesic/component calls (at trace time)."""

    def __init__(self):
        self.calls = {"exp": 0, "log": 0, "geodesic": 0, "component": 0}
        self.base = Euclidean(2)

    __hash__ = object.__hash__

    point_shape = property(lambda self: (2,))
    tangent_shape = property(lambda self: (2,))
    dim = property(lambda self: 2)

    def exp(self, p, v):
        self.calls["exp"] += 1
        return p + v

    def log(self, p, q):
        self.calls["log"] += 1
        return q - p

    def geodesic(self, p, q, w):
        self.calls["geodesic"] += 1
        return p + w * (q - p)

    def component(self, p, derivatives, dt):
        self.calls["component"] += 1
        return self.exp(p, dt * derivatives[0])

    def to_ambient(self, p, v):
        return v

    def project(self, p, a):
        return a

    def random_point(self, key, shape=(), dtype=None):
        return self.base.random_point(key, shape, dtype)

    def point_error(self, p):
        return jnp.zeros(())


@pytest.mark.parametrize("m", [1, 2, 3])
def test_counts_match_the_algorithms(m):
    """The counts of evaluation_counts are what the implementations actually call."""
    M = _Counting()
    p0, v0, p1, v1 = jnp.zeros(2), jnp.ones(2), jnp.ones(2), jnp.ones(2)
    decasteljau_segment(M, p0, v0, p1, v1, 1.0, m, 0.3)
    c = evaluation_counts(m, include_control_points=True)["decasteljau"]
    assert M.calls["geodesic"] == c.geodesic
    assert M.calls["exp"] == c.exp - c.geodesic  # control points; geodesics are direct here
    two_step = pytest.importorskip("jaxspline._two_step")
    M = _Counting()
    two_step.segment_point(M, smoothing(m), p0, (v0,), p1, (v1,), 1.0, 0.3)
    c2 = evaluation_counts(m)["two_step"]
    assert M.calls["geodesic"] == c2.geodesic
    assert M.calls["component"] == c2.exp - c2.geodesic  # two components, one exp each
