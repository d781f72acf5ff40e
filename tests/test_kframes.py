"""k-frames of any order on Lie groups and spheres (issue 13; manifolds/_lie.py, _sphere.py).

float64. A knot's data are the point p, the velocity ξ and its time derivatives ξ', ξ'', ...
(angular acceleration, angular jerk on SO3); the component is E(A(t)) p with A from the
Magnus recurrence. Claims and tolerances:

* At every knot, from both sides (the last knot and the left-hand limits included), on SO3
  (matrices, quaternions; spatial and body), SE3 (spatial and body) and SO3 × R^3, k = 2 and
  3 with per-knot orders 0..k, m = 3..5: ``velocity_derivative(t_i, q)`` is the data for
  q < k_i and 0 for k_i <= q < m; 1e-10 relative to max(1, |data|) per knot. The spline
  stays on the manifold (1e-12) and passes through the points (1e-12, as rotations for
  quaternions).
* Independent reference for the derivatives: nested ``jax.jvp`` in t of
  ξ = vee(Ṙ Rᵀ) (spatial) / vee(Rᵀ Ṙ) (body) on the matrix evaluation ``spline(t)``, which
  never sees the recurrence or the time jets; 1e-10 relative.
* The recurrence against the closed forms of its first terms (A = Σ c_n t^n / n!):
  c1 = ω, c2 = ω', c3 = ω'' ∓ ½[ω, ω'], c4 = ω''' ∓ [ω, ω''] (upper sign spatial); 1e-14.
* A 1-frame component is the geodesic E(t ξ) p whatever m (bitwise); k = 2 with m = 2 is
  E(t ξ + t² ξ'/2) p (the previous convention), to 1e-15.
* Edge inputs with 2- and 3-frames (zero data, identical frames, a rotation by π − 1e-9):
  values and gradients with respect to every derivative are finite, in float64 and float32.
"""

import functools
import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import MANIFOLDS, random_frames

import jaxspline as js
from jaxspline.manifolds import SO3, Euclidean, Product, Sphere
from jaxspline.manifolds._lie import MatrixLieGroup
from jaxspline.manifolds._so3 import vee3

jax.config.update("jax_enable_x64", True)

# (manifold, k, m): every group, both conventions, both SO3 representations and a product;
# k = 2 and 3 with per-knot orders 0..k; m up to 5 (one compiled program per case).
CASES = [
    ("SO3", 2, 3),
    ("SO3", 3, 5),
    ("SO3_quat", 3, 4),
    ("SO3_body", 3, 4),
    ("SE3", 3, 4),
    ("SE3_body", 2, 3),
    ("SO3xR3", 3, 3),
]


def _leaves(x):
    return [np.asarray(a) for a in jax.tree.leaves(x)]


def _knot_err(got, want):
    """Worst knot of max |got − want| / max(1, max |want|) over the leaves (rows = knots)."""
    out = 0.0
    for g, w in zip(_leaves(got), _leaves(want), strict=True):
        g, w = g.reshape(g.shape[0], -1), w.reshape(w.shape[0], -1)
        assert np.all(np.isfinite(g))
        err = np.max(np.abs(g - w), axis=1) / np.maximum(1.0, np.max(np.abs(w), axis=1))
        out = max(out, float(err.max()))
    return out


def _velocity_jet(s, t, m):
    """[ξ, ..., ξ^(m−1)] from one jet (``velocity_jet``; the last order is also checked
    against ``velocity_derivative`` in test_velocity_jet_is_velocity_derivative)."""
    return s.velocity_jet(t, m - 1)


