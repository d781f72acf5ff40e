"""Matrix Lie groups: SO3 (matrix and quaternion), SO(d), SE3, both conventions.

float64 (conftest enables x64) for accuracy claims; float32 tests pass float32 arrays and
make robustness claims (finite values and gradients, accuracy near thresholds). Tolerances
are stated at each assertion; the shared ones are:

* ``TIGHT = 1e-12``: float64 identities (round trips).
* ``SCIPY = 3e-14``: float64 agreement with scipy on generic inputs (SO3 Rotation, SO(d)
  expm; the SO(d) log against the exact logarithm the rotation is built from), the number
  README states; SE3 against expm/logm ``SE3_SCIPY = 1e-13`` times
  max(1, the largest entry) (translations up to ~10).
* ``F32 = 2e-6``: float32 values of O(1) quantities; ``SCIPY_F32 = 4e-6``: float32 against
  scipy on generic inputs (README), SE3 times max(1, the largest entry).

Edge inputs are evaluated in batches under one ``jit(vmap(...))`` each, to keep the number
of compilations small. ``python tests/test_lie_groups.py`` prints the SO(d) log accuracy
table (vs the exact logarithm) quoted in the docstring of ``log_orthogonal``.
"""

import dataclasses
import functools
from fractions import Fraction

import _mpref as mpref
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg as sl
from jax.test_util import check_grads
from scipy.spatial.transform import Rotation

from jaxspline._numerics import eps_sq
from jaxspline.manifolds import SE3, SO, SO3, MatrixLieGroup
from jaxspline.manifolds._so3 import (
    hat3,
    matrix_to_quaternion,
    quaternion_exp,
    quaternion_log,
    quaternion_multiply,
    quaternion_to_matrix,
    so3_exp,
    so3_log,
    unstack,
    unstack_matrix,
)
from jaxspline.manifolds._son import _regularizer, log_orthogonal, skew_pairs

TIGHT = 1e-12
SCIPY = 3e-14  # float64 agreement with scipy on generic inputs (README, Numerical guarantees)
SE3_SCIPY = 1e-13  # SE3 vs expm/logm, times max(1, largest entry) (measured: 5e-14 absolute)
F32 = 2e-6
SCIPY_F32 = 4e-6  # float32 vs scipy (README; measured: SO(d) expm 2.0e-6 at d = 5, SE3 2.3e-7)

MANIFOLDS = [
    SO3(),
    SO3(convention="body"),
    SO3(representation="quaternion"),
    SO3(representation="quaternion", convention="body"),
    SO(2),
    SO(3),
    SO(4),
    SO(5, convention="body"),
    SE3(),
    SE3(convention="body"),
]
IDS = [repr(m) for m in MANIFOLDS]


def _as_matrix(man, p):
    return man.to_matrix(p) if isinstance(man, SO3) else p


def _same_point(man, a, b):
    """Distance between two points (as rotations for quaternions: q ~ −q)."""
    if isinstance(man, SO3) and man.representation == "quaternion":
        return min(
            np.abs(np.asarray(a) - np.asarray(b)).max(), np.abs(np.asarray(a) + np.asarray(b)).max()
        )
    return np.abs(np.asarray(a) - np.asarray(b)).max()


def _small_tangent(man, key, scale=0.8):
    """A tangent whose rotation angle is < π (so log(exp(ξ)) = ξ)."""
    v = jax.random.normal(key, man.tangent_shape)
    return scale * v / jnp.sqrt(jnp.sum(v * v)) * jnp.sqrt(man.dim)


@functools.cache
def _data_fn(man):
    @jax.jit
    def data(key):
        k = jax.random.split(key, 4)
        p = man.random_point(k[0])
        q = man.random_point(k[1])
        v = _small_tangent(man, k[2], scale=0.5)
        w = jax.random.normal(k[3], man.tangent_shape)
        return p, q, v, w

    return data


def _data(man, seed):
    """Two random points p, q, a moderate tangent v and a standard normal tangent w (one
    compilation per manifold)."""
    return _data_fn(man)(jax.random.PRNGKey(seed))


def _rot_angles(d, angles, rng, dtype=np.float64):
    """A rotation of R^d with the given plane angles, in a random orthonormal frame, and its
    exact (principal) logarithm."""
    q, _ = np.linalg.qr(rng.standard_normal((d, d)))
    log = np.zeros((d, d))
    for i, a in enumerate(angles):
        log[2 * i + 1, 2 * i], log[2 * i, 2 * i + 1] = a, -a
    log = q @ log @ q.T
    return sl.expm(log).astype(dtype), log


# --- the manifold objects -------------------------------------------------------------------
def test_dataclasses_are_frozen_hashable_and_validated():
    for man in MANIFOLDS:
        assert isinstance(man, MatrixLieGroup)
        assert hash(man) == hash(dataclasses.replace(man))
        with pytest.raises(dataclasses.FrozenInstanceError):
            man.convention = "body"
    assert SO3() == SO3() and SO3() != SO3(convention="body") and SO(3) != SO(4)
    assert len({SO3(), SO3(), SE3(), SO(4), SO(4)}) == 3
    with pytest.raises(ValueError, match="convention"):
        SO3(convention="left")
    with pytest.raises(ValueError, match="convention"):
        SE3(convention="Spatial")
    with pytest.raises(ValueError, match="representation"):
        SO3(representation="euler")
    for bad in (1, 0, 2.0, True, "3"):
        with pytest.raises(ValueError, match="`d`"):
            SO(bad)
    with pytest.raises(TypeError):  # convention is keyword-only
        SO3("body")
    # k-frames of any order k <= m (tests/test_kframes.py); interpolate enforces k <= m
    assert SO3().max_order >= 10**6 and SO(4).max_order >= 10**6 and SE3().max_order >= 10**6
    assert (SO(5).dim, SO(5).tangent_shape, SO(5).point_shape) == (10, (10,), (5, 5))
    assert (SE3().dim, SO3(representation="quaternion").point_shape) == (6, (4,))


@pytest.mark.parametrize("man", MANIFOLDS, ids=IDS)
def test_component_takes_k3(man):
    """A 3-frame component passes through p (its velocity jets: tests/test_kframes.py)."""
    p, _, v, w = _data(man, 0)
    out = man.component(p, (v, w, w), 0.0)
    assert _same_point(man, out, p) < TIGHT


# --- hat / vee and the coordinate ordering --------------------------------------------------
def test_hat_conventions():
    w = np.array([1.0, 2.0, 3.0])
    want = np.array([[0, -3, 2], [3, 0, -1], [-2, 1, 0]], dtype=float)
    hats = jax.jit(lambda w: (SO3().hat(w), SO(3).hat(w), hat3(w) @ jnp.array([4.0, 5, 6])))(w)
    np.testing.assert_array_equal(hats[0], want)
    np.testing.assert_array_equal(hats[1], want)  # SO(3) coordinates are SO3's ω
    np.testing.assert_array_equal(hats[2], np.cross(w, [4, 5, 6]))  # hat(ω) x = ω × x
    np.testing.assert_array_equal(jax.jit(SO(2).hat)(np.array([0.5])), [[0, -0.5], [0.5, 0]])
    rows, cols, signs = skew_pairs(3)
    assert list(zip(cols, rows, strict=True)) == [(1, 2), (0, 2), (0, 1)]
    np.testing.assert_array_equal(signs, [1, -1, 1])
    for d in range(2, 9):
        so = SO(d)
        xi = np.random.default_rng(d).standard_normal(so.dim)
        x, back, basis = jax.jit(
            lambda xi, so=so: (so.hat(xi), so.vee(so.hat(xi)), jax.vmap(so.hat)(jnp.eye(so.dim)))
        )(xi)
        np.testing.assert_array_equal(x, -x.T)
        np.testing.assert_array_equal(back, xi)
        np.testing.assert_allclose(np.sum(x * x), 2 * np.sum(xi * xi), rtol=1e-14)
        assert (np.abs(basis).sum(axis=(1, 2)) == 2).all()  # one ±1 pair per coordinate
    se3 = SE3()
    xi = np.arange(1.0, 7.0)
    x, back = jax.jit(lambda xi: (se3.hat(xi), se3.vee(se3.hat(xi))))(xi)
    np.testing.assert_array_equal(back, xi)
    np.testing.assert_array_equal(x[:3, 3], [4, 5, 6])
    np.testing.assert_array_equal(x[3], [0, 0, 0, 0])


