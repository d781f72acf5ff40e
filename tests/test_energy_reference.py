"""Covariant energies on Lie groups and spheres against an independent reference (issue #19, 9).

``js.energy(spline, j)`` = ∫ ‖V_j‖² dt (jaxspline/_objectives.py) is computed from Taylor-mode
time jets of the segment formulas (jaxspline/_jets.py). The reference here shares none of that
code: it evaluates the paper's segment formula s(τ) = geodesic(l(τ), r(τ), φ_m(τ)) in 40-digit
mpmath (the point maps of tests/_mpref.py: Rodrigues exp, atan2 log, slerp; SE3 in closed
form), with its own φ_m(τ) = τ^{m+1} Σ_{k<=m} C(m+k, k)(1 − τ)^k (the regularised incomplete
beta I_τ(m+1, m+1)), takes the time derivatives s', s'', s''' by 7-point central differences
in τ of that point map, and forms V_j with the textbook geometry below. Segments are
differentiated from their own formula (the stencil never crosses a knot), so the C^m
smoothness at the knots does not enter.

Metrics (``manifold.inner`` is the plain Euclidean sum of tangent coordinates on every
manifold here):

* SO3 (matrix and quaternion points): ‖ω‖², ω the angular velocity (spatial ṡ = hat(ω) s);
  i.e. *half* the Frobenius metric ‖hat ω‖²_F = 2‖ω‖², the bi-invariant metric, with the same
  Levi-Civita connection. Reference, body trivialisation ω_b = vee(Rᵀ Ṙ):
  V_1 = ω_b, V_2 = ω̇_b = vee(skew(Rᵀ R̈)), V_3 = ω̈_b + ½ ω_b × ω̇_b with
  ω̈_b = vee(skew(Ṙᵀ R̈ + Rᵀ R⃛)). (For a field R hat(η) along R(t), D η/dt = η̇ + ½ ω_b × η:
  ∇_X Y = ½ [X, Y] on left-invariant fields; the norms equal the spatial ones since ω = R ω_b.)
  The sign of the ½ term is pinned by ``test_reference_geometry_on_closed_form_curves``: on a
  coning motion it agrees with the Gauss formula in R^{3x3} (the tangential projection
  P_R(M) = R skew(Rᵀ M) of the ambient derivative, the Levi-Civita connection of the embedded
  SO(3)) and with the closed form, and the opposite sign does not.
* S^2: the round metric, tangents as ambient vectors. V_1 = ṡ, V_2 = P_s s̈, V_3 = P_s d/dt(P_s s̈)
  = P_s s⃛ − (s·s̈) ṡ, with P_s = I − s sᵀ (Gauss formula).
* SE3: twists ξ = (ω, v) with ṡ = hat(ξ) s (spatial), ‖ξ‖² = ‖ω‖² + ‖v‖² (not a Riemannian
  metric: SE3 has no bi-invariant one). The reference transcribes the documented definition with
  its own hat and projection P(M) = (vee skew of the 3x3 block, the translation column):
  V_1 = P(ṡ s⁻¹), V_2 = P(s̈ s⁻¹), V_3 = P(s⃛ s⁻¹ − s̈ s⁻¹ ṡ s⁻¹ + hat(V_2) hat(V_1)) (the
  derivative of hat(V_2) s, projected). On a screw motion e^{t hat ξ} this gives
  V_2 = (0, ω × v) ≠ 0 and V_3 = 0.
* SO3 × R^3: the product metric; the energy is the sum of the factors' (R^3: ordinary
  derivatives).

Cases: SO3 with quaternion points (m = 3; the sign of one knot's quaternion flipped), SE3
(m = 3), S^2 (m = 2) and SO3 × R^3 with matrix points (m = 2; this is the matrix-SO3 case, the
R^3 data small so that the rotation factor carries 47-68% of each energy), 5 knots, h in
[0.5, 1.5], geodesic angles from l to r <= 1.75 rad, h‖v‖ <= 0.7.

Quadrature: the library's default, 16 Gauss–Legendre nodes per segment, and the reference with
the same rule (numpy's ``leggauss``), so the comparison measures the integrand V_j at the
nodes. On SO3 (quaternions) and S^2 the reference is also evaluated with 24 nodes, the
integral itself (24 and 32 nodes agree to <= 1.5e-15 relative on every case): that bounds
the error of the 16-node rule, 4.0e-11 relative for the m = 3 jerk energy.

Reference accuracy: 40 digits, step δ = 1e-6 in τ; the stencil's truncation error is
O(δ⁴ s^(7)) ~ 1e-24 and its rounding error ~1e-40/δ³ = 1e-22 (measured: the energies with
δ = 1e-5 and 1e-6 agree to 1e-18 relative, the δ = 1e-5 error), far below float64.

Cost (2 CPU cores): one jitted program (E_1, E_2, E_3 at once) per manifold, shared by the
random and the closed-form case (same shapes): 10-16 s of CPU to trace and compile each; the
mpmath reference ~7 s in all.
"""