@pytest.mark.parametrize("name,k,m", CASES)
def test_prescribed_derivatives_met_at_every_knot(name, k, m):
    man = MANIFOLDS[name]
    n = 5
    times, points, derivs = random_frames(man, 7 * k + m, n, k)
    orders = np.array([k, 1, k - 1, 0, k])  # Remark 3.3: orders vary from knot to knot
    s = js.interpolate(times, points, *derivs, m=m, manifold=man, orders=orders)

    def want(q):
        zero = jax.tree.map(jnp.zeros_like, derivs[0])
        if q >= k:
            return zero
        keep = jnp.asarray(orders > q)
        return jax.tree.map(lambda d, z: jnp.where(keep[:, None], d, z), derivs[q], zero)

    # at every knot from the right (the last knot: from the left, τ = 1)
    got = _velocity_jet(s, times, m)
    for q in range(m):
        assert _knot_err(got[q], want(q)) <= 1e-10, q
    # from the left at the interior knots: segment i−1 at τ = 1 (a one-segment spline is that
    # segment; one compiled program for all i)
    cut = lambda x, i: jax.tree.map(lambda a: a[i - 1 : i + 1], x)  # noqa: E731
    for i in range(1, n - 1):
        seg = js.interpolate(
            times[i - 1 : i + 1],
            cut(points, i),
            *[cut(d, i) for d in derivs],
            m=m,
            manifold=man,
            orders=orders[i - 1 : i + 1],
        )
        left = _velocity_jet(seg, times[i : i + 1], m)
        for q in range(m):
            w = jax.tree.map(lambda x, i=i: x[i : i + 1], want(q))
            assert _knot_err(left[q], w) <= 1e-10, (i, q)
    # through the points and on the manifold
    dense = jnp.linspace(times[0], times[-1], 41)
    factors = man.factors if isinstance(man, Product) else (man,)
    values = s(dense) if isinstance(man, Product) else (s(dense),)
    for f, x in zip(factors, values, strict=True):
        assert float(jnp.max(jax.vmap(f.point_error)(x))) <= 1e-12
    at_knots = s(times)
    for a, b in zip(jax.tree.leaves(at_knots), jax.tree.leaves(points), strict=True):
        a, b = np.asarray(a), np.asarray(b)
        if name == "SO3_quat":  # q and −q are the same rotation
            d = np.minimum(np.abs(a - b).max(-1), np.abs(a + b).max(-1))
        else:
            d = np.abs(a - b).reshape(len(b), -1).max(-1)
        assert d.max() <= 1e-12


@functools.partial(jax.jit, static_argnums=2)
def _nested_velocity(s, t, m):
    """[ξ, ξ', ..., ξ^(m−1)] at scalar t by nested jvp of the matrix evaluation."""
    spatial = s.manifold.convention == "spatial"

    def xi(x):
        r, rdot = jax.jvp(s, (x,), (jnp.ones_like(x),))
        return vee3(rdot @ r.T) if spatial else vee3(r.T @ rdot)

    out, f = [], xi
    for _ in range(m):
        out.append(f(t))
        f = (lambda g: lambda x: jax.jvp(g, (x,), (jnp.ones_like(x),))[1])(f)
    return out


@pytest.mark.parametrize("name", ["SO3", "SO3_body"])
def test_against_nested_forward_mode(name):
    man = MANIFOLDS[name]
    k, m = 3, 3
    times, points, derivs = random_frames(man, 3, 4, k)
    s = js.interpolate(times, points, *derivs, m=m, manifold=man)
    for i, t in enumerate(np.asarray(times)):
        ref = _nested_velocity(s, jnp.asarray(t), m)
        for q in range(m):
            want = derivs[q][i] if q < k else jnp.zeros(3)
            scale = max(1.0, float(jnp.max(jnp.abs(want))))
            assert float(jnp.max(jnp.abs(ref[q] - want))) <= 1e-10 * scale, (i, q)
    # and between the knots, the jets agree with nested forward mode too
    t = jnp.asarray(0.5 * (times[1] + times[2]))
    ref = _nested_velocity(s, t, m)
    got = _velocity_jet(s, t[None], m)
    for q in range(m):
        assert float(jnp.max(jnp.abs(got[q][0] - ref[q]))) <= 1e-10 * max(
            1.0, float(jnp.max(jnp.abs(ref[q])))
        ), q


@pytest.mark.parametrize("convention", ["spatial", "body"])
def test_magnus_coefficients_closed_forms(convention):
    man = SO3(convention=convention)
    rng = np.random.default_rng(5)
    w = [jnp.asarray(rng.normal(size=3)) for _ in range(4)]
    a = man.magnus_coefficients(tuple(w))
    c = [math.factorial(n + 1) * np.asarray(x) for n, x in enumerate(a)]
    sgn = 1.0 if convention == "spatial" else -1.0
    want = [w[0], w[1], w[2] - sgn * 0.5 * np.cross(w[0], w[1]), w[3] - sgn * np.cross(w[0], w[2])]
    for n in range(4):
        np.testing.assert_allclose(c[n], want[n], atol=1e-14, rtol=0)
    # the generic hat/vee bracket (SO(d), and the default of every group) is the cross product
    x, y = w[0], w[1]
    np.testing.assert_allclose(MatrixLieGroup.bracket(man, x, y), np.cross(x, y), atol=1e-15)