# --- generic properties of every group and convention ---------------------------------------
@pytest.mark.parametrize("man", MANIFOLDS, ids=IDS)
def test_exp_log_round_trip(man):
    @jax.jit
    def run(key):
        keys = jax.random.split(key, 16)
        p = man.random_point(keys[0], (16,))
        q = man.random_point(keys[1], (16,))
        v = jax.vmap(lambda k: _small_tangent(man, k))(keys)
        e, l = jax.vmap(man.exp), jax.vmap(man.log)
        return q, v, l(p, e(p, v)), e(p, l(p, q)), l(p, p)

    q, v, log_exp, exp_log, log_pp = run(jax.random.PRNGKey(1))
    assert np.abs(log_exp - v).max() < TIGHT  # log(p, exp(p, ξ)) = ξ for |angle| < π
    assert max(_same_point(man, exp_log[i], q[i]) for i in range(16)) < TIGHT  # = q
    np.testing.assert_allclose(log_pp, 0.0, atol=TIGHT)


@pytest.mark.parametrize("man", MANIFOLDS, ids=IDS)
def test_to_ambient_is_the_derivative_of_exp(man):
    @jax.jit
    def run(p, v):
        def curve(t):
            return man.exp(p, t * v)

        d0 = jax.jvp(curve, (0.0,), (1.0,))[1]
        d1 = jax.jvp(curve, (0.3,), (1.0,))[1]  # and at a point that is not a knot
        return man.to_ambient(p, v), d0, man.to_ambient(curve(0.3), v), d1

    p, _, v, _ = _data(man, 2)
    a0, d0, a1, d1 = run(p, v)
    np.testing.assert_allclose(a0, d0, atol=TIGHT)
    np.testing.assert_allclose(a1, d1, atol=TIGHT)


@pytest.mark.parametrize("man", MANIFOLDS, ids=IDS)
def test_project_inverts_to_ambient(man):
    @jax.jit
    def run(p, v, a):
        once = man.project(p, a)
        resid = a - man.to_ambient(p, once)
        inner = jax.vmap(lambda xi: jnp.sum(resid * man.to_ambient(p, xi)))(jnp.eye(man.dim))
        return (
            man.project(p, man.to_ambient(p, v)),
            once,
            man.project(p, man.to_ambient(p, once)),
            inner,
        )

    p, _, v, _ = _data(man, 3)
    a = np.random.default_rng(4).standard_normal(man.point_shape)
    back, once, again, inner = run(p, v, a)
    np.testing.assert_allclose(back, v, atol=TIGHT)
    np.testing.assert_allclose(again, once, atol=TIGHT)  # a projection
    if not isinstance(man, SE3):  # SO(d), quaternions: orthogonal projection (bi-invariant)
        assert np.abs(inner).max() < TIGHT


@pytest.mark.parametrize("man", MANIFOLDS, ids=IDS)
def test_geodesic(man):
    p, q, _, _ = _data(man, 5)
    ws = np.array([0.0, 1.0, -0.5, 0.3, 1.5])
    got = jax.jit(jax.vmap(man.geodesic, in_axes=(None, None, 0)))(p, q, ws)
    np.testing.assert_allclose(got[0], p, atol=TIGHT)
    assert _same_point(man, got[1], q) < TIGHT
    pm, qm = np.asarray(_as_matrix(man, p)), np.asarray(_as_matrix(man, q))
    for w, g in zip(ws, got, strict=True):
        if man.convention == "spatial":  # eq. (16)-(17): e^{w B} p, B = Log(q p⁻¹)
            want = sl.expm(w * sl.logm(qm @ np.linalg.inv(pm))) @ pm
        else:
            want = pm @ sl.expm(w * sl.logm(np.linalg.inv(pm) @ qm))
        np.testing.assert_allclose(_as_matrix(man, g), want.real, atol=1e-11)


def _velocity_ad(man, curve):
    """Ξ(dt) = project(s, ṡ): the velocity of a curve in tangent coordinates, by AD."""

    def xi(dt):
        s, sdot = jax.jvp(curve, (dt,), (jnp.ones_like(dt),))
        return man.project(s, sdot)

    return xi


def _velocity_fd(man, curve, h=1e-4):
    """Ξ(dt) by central differences of the manifold's log (no AD)."""

    def xi(dt):
        s = curve(dt)
        return (man.log(s, curve(dt + h)) - man.log(s, curve(dt - h))) / (2 * h)

    return xi


@pytest.mark.parametrize("man", MANIFOLDS, ids=IDS)
def test_component_k2_has_velocity_v_and_acceleration_w(man):
    @jax.jit
    def run(p, v, w):
        def curve(dt):
            return man.component(p, (v, w), dt)

        xi, xi_fd = _velocity_ad(man, curve), _velocity_fd(man, curve)
        return {
            "k1": man.component(p, (v,), 0.3) - man.exp(p, 0.3 * v),
            "s0": curve(0.0) - p,
            "xi0": xi(0.0) - v,  # Ξ(0) = V
            "xi_dot0": jax.jvp(xi, (0.0,), (1.0,))[1] - w,  # dΞ/dt(0) = W
            # the same without AD: nested central differences (h = 1e-4 inside, 1e-3 outside)
            "fd_xi0": xi_fd(0.0) - v,
            "fd_xi_dot0": (xi_fd(1e-3) - xi_fd(-1e-3)) / 2e-3 - w,
            # a right component (dt < 0) is the same curve
            "right": xi(-0.2) - xi_fd(-0.2),
        }

    p, _, v, w = _data(man, 6)
    tols = {
        "k1": TIGHT,
        "s0": TIGHT,
        "xi0": TIGHT,
        "xi_dot0": 1e-11,
        "fd_xi0": 1e-7,
        "fd_xi_dot0": 1e-5,
        "right": 1e-7,
    }  # FD: O(h²) truncation plus eps/h roundoff
    for name, err in run(p, v, w).items():
        assert np.abs(err).max() < tols[name], name


@pytest.mark.parametrize("man", MANIFOLDS, ids=IDS)
def test_check_grads_generic(man):
    # one function of all arguments, so one random direction perturbs all of them at once
    p, q, v, _ = _data(man, 7)

    def everything(p, q, v, a, w):
        return (
            man.exp(p, v),
            man.log(p, q),
            man.geodesic(p, q, w),
            man.project(p, a),
            man.to_ambient(p, v),
        )

    args = (p, q, v, jax.jit(man.to_ambient)(p, v), 0.3)
    check_grads(jax.jit(everything), args, order=1, modes=("fwd", "rev"))