from __future__ import annotations

import functools
from math import comb

import jax
import jax.numpy as jnp
import mpmath as mp
import numpy as np
import pytest
from _mpref import Reference, _se3_exp, so3_exp
from scipy.spatial.transform import Rotation

import jaxspline as js
from jaxspline.manifolds import SE3, SO3, Euclidean, Product, Sphere

mp.mp.dps = 40
_F = mp.mpf

#: Tolerances, float64: relative errors |library − reference| / reference over E_1, E_2, E_3.
#: Same 16-node rule: the library's rounding error in V_j at the nodes only. Measured worst
#: 6.6e-16 (S^2, E_2; <= 3.6e-16 on the groups); bound 15x above.
RTOL_SAME_RULE = 1e-14
#: Against the integral (24-node reference): adds the 16-node rule's quadrature error.
#: Measured worst 4.0e-11 (SO3 quaternions, m = 3, E_3; S^2 with m = 2: 6.1e-15); bound 10x.
RTOL_INTEGRAL = 4e-10
#: Closed forms (one-parameter subgroups, a great circle, a screw), |E_j − exact| divided by
#: ‖ξ0‖^(2j) T (the size of E_j for a speed ‖ξ0‖). Measured worst 5.7e-16 (SO3 quaternions,
#: E_1; E_2, E_3 <= 6e-17 where the exact value is nonzero, <= 1e-23 where it is 0); bound 17x.
CLOSED_TOL = 1e-14
#: The reference against closed forms on analytic curves (absolute, on quantities of size
#: ~1). Measured worst 3.2e-23 (SE3 screw, V_3; the FD truncation); bound 10x.
REF_TOL = mp.mpf("3e-22")

N_KNOTS = 5
NODES = 16
#: The integral: 24 nodes agree with 32 to <= 1.5e-15 relative on these data.
INTEGRAL_NODES = 24
INTEGRAL_CASES = ("SO3_quat", "S2")

# --- the reference (mpmath) ------------------------------------------------------------------

#: Central differences on offsets −3..3 (steps of δ) for the derivatives of order 0..3
#: (orders 6, 6, 6 and 4 of accuracy; the standard Fornberg weights).
_STENCIL = (
    (0, 0, 0, 1, 0, 0, 0),
    (_F(-1) / 60, _F(3) / 20, _F(-3) / 4, 0, _F(3) / 4, _F(-3) / 20, _F(1) / 60),
    (_F(1) / 90, _F(-3) / 20, _F(3) / 2, _F(-49) / 18, _F(3) / 2, _F(-3) / 20, _F(1) / 90),
    (_F(1) / 8, -1, _F(13) / 8, 0, _F(-13) / 8, 1, _F(-1) / 8),
)
_DELTA = _F("1e-6")


def _phi(m, tau):
    """φ_m(τ) = I_τ(m+1, m+1) = τ^{m+1} Σ_{k=0}^{m} C(m+k, k) (1 − τ)^k."""
    return tau ** (m + 1) * sum(comb(m + k, k) * (1 - tau) ** k for k in range(m + 1))


def _derivatives(curve, t, scale=1):
    """[c, c', c'', c'''] at t by the 7-point stencils; derivatives divided by scale^j."""
    vals = [curve(t + k * _DELTA) for k in range(-3, 4)]
    out = []
    for j, weights in enumerate(_STENCIL):
        acc = 0 * vals[0]
        for c, v in zip(weights, vals, strict=True):
            if c != 0:
                acc = acc + v * c  # matrix * scalar (scalar * matrix is slow)
        out.append(acc / (_DELTA * scale) ** j)
    return out