def test_low_orders_keep_their_components():
    """A 1-frame is the geodesic for every m, and a 2-frame with m = 2 is E(tξ + t²ξ'/2) p."""
    man = SO3()
    times, points, derivs = random_frames(man, 11, 3, 2)
    t = jnp.linspace(times[0], times[-1], 9)
    one = [
        js.interpolate(times, points, derivs[0], m=m, manifold=man).components(t) for m in (1, 2, 4)
    ]
    for other in one[1:]:
        np.testing.assert_array_equal(np.asarray(one[0][0]), np.asarray(other[0]))
    s = js.interpolate(times, points, *derivs, m=2, manifold=man)
    p, v, acc = points[0], derivs[0][0], derivs[1][0]
    dt = jnp.asarray(0.3)
    np.testing.assert_allclose(  # the same formula, up to the order of the additions
        np.asarray(man.component(p, (v, acc), dt)),
        np.asarray(man.exp(p, dt * v + 0.5 * dt * dt * acc)),
        atol=1e-15,
        rtol=0,
    )
    assert s.k == 2


def _edge_frames(dtype):
    times = jnp.array([0.0, 0.7, 1.5], dtype)
    axis = jnp.array([0.0, 0.0, 1.0], dtype)
    so3 = SO3()
    near_pi = jax.vmap(so3.group_exp)(jnp.stack([0 * axis, (np.pi - 1e-9) * axis, 0 * axis]))
    ident = jnp.broadcast_to(jnp.eye(3, dtype=dtype), (3, 3, 3))
    zero = jnp.zeros((3, 3), dtype)
    return {
        "identical frames, zero data": (times, ident, zero),
        "rotation by ~pi": (times, near_pi.astype(dtype), zero),
    }


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_edge_inputs_finite(dtype):
    """k = 3 with per-knot orders (3, 2, 3): 3- and 2-frames at the edge inputs."""
    man = SO3()

    @jax.jit
    def loss(derivs, times, points):
        s = js.interpolate(times, points, *derivs, m=3, manifold=man, orders=np.array([3, 2, 3]))
        t = jnp.concatenate([times, jnp.linspace(times[0], times[-1], 7)])
        return jnp.sum(s.velocity_derivative(t, 2) ** 2) + jnp.sum(s(t))  # jerk: the top order

    for times, points, zero in _edge_frames(dtype).values():
        derivs = (zero, zero, zero)
        val, grads = jax.value_and_grad(loss)(derivs, times, points)
        chex.assert_tree_all_finite((val, grads))


def test_product_factors_take_their_own_derivatives():
    """On SO3 × R^3 the R^3 factor's k-frame data are ordinary derivatives of the position."""
    man = Product(SO3(), Euclidean(3))
    times, points, derivs = random_frames(man, 2, 4, 3)
    s = js.interpolate(times, points, *derivs, m=3, manifold=man)
    for j in (1, 2, 3):
        got = s.derivative(times, j)[1]
        np.testing.assert_allclose(np.asarray(got), np.asarray(derivs[j - 1][1]), atol=1e-12)


def test_velocity_jet_is_velocity_derivative():
    man = MANIFOLDS["SO3"]
    times, points, derivs = random_frames(man, 11, 4, 2)
    s = js.interpolate(times, points, *derivs, m=3, manifold=man)
    t = jnp.linspace(times[0], times[-1], 9)
    jet = s.velocity_jet(t, 2)
    for q in range(3):
        np.testing.assert_allclose(
            np.asarray(jet[q]), np.asarray(s.velocity_derivative(t, q)), rtol=0, atol=1e-12
        )


# --- spheres (issue 13, item 2): ambient data, normal parts from |s| = 1 ---------------------
# Claims and tolerances (float64):
# * ambient convention, k = 2..3 with per-knot orders, m up to 4, S^2, S^3 and S^2 x R^3: at
#   every knot from both sides, ``derivative(t_i, n)`` is the data's tangential part plus the
#   normal part p·x_n = −½ Σ_{i=1}^{n−1} C(n, i) x_i·x_{n−i} for n <= k_i, and that normal part
#   with a zero tangential part for k_i < n <= m (a reference recurrence in numpy here);
#   1e-10 relative per knot. On the sphere and through the points to 1e-12.
# * nested jax.jvp of the row evaluation agrees with the jets at a knot and between knots.
# * data with the normal parts filled in give the same spline as tangential data (1e-15);
#   other normal parts are rejected.
# * covariant convention: covariant_derivative(t_i, j) = the data (j <= 3), and the spline
#   equals the ambient one of x_2 = Dv − |v|² p, x_3 = D²v − |v|² v − 3 (v·Dv) p.