@pytest.mark.parametrize("man", MANIFOLDS, ids=IDS)
@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_random_point_and_point_error(man, dtype):
    @jax.jit
    def run(key):
        pts = man.random_point(key, (3, 2), dtype=dtype)
        err = jax.vmap(jax.vmap(man.point_error))(pts)
        ok = jax.vmap(jax.vmap(man.check_point))(pts)
        out = man.exp(pts[0, 0], jnp.ones(man.tangent_shape, dtype))
        return pts, err, ok, man.point_error(1.01 * pts[0, 0]), out, man.log(pts[0, 0], out)

    pts, err, ok, off, out, log = run(jax.random.PRNGKey(8))
    assert pts.shape == (3, 2, *man.point_shape) and pts.dtype == dtype
    assert err.max() < (1e-5 if dtype == jnp.float32 else TIGHT) and bool(ok.all())
    assert off > 1e-3
    assert out.dtype == dtype and log.dtype == dtype


def test_uniform_rotations_have_zero_mean():
    # Haar measure: E[R] = 0; with 4000 samples each entry's mean is ~N(0, 1/(3·4000)).
    for man in (SO3(), SO(3), SO(4)):
        mean = jax.jit(
            lambda k, man=man: jnp.mean(_as_matrix(man, man.random_point(k, (4000,))), axis=0)
        )(jax.random.PRNGKey(9))
        assert np.abs(mean).max() < 0.05


# --- SO3: accuracy against scipy, edge inputs ------------------------------------------------
def _edge_rotvecs():
    x, y = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    n = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    return np.stack(
        [
            0 * x,
            1e-12 * n,
            1e-8 * n,
            1e-4 * n,
            1e-2 * n,
            0.15 * n,
            0.16 * n,
            1.0 * n,
            (np.pi - 1e-3) * n,
            (np.pi - 1e-6) * n,
            np.pi * x,
            np.pi * y,
            np.pi * n,
            (np.pi + 1e-6) * n,
            2 * np.pi * n,
            np.array([30.0, 5.0, -1.0]),
            np.array([20.0, -1, 0]),
        ]
    )


def test_so3_exp_log_against_scipy():
    rng = np.random.default_rng(10)
    w = np.concatenate([_edge_rotvecs(), rng.standard_normal((64, 3)) * 2])
    qs = rng.standard_normal((64, 4))
    qs /= np.linalg.norm(qs, axis=1, keepdims=True)
    rs = Rotation.from_quat(qs[:, [1, 2, 3, 0]]).as_matrix()  # scipy's (x, y, z, w) order

    @jax.jit
    def run(w, qs, rs):
        r = so3_exp(w)
        logs = so3_log(r)
        return {
            "r": r,
            "rq": quaternion_to_matrix(quaternion_exp(w)),
            "logs": logs,
            "exp_logs": so3_exp(logs),
            "q2m": quaternion_to_matrix(qs),
            "m2q": matrix_to_quaternion(rs),
            "mult": quaternion_to_matrix(quaternion_multiply(qs[:32], qs[32:])),
        }

    out = {k: np.asarray(v) for k, v in run(w, qs, rs).items()}
    r = out["r"]
    assert np.abs(r - Rotation.from_rotvec(w).as_matrix()).max() < SCIPY
    assert np.abs(out["rq"] - r).max() < TIGHT
    logs, want = out["logs"], Rotation.from_matrix(r).as_rotvec()
    assert (np.linalg.norm(logs, axis=1) <= np.pi + 1e-15).all()
    away = np.linalg.norm(want, axis=1) < np.pi - 1e-6  # at π, ±ω: compare modulo the sign
    assert np.abs(logs[away] - want[away]).max() < SCIPY
    assert np.abs(np.abs(logs[~away]) - np.abs(want[~away])).max() < 1e-9
    assert np.abs(out["exp_logs"] - r).max() < TIGHT
    assert np.abs(out["q2m"] - rs).max() < SCIPY
    back = out["m2q"]
    assert (back[:, 0] >= 0).all() and np.abs(np.abs((back * qs).sum(1)) - 1).max() < TIGHT
    np.testing.assert_allclose(out["mult"], rs[:32] @ rs[32:], atol=TIGHT)


# Rotations by π about axes n = (integers)/norm: R = 2 n nᵀ − I from the exact rationals (exact
# in float64 for the first seven), and the branch README's rule gives: the canonical quaternion
# has w = 0 and, after normalization, a positive best-conditioned candidate component (the
# largest |n_k|, the first on ties), so log R = π s n with s the sign of that n_k.
PI_AXES = [  # (axis numerators, the expected log / π as numerators over the same norm)
    ((1, 0, 0), (1, 0, 0)),  # diag(1, −1, −1): (π, 0, 0) as README says
    ((0, 1, 0), (0, 1, 0)),
    ((0, 0, -1), (0, 0, 1)),  # diag(−1, −1, 1): z, whatever sign the axis was given
    ((0, 1, 1), (0, 1, 1)),  # ties y, z: y is chosen
    ((0, -1, 1), (0, 1, -1)),  # the same tie, opposite signs: y positive
    ((-1, 1, 0), (1, -1, 0)),  # ties x, y: x positive
    ((-1, 0, 1), (1, 0, -1)),  # ties x, z: x positive
    ((-1, 4, 8), (-1, 4, 8)),  # z best, positive
    ((4, -8, 1), (-4, 8, -1)),  # y best, negative: flipped
    ((-8, 1, 4), (8, -1, -4)),  # x best, negative: flipped
    ((-6, -2, 3), (6, 2, -3)),
    ((2, -3, 6), (2, -3, 6)),
]


def _pi_rotations():
    """The matrices of PI_AXES (float64, exactly symmetric) and their expected logs."""
    rs, logs = [], []
    for axis, want in PI_AXES:
        a = np.array(axis, dtype=object)
        norm2 = int(np.dot(a, a))
        exact = [
            [Fraction(2 * int(a[i] * a[j]), norm2) - (i == j) for j in range(3)] for i in range(3)
        ]
        rs.append(np.array(exact, dtype=np.float64))
        logs.append(np.pi * np.array(want) / np.sqrt(norm2))
    return np.array(rs), np.array(logs)