def _hat3(w):
    return mp.matrix([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def _vee_skew3(a):
    """vee((a − aᵀ)/2) of the top-left 3x3 block."""
    return mp.matrix([(a[2, 1] - a[1, 2]) / 2, (a[0, 2] - a[2, 0]) / 2, (a[1, 0] - a[0, 1]) / 2])


def _cross(a, b):
    return mp.matrix(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def _sq(a):
    """Sum of squares of all entries."""
    return mp.fsum(a[i, j] ** 2 for i in range(a.rows) for j in range(a.cols))


def _so3_fields(d, sign=1):
    """Body V_1, V_2, V_3 of a rotation curve from [R, Ṙ, R̈, R⃛] (``sign`` of the ½ term; the
    closed-form test flips it to show that the sign matters)."""
    r, r1, r2, r3 = d
    wb = _vee_skew3(r.T * r1)
    wb1 = _vee_skew3(r.T * r2)
    wb2 = _vee_skew3(r1.T * r2 + r.T * r3)
    return wb, wb1, wb2 + _cross(wb, wb1) * (_F(sign) / 2)


def _so3_fields_ambient(d):
    """Gauss formula in R^{3x3}: V_2 = P_R(R̈), V_3 = P_R(d/dt V_2), P_R(M) = R skew(Rᵀ M), as
    body coordinates vee(Rᵀ V)."""
    r, r1, r2, r3 = d

    def skew(a):
        return (a - a.T) / 2

    v2 = r * skew(r.T * r2)
    dv2 = r1 * skew(r.T * r2) + r * skew(r1.T * r2 + r.T * r3)
    v3 = r * skew(r.T * dv2)
    return _vee_skew3(r.T * r1), _vee_skew3(r.T * v2), _vee_skew3(r.T * v3)


def _sphere_fields(d):
    s, s1, s2, s3 = d
    ss2, ss3 = (s.T * s2)[0], (s.T * s3)[0]
    return s1, s2 - s * ss2, s3 - s * ss3 - s1 * ss2


def _se3_hat(xi):
    """4x4 [[hat ω, v], [0, 0]] of a twist (ω, v) (numpy or mpmath entries)."""
    out = mp.zeros(4, 4)
    k = _hat3([xi[0], xi[1], xi[2]])
    for i in range(3):
        out[i, 3] = xi[3 + i]
        for j in range(3):
            out[i, j] = k[i, j]
    return out


def _se3_project(a):
    w = _vee_skew3(a)
    return mp.matrix([w[0], w[1], w[2], a[0, 3], a[1, 3], a[2, 3]])


def _se3_fields(d):
    s, s1, s2, s3 = d
    si = s**-1
    v1, v2 = _se3_project(s1 * si), _se3_project(s2 * si)
    v3 = _se3_project(s3 * si - s2 * si * s1 * si + _se3_hat(v2) * _se3_hat(v1))
    return v1, v2, v3


def _euclidean_fields(d):
    return d[1], d[2], d[3]


_FIELDS = {
    "so3": _so3_fields,
    "so3_quat": _so3_fields,
    "sphere": _sphere_fields,
    "se3": _se3_fields,
    "euclidean": _euclidean_fields,
}


def _np_se3_hat(xi):
    xi = np.asarray(xi, np.float64)
    out = np.zeros((4, 4))
    out[:3, :3] = [[0, -xi[2], xi[1]], [xi[2], 0, -xi[0]], [-xi[1], xi[0], 0]]
    out[:3, 3] = xi[3:]
    return out


def _np_se3_exp(xi):
    """e^{hat ξ} in closed form: [[R, V v], [0, 1]], R from scipy's rotation vector (orthogonal
    to ~1e-16; scipy.linalg.expm's rotation block is off by 1e-13 here, which shows in E_1),
    V = I + (1 − cos θ)/θ² K + (θ − sin θ)/θ³ K², K = hat ω."""
    w, v = xi[:3], xi[3:]
    th = np.linalg.norm(w)
    if th == 0:
        return _np_se3_hat(xi) + np.eye(4)
    k = _np_se3_hat(np.concatenate([w, np.zeros(3)]))[:3, :3]
    out = np.eye(4)
    out[:3, :3] = Rotation.from_rotvec(w).as_matrix()
    vm = np.eye(3) + (1 - np.cos(th)) / th**2 * k + (th - np.sin(th)) / th**3 * (k @ k)
    out[:3, 3] = vm @ v
    return out


def reference_energies(kind, m, times, points, vel, nodes):
    """[E_1, E_2, E_3] (mpmath) of the two-step spline (k = 1, φ_m) on one manifold kind,
    ``nodes`` Gauss–Legendre nodes per segment."""
    ref = Reference(kind, hat=_np_se3_hat)
    x, w = np.polynomial.legendre.leggauss(nodes)
    total = [_F(0)] * 3
    for i in range(len(times) - 1):
        h = _F(float(times[i + 1])) - _F(float(times[i]))
        p0, p1 = ref._point(points[i]), ref._point(points[i + 1])
        v0, v1 = ref._tangent(vel[i]), ref._tangent(vel[i + 1])

        def curve(tau, p0=p0, p1=p1, v0=v0, v1=v1, h=h):
            left = ref._exp(p0, v0 * (tau * h))
            right = ref._exp(p1, v1 * ((tau - 1) * h))
            return ref._geodesic(left, right, _phi(m, tau))

        for xk, wk in zip(x, w, strict=True):
            fields = _FIELDS[kind](_derivatives(curve, (_F(float(xk)) + 1) / 2, scale=h))
            for j, v in enumerate(fields):
                total[j] += h * _F(float(wk)) / 2 * _sq(v)
    return total


# --- data (numpy / scipy) --------------------------------------------------------------------


def _times(rng):
    return np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 1.5, N_KNOTS - 1))])