SPHERE_CASES = [("S2", 2, 3), ("S3", 3, 4), ("S2xR3", 3, 3)]


def _completed(p, xs):
    """The reference recurrence: ambient derivatives with tangential parts ``xs`` at p."""
    out = []
    for n, x in enumerate(xs, start=1):
        normal = -0.5 * sum(math.comb(n, i) * (out[i - 1] @ out[n - i - 1]) for i in range(1, n))
        out.append(x - (x @ p) * p + normal * p)
    return out


def _sphere_want(points, derivs, orders, m):
    """(n, m, d + 1): the derivatives s^(1..m)(t_i) that the data prescribe."""
    points = np.asarray(points)
    rows = []
    for i, p in enumerate(points):
        xs = (
            [np.asarray(derivs[j][i]) if j < orders[i] else np.zeros_like(p) for j in range(m)]
            if len(derivs) > 0
            else []
        )
        rows.append(_completed(p, xs))
    return np.asarray(rows)


def _euclidean_want(derivs, orders, m):
    return np.asarray(
        [
            [
                np.asarray(derivs[j][i])
                if j < min(orders[i], len(derivs))
                else np.zeros_like(np.asarray(derivs[0][i]))
                for j in range(m)
            ]
            for i in range(len(orders))
        ]
    )


@pytest.mark.parametrize("name,k,m", SPHERE_CASES)
def test_sphere_prescribed_derivatives_met_at_every_knot(name, k, m):
    man = MANIFOLDS[name]
    n = 5
    times, points, derivs = random_frames(man, 3 * k + m, n, k, scale=0.7)
    orders = np.array([k, 1, k - 1, 0, k])
    s = js.interpolate(times, points, *derivs, m=m, manifold=man, orders=orders)
    product = isinstance(man, Product)
    sph_points = points[0] if product else points
    sph_derivs = [d[0] for d in derivs] if product else list(derivs)
    want = _sphere_want(sph_points, sph_derivs, orders, m)  # (n, m, d + 1)
    euc_want = _euclidean_want([d[1] for d in derivs], orders, m) if product else None

    def check(spline, t, rows):
        for j in range(1, m + 1):
            got = spline.derivative(t, j)
            sph = got[0] if product else got
            assert _knot_err(sph, want[rows, j - 1]) <= 1e-10, (j, rows)
            if product:
                assert _knot_err(got[1], euc_want[rows, j - 1]) <= 1e-10, (j, rows)

    check(s, times, slice(None))  # from the right (the last knot from the left)
    cut = lambda x, i: jax.tree.map(lambda a: a[i - 1 : i + 1], x)  # noqa: E731
    for i in range(1, n - 1):  # from the left: segment i − 1 at τ = 1
        seg = js.interpolate(
            times[i - 1 : i + 1],
            cut(points, i),
            *[cut(d, i) for d in derivs],
            m=m,
            manifold=man,
            orders=orders[i - 1 : i + 1],
        )
        check(seg, times[i : i + 1], slice(i, i + 1))
    dense = jnp.linspace(times[0], times[-1], 41)
    on = s(dense)[0] if product else s(dense)
    assert float(jnp.max(jnp.abs(jnp.linalg.norm(on, axis=-1) - 1.0))) <= 1e-12
    at = s(times)[0] if product else s(times)
    assert float(jnp.max(jnp.abs(at - sph_points))) <= 1e-12


@functools.partial(jax.jit, static_argnums=2)
def _nested_ambient(s, t, order):
    """[s, s', ..., s^(order)] at scalar t by nested jvp of the row evaluation."""
    out, f = [], lambda x: s(x, layout="rows")
    for _ in range(order + 1):
        out.append(f(t))
        f = (lambda g: lambda x: jax.jvp(g, (x,), (jnp.ones_like(x),))[1])(f)
    return out