def test_so3_log_at_exactly_pi_is_deterministic():
    """At exactly π the documented branch (README, "The cut locus"; PI_AXES): so3_log equals
    the hard-coded π s n, matrix_to_quaternion is (0, s n), exp(log R) = R, and values and
    Jacobians are finite in both dtypes. float64: the logs to 4 ulp of π (1.8e-15; measured
    ≤ 1 ulp), the quaternions to 2 eps (measured 0.5), exp(log R) to 4 eps (measured 1.3);
    float32: the logs to 4 float32 ulp of π (9.5e-7; measured 1.2)."""
    r, want = _pi_rotations()
    run = jax.jit(
        jax.vmap(
            lambda m: (
                so3_log(m),
                matrix_to_quaternion(m),
                so3_exp(so3_log(m)),
                jax.jacrev(so3_log)(m),
            )
        )
    )
    logs, quats, back, _ = run(r)
    np.testing.assert_allclose(logs, want, rtol=0, atol=1.8e-15)
    quat_want = np.concatenate([np.zeros((len(want), 1)), want / np.pi], axis=1)
    np.testing.assert_allclose(quats, quat_want, rtol=0, atol=4.5e-16)
    np.testing.assert_allclose(back, r, rtol=0, atol=8.9e-16)
    for dtype in (jnp.float32, jnp.float64):
        out = run(jnp.asarray(r, dtype))
        assert all(np.isfinite(x).all() for x in out)
        if dtype == jnp.float32:
            np.testing.assert_allclose(np.asarray(out[0], np.float64), want, rtol=0, atol=9.5e-7)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_so3_edge_values_and_gradients_are_finite_and_accurate(dtype):
    w64 = _edge_rotvecs()
    w = jnp.asarray(w64, dtype)
    r = jax.jit(jax.vmap(so3_exp))(w)
    q = jax.jit(jax.vmap(quaternion_exp))(w)
    tol = F32 if dtype == jnp.float32 else TIGHT
    assert r.dtype == dtype and q.dtype == dtype
    assert np.abs(np.asarray(r, np.float64) - Rotation.from_rotvec(w64).as_matrix()).max() < tol
    # log of the rounded input, against float64 scipy on the same (rounded) matrices
    r_in = np.asarray(r, np.float64)
    want = Rotation.from_matrix(r_in).as_rotvec()
    for got in (jax.jit(jax.vmap(so3_log))(r), jax.jit(jax.vmap(quaternion_log))(q)):
        got = np.asarray(got, np.float64)
        assert np.isfinite(got).all()
        near_pi = np.linalg.norm(want, axis=1) > np.pi - 1e-5
        assert np.abs(got[~near_pi] - want[~near_pi]).max() < tol
        # near π (to 1e-6) the f32 angle is still accurate to a few ulps (edge input #6)
        np.testing.assert_allclose(
            np.linalg.norm(got, axis=1), np.linalg.norm(want, axis=1), atol=tol
        )

    def round_trip(w):
        return so3_log(so3_exp(w))

    jacs = {
        "exp": jax.jit(jax.vmap(jax.jacfwd(so3_exp)))(w),
        "exp_rev": jax.jit(jax.vmap(jax.jacrev(so3_exp)))(w),
        "qexp": jax.jit(jax.vmap(jax.jacrev(quaternion_exp)))(w),
        "log": jax.jit(jax.vmap(jax.jacrev(so3_log)))(r),
        "log_fwd": jax.jit(jax.vmap(jax.jacfwd(so3_log)))(r),
        "qlog": jax.jit(jax.vmap(jax.jacrev(quaternion_log)))(q),
        "round_trip": jax.jit(jax.vmap(jax.jacrev(round_trip)))(w),
        "hessian_exp": jax.jit(jax.vmap(jax.hessian(so3_exp)))(w),
    }
    for name, jac in jacs.items():
        assert np.isfinite(np.asarray(jac)).all(), name
    # at ω = 0 the Jacobian of exp is the generators (not 0, not NaN; edge input #1)
    np.testing.assert_allclose(
        jacs["exp"][0], np.stack([hat3(e) for e in np.eye(3)], -1), atol=1e-7
    )
    # d log(exp(ω))/dω = I where the log is smooth (‖ω‖ < π)
    small = np.linalg.norm(w64, axis=1) < np.pi - 1e-2
    np.testing.assert_allclose(
        jacs["round_trip"][small],
        np.broadcast_to(np.eye(3), (small.sum(), 3, 3)),
        atol=2e-5 if dtype == jnp.float32 else 1e-9,
    )


def test_so3_second_derivatives_near_identity_float32():
    # d²/dt² exp(t ω) = Ω² exp(t ω): float32 (Taylor branch) against float64 (edge input #13)
    om = np.array([0.3, -0.2, 0.9])
    scales = np.array([0.0, 1e-4, 1e-3, 0.1, 0.149, 0.151])

    @jax.jit
    @jax.vmap
    def second(w):
        return jax.jacfwd(jax.jacfwd(lambda t: so3_exp(t * w)))(jnp.ones((), w.dtype))

    got = second(jnp.asarray(scales[:, None] * om, jnp.float32))
    want = second(jnp.asarray(scales[:, None] * om))
    assert got.dtype == jnp.float32
    # relative to each scale's size (9e-9 at 1e-4, 9e-7 at 1e-3): 4 float32 eps of the
    # largest entry (measured ≤ 1.1 eps), and exactly 0 at ω = 0
    err = np.abs(np.asarray(got, np.float64) - np.asarray(want)).max(axis=(1, 2))
    size = np.abs(np.asarray(want)).max(axis=(1, 2))
    assert np.all(err <= 4 * np.finfo(np.float32).eps * size), err / np.maximum(size, 1e-300)
    # and the exact value Ω² exp(Ω) for the float64 reference
    for w, h in zip(scales[:, None] * om, want, strict=True):
        r = sl.expm(np.asarray(hat3(w)))
        np.testing.assert_allclose(h, np.asarray(hat3(w)) @ np.asarray(hat3(w)) @ r, atol=1e-14)


def test_taylor_switches_are_continuous_in_float32():
    # sweep θ across the float32 (0.15) and float64 (1e-2) switches: value and Jacobian of
    # exp, log and the SE3 maps in float32 agree with float64 (edge input #3)
    n = np.array([0.6, -0.48, 0.64])
    thetas = np.concatenate(
        [np.geomspace(1e-8, 1e-1, 8), np.linspace(0.14, 0.16, 9), np.linspace(9e-3, 1.1e-2, 5)]
    )
    om = thetas[:, None] * n
    xi = np.concatenate([om, np.tile([[0.5, -1.0, 2.0]], (len(om), 1))], axis=1)
    se3 = SE3()
    fns = {
        "so3_exp": (so3_exp, om),
        "so3_log": (lambda w: so3_log(so3_exp(w)), om),
        "quat": (lambda w: quaternion_log(quaternion_exp(w)), om),
        "se3_exp": (se3.group_exp, xi),
        "se3_log": (lambda x: se3.group_log(se3.group_exp(x)), xi),
    }
    for name, (fn, x) in fns.items():
        fj = jax.jit(jax.vmap(lambda y, fn=fn: (fn(y), jax.jacfwd(fn)(y))))
        (f32, j32), (f64, j64) = fj(jnp.asarray(x, jnp.float32)), fj(jnp.asarray(x))
        assert np.abs(np.asarray(f32, float) - f64).max() < 4e-6, name
        assert np.abs(np.asarray(j32, float) - j64).max() < 2e-5, name


def _switch_angles():
    """Angles on both sides of each float64 Taylor switch, from the library's threshold
    θ² < x₀ = 1e-4 (README): θ = √x₀ (the V-matrix coefficients (1 − cos θ)/θ² ... of SE3),
    2√x₀ (the half-angle sincos of exp: (θ/2)² < x₀) and 2 atan √x₀ (the log's atan(t)/t with
    t = tan(θ/2)), each at relative offsets ∓1e-9 (the two branches 1e-9 apart: the jump)
    and ∓1e-3; plus 1e-3 and 3e-2."""
    x0 = eps_sq(jnp.zeros(()), "cancel")
    assert x0 == 1e-4  # the float64 switch README states
    angles = [1e-3, 3e-2]
    for c in (np.sqrt(x0), 2 * np.sqrt(x0), 2 * np.arctan(np.sqrt(x0))):
        angles += [c * (1 - 1e-9), c * (1 + 1e-9), c * (1 - 1e-3), c * (1 + 1e-3)]
    return np.array(angles)