def _rotations(rng, step=0.6):
    """A chain of rotation matrices, neighbours ~``step`` rad apart (far from the cut locus)."""
    rots = [Rotation.from_rotvec(rng.normal(size=3))]
    for _ in range(N_KNOTS - 1):
        rots.append(Rotation.from_rotvec(step * rng.normal(size=3)) * rots[-1])
    return np.stack([r.as_matrix() for r in rots])


def _to_quaternions(mats):
    """(w, x, y, z), with the sign of knot 2 flipped (the library takes the short way)."""
    q = Rotation.from_matrix(mats).as_quat()[:, [3, 0, 1, 2]]
    q[2] *= -1.0
    return q


def _random_case(name, seed=0):
    """(times, points, velocities) for the library, and [(kind, points, velocities)] per factor
    for the reference, with m; velocities are standard normal times 0.5 (h‖v‖ <= ~2)."""
    rng = np.random.default_rng(seed)
    times = _times(rng)
    rots = _rotations(rng)
    if name == "S2":  # p_i = R_i e_3: neighbours as far apart as the rotations
        p = rots[:, :, 2].copy()
        v = 0.5 * rng.normal(size=(N_KNOTS, 3))
        v -= np.sum(v * p, axis=1, keepdims=True) * p
        return times, p, v, [("sphere", p, v)]
    w = 0.5 * rng.normal(size=(N_KNOTS, 3))
    if name == "SO3":
        return times, rots, w, [("so3", rots, w)]
    if name == "SO3_quat":
        return times, _to_quaternions(rots), w, [("so3", rots, w)]
    if name == "SE3":
        x, u = rng.normal(size=(N_KNOTS, 3)), 0.5 * rng.normal(size=(N_KNOTS, 3))
        g = np.tile(np.eye(4), (N_KNOTS, 1, 1))
        g[:, :3, :3], g[:, :3, 3] = rots, x
        xi = np.concatenate([w, u], axis=1)
        return times, g, xi, [("se3", g, xi)]
    # SO3xR3: the R^3 steps are small, so that both factors weigh in each energy
    x, u = np.cumsum(0.3 * rng.normal(size=(N_KNOTS, 3)), 0), 0.2 * rng.normal(size=(N_KNOTS, 3))
    return times, (rots, x), (w, u), [("so3", rots, w), ("euclidean", x, u)]


#: name -> (manifold, m): m = 2 (the default) and m = 3 (C^3, a continuous jerk) both appear.
CASES = {
    "SO3_quat": (SO3(representation="quaternion"), 3),
    "SE3": (SE3(), 3),
    "S2": (Sphere(2), 2),
    "SO3xR3": (Product(SO3(), Euclidean(3)), 2),
}