def test_sphere_against_nested_forward_mode():
    man = MANIFOLDS["S2"]
    times, points, derivs = random_frames(man, 8, 4, 3, scale=0.7)
    s = js.interpolate(times, points, *derivs, m=3, manifold=man)
    for t in (times[1], 0.4 * times[1] + 0.6 * times[2]):
        ref = _nested_ambient(s, jnp.asarray(t), 3)
        for j in range(1, 4):
            got = s.derivative(jnp.asarray(t)[None], j)[0]
            scale = max(1.0, float(jnp.max(jnp.abs(ref[j]))))
            assert float(jnp.max(jnp.abs(got - ref[j]))) <= 1e-10 * scale, j


def test_sphere_normal_parts_completed_or_rejected():
    man = MANIFOLDS["S2"]
    times, points, derivs = random_frames(man, 4, 4, 2, scale=0.7)
    full = jax.vmap(lambda p, v, a: man.ambient_jet(p, (v, a))[1])(points, *derivs)
    t = jnp.linspace(times[0], times[-1], 17)
    tangential = js.interpolate(times, points, *derivs, m=2, manifold=man)
    completed = js.interpolate(times, points, derivs[0], full, m=2, manifold=man)
    np.testing.assert_allclose(
        np.asarray(completed(t)), np.asarray(tangential(t)), atol=1e-15, rtol=0
    )
    normal = -np.sum(np.asarray(derivs[0]) ** 2, axis=1)  # p·x_2 = −|v|²
    np.testing.assert_allclose(np.sum(np.asarray(full * points), axis=1), normal, atol=1e-14)
    bad = full.at[2].add(0.2 * points[2])  # knot 2: a normal part |s| = 1 does not allow
    with pytest.raises(ValueError, match=r"frame data of the manifold \(knot 2\)"):
        js.interpolate(times, points, derivs[0], bad, m=2, manifold=man)


def test_sphere_covariant_convention():
    amb, cov = MANIFOLDS["S2"], Sphere(2, convention="covariant")
    times, points, derivs = random_frames(amb, 6, 4, 3, scale=0.7)
    s = js.interpolate(times, points, *derivs, m=3, manifold=cov)
    for j in (1, 2, 3):
        got = s.covariant_derivative(times, j)
        assert _knot_err(got, derivs[j - 1]) <= 1e-10, j
    p, (v, dv, d2v) = np.asarray(points), [np.asarray(d) for d in derivs]
    sq = np.sum(v * v, axis=1, keepdims=True)
    x2 = dv - sq * p
    x3 = d2v - sq * v - 3.0 * np.sum(v * dv, axis=1, keepdims=True) * p
    ambient = js.interpolate(
        times, points, derivs[0], jnp.asarray(x2), jnp.asarray(x3), m=3, manifold=amb
    )
    t = jnp.linspace(times[0], times[-1], 17)
    np.testing.assert_allclose(np.asarray(s(t)), np.asarray(ambient(t)), atol=1e-14, rtol=0)
    with pytest.raises(ValueError, match="up to order 3"):
        js.interpolate(times, points, *derivs, derivs[0], m=4, manifold=cov)


def test_sphere_estimated_derivatives_converge():
    """estimate_derivatives(order=3) on a sphere curve with known derivatives: the tangential
    parts of the ambient data at interior knots, and in the covariant convention D ṡ."""

    def curve(x):
        a = 0.3 * x + 0.2 * x**2
        return jnp.stack([jnp.cos(x) * jnp.cos(a), jnp.sin(x) * jnp.cos(a), jnp.sin(a)])

    jets = [curve]
    for _ in range(3):
        jets.append(jax.jacfwd(jets[-1]))
    errs = []
    for h in (0.05, 0.025):
        t = jnp.arange(0.0, 1.0 + h / 2, h)
        pts = jax.vmap(curve)(t)
        est = js.estimate_derivatives(t, pts, MANIFOLDS["S2"], order=3)
        inner = slice(2, -2)
        err = []
        for j in (1, 2, 3):
            exact = jax.vmap(jets[j])(t)
            tangential = exact - jnp.sum(exact * pts, axis=1, keepdims=True) * pts
            err.append(float(jnp.max(jnp.abs(est[j - 1] - tangential)[inner])))
        cov = js.estimate_derivatives(t, pts, Sphere(2, convention="covariant"), order=2)
        exact2 = jax.vmap(jets[2])(t)
        dv = exact2 - jnp.sum(exact2 * pts, axis=1, keepdims=True) * pts  # D ṡ = tan(s̈)
        err.append(float(jnp.max(jnp.abs(cov[1] - dv)[inner])))
        errs.append(err)
    for coarse, fine in zip(errs[0], errs[1], strict=True):
        assert fine < 0.35 * coarse  # at least O(h^2): 0.25 in the limit (jerks, 5 points)
    assert max(errs[1]) <= 2e-3  # the jerk; velocities and accelerations are O(h^4), ~1e-7


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_sphere_edge_inputs_finite(dtype):
    """3-frames (orders 3, 2, 3) at zero data, identical points and antipodal neighbours."""
    man = MANIFOLDS["S2"]
    times = jnp.array([0.0, 0.7, 1.5], dtype)
    e = jnp.array([1.0, 0.0, 0.0], dtype)
    cases = {
        "identical points": jnp.stack([e, e, e]),
        "antipodal neighbours": jnp.stack([e, -e, e]),
    }

    @jax.jit
    def loss(derivs, times, points):
        s = js.interpolate(times, points, *derivs, m=3, manifold=man, orders=np.array([3, 2, 3]))
        t = jnp.concatenate([times, jnp.linspace(times[0], times[-1], 7)])
        return jnp.sum(s.derivative(t, 3) ** 2) + jnp.sum(s(t))

    zero = jnp.zeros((3, 3), dtype)
    for points in cases.values():
        for derivs in (
            (zero, zero, zero),
            (zero, jnp.broadcast_to(jnp.array([0.0, 1.0, 0.0], dtype), (3, 3)), zero),
        ):
            val, grads = jax.value_and_grad(loss)(derivs, times, points)
            chex.assert_tree_all_finite((val, grads))