def test_taylor_switches_against_mpmath_float64():
    """float64 values and first derivatives of SO3 exp/log (matrix and quaternion) and SE3
    exp/log (the V matrix and V⁻¹: translations) across the Taylor switches, against the
    40-digit closed forms of tests/_mpref.py (Jacobians there by central differences).

    The logs get the float64 roundings of the exact exps as inputs, and the reference takes
    the same float64 numbers, so only the evaluation error is measured. Derivatives of the
    matrix logs are taken along the group (ε ↦ log(exp(ε) g) at ε = 0; off-group directions
    depend on how a formula extends off SO3), the quaternion log's with respect to all four
    entries (it is scale invariant, the same extension as the reference).

    Errors in units of eps = 2.2e-16 relative to the largest entry of each output. Measured:
    values ≤ 0.8 eps everywhere (asserted 4); SO3 and quaternion Jacobians ≤ 1.0 eps
    (asserted 4); SE3 Jacobians ≤ 107 eps (asserted 300 ≈ 6.7e-14), on the closed-form
    side only (≤ 2 eps below the switch): autodiff of (θ − sin θ)/θ³ and
    (1 − (θ/2) cot(θ/2))/θ² cancels (their θ²-derivatives are off by 7e-7 and 2e-5 relative
    just above θ = 1e-2), damped to ~1e-14 by the θ³ factor they multiply. The jump across
    each switch (θ(1 ± 1e-9), minus the reference's change) is asserted at the same bounds
    (measured ≤ 1.2 eps for values, 1 eps for SO3 Jacobians and 107 eps for SE3's).
    """
    angles = _switch_angles()
    n = np.array([0.6, -0.48, 0.64])
    om = angles[:, None] * n
    xi = np.concatenate([om, np.tile([0.5, -1.0, 2.0], (len(om), 1))], axis=1)

    def mpv(a):
        return mpref.mp.matrix([mpref.mp.mpf(float(c)) for c in np.ravel(a)])

    def mpm(a):
        return mpref.mp.matrix([[mpref.mp.mpf(float(c)) for c in row] for row in a])

    # the logs' inputs: the float64 roundings of the exact exps
    r_in = np.array([mpref.to_np(mpref.so3_exp(mpv(w))) for w in om])
    q_in = np.array([mpref.to_np(mpref.quaternion_exp(mpv(w))) for w in om])
    g_in = np.array([mpref.to_np(mpref.se3_exp(mpv(x))) for x in xi])
    se3 = SE3()

    @jax.jit
    @jax.vmap
    def run(w, x, r, q, g):
        z3, z6 = jnp.zeros(3), jnp.zeros(6)
        return {
            "so3_exp": (so3_exp(w), jax.jacfwd(so3_exp)(w)),
            "quat_exp": (quaternion_exp(w), jax.jacfwd(quaternion_exp)(w)),
            "so3_log": (so3_log(r), jax.jacfwd(lambda e: so3_log(so3_exp(e) @ r))(z3)),
            "quat_log": (quaternion_log(q), jax.jacfwd(quaternion_log)(q)),
            "se3_exp": (se3.group_exp(x), jax.jacfwd(se3.group_exp)(x)),
            "se3_log": (
                se3.group_log(g),
                jax.jacfwd(lambda e: se3.group_log(se3.group_exp(e) @ g))(z6),
            ),
        }

    def reference(i):
        w, x, r, q, g = mpv(om[i]), mpv(xi[i]), mpm(r_in[i]), mpv(q_in[i]), mpm(g_in[i])
        z3, z6 = mpref.mp.zeros(3, 1), mpref.mp.zeros(6, 1)
        jac = mpref.jacobian
        return {
            "so3_exp": (mpref.so3_exp(w), jac(mpref.so3_exp, w)),
            "quat_exp": (mpref.quaternion_exp(w), jac(mpref.quaternion_exp, w)),
            "so3_log": (mpref.so3_log(r), jac(lambda e: mpref.so3_log(mpref.so3_exp(e) * r), z3)),
            "quat_log": (mpref.quaternion_log(q), jac(mpref.quaternion_log, q)),
            "se3_exp": (mpref.se3_exp(x), jac(mpref.se3_exp, x)),
            "se3_log": (mpref.se3_log(g), jac(lambda e: mpref.se3_log(mpref.se3_exp(e) * g), z6)),
        }

    got = run(om, xi, r_in, q_in, g_in)
    refs = [reference(i) for i in range(len(angles))]
    eps = np.finfo(np.float64).eps
    for name, outputs in got.items():
        for k, label in enumerate(("value", "jacobian")):
            bound = 300 if (k == 1 and name.startswith("se3")) else 4
            out = np.asarray(outputs[k])
            want = np.stack(
                [mpref.to_np(ref[name][0]) if k == 0 else ref[name][1] for ref in refs]
            ).reshape(out.shape)
            size = np.abs(want).max(axis=tuple(range(1, want.ndim)))
            err = np.abs(out - want).max(axis=tuple(range(1, want.ndim))) / (eps * size)
            assert err.max() <= bound, (name, label, err)
            # the jumps across the switches: pairs (θ(1 − 1e-9), θ(1 + 1e-9)) at 2..3, 6..7, 10..11
            for lo in (2, 6, 10):
                jump = (out[lo + 1] - out[lo]) - (want[lo + 1] - want[lo])
                assert np.abs(jump).max() <= bound * eps * size[lo], (name, label, lo)


# --- columns of a point: one split -----------------------------------------------------------
def test_unstack_is_one_split_and_its_transpose_one_concatenate():
    """``unstack``/``unstack_matrix`` return the entries bitwise, as one ``split`` per axis,
    so that the reverse mode transposes them into concatenates and never pads the whole
    array once per column (the compile-time reason, jaxspline/manifolds/_so3.py)."""
    x = jax.random.normal(jax.random.PRNGKey(5), (6, 4, 3))
    rows = unstack_matrix(x)
    assert all(np.array_equal(rows[i][j], x[..., i, j]) for i in range(4) for j in range(3))
    assert all(np.array_equal(c, x[..., j]) for j, c in enumerate(unstack(x)))
    assert all(np.array_equal(c, x[:, i]) for i, c in enumerate(unstack(x, 1)))

    def loss(q):  # a product of quaternions uses each column of each factor four times
        return jnp.sum(quaternion_multiply(q, q[::-1]) ** 2)

    q = jax.random.normal(jax.random.PRNGKey(6), (5, 4))
    prims = [e.primitive.name for e in jax.make_jaxpr(jax.grad(loss))(q).jaxpr.eqns]
    assert "pad" not in prims and "slice" not in prims
    assert prims.count("split") == 2 and prims.count("concatenate") >= 1
    check_grads(loss, (q,), order=1, modes=["rev"])


# --- quaternion path == matrix path; SO(3) == SO3 -------------------------------------------
@pytest.mark.parametrize("convention", ["spatial", "body"])
def test_quaternion_path_equals_matrix_path(convention):
    mq = SO3(representation="quaternion", convention=convention)
    mm = SO3(convention=convention)
    so = SO(3, convention=convention)
    keys = jax.random.split(jax.random.PRNGKey(11), 4)
    qp, qq = mq.random_point(keys[0], (8,)), mq.random_point(keys[1], (8,))
    qq = qq.at[:4].multiply(-1.0)  # sign flips must not matter (edge input #23)
    v = jax.random.normal(keys[2], (8, 3))
    w = jax.random.normal(keys[3], (8, 3))
    weights = jnp.array([0.0, 0.3, 1.0, 1.7])

    def segment(man, p0, p1, tau):
        """A two-step segment s(τ) = geodesic(l(τ), r(τ), φ(τ)) (eq. 15-17), k = 2 frames."""
        phi = tau**3 * (10 - 15 * tau + 6 * tau**2)
        left = man.component(p0, (v[0], w[0]), tau * 1.3)
        right = man.component(p1, (v[1], w[1]), (tau - 1.0) * 1.3)
        return man.geodesic(left, right, phi)

    def geodesics(man, p, q):
        return jax.vmap(lambda wt: jax.vmap(man.geodesic, (0, 0, None))(p, q, wt))(weights)

    @jax.jit
    def run(qp, qq):
        rp, rq = quaternion_to_matrix(qp), quaternion_to_matrix(qq)
        taus = jnp.linspace(0.0, 1.0, 7)
        out = {"q": {}, "m": {}, "so": {}}
        for key, man, p, q in (("q", mq, qp, qq), ("m", mm, rp, rq), ("so", so, rp, rq)):
            to_m = quaternion_to_matrix if man is mq else (lambda x: x)
            out[key]["exp"] = to_m(jax.vmap(man.exp)(p, v))
            out[key]["component"] = to_m(
                jax.vmap(lambda a, b, man=man: man.component(a, (b, 0.5 * b), -0.7))(p, v)
            )
            out[key]["log"] = jax.vmap(man.log)(p, q)
            out[key]["geodesic"] = to_m(geodesics(man, p, q))
            out[key]["segment"] = to_m(
                jax.vmap(lambda t, man=man, p=p, q=q: segment(man, p[0], q[0], t))(taus)
            )
            amb = jax.vmap(man.to_ambient)(p, v)
            if man is mq:  # ambient velocities: d/dt R(q(t)) = Ṙ
                amb = jax.vmap(lambda a, b: jax.jvp(quaternion_to_matrix, (a,), (b,))[1])(p, amb)
            out[key]["ambient"] = amb
            out[key]["project"] = jax.vmap(man.project)(
                to_m(p) if man is not mq else p, jax.vmap(man.to_ambient)(p, v)
            )
        out["q"]["log_minus"] = jax.vmap(mq.log)(qp, -qq)
        return out

    out = run(qp, qq)
    for key in ("m", "so"):  # SO3 matrices and SO(3) agree with the quaternion path
        for name, value in out[key].items():
            assert np.abs(out["q"][name] - value).max() < TIGHT, (key, name)
    assert np.abs(out["q"]["log_minus"] - out["m"]["log"]).max() < TIGHT


