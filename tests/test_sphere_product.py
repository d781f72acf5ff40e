"""Tests of Sphere(d) and Product(...).

Tolerances: accuracy claims are float64 (1e-12 for closed forms and round trips at generic
points, 1e-9 for second derivatives), float32 tests are robustness claims (finite values and
gradients everywhere; accuracy 1e-5 where stated). Edge inputs are batched and vmapped under
one jit per dtype to keep compile counts low.
"""

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads
from scipy.spatial import geometric_slerp

from jaxspline.manifolds import Euclidean, Product, Sphere

S2 = Sphere(2)


def _generic_pairs(n=16, d=2, seed=0, max_angle=3.0):
    """Pairs (p, q = exp(p, v)) with ‖v‖ uniform in (0.05, max_angle)."""
    S = Sphere(d)
    kp, kv, kr = jax.random.split(jax.random.PRNGKey(seed), 3)
    p = S.random_point(kp, (n,))
    v = jax.vmap(S.random_tangent)(jax.random.split(kv, n), p)
    r = jax.random.uniform(kr, (n,), minval=0.05, maxval=max_angle)
    v = v / jnp.linalg.norm(v, axis=-1, keepdims=True) * r[:, None]
    return p, v


# --- construction ------------------------------------------------------------------------------


def test_sphere_is_static_config():
    assert Sphere(2) == Sphere(2) and hash(Sphere(2)) == hash(Sphere(2))
    assert Sphere(2) != Sphere(3)
    assert S2.point_shape == (3,) and S2.tangent_shape == (3,) and S2.dim == 2
    assert S2.max_order >= 10**6 and Sphere(2, convention="covariant").max_order == 3
    assert repr(S2) == "Sphere(d=2)" and Sphere(2) != Sphere(2, convention="covariant")
    assert repr(Sphere(2, "covariant")) == "Sphere(d=2, convention='covariant')"
    with pytest.raises(ValueError, match="`convention`"):
        Sphere(2, convention="intrinsic")
    with pytest.raises(ValueError, match="`d`"):
        Sphere(0)
    with pytest.raises(ValueError, match="`d`"):
        Sphere(2.0)
    with pytest.raises(AttributeError):
        S2.d = 3


# --- accuracy at generic points (float64) ------------------------------------------------------