@functools.cache
def _reference(name, nodes):
    """Reference energies (float) of ``_random_case(name)``; SO3 and SO3_quat share data."""
    m = CASES[name][1]
    times, _, _, factors = _random_case(name)
    total = np.zeros(3)
    for kind, p, v in factors:
        total += np.array([float(e) for e in reference_energies(kind, m, times, p, v, nodes)])
    return total


@jax.jit
def _energies(spline):
    """The library's E_1, E_2, E_3 (16 nodes per segment), one program per manifold."""
    return jnp.stack([js.energy(spline, j) for j in (1, 2, 3)])


def _library(name, times, points, vel):
    man, m = CASES[name]
    spline = js.interpolate(
        jnp.asarray(times),
        jax.tree.map(jnp.asarray, points),
        jax.tree.map(jnp.asarray, vel),
        m=m,
        manifold=man,
    )
    return np.asarray(_energies(spline))


# --- tests -----------------------------------------------------------------------------------


def test_reference_geometry_on_closed_form_curves():
    """The reference's derivatives and geometry on analytic curves with known answers, to
    REF_TOL = 3e-22 (relative, or absolute on vectors of size ~1; measured <= 3.2e-23, the FD
    truncation):

    * SO3, coning R(t) = e^{t hat a} e^{t hat b}: ω_b = e^{−t hat b} a + b, so ‖V_1‖² = ‖a + b‖²,
      V_2 = −b × ω_b (‖V_2‖² = ‖a × b‖²) and V_3 = b × (b × ω) − ½ ω × (b × ω) at t = 0;
      the body formula equals the Gauss (ambient projection) formula, and with −½ it does not;
    * S^2, a latitude circle (r cos ωt, r sin ωt, z): ‖V_2‖ = r z ω², ‖V_3‖ = r z² ω³
      (geodesic curvature z/r);
    * SE3, a screw e^{t hat ξ} g: V_1 = ξ, V_2 = (0, ω × v), V_3 = 0.
    """
    a, b = mp.matrix([0.3, -0.7, 0.5]), mp.matrix([0.9, 0.2, -0.4])

    def coning(t):
        return so3_exp(t * a) * so3_exp(t * b)

    for t in (_F(0), _F("0.37")):
        d = _derivatives(coning, t)
        body, ambient = _so3_fields(d), _so3_fields_ambient(d)
        for x, y in zip(body, ambient, strict=True):
            assert mp.norm(x - y) <= REF_TOL * (1 + mp.norm(y))
        wrong = _so3_fields(d, sign=-1)[2]
        assert mp.norm(wrong - ambient[2]) > 1e-2
        wb = so3_exp(-t * b) * a + b
        assert mp.norm(body[0] - wb) <= REF_TOL
        assert mp.norm(body[1] + _cross(b, wb)) <= REF_TOL
    w0 = a + b
    v3 = _cross(b, _cross(b, w0)) - _cross(w0, _cross(b, w0)) / 2
    assert abs(_sq(body[2]) - _sq(v3)) <= REF_TOL * _sq(v3)  # constant along the cone

    r, z, om = _F("0.6"), _F("0.8"), _F("1.7")

    def circle(t):
        return mp.matrix([r * mp.cos(om * t), r * mp.sin(om * t), z])

    v1, v2, v3 = _sphere_fields(_derivatives(circle, _F("0.4")))
    for got, want in (
        (_sq(v1), (r * om) ** 2),
        (_sq(v2), (r * z * om**2) ** 2),
        (_sq(v3), (r * z**2 * om**3) ** 2),
    ):
        assert abs(got - want) <= REF_TOL * want

    xi = mp.matrix([0.4, -0.3, 0.8, 1.1, 0.5, -0.6])
    g0 = _se3_hat(mp.matrix([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]))
    g0 = _se3_exp(g0)

    def screw(t):
        return _se3_exp(t * _se3_hat(xi)) * g0

    v1, v2, v3 = _se3_fields(_derivatives(screw, _F("0.3")))
    w_cross_v = _cross(xi[:3], xi[3:])
    want2 = mp.matrix([0, 0, 0, w_cross_v[0], w_cross_v[1], w_cross_v[2]])
    assert mp.norm(v1 - xi) <= REF_TOL and mp.norm(v2 - want2) <= REF_TOL
    assert mp.norm(v3) <= REF_TOL