def test_quaternion_sign_and_near_degenerate_inputs():
    mq = SO3(representation="quaternion")
    # w ≈ 1e-12 (angle ≈ π) and w < 0 near the identity: principal angles ≤ π (edge input #7)
    qs = np.array(
        [[1e-12, 0, 1, 0], [-1e-12, 0, 1, 0], [-1.0, 1e-5, 0, 0], [-1.0, 0, 0, 0], [0.0, 0, 0, 1.0]]
    )
    p = mq.random_point(jax.random.PRNGKey(12))

    @jax.jit
    def run(qs, p):
        return (
            jax.vmap(quaternion_log)(qs),
            jax.vmap(jax.jacrev(quaternion_log))(qs),
            quaternion_log(3.0 * qs[2]),
            quaternion_to_matrix(2.0 * qs[4]),
            mq.log(p, -p),
        )

    logs, jac, scaled, r, antipodal = run(qs, p)
    np.testing.assert_allclose(
        np.linalg.norm(logs, axis=1), [np.pi - 2e-12, np.pi - 2e-12, 2e-5, 0.0, np.pi], atol=1e-15
    )
    np.testing.assert_allclose(logs[2], [-2e-5, 0, 0], atol=1e-15)
    assert np.isfinite(jac).all()
    np.testing.assert_allclose(scaled, logs[2], atol=1e-15)  # non-unit q: rotation of q/‖q‖
    np.testing.assert_allclose(r, np.diag([-1.0, -1, 1]), atol=1e-15)
    np.testing.assert_allclose(antipodal, 0.0, atol=1e-15)  # −p is the same rotation as p


def test_drift_after_1000_compositions():
    # edge input #11: the group product keeps points on the group to ~eps
    step = jnp.asarray([0.01, -0.02, 0.005])
    for man in (SO3(), SO3(representation="quaternion"), SE3(), SO(4)):
        xi = jnp.resize(step, man.tangent_shape)
        g = man.group_exp(xi)

        def body(p, _, g=g, man=man):
            return man.compose(g, p), None

        p, _ = jax.lax.scan(body, man.identity(), None, length=1000)
        assert man.point_error(p) < 1e-12, man


# --- SE3 ---------------------------------------------------------------------------------------
def test_se3_against_scipy():
    se3 = SE3()
    rng = np.random.default_rng(13)
    xi = rng.standard_normal((32, 6)) * np.array([1.5] * 3 + [3.0] * 3)
    xi[0, :3] = 0.0
    xi[1, :3] = 1e-9
    a = rng.standard_normal((4, 4))

    @jax.jit
    def run(xi, a):
        g = jax.vmap(se3.group_exp)(xi)
        logs = jax.vmap(se3.group_log)(g)
        return (
            g,
            logs,
            jax.vmap(se3.hat)(xi),
            jax.vmap(se3.hat)(logs),
            jax.vmap(se3.inverse)(g),
            se3.project(g[2], a),
        )

    g, logs, hats, log_hats, inv, proj = (np.asarray(x) for x in run(xi, a))
    for i in range(32):
        ref = sl.expm(hats[i])  # translations up to ~10: relative to the largest entry
        np.testing.assert_allclose(g[i], ref, atol=SE3_SCIPY * max(1.0, np.abs(ref).max()), rtol=0)
        if np.linalg.norm(xi[i, :3]) < np.pi:
            np.testing.assert_allclose(logs[i], xi[i], atol=1e-12)
        ref = sl.logm(g[i]).real
        np.testing.assert_allclose(
            log_hats[i], ref, atol=SE3_SCIPY * max(1.0, np.abs(ref).max()), rtol=0
        )
    np.testing.assert_allclose(inv, np.linalg.inv(g), atol=1e-12)
    # float32 (the references take the same rounded inputs)
    g32, _, hats32, log_hats32, _, _ = (
        np.asarray(x, np.float64) for x in run(jnp.asarray(xi, jnp.float32), a)
    )
    for i in range(32):
        for got, ref in ((g32[i], sl.expm(hats32[i])), (log_hats32[i], sl.logm(g32[i]).real)):
            np.testing.assert_allclose(
                got, ref, atol=SCIPY_F32 * max(1.0, np.abs(ref).max()), rtol=0
            )
    # project (spatial): the se(3) part of a p⁻¹
    b = a @ np.linalg.inv(g[2])
    want = (
        np.concatenate([[b[2, 1] - b[1, 2], b[0, 2] - b[2, 0], b[1, 0] - b[0, 1]], 2 * b[:3, 3]])
        / 2
    )
    np.testing.assert_allclose(proj, want, atol=1e-12)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_se3_translation_derivatives_at_zero_rotation(dtype):
    # edge input #14 (the jaxlie slip): ∂t/∂ω = −hat(v)/2 at ω = 0 for t = V(ω) v, and for
    # the log, ∂v/∂ω = +hat(t)/2 at fixed translation t; at ω = 0 and ω = 1e-7.
    se3 = SE3()
    v = jnp.asarray([0.7, -1.2, 2.0], dtype)
    tol = 1e-6 if dtype == jnp.float32 else 1e-12

    def exp_t(om):
        return se3.group_exp(jnp.concatenate([om, v]))[:3, 3]

    def log_v(om):
        g = jnp.eye(4, dtype=dtype).at[:3, :3].set(so3_exp(om)).at[:3, 3].set(v)
        return se3.group_log(g)[3:]

    @jax.jit
    @jax.vmap
    def jacobians(om):
        return [jac(f)(om) for jac in (jax.jacfwd, jax.jacrev) for f in (exp_t, log_v)]

    om0 = jnp.asarray([[0.0, 0.0, 0.0], [1e-7, -2e-7, 0.5e-7]], dtype)
    want = [-0.5 * hat3(v), 0.5 * hat3(v)] * 2
    # at ω = 1e-7 the exact Jacobian differs from ∓hat(v)/2 by O(θ‖v‖) ≈ 1e-7; the jaxlie
    # slip would be off by ‖v‖/2
    for got, w in zip(jacobians(om0), want, strict=True):
        np.testing.assert_allclose(got[0], w, atol=tol)
        np.testing.assert_allclose(got[1], w, atol=1e-6)
    xi = jnp.concatenate([jnp.zeros(3, dtype), v])
    jr = jax.jit(jax.jacfwd(lambda x: se3.group_log(se3.group_exp(x))))(xi)
    np.testing.assert_allclose(jr, np.eye(6), atol=tol)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_se3_edge_gradients_finite(dtype):
    se3 = SE3()
    om = jnp.asarray(_edge_rotvecs(), dtype)
    xi = jnp.concatenate([om, jnp.ones_like(om)], axis=1)

    def everything(x):
        g = se3.group_exp(x)
        return (
            g,
            se3.group_log(g),
            jax.jacrev(se3.group_exp)(x),
            jax.jacfwd(se3.group_log)(g),
            jax.jacrev(se3.group_log)(g),
        )

    for value in jax.jit(jax.vmap(everything))(xi):
        assert np.isfinite(np.asarray(value)).all()