@pytest.mark.parametrize("d", [1, 2, 5])
def test_exp_log_round_trip(d):
    S = Sphere(d)
    p, v = _generic_pairs(d=d, seed=d)
    q = jax.vmap(S.exp)(p, v)
    np.testing.assert_allclose(jnp.linalg.norm(q, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(jax.vmap(S.log)(p, q), v, atol=1e-12)
    np.testing.assert_allclose(jax.vmap(S.exp)(p, jax.vmap(S.log)(p, q)), q, atol=1e-13)
    # log is tangent and its norm is the angle.
    lg = jax.vmap(S.log)(p, q)
    np.testing.assert_allclose(jnp.sum(lg * p, -1), 0.0, atol=1e-14)
    ang = np.arccos(np.clip(np.sum(np.asarray(p) * np.asarray(q), -1), -1, 1))
    np.testing.assert_allclose(jnp.linalg.norm(lg, axis=-1), ang, atol=1e-12)


def test_exp_matches_eq29():
    p, v = _generic_pairs(seed=3, max_angle=9.0)  # also ‖v‖ > 2π
    p, v = np.asarray(p), np.asarray(v)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    ref = np.cos(n) * p + np.sin(n) / n * v
    np.testing.assert_allclose(jax.vmap(S2.exp)(p, v), ref, atol=1e-14)


def test_geodesic_matches_eq30_and_scipy():
    p, v = _generic_pairs(seed=4)
    q = jax.vmap(S2.exp)(p, v)
    ws = np.array([0.0, 0.1, 0.25, 0.5, 0.9, 1.0])
    ours = jax.vmap(lambda a, b: jax.vmap(lambda w: S2.geodesic(a, b, w))(ws))(p, q)
    for i in range(p.shape[0]):
        a, b = np.asarray(p[i]), np.asarray(q[i])
        th = np.arccos(np.clip(a @ b, -1, 1))
        eq30 = (np.sin((1 - ws) * th)[:, None] * a + np.sin(ws * th)[:, None] * b) / np.sin(th)
        np.testing.assert_allclose(ours[i], eq30, atol=1e-12)
        np.testing.assert_allclose(ours[i], geometric_slerp(a, b, ws), atol=1e-12)
    # geodesic(p, q, w) = exp(p, w log(p, q)), also extrapolating (w outside [0, 1]).
    for w in (0.3, -0.4, 1.7):
        via_exp = jax.vmap(lambda a, b, w=w: S2.exp(a, w * S2.log(a, b)))(p, q)
        np.testing.assert_allclose(
            jax.vmap(lambda a, b, w=w: S2.geodesic(a, b, w))(p, q), via_exp, atol=1e-12
        )


def test_blend_is_the_geodesic_of_unit_points():
    """Sphere.blend (the two-step engine's geodesic, which skips normalising p and q) equals
    geodesic on unit points, near-antipodal and antipodal ones included, and in a product;
    off the sphere only geodesic normalises (its documented promise)."""
    p, v = _generic_pairs(seed=11, max_angle=3.1)
    q = jax.vmap(S2.exp)(p, v)
    q = q.at[0].set(-p[0])  # the cut locus
    ws = jnp.array([0.0, 0.3, 0.5, 1.0, 1.4])
    both = lambda f: jax.vmap(lambda a, b: jax.vmap(lambda w: f(a, b, w))(ws))(p, q)  # noqa: E731
    np.testing.assert_allclose(both(S2.blend), both(S2.geodesic), rtol=0, atol=1e-15)
    prod = Product(Sphere(2), Euclidean(3))
    x = jnp.ones((p.shape[0], 3))
    np.testing.assert_allclose(
        jax.vmap(lambda a, b: prod.blend((a, x[0]), (b, 2 * x[0]), 0.3)[0])(p, q),
        jax.vmap(lambda a, b: S2.geodesic(a, b, 0.3))(p, q),
        rtol=0,
        atol=1e-15,
    )
    off = jax.vmap(lambda a, b: S2.geodesic(2.0 * a, 0.5 * b, 0.3))(p, q)
    np.testing.assert_allclose(off, jax.vmap(lambda a, b: S2.geodesic(a, b, 0.3))(p, q), atol=1e-15)


def test_check_grads_generic():
    """check_grads (order 1, fwd and rev; f64 default tolerances) at generic points and at the
    removable singularities v = 0 and p = q, where the maps are smooth."""
    p, v = _generic_pairs(n=2, seed=5)
    p0, v0, p1 = p[0], v[0], p[1]
    q0 = S2.exp(p0, v0)
    check_grads(S2.exp, (p0, v0), order=1, modes=("fwd", "rev"))
    check_grads(S2.log, (p0, q0), order=1, modes=("fwd", "rev"))
    check_grads(S2.log, (p0, p1), order=1, modes=("fwd", "rev"))
    check_grads(S2.geodesic, (p0, q0, 0.3), order=1, modes=("fwd", "rev"))
    check_grads(S2.exp, (p0, jnp.zeros(3)), order=1, modes=("fwd", "rev"))
    check_grads(S2.log, (p0, p0), order=1, modes=("fwd", "rev"))
    check_grads(S2.geodesic, (p0, p0, 0.3), order=1, modes=("fwd", "rev"))


# --- derivatives along geodesics: exact through every Taylor switch --------------------------


def _second_derivative(f, x):
    return jax.jvp(lambda y: jax.jvp(f, (y,), (jnp.ones_like(y),))[1], (x,), (jnp.ones_like(x),))


@pytest.mark.parametrize(
    "dtype, tol, ts",
    [
        (jnp.float64, 1e-10, [0.0, 1e-12, 1e-8, 1e-3, 9.99e-3, 1.001e-2, 0.1, 1.0, 3.0, 7.0]),
        (jnp.float32, 2e-5, [0.0, 1e-8, 1e-3, 0.149, 0.151, 0.5, 1.0, 3.0]),
    ],
)
def test_exp_curve_derivatives(dtype, tol, ts):
    """c(t) = exp(p, t v) with ‖v‖ = 1: c(t) = cos t p + sin t v, c' = −sin t p + cos t v,
    c'' = −c. Checked at t straddling the Taylor switches (θ = 1e-2 in f64, 0.15 in f32) and
    at t = 0 exactly, where a norm-based formula would give c''(0) = 0."""
    p = jnp.array([0.6, 0.0, 0.8], dtype)
    v = jnp.array([0.0, 1.0, 0.0], dtype)
    ts = jnp.asarray(ts, dtype)

    def derivs(t):
        c = lambda s: S2.exp(p, s * v)  # noqa: E731
        (c1, c2) = _second_derivative(c, t)
        return c(t), c1, c2

    c0, c1, c2 = jax.jit(jax.vmap(derivs))(ts)
    assert c0.dtype == dtype
    ref0 = jnp.cos(ts)[:, None] * p + jnp.sin(ts)[:, None] * v
    ref1 = -jnp.sin(ts)[:, None] * p + jnp.cos(ts)[:, None] * v
    np.testing.assert_allclose(c0, ref0, atol=tol)
    np.testing.assert_allclose(c1, ref1, atol=tol)
    np.testing.assert_allclose(c2, -ref0, atol=tol)


@pytest.mark.parametrize(
    "dtype, tol, thetas",
    [
        (jnp.float64, 1e-9, [0.0, 1e-9, 1e-4, 9.99e-3, 1.001e-2, 0.5, 1.5, 3.0, 3.1]),
        (jnp.float32, 1e-4, [0.0, 1e-4, 0.149, 0.151, 0.5, 1.5, 3.0]),
    ],
)
def test_geodesic_curve_derivatives(dtype, tol, thetas):
    """y(w) = geodesic(p, q, w) with angle θ: y'(0) = log(p, q), ‖y'‖ = θ, y'' = −θ² y,
    at every w in [0, 1], including θ = 0 (p = q) exactly."""
    p = jnp.array([1.0, 0.0, 0.0], dtype)
    e = jnp.array([0.0, 0.6, 0.8], dtype)
    thetas = jnp.asarray(thetas, dtype)
    ws = jnp.asarray([0.0, 0.3, 1.0], dtype)

    def per_theta(th):
        q = jnp.cos(th) * p + jnp.sin(th) * e

        def per_w(w):
            y = lambda s: S2.geodesic(p, q, s)  # noqa: E731
            y1, y2 = _second_derivative(y, w)
            return y(w), y1, y2

        return jax.vmap(per_w)(ws), S2.log(p, q)

    (y0, y1, y2), lg = jax.jit(jax.vmap(per_theta))(thetas)
    th = thetas[:, None, None]
    w = ws[None, :, None]
    np.testing.assert_allclose(y0, jnp.cos(w * th) * p + jnp.sin(w * th) * e, atol=tol)
    np.testing.assert_allclose(y1, th * (-jnp.sin(w * th) * p + jnp.cos(w * th) * e), atol=tol)
    np.testing.assert_allclose(y2, -(th**2) * y0, atol=tol)
    np.testing.assert_allclose(lg, thetas[:, None] * e, atol=tol)


def test_second_derivatives_in_q_at_p_equals_q():
    """The Hessian of geodesic/log in q is finite at p = q and continuous there (compared with
    q one 1e-5 step away: differences O(1e-5))."""
    p = jnp.array([0.0, 0.6, 0.8])
    near = S2.exp(p, jnp.array([1e-5, 0.0, 0.0]))
    hess = jax.jacfwd(jax.jacfwd(lambda q: S2.geodesic(p, q, 0.3)))
    hess_log = jax.jacfwd(jax.jacfwd(lambda q: S2.log(p, q)))
    h0, h1 = hess(p), hess(near)
    chex.assert_tree_all_finite((h0, h1))
    np.testing.assert_allclose(h0, h1, atol=1e-4)
    l0, l1 = hess_log(p), hess_log(near)
    chex.assert_tree_all_finite((l0, l1))
    np.testing.assert_allclose(l0, l1, atol=1e-4)


# --- edge inputs: finite values AND gradients, in float64 and float32 --------------------------


def _edge_pairs():
    """Pairs (p, q) (float64 numpy) covering every singular or ill-conditioned case."""
    rng = np.random.default_rng(0)
    g = rng.normal(size=3)
    g /= np.linalg.norm(g)
    t = np.cross(g, rng.normal(size=3))
    t /= np.linalg.norm(t)
    e0, e1 = np.eye(3)[0], np.eye(3)[1]

    def near(p, step, direction):
        return np.cos(step) * p + np.sin(step) * direction

    def anti(p, dist, direction):  # ‖p + q‖ ≈ dist
        return near(-p, dist, direction)

    pairs = {
        "p = q": (g, g),
        "p = q axis": (e0, e0),
        "1e-7 apart": (g, near(g, 1e-7, t)),
        "1e-12 apart": (g, near(g, 1e-12, t)),
        "generic": (g, near(g, 1.3, t)),
        "right angle": (e0, e1),
        "antipodal": (g, -g),
        "antipodal axis": (e0, -e0),
        "antipodal 1e-9": (g, anti(g, 1e-9, t)),
        "antipodal 1e-5": (g, anti(g, 1e-5, t)),
        "antipodal 1e-2": (g, anti(g, 1e-2, t)),
        "dot = 1 + 1e-7": (g, g * (1 + 1e-7)),
        "dot = -(1 + 1e-7)": (g, -g * (1 + 1e-7)),
        "off-sphere 1e-7": (g * (1 - 1e-7), near(g, 0.5, t) * (1 + 1e-7)),
    }
    names = list(pairs)
    P = np.stack([pairs[k][0] for k in names])
    Q = np.stack([pairs[k][1] for k in names])
    return names, P, Q


def _edge_outputs(P, Q):
    ws = jnp.asarray([0.0, 0.5, 1.0], P.dtype)

    def one(p, q):
        geo = jax.vmap(lambda w: S2.geodesic(p, q, w))(ws)
        lg = S2.log(p, q)
        jac_log = jax.jacfwd(S2.log, argnums=(0, 1))(p, q)
        jac_geo = jax.jacfwd(S2.geodesic, argnums=(0, 1, 2))(p, q, ws[1])
        grad_geo = jax.grad(lambda a, b, w: jnp.sum(S2.geodesic(a, b, w) ** 3), (0, 1, 2))(
            p, q, ws[1]
        )
        grad_log = jax.grad(lambda a, b: jnp.sum(jnp.sin(S2.log(a, b))), (0, 1))(p, q)
        hess_geo = jax.jacfwd(jax.jacrev(lambda w: S2.geodesic(p, q, w)))(ws[1])
        return geo, lg, (jac_log, jac_geo, grad_geo, grad_log, hess_geo)

    return jax.jit(jax.vmap(one))(P, Q)


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_edge_inputs_finite(dtype):
    names, P, Q = _edge_pairs()
    P, Q = jnp.asarray(P, dtype), jnp.asarray(Q, dtype)
    geo, lg, grads = _edge_outputs(P, Q)
    assert geo.dtype == dtype and lg.dtype == dtype
    tol = 1e-14 if dtype == jnp.float64 else 1e-6
    for i, name in enumerate(names):
        chex.assert_tree_all_finite((geo[i], lg[i]))
        chex.assert_tree_all_finite(jax.tree.map(lambda x, i=i: x[i], grads))
        np.testing.assert_allclose(jnp.linalg.norm(geo[i], axis=-1), 1.0, atol=tol, err_msg=name)
        # Endpoints are exact (to rounding), on the cut locus too; inputs are normalised.
        p_hat = P[i] / jnp.linalg.norm(P[i])
        q_hat = Q[i] / jnp.linalg.norm(Q[i])
        np.testing.assert_allclose(geo[i, 0], p_hat, atol=4 * tol, err_msg=name)
        np.testing.assert_allclose(geo[i, 2], q_hat, atol=4 * tol, err_msg=name)
        # log is tangent at p and no longer than π.
        assert abs(float(jnp.dot(lg[i], p_hat))) < 10 * tol * max(1.0, float(jnp.pi)), name
        assert float(jnp.linalg.norm(lg[i])) <= math.pi * (1 + 4 * tol), name


def test_edge_inputs_f32_matches_f64():
    """float32 values agree with float64 to 2e-6 / min(1, ‖p + q‖) (the conditioning of the
    geodesic grows like 1/‖p + q‖ towards the antipode), except inside the f32 cut tolerance."""
    names, P, Q = _edge_pairs()
    g64, l64, _ = _edge_outputs(jnp.asarray(P), jnp.asarray(Q))
    g32, l32, _ = _edge_outputs(jnp.asarray(P, jnp.float32), jnp.asarray(Q, jnp.float32))
    # Near the antipode the two dtypes follow different branches (tolerance 1e-7 vs 1e-3),
    # which is the documented policy; everywhere else they must agree.
    skip = {"antipodal 1e-9", "antipodal 1e-5"}
    for i, name in enumerate(names):
        if name in skip:
            continue
        b = float(np.linalg.norm(P[i] + Q[i]))
        atol = 2e-6 / min(1.0, b) if b > 1e-3 else 2e-6  # both dtypes on the cut branch
        np.testing.assert_allclose(g32[i], g64[i], atol=atol, err_msg=name)
        np.testing.assert_allclose(l32[i], l64[i], atol=atol, err_msg=name)


def test_exp_edge_inputs():
    """exp at v = 0 gives p with Jacobian identity on T_p; tiny, π, 2π and huge ‖v‖ finite."""
    p = jnp.array([0.0, 0.6, 0.8])
    t = jnp.array([1.0, 0.0, 0.0])
    scales = jnp.array([0.0, 1e-300, 1e-12, 1e-7, math.pi, 2 * math.pi, 1e3])
    for dtype in (jnp.float64, jnp.float32):
        pp, tt, ss = p.astype(dtype), t.astype(dtype), scales.astype(dtype)

        def one(s, pp=pp, tt=tt):
            v = s * tt
            return S2.exp(pp, v), jax.jacfwd(S2.exp, argnums=(0, 1))(pp, v)

        out, (jp, jv) = jax.jit(jax.vmap(one))(ss)
        chex.assert_tree_all_finite((out, jp, jv))
        np.testing.assert_allclose(jnp.linalg.norm(out, axis=-1), 1.0, atol=1e-6)
        np.testing.assert_allclose(out[0], pp, atol=0)
        np.testing.assert_allclose(jv[0] @ tt, tt, atol=1e-7)  # d exp(p, ·) at 0 = id on T_p
    np.testing.assert_allclose(S2.exp(p, math.pi * t), -p, atol=1e-15)


@pytest.mark.parametrize("delta", [1e-3, 1e-5, 1e-6, 1e-7])
def test_f32_small_angles_are_accurate(delta):
    """float32 p = e0, q = (1, δ, 0): p·q rounds to 1 (arccos would give 0), yet the angle is
    δ to 1e-6 relative (Kahan's 2 atan2(‖q − p‖, ‖q + p‖))."""
    p = jnp.array([1.0, 0.0, 0.0], jnp.float32)
    q = jnp.array([1.0, delta, 0.0], jnp.float32)
    lg = S2.log(p, q)
    expected = math.atan(delta)
    np.testing.assert_allclose(float(jnp.linalg.norm(lg)), expected, rtol=1e-6)
    mid = S2.geodesic(p, q, 0.5)
    np.testing.assert_allclose(float(mid[1]), math.sin(expected / 2), rtol=1e-6)


# --- the cut-locus policy ------------------------------------------------------------------------


def test_cut_locus_exact_antipodes_axis():
    """p = e0: the least-aligned axis is e1 (first of the ties), so log(e0, −e0) = π e1 and the
    midpoint is e1; for p = e2 it is e0."""
    e = jnp.eye(3)
    np.testing.assert_allclose(S2.log(e[0], -e[0]), math.pi * e[1], atol=1e-15)
    np.testing.assert_allclose(S2.geodesic(e[0], -e[0], 0.5), e[1], atol=1e-15)
    np.testing.assert_allclose(S2.log(e[2], -e[2]), math.pi * e[0], atol=1e-15)
    np.testing.assert_allclose(S2.geodesic(e[0], -e[0], 1.0), -e[0], atol=1e-15)


def test_cut_locus_policy_generic_and_deterministic():
    p = jnp.array([0.48, -0.6, 0.64])  # least aligned with axis 0
    e = jnp.array([1.0, 0.0, 0.0]) - 0.48 * p
    e = e / jnp.linalg.norm(e)
    for q in (-p, S2.exp(-p, 1e-9 * e), S2.exp(-p, 5e-8 * jnp.cross(p, e))):
        lg = S2.log(p, q)
        np.testing.assert_allclose(lg / jnp.linalg.norm(lg), e, atol=1e-15)
        np.testing.assert_allclose(jnp.linalg.norm(lg), math.pi, atol=1e-7)
        np.testing.assert_allclose(S2.exp(p, lg), q, atol=2 * float(jnp.linalg.norm(p + q)) + 1e-15)
        ws = jnp.linspace(0.0, 1.0, 9)
        path = jax.vmap(lambda w, q=q: S2.geodesic(p, q, w))(ws)
        np.testing.assert_allclose(path[0], p, atol=1e-15)
        np.testing.assert_allclose(path[-1], q, atol=1e-15)
        # the path follows the great circle through p and e(p), to within ‖p + q‖.
        ref = jnp.cos(jnp.pi * ws)[:, None] * p + jnp.sin(jnp.pi * ws)[:, None] * e
        np.testing.assert_allclose(path, ref, atol=2e-7)
        # the midpoint against the closed-form great circle (an independent reference)
        np.testing.assert_allclose(S2.geodesic(p, q, 0.5), ref[4], atol=2e-7)
        np.testing.assert_allclose(jax.jit(S2.geodesic)(p, q, 0.5), path[4], atol=1e-15)


def test_cut_locus_thresholds():
    """‖p + q‖ = 1e-8 is on the cut branch in f64 and 1e-6 is not (the true direction is used);
    in f32 the threshold is 1e-3."""
    p = jnp.array([0.48, -0.6, 0.64])
    e_policy = jnp.array([1.0, 0.0, 0.0]) - 0.48 * p
    e_policy = e_policy / jnp.linalg.norm(e_policy)
    u = jnp.cross(p, e_policy)  # a direction orthogonal to the policy's
    for dist, on_cut in ((1e-8, True), (1e-6, False), (1e-2, False)):
        q = S2.exp(-p, dist * u)  # ‖p + q‖ ≈ dist; seen from p, q lies in direction u
        direction = S2.log(p, q) / math.pi
        expected = e_policy if on_cut else u
        np.testing.assert_allclose(direction, expected, atol=max(2 * dist, 1e-8))
    p32 = p.astype(jnp.float32)
    for dist, on_cut in ((1e-4, True), (1e-2, False)):
        q = S2.exp(-p32, dist * u.astype(jnp.float32))
        direction = S2.log(p32, q) / math.pi
        expected = e_policy if on_cut else u
        np.testing.assert_allclose(direction, expected, atol=2 * dist + 1e-3)


# --- projection, sampling, checks ---------------------------------------------------------------


def test_project_to_ambient_consistency():
    key = jax.random.PRNGKey(7)
    k1, k2, k3 = jax.random.split(key, 3)
    p = S2.random_point(k1, (32,))
    v = jax.vmap(S2.random_tangent)(jax.random.split(k2, 32), p)
    a = jax.random.normal(k3, (32, 3))
    np.testing.assert_allclose(
        jax.vmap(S2.project)(p, jax.vmap(S2.to_ambient)(p, v)), v, atol=1e-15
    )
    pa = jax.vmap(S2.project)(p, a)
    np.testing.assert_allclose(jax.vmap(S2.project)(p, pa), pa, atol=1e-15)
    np.testing.assert_allclose(jax.vmap(S2.tangent_error)(p, pa), 0.0, atol=1e-15)
    np.testing.assert_allclose(a - pa, jnp.sum(a * p, -1, keepdims=True) * p, atol=1e-15)
    np.testing.assert_allclose(jax.vmap(S2.tangent_error)(p, v), 0.0, atol=1e-15)
    np.testing.assert_allclose(jax.vmap(S2.point_error)(p), 0.0, atol=1e-15)
    np.testing.assert_allclose(jax.vmap(S2.inner)(p, v, pa), jnp.sum(v * pa, -1), atol=1e-15)
    assert bool(jnp.all(jax.vmap(S2.check_point)(p)))
    assert not bool(S2.check_point(1.001 * p[0]))
    np.testing.assert_allclose(S2.point_error(2.0 * p[0]), 1.0, atol=1e-15)
    np.testing.assert_allclose(S2.tangent_error(p[0], p[0]), 1.0, atol=1e-15)


def test_random_point_uniform():
    """Mean ≈ 0 and second moment ≈ I/3 over 20000 samples (tolerance 0.02 ≈ 5σ)."""
    x = S2.random_point(jax.random.PRNGKey(1), (20000,))
    assert x.shape == (20000, 3) and x.dtype == jnp.float64
    np.testing.assert_allclose(jnp.mean(x, 0), 0.0, atol=0.02)
    np.testing.assert_allclose(x.T @ x / x.shape[0], np.eye(3) / 3, atol=0.02)
    x32 = Sphere(4).random_point(jax.random.PRNGKey(2), (5, 2), dtype=jnp.float32)
    assert x32.shape == (5, 2, 5) and x32.dtype == jnp.float32
    np.testing.assert_allclose(jnp.linalg.norm(x32, axis=-1), 1.0, atol=1e-6)


def test_component_is_eq32():
    p, v = _generic_pairs(n=1, seed=9)
    p, v = p[0], v[0]
    for dt in (0.7, -0.4, 0.0):
        n = jnp.linalg.norm(v)
        ref = jnp.cos(dt * n) * p + jnp.sin(dt * n) / n * v
        np.testing.assert_allclose(S2.component(p, (v,), dt), ref, atol=1e-14)
    # k >= 2 (tests/test_kframes.py): the normalised Taylor polynomial of the completed jet,
    # p + dt v + dt² x_2 / 2 with x_2 = a − |v|² p for a tangential a
    a = S2.project(p, jnp.array([0.3, -0.2, 0.5]))
    for dt in (0.7, -0.4):
        q = p + dt * v + 0.5 * dt * dt * (a - jnp.dot(v, v) * p)
        np.testing.assert_allclose(S2.component(p, (v, a), dt), q / jnp.linalg.norm(q), atol=1e-15)


# --- Product ---------------------------------------------------------------------------------

PROD = Product(Sphere(2), Euclidean(3))


def _product_data(seed=0, n=8):
    kp, kv, kq = jax.random.split(jax.random.PRNGKey(seed), 3)
    p = PROD.random_point(kp, (n,))
    v = jax.vmap(PROD.random_tangent)(jax.random.split(kv, n), p)
    q = PROD.random_point(kq, (n,))
    return p, v, q


def test_product_static_config_and_shapes():
    assert PROD == Product(Sphere(2), Euclidean(3)) and hash(PROD) == hash(
        Product(Sphere(2), Euclidean(3))
    )
    assert PROD != Product(Euclidean(3), Sphere(2))
    assert PROD.point_shape == ((3,), (3,)) and PROD.tangent_shape == ((3,), (3,))
    assert PROD.dim == 5 and PROD.max_order >= 10**6
    assert Product(Sphere(2, "covariant"), Euclidean(3)).max_order == 3
    assert Product(Euclidean(2), Euclidean(1)).max_order == Euclidean.max_order
    assert repr(PROD) == "Product(Sphere(d=2), Euclidean(d=3))"
    with pytest.raises(ValueError, match="at least one"):
        Product()
    with pytest.raises(ValueError, match="factor 1"):
        Product(Sphere(2), 3)
    with pytest.raises(AttributeError):
        PROD.factors = ()
    with pytest.raises(ValueError, match="one entry per factor"):
        PROD.exp((jnp.zeros(3),), (jnp.zeros(3), jnp.zeros(3)))
    nested = Product(PROD, Sphere(1))
    assert nested.point_shape == (((3,), (3,)), (2,)) and nested.dim == 6


def test_product_maps_over_factors():
    p, v, q = _product_data()
    S, E = PROD.factors
    out = jax.vmap(PROD.exp)(p, v)
    assert isinstance(out, tuple) and len(out) == 2
    np.testing.assert_allclose(out[0], jax.vmap(S.exp)(p[0], v[0]), atol=0)
    np.testing.assert_allclose(out[1], p[1] + v[1], atol=0)
    lg = jax.vmap(PROD.log)(p, q)
    np.testing.assert_allclose(lg[0], jax.vmap(S.log)(p[0], q[0]), atol=0)
    np.testing.assert_allclose(lg[1], q[1] - p[1], atol=0)
    back = jax.vmap(PROD.exp)(p, lg)
    np.testing.assert_allclose(back[0], q[0], atol=1e-12)
    np.testing.assert_allclose(back[1], q[1], atol=1e-12)
    geo = jax.vmap(lambda a, b: PROD.geodesic(a, b, 0.3))(p, q)
    np.testing.assert_allclose(geo[0], jax.vmap(lambda a, b: S.geodesic(a, b, 0.3))(p[0], q[0]))
    np.testing.assert_allclose(geo[1], 0.7 * p[1] + 0.3 * q[1], atol=1e-15)
    amb = jax.vmap(PROD.to_ambient)(p, v)
    proj = jax.vmap(PROD.project)(p, amb)
    np.testing.assert_allclose(proj[0], v[0], atol=1e-15)
    np.testing.assert_allclose(proj[1], v[1], atol=0)
    inner = jax.vmap(PROD.inner)(p, v, lg)
    np.testing.assert_allclose(inner, jnp.sum(v[0] * lg[0], -1) + jnp.sum(v[1] * lg[1], -1))
    # under jit with the manifold static
    jitted = jax.jit(lambda M, a, b: M.geodesic(a, b, 0.3), static_argnums=0)
    first = jax.tree.map(lambda x: x[0], (p, q))
    np.testing.assert_allclose(jitted(PROD, *first)[0], geo[0][0], atol=1e-15)


def test_product_errors_and_sampling():
    p, v, _ = _product_data(n=4)
    assert p[0].shape == (4, 3) and p[1].shape == (4, 3)
    assert bool(jnp.all(jax.vmap(PROD.check_point)(p)))
    np.testing.assert_allclose(jax.vmap(PROD.tangent_error)(p, v), 0.0, atol=1e-15)
    p0 = (1.001 * p[0][0], p[1][0])
    np.testing.assert_allclose(PROD.point_error(p0), 1e-3, rtol=1e-9)
    assert not bool(PROD.check_point(p0))
    bad_v = (v[0][0] + 0.5 * p[0][0], v[1][0])
    np.testing.assert_allclose(PROD.tangent_error((p[0][0], p[1][0]), bad_v), 0.5, rtol=1e-12)
    p32 = PROD.random_point(jax.random.PRNGKey(3), (), dtype=jnp.float32)
    assert all(x.dtype == jnp.float32 for x in p32) and p32[0].shape == (3,)


def test_product_component():
    """derivatives is a tuple over orders of tuples over factors."""
    p, v, q = _product_data(n=1)
    p, v = jax.tree.map(lambda x: x[0], (p, v))
    S, E = PROD.factors
    out = PROD.component(p, (v,), 0.4)
    np.testing.assert_allclose(out[0], S.exp(p[0], 0.4 * v[0]), atol=0)
    np.testing.assert_allclose(out[1], p[1] + 0.4 * v[1], atol=1e-15)
    two = PROD.component(p, (v, v), 0.4)  # a 2-frame: factor by factor
    np.testing.assert_allclose(two[0], S.component(p[0], (v[0], v[0]), 0.4), atol=0)
    np.testing.assert_allclose(two[1], p[1] + 0.4 * v[1] + 0.08 * v[1], atol=1e-15)
    EE = Product(Euclidean(2), Euclidean(3))
    pe = (jnp.array([1.0, 2.0]), jnp.array([0.0, 1.0, 2.0]))
    ve = (jnp.array([1.0, -1.0]), jnp.array([2.0, 0.0, 1.0]))
    ae = (jnp.array([2.0, 4.0]), jnp.array([-2.0, 0.0, 6.0]))
    t = 0.5
    out = EE.component(pe, (ve, ae), t)
    for i in range(2):
        np.testing.assert_allclose(out[i], pe[i] + t * ve[i] + t**2 / 2 * ae[i], atol=1e-15)


def test_product_grads_finite_at_edges():
    """Gradients through a product with sphere factor at p = q and at the antipode."""
    g = jnp.array([0.48, -0.6, 0.64])
    x = jnp.array([1.0, 2.0, 3.0])
    f = lambda a, b: sum(jnp.sum(y**2) for y in PROD.geodesic(a, b, 0.3))  # noqa: E731
    for q in ((g, x), (-g, x + 1.0)):
        grads = jax.grad(f, argnums=(0, 1))((g, x), q)
        chex.assert_tree_all_finite(grads)
    check_grads(lambda a, b: PROD.log(a, b), ((g, x), (S2.exp(g, jnp.cross(g, x) / 20), -x)), 1)


def test_product_with_so3_factor():
    """The paper's rigid-body space SO(3) x R^3 (Section 4.1, Fig. 2)."""
    so3 = pytest.importorskip("jaxspline.manifolds._so3")
    M = Product(so3.SO3(), Euclidean(3))
    assert M.dim == 6 and M.point_shape == ((3, 3), (3,)) and M.tangent_shape == ((3,), (3,))
    p0 = (jnp.eye(3), jnp.zeros(3))
    p1 = (jnp.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]), jnp.array([10.0, -3.0, 0.0]))
    lg = M.log(p0, p1)
    np.testing.assert_allclose(jnp.linalg.norm(lg[0]), math.pi / 2, atol=1e-12)
    np.testing.assert_allclose(lg[1], p1[1], atol=0)
    back = M.exp(p0, lg)
    np.testing.assert_allclose(back[0], p1[0], atol=1e-12)
    mid = M.geodesic(p0, p1, 0.5)
    np.testing.assert_allclose(M.point_error(mid), 0.0, atol=1e-12)
    np.testing.assert_allclose(mid[1], p1[1] / 2, atol=1e-15)
    p, q = M.random_point(jax.random.PRNGKey(0), (4,)), M.random_point(jax.random.PRNGKey(1), (4,))
    rt = jax.vmap(lambda a, b: M.exp(a, M.log(a, b)))(p, q)
    np.testing.assert_allclose(rt[0], q[0], atol=1e-10)
    np.testing.assert_allclose(rt[1], q[1], atol=1e-12)
    grads = jax.grad(lambda a: jnp.sum(M.geodesic(a, p1, 0.3)[0]))(p0)
    chex.assert_tree_all_finite(grads)