@pytest.mark.parametrize("name", list(CASES))
def test_energies_against_reference(name):
    """E_1, E_2, E_3 of a random 5-knot spline (k = 1; m = 2 or 3; h in [0.5, 1.5]) against the
    mpmath reference with the same 16-node rule, to RTOL_SAME_RULE; on SO3 (quaternions) and S^2
    also against the integral (the reference with 24 nodes), to RTOL_INTEGRAL."""
    times, points, vel, _ = _random_case(name)
    got = _library(name, times, points, vel)
    same = _reference(name, NODES)
    err = np.abs(got - same) / np.abs(same)
    print(name, "energies", got, "rel. err, same rule", err)
    assert np.all(err <= RTOL_SAME_RULE), err
    if name in INTEGRAL_CASES:
        integral = _reference(name, INTEGRAL_NODES)
        err = np.abs(got - integral) / np.abs(integral)
        print(name, "rel. err against the integral", err)
        assert np.all(err <= RTOL_INTEGRAL), err


def _closed_form_case(name):
    """Frames (times, points, velocities) sampled from a curve with known energies, the exact
    (E_1, E_2, E_3), and ‖ξ0‖² (the squared speed)."""
    rng = np.random.default_rng(1)
    times = _times(rng)
    length = times[-1] - times[0]
    w0, u0 = np.array([0.8, -0.5, 0.9]), np.array([0.7, 0.4, -1.1])
    rot0 = Rotation.from_rotvec([0.3, 1.0, -0.2])
    rots = np.stack([(Rotation.from_rotvec(t * w0) * rot0).as_matrix() for t in times])
    wn = np.tile(w0, (N_KNOTS, 1))
    ww = float(w0 @ w0)
    if name == "S2":  # the great circle cos(ωt) a + sin(ωt) b, ω = ‖w0‖ (a, b orthonormal)
        a, b, om = np.array([0.6, 0.0, 0.8]), np.array([0.0, 1.0, 0.0]), np.sqrt(ww)
        p = np.cos(om * times)[:, None] * a + np.sin(om * times)[:, None] * b
        v = om * (-np.sin(om * times)[:, None] * a + np.cos(om * times)[:, None] * b)
        return times, p, v, (ww * length, 0.0, 0.0), ww
    if name == "SO3_quat":  # the one-parameter subgroup e^{t hat w0} R0 (spatial velocity w0)
        return times, _to_quaternions(rots), wn, (ww * length, 0.0, 0.0), ww
    if name == "SE3":  # the screw e^{t hat ξ} g0, ξ = (w0, u0): V_2 = (0, w0 × u0), V_3 = 0
        xi = np.concatenate([w0, u0])
        g0 = np.eye(4)
        g0[:3, :3], g0[:3, 3] = rot0.as_matrix(), [0.2, -0.1, 0.4]
        g = np.stack([_np_se3_exp(t * xi) @ g0 for t in times])
        wxu = np.cross(w0, u0)
        return (
            times,
            g,
            np.tile(xi, (N_KNOTS, 1)),
            (float(xi @ xi) * length, float(wxu @ wxu) * length, 0.0),
            float(xi @ xi),
        )
    x = np.array([0.5, 0.1, -0.3]) + times[:, None] * u0  # SO3xR3: subgroup x straight line
    return (
        times,
        (rots, x),
        (wn, np.tile(u0, (N_KNOTS, 1))),
        ((ww + float(u0 @ u0)) * length, 0.0, 0.0),
        ww + float(u0 @ u0),
    )


@pytest.mark.parametrize("name", list(CASES))
def test_energies_closed_form(name):
    """One-parameter subgroups (SO3 quaternions, SO3 matrices × a straight line), a great circle at
    constant speed (S^2) and a screw motion (SE3): the spline through frames sampled from the
    curve is the curve, so E_1 = ‖ξ‖² T, E_2 = E_3 = 0, except SE3's E_2 = ‖ω × v‖² T (see
    the module docstring). |E_j − exact| <= CLOSED_TOL · ‖ξ‖^(2j) T."""
    times, points, vel, want, scale = _closed_form_case(name)
    got = _library(name, times, points, vel)
    length = times[-1] - times[0]
    err = np.abs(got - np.array(want)) / (scale ** np.arange(1, 4) * length)
    print(name, "closed form", got, "scaled err", err)
    assert np.all(err <= CLOSED_TOL), err