def test_sphere_tune_free_accelerations():
    """With the points and velocities fixed, free accelerations lower the jerk energy."""
    man = MANIFOLDS["S2"]
    times, points, derivs = random_frames(man, 9, 5, 2, scale=0.5)
    s = js.interpolate(times, points, *derivs, m=3, manifold=man)
    tuned, info = js.tune(s, "jerk", free=("accelerations",), steps=20)
    before, after = float(js.energy(s, 3)), float(js.energy(tuned, 3))
    assert np.isfinite(after) and after < 0.9 * before
    np.testing.assert_allclose(np.asarray(tuned(times)), np.asarray(points), atol=1e-12)


def test_so3_component_against_mpmath():
    """A 3-frame component on SO3 is expm(hat A(dt)) p with A = dt ω + dt² ω'/2 +
    dt³ (ω'' − ½ ω × ω')/6 (the issue's closed form of the Magnus coefficients), evaluated here
    in 40-digit mpmath (Rodrigues, tests/_mpref.py); and the spatial angular velocity of that
    mpmath curve has the derivatives ω, ω', ω'' at dt = 0 (mpmath's numerical derivatives of
    vee(Ṙ Rᵀ)). float64 component to 1e-14."""
    import mpmath as mp
    from _mpref import _mat, _so3_exp, _to_np, _vec

    man = SO3()
    rng = np.random.default_rng(13)
    p = man.group_exp(jnp.asarray(rng.normal(size=3)))
    w = [rng.normal(size=3) for _ in range(3)]

    def curve(t):
        o, o1, o2 = (_vec(x) for x in w)
        cross = mp.matrix(
            [o[1] * o1[2] - o[2] * o1[1], o[2] * o1[0] - o[0] * o1[2], o[0] * o1[1] - o[1] * o1[0]]
        )
        a = t * o + (t**2 / 2) * o1 + (t**3 / 6) * (o2 - cross / 2)
        return _so3_exp(a) * _mat(p)

    for dt in (0.3, -0.7, 1.3):
        got = man.component(p, tuple(jnp.asarray(x) for x in w), jnp.asarray(dt))
        np.testing.assert_allclose(np.asarray(got), _to_np(curve(mp.mpf(dt))), atol=1e-14, rtol=0)

    def omega(t, i):  # the i-th component of vee(Ṙ Rᵀ) at t
        r = curve(t)
        rdot = mp.matrix(3, 3)
        for a in range(3):
            for b in range(3):
                rdot[a, b] = mp.diff(lambda x, a=a, b=b: curve(x)[a, b], t)
        x = rdot * r.T
        return [x[2, 1], x[0, 2], x[1, 0]][i]

    mp.mp.dps = 40
    for q in range(3):
        got = [float(mp.diff(lambda t, i=i: omega(t, i), mp.mpf(0), q)) for i in range(3)]
        np.testing.assert_allclose(got, w[q], atol=1e-12, rtol=0)