def test_rigid_body_spline_through_engine():
    """A two-step spline on SO(3) x R^3 with the data of the paper's Fig. 2 (rotation velocities
    as ω: π/2 about z, then 3π/4 about x): interpolation of points and velocities at the knots
    and zero covariant acceleration there for m = 2 (Theorem 4.1 and below); tolerance 1e-10."""
    so3 = pytest.importorskip("jaxspline.manifolds._so3")
    import jaxspline as js

    M = Product(so3.SO3(), Euclidean(3))
    rot = jnp.stack([jnp.eye(3), jnp.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])])
    pos = jnp.array([[0.0, 0.0, 0.0], [10.0, -3.0, 0.0]])
    omega = jnp.array([[0.0, 0.0, math.pi / 2], [3 * math.pi / 4, 0.0, 0.0]])
    vel = jnp.array([[3.0, 3.0, 0.0], [3.0, -3.0, 0.0]])
    times = jnp.array([0.0, 1.0])
    spline = js.interpolate(times, (rot, pos), (omega, vel), m=2, manifold=M)
    s = spline(times)
    np.testing.assert_allclose(s[0], rot, atol=1e-12)
    np.testing.assert_allclose(s[1], pos, atol=1e-12)
    v = spline.velocity(times)
    np.testing.assert_allclose(v[0], omega, atol=1e-10)
    np.testing.assert_allclose(v[1], vel, atol=1e-10)
    acc = spline.covariant_acceleration(times)
    np.testing.assert_allclose(acc[0], 0.0, atol=1e-10)
    np.testing.assert_allclose(acc[1], 0.0, atol=1e-10)
    mid = spline(jnp.linspace(0.0, 1.0, 7))
    assert float(jnp.max(jax.vmap(M.point_error)(mid))) < 1e-12