# --- SO(d) and log_orthogonal --------------------------------------------------------------
def _logm_cases(d, delta, rng, n=6):
    rs, logs = [], []
    for _ in range(n):
        angles = rng.uniform(-np.pi + 0.05, np.pi - 0.05, d // 2)
        if delta is not None:
            angles[0] = np.pi - delta
        r, log = _rot_angles(d, angles, rng)
        rs.append(r)
        logs.append(log)
    return np.array(rs), np.array(logs)


# The reference is the logarithm the rotation was built from (exact up to the rounding of expm),
# not scipy.linalg.logm: at d = 8 logm's own error reaches 2e-14 on these cases, half the bound.
LOGM_TOL = {  # (float64, float32) max-entry error vs the exact logarithm
    None: (3e-14, 4e-6),  # generic rotations with angles in (−π + 0.05, π − 0.05)
    1e-3: (3e-12, 1e-4),  # one angle π − 1e-3 (errors ~ eps/(π − θ))
}


def test_log_orthogonal_against_the_exact_logarithm():
    rng = np.random.default_rng(14)
    f = jax.jit(jax.vmap(log_orthogonal))
    for d in range(2, 9):  # 20 rotations per cell: `python tests/test_lie_groups.py`
        cases = [_logm_cases(d, delta, rng) for delta in LOGM_TOL]
        rs = np.concatenate([c[0] for c in cases])
        for dtype, col in ((jnp.float64, 0), (jnp.float32, 1)):
            got = np.asarray(f(jnp.asarray(rs, dtype)), np.float64)
            for i, (delta, tols) in enumerate(LOGM_TOL.items()):
                err = np.abs(got[6 * i : 6 * i + 6] - cases[i][1]).max()
                assert err < tols[col], (d, dtype, delta, err)
        if d <= 4:  # the closed forms of SO(2), SO(3), SO(4)
            so = SO(d)
            got = jax.jit(jax.vmap(lambda r, so=so: so.hat(so.log(so.identity(), r))))(rs)
            want = np.concatenate([c[1] for c in cases])
            assert np.abs(got - want).max() < 2e-11


def test_son_exp_against_scipy_expm():
    rng = np.random.default_rng(15)
    for d in range(2, 9):
        so = SO(d)
        xi = rng.standard_normal((6, so.dim)) * 1.5
        xi[0] = 0.0
        run = jax.jit(lambda x, so=so: (jax.vmap(so.group_exp)(x), jax.vmap(so.hat)(x)))
        for dtype, tol in ((jnp.float64, SCIPY), (jnp.float32, SCIPY_F32)):
            got, hats = (np.asarray(a, np.float64) for a in run(jnp.asarray(xi, dtype)))
            for i in range(6):  # the reference takes the same (rounded) input
                np.testing.assert_allclose(got[i], sl.expm(hats[i]), atol=tol, rtol=0)


def _log_at_pi_rule(r):
    """The branch log_orthogonal's docstring documents for a rotation by exactly π whose −1
    eigenspace is spanned by coordinate axes S: π U on S, with U the orthogonal polar factor
    of the regularizer G restricted to S (scipy), 0 elsewhere. (I + R + eps·G is εG on S, whose
    polar factor U is skew with U² = −I, so √R = U there and log R = 2 log U = π U.) For a
    plane S = {i, j}, i < j, U = [[0, −1], [1, 0]]: log[j, i] = +π since G[j, i] > 0."""
    s = np.flatnonzero(np.diag(r) == -1.0)
    out = np.zeros_like(r)
    out[np.ix_(s, s)] = np.pi * sl.polar(_regularizer(len(r))[np.ix_(s, s)])[0]
    return out


def test_log_orthogonal_at_pi_is_finite_deterministic_and_flagged():
    """At exactly π: the documented branch (:func:`_log_at_pi_rule`) for diagonal rotations,
    to 32 eps of the dtype (measured ≤ 8 eps in float64 and 13 eps in float32; the other
    valid logs are ≥ 4.4 away), expm(log R) = R against scipy at the same 32 eps (measured
    ≤ 8 and 13 eps), the margin flags every case (< 1e-5; also a rotation by π in general
    position, rounded, for which only finite values are promised), and a second call returns
    the same bits."""
    rng = np.random.default_rng(16)
    exact = {  # exactly representable rotations by π
        2: [-np.eye(2)],
        3: [np.diag([1.0, -1, -1])],
        4: [np.diag([-1.0, -1, 1, 1]), -np.eye(4)],
        5: [np.diag([-1.0, -1, -1, -1, 1]), np.diag([1.0, -1, 1, -1, 1])],
    }
    # d = 3 agrees with SO3's rule (README): log diag(1, −1, −1) = hat(π, 0, 0)
    np.testing.assert_allclose(
        _log_at_pi_rule(exact[3][0]), hat3(np.array([np.pi, 0, 0])), rtol=0, atol=1e-15
    )
    f = jax.jit(jax.vmap(lambda r: log_orthogonal(r, return_margin=True)))
    for d, mats in exact.items():
        general = _rot_angles(d, [np.pi], rng)[0]  # in general position, rounded
        batch = np.array([*mats, general])
        for dtype in (jnp.float64, jnp.float32):
            logs, margins = f(jnp.asarray(batch, dtype))
            assert np.isfinite(logs).all() and float(margins.max()) < 1e-5
            tol = 32 * np.finfo(dtype).eps
            for r, log in zip(mats, np.asarray(logs, np.float64), strict=False):
                np.testing.assert_allclose(log, _log_at_pi_rule(r), rtol=0, atol=tol)
                np.testing.assert_allclose(sl.expm(log), r, rtol=0, atol=tol)
            np.testing.assert_array_equal(logs, f(jnp.asarray(batch, dtype))[0])  # an extra
    # away from π the margin is O(1): 2 cos(θ_max/2)/√d ≤ 1/‖(I + R)⁻¹‖_F ≤ 2 cos(θ_max/2)
    r, _ = _rot_angles(4, [2.0, 1.0], rng)
    _, margin = f(jnp.asarray(r)[None])
    assert 2 * np.cos(1.0) / 2 < float(margin[0]) <= 2 * np.cos(1.0) + 1e-12
    with pytest.raises(ValueError, match="`r`"):
        log_orthogonal(jnp.eye(3)[:2])


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_son_edge_values_and_gradients_are_finite(dtype):
    # edge inputs #15-#17: identity, tiny angles, near π, ‖ξ‖ > 2π; exp, log and their
    # Jacobians are finite in both dtypes (one compiled function per d)
    for d in (2, 4):
        so = SO(d)
        rng = np.random.default_rng(d)
        direction = rng.standard_normal(so.dim)
        direction /= np.linalg.norm(direction)
        e1 = np.zeros(so.dim)
        e1[0] = 1.0
        xi = np.stack(
            [
                0 * e1,
                1e-8 * direction,
                1e-3 * direction,
                0.5 * direction,
                (np.pi - 1e-3) * e1,
                3.0 * direction,
                9.0 * direction,
            ]
        )

        def everything(x, so=so):
            g = so.group_exp(x)
            return {
                "exp": g,
                "log": so.group_log(g),
                "jac_exp": jax.jacrev(so.group_exp)(x),
                "jac_log_fwd": jax.jacfwd(so.group_log)(g),
                "jac_log_rev": jax.jacrev(so.group_log)(g),
                "jac_round_trip": jax.jacrev(lambda y: so.group_log(so.group_exp(y)))(x),
            }

        out = jax.jit(jax.vmap(everything))(jnp.asarray(xi, dtype))
        assert out["exp"].dtype == dtype
        for name, value in out.items():
            assert np.isfinite(np.asarray(value)).all(), (d, name)
        jr = out["jac_round_trip"][:4]
        np.testing.assert_allclose(
            jr,
            np.broadcast_to(np.eye(so.dim), jr.shape),
            atol=1e-4 if dtype == jnp.float32 else 1e-9,
        )


def test_log_orthogonal_check_grads():
    rng = np.random.default_rng(17)
    check_grads(jax.jit(log_orthogonal), (jnp.eye(4),), order=1, modes=("fwd", "rev"))
    r, _ = _rot_angles(4, [2.5, -1.0], rng)
    check_grads(jax.jit(log_orthogonal), (jnp.asarray(r),), order=1, modes=("fwd", "rev"))
    r, _ = _rot_angles(3, [1.3], rng)  # the ISS path agrees with the SO3 closed form at d = 3
    np.testing.assert_allclose(
        log_orthogonal(jnp.asarray(r)), hat3(so3_log(jnp.asarray(r))), atol=1e-13
    )


def _np_qmul(a, b):
    """Hamilton product of (w, x, y, z) quaternions in numpy (an independent reference)."""
    aw, av, bw, bv = a[0], a[1:], b[0], b[1:]
    return np.concatenate([[aw * bw - av @ bv], aw * bv + bw * av + np.cross(av, bv)])


def test_so4_quaternion_pairs():
    """SO(4)'s closed forms (jaxspline/manifolds/_so4.py) against independent references, float64:
    exp(hat(ξ)) is x ↦ qexp(u) ⊗ x ⊗ conj(qexp(v)) (numpy products, u and v from ξ as the
    module docstring says) and equals scipy's expm; a matrix is read back into its pair up to
    the joint sign; the pair bracket is the matrix commutator; the log at rotation angles
    π − 1e-6 against the exact logarithm to 1e-13 (log_orthogonal: ~2e-9 there; 1e-9 within
    1e-6 of −I, where the problem's condition is eps/1e-6); and the π
    rule: log(diag(−1, −1, 1, 1)) = −π in the plane (0, 1), log(−I) = π in the planes (0, 1)
    and (2, 3), exp(log R) = R, with finite Jacobians. Rounding tolerances 1e-14 (TIGHT where
    a formula has θ-sized terms)."""
    from jaxspline.manifolds._so4 import matrix_pair_columns, pair_matrix_columns

    so = SO(4)
    rng = np.random.default_rng(18)
    xi = rng.standard_normal((8, 6)) * 1.5
    y = rng.standard_normal((8, 6))

    def qexp_np(w):
        t = np.linalg.norm(w)
        return np.concatenate([[np.cos(t / 2)], np.sin(t / 2) * w / t])

    @jax.jit
    def run(xi, y):
        g = jax.vmap(so.group_exp)(xi)
        l, r = matrix_pair_columns(unstack_matrix(g))
        back = jnp.stack([jnp.stack(row, -1) for row in pair_matrix_columns((l, r))], -2)
        br = jax.vmap(so.bracket_columns)(tuple(xi.T), tuple(y.T))
        return g, jnp.stack(l, -1), jnp.stack(r, -1), back, jnp.stack(br, -1)

    g, l, r, back, br = (np.asarray(a) for a in run(xi, y))
    eye = np.eye(4)
    for i in range(8):
        x = xi[i]
        u = np.array([x[0] + x[5], x[1] - x[4], x[2] + x[3]])
        v = np.array([x[0] - x[5], x[1] + x[4], x[2] - x[3]])
        lq, rq = qexp_np(u), qexp_np(v) * np.array([1, -1, -1, -1])
        want = np.stack([_np_qmul(_np_qmul(lq, e), rq) for e in eye], axis=1)
        np.testing.assert_allclose(g[i], want, rtol=0, atol=1e-14)
        np.testing.assert_allclose(g[i], sl.expm(np.asarray(so.hat(x))), rtol=0, atol=SCIPY)
        sign = np.sign(l[i] @ qexp_np(u))  # the pair, up to the joint sign
        np.testing.assert_allclose(sign * l[i], qexp_np(u), rtol=0, atol=1e-14)
        np.testing.assert_allclose(sign * r[i], qexp_np(v), rtol=0, atol=1e-14)
        np.testing.assert_allclose(back[i], g[i], rtol=0, atol=1e-14)
        hx, hy = np.asarray(so.hat(x)), np.asarray(so.hat(y[i]))
        np.testing.assert_allclose(np.asarray(so.hat(br[i])), hx @ hy - hy @ hx, atol=1e-14)

    # the last: both angles π − 1e-6, R within 1e-6 of −I, where the log itself is
    # ill-conditioned (~eps/(π − θ) = 2e-10: the rounding of R moves the complex structure)
    near = [_rot_angles(4, [np.pi - 1e-6, a], rng) for a in (0.3, -2.0, np.pi - 1e-6)]
    near_tol = (1e-13, 1e-13, 1e-9)
    at_pi = [np.diag([-1.0, -1, 1, 1]), -np.eye(4)]
    want_pi = [np.zeros(6), np.zeros(6)]
    want_pi[0][5] = -np.pi  # hat[1, 0] = ξ5
    want_pi[1][[0, 5]] = np.pi
    batch = jnp.asarray(np.array([r for r, _ in near] + at_pi))
    logs, jac = jax.jit(jax.vmap(lambda r: (so.group_log(r), jax.jacrev(so.group_log)(r))))(batch)
    for i, (_, exact) in enumerate(near):
        np.testing.assert_allclose(np.asarray(so.hat(logs[i])), exact, rtol=0, atol=near_tol[i])
    for i, (rot, want) in enumerate(zip(at_pi, want_pi, strict=True)):
        np.testing.assert_allclose(logs[len(near) + i], want, rtol=0, atol=1e-15)
        np.testing.assert_allclose(sl.expm(np.asarray(so.hat(want))), rot, atol=1e-15)
    assert np.isfinite(np.asarray(jac)).all()


def _accuracy_table():
    """The SO(d) log accuracy table (max entry error vs the exact logarithm)."""
    rng = np.random.default_rng(0)
    print("max |log_orthogonal(R) - log R| (R = expm of a known logarithm), 20 rotations per cell")
    print("case          dtype    " + " ".join(f"d={d:<6d}" for d in range(2, 9)))
    cases = [
        ("generic", None),
        ("pi-1e-1", 1e-1),
        ("pi-1e-2", 1e-2),
        ("pi-1e-3", 1e-3),
        ("pi-1e-6", 1e-6),
    ]
    f = jax.jit(jax.vmap(log_orthogonal))
    for name, delta in cases:
        data = [_logm_cases(d, delta, rng, n=20) for d in range(2, 9)]
        for dtype in (jnp.float64, jnp.float32):
            errs = [
                np.abs(np.asarray(f(jnp.asarray(rs, dtype)), np.float64) - want).max()
                for rs, want in data
            ]
            print(f"{name:13s} {jnp.dtype(dtype).name:8s} " + " ".join(f"{e:.1e}  " for e in errs))


if __name__ == "__main__":
    jax.config.update("jax_enable_x64", True)
    _accuracy_table()
