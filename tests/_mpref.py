"""An independent arbitrary-precision reference for two-step splines (m = 2, k = 1), in mpmath.

It transcribes the paper's construction directly, with none of jaxspline's numerics (no θ²
forms, no Taylor branches, no quaternions): on segment i, τ = (t − t_i)/h_i,

    l(τ) = Exp_{p_i}(τ h_i v_i),   r(τ) = Exp_{p_{i+1}}((τ − 1) h_i v_{i+1}),
    s(τ) = the point at fraction φ_2(τ) = 10τ³ − 15τ⁴ + 6τ⁵ of the geodesic from l to r.

* R^d: Exp_p(v) = p + v, geodesic = (1 − w) l + w r (eq. 6).
* Matrix groups, spatial convention (eq. 15–17): Exp_p(ξ) = expm(hat ξ) p and
  geodesic(l, r, w) = expm(w logm(r l⁻¹)) l. SO3: the Rodrigues formula and an atan2 angle;
  SE3: the same with the V matrix (t = V ρ, solved for ρ in the log); SO(d): mpmath's
  ``expm`` and a principal log from the eigen-decomposition (``mp.eig``, log of each
  eigenvalue). mpmath's own ``logm`` is not used: it returned a non-principal branch for
  rotations in SO(4) with an angle near π (3.05 rad; error 2.1 against scipy's ``logm``).
* S^d (eq. 29–33): Exp_p(v) = cos‖v‖ p + sin‖v‖ v/‖v‖, slerp with θ = atan2(‖q − ⟨p,q⟩p‖, ⟨p,q⟩).

Inputs are the float64 numbers the spline under test received, so the reference has the same
input rounding and measures only the error of the evaluation. Not for the cut locus (a
rotation by exactly π, antipodal points), where the geodesic is not unique.
"""

from __future__ import annotations

import mpmath as mp
import numpy as np

mp.mp.dps = 40


def phi2(tau):
    return tau**3 * (10 - 15 * tau + 6 * tau**2)


def _mat(a):
    a = np.asarray(a, dtype=np.float64)
    return mp.matrix([[mp.mpf(float(x)) for x in row] for row in a])


def _vec(a):
    return mp.matrix([mp.mpf(float(x)) for x in np.asarray(a, dtype=np.float64).ravel()])


def _to_np(a):
    return np.array([[float(mp.re(x)) for x in row] for row in a.tolist()], dtype=np.float64)


# --- geometry -------------------------------------------------------------------------------


def _so3_exp(w):
    """expm(hat w) by Rodrigues, in mpmath."""
    th = mp.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2)
    k = mp.matrix([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if th == 0:
        return mp.eye(3)
    return mp.eye(3) + (mp.sin(th) / th) * k + ((1 - mp.cos(th)) / th**2) * (k * k)


def _so3_log(r):
    """vee(logm r) with the angle from atan2 (principal, 0 <= θ < π)."""
    a = (r - r.T) / 2
    w = mp.matrix([a[2, 1], a[0, 2], a[1, 0]])
    s = mp.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2)
    c = (r[0, 0] + r[1, 1] + r[2, 2] - 1) / 2
    th = mp.atan2(s, c)
    if s == 0:
        return mp.matrix([0, 0, 0])
    return (th / s) * w


def _so3_v(w):
    """The SE(3) V matrix I + (1 − cos θ)/θ² K + (θ − sin θ)/θ³ K², in mpmath."""
    th = mp.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2)
    k = mp.matrix([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if th == 0:
        return mp.eye(3)
    return mp.eye(3) + ((1 - mp.cos(th)) / th**2) * k + ((th - mp.sin(th)) / th**3) * (k * k)


def _se3_matrix(top_left, column, corner):
    """[[top_left, column], [0, corner]]: corner 1 for a group element, 0 for a twist."""
    out = mp.zeros(4, 4)
    out[3, 3] = corner
    for i in range(3):
        out[i, 3] = column[i]
        for j in range(3):
            out[i, j] = top_left[i, j]
    return out


def _se3_exp(a):
    """expm of a 4x4 twist matrix [[K, ρ], [0, 0]] in closed form."""
    w = mp.matrix([a[2, 1], a[0, 2], a[1, 0]])
    rho = mp.matrix([a[0, 3], a[1, 3], a[2, 3]])
    return _se3_matrix(_so3_exp(w), _so3_v(w) * rho, 1)


def _se3_log(g):
    """The 4x4 twist matrix of the principal log of g = [[R, t], [0, 1]]."""
    rot = mp.matrix([[g[i, j] for j in range(3)] for i in range(3)])
    w = _so3_log(rot)
    rho = mp.lu_solve(_so3_v(w), mp.matrix([g[0, 3], g[1, 3], g[2, 3]]))
    k = mp.matrix([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    return _se3_matrix(k, rho, 0)


def _son_log(r):
    """Principal log of a rotation matrix from its eigen-decomposition: V diag(log λ) V⁻¹."""
    lam, vec = mp.eig(r)
    out = vec * mp.diag([mp.log(x) for x in lam]) * vec**-1
    return mp.matrix([[mp.re(out[i, j]) for j in range(r.cols)] for i in range(r.rows)])


class Reference:
    """Two-step spline (m = 2, k = 1) evaluated in mpmath for one manifold kind.

    ``kind``: "euclidean", "so3" (matrix points), "so3_quat" (quaternion points (w, x, y, z);
    the result is the rotation matrix), "son" or "se3" (with the manifold's ``hat``, a linear
    map from coordinates to the algebra), "sphere". Products are evaluated factor by factor.
    """

    def __init__(self, kind, hat=None):
        self.kind = kind
        self.hat = hat

    def _exp(self, p, v):
        k = self.kind
        if k == "euclidean":
            return p + v
        if k in ("so3", "so3_quat"):
            return _so3_exp(v) * p
        if k == "son":
            return mp.expm(v) * p
        if k == "se3":
            return _se3_exp(v) * p
        if k == "sphere":
            nv = mp.norm(v)
            if nv == 0:
                return p
            return mp.cos(nv) * p + (mp.sin(nv) / nv) * v
        raise ValueError(k)

    def _geodesic(self, p, q, w):
        k = self.kind
        if k == "euclidean":
            return (1 - w) * p + w * q
        if k in ("so3", "so3_quat"):
            return _so3_exp(w * _so3_log(q * p**-1)) * p
        if k == "son":
            return mp.expm(w * _son_log(q * p**-1)) * p
        if k == "se3":
            return _se3_exp(w * _se3_log(q * p**-1)) * p
        if k == "sphere":
            c = (p.T * q)[0]
            perp = q - c * p
            th = mp.atan2(mp.norm(perp), c)
            if th == 0:
                return p
            return (mp.sin((1 - w) * th) * p + mp.sin(w * th) * q) / mp.sin(th)
        raise ValueError(k)

    def _point(self, p):
        k = self.kind
        if k == "so3_quat":
            w, x, y, z = (mp.mpf(float(c)) for c in np.asarray(p, np.float64))
            n2 = w * w + x * x + y * y + z * z
            s = 2 / n2
            return mp.matrix(
                [
                    [1 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)],
                    [s * (x * y + w * z), 1 - s * (x * x + z * z), s * (y * z - w * x)],
                    [s * (x * z - w * y), s * (y * z + w * x), 1 - s * (x * x + y * y)],
                ]
            )
        if k in ("so3", "son", "se3"):
            return _mat(p)
        return _vec(p)

    def _tangent(self, v):
        if self.kind in ("son", "se3"):
            return _mat(self.hat(v))
        return _vec(v)

    def _components(self, p0, v0, p1, v1, h, tau):
        tau, h = mp.mpf(tau), mp.mpf(float(h))
        l = self._exp(self._point(p0), (tau * h) * self._tangent(v0))
        r = self._exp(self._point(p1), ((tau - 1) * h) * self._tangent(v1))
        return l, r, tau

    def components(self, p0, v0, p1, v1, h, tau):
        """(l(τ), r(τ)): the two Taylor components of one segment, float64 numpy (2-d; rotation
        matrices for quaternions; (d, 1) columns for vectors). Their geodesic angle and the
        data sizes set the conditioning κ the edge matrix holds the spline to."""
        l, r, _ = self._components(p0, v0, p1, v1, h, tau)
        return _to_np(l), _to_np(r)

    def segment_point(self, p0, v0, p1, v1, h, tau):
        l, r, tau = self._components(p0, v0, p1, v1, h, tau)
        return _to_np(self._geodesic(l, r, phi2(tau)))

    def __call__(self, times, points, vel, t):
        """s(t) for one query t in [t_0, t_{n−1}] (float64 inputs; numpy result)."""
        times = np.asarray(times, np.float64)
        i = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
        h = times[i + 1] - times[i]
        tau = (mp.mpf(float(t)) - mp.mpf(float(times[i]))) / mp.mpf(float(h))
        return self.segment_point(points[i], vel[i], points[i + 1], vel[i + 1], h, tau)


# --- single maps and their Jacobians (tests/test_lie_groups.py, the float64 Taylor switches) --
# The same closed forms as above (Rodrigues, the V matrix, the atan2 angle), plus the unit
# quaternion, for one input of float64 numbers; Jacobians by central differences in mpmath
# (step 1e-15 at 40 digits: truncation ~1e-31, rounding ~1e-25 relative, far below float64).


def quaternion_exp(w):
    """(cos(θ/2), sin(θ/2) ω/θ) of a 3-vector ω (an mp.matrix), as a 4-vector."""
    th = mp.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2)
    s = mp.sin(th / 2) / th if th != 0 else mp.mpf(1) / 2
    return mp.matrix([mp.cos(th / 2), s * w[0], s * w[1], s * w[2]])


def quaternion_log(q):
    """ω = 2 atan2(‖v‖, w) v/‖v‖ of q = (w, v) flipped to w >= 0 (any nonzero scale)."""
    if q[0] < 0:
        q = -q
    s = mp.sqrt(q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    return (2 * mp.atan2(s, q[0]) / s) * mp.matrix([q[1], q[2], q[3]])


#: Rodrigues' rotation matrix of a 3-vector ω; vee(log r) of a 3x3 mp.matrix (skew part and
#: an atan2 angle): the Reference's own maps, under public names.
so3_exp, so3_log = _so3_exp, _so3_log


def se3_exp(xi):
    """The 4x4 pose exp(hat ξ) of a twist ξ = (ω, v) (6-vector): (R, V v)."""
    w = mp.matrix([xi[0], xi[1], xi[2]])
    return _se3_matrix(_so3_exp(w), _so3_v(w) * mp.matrix([xi[3], xi[4], xi[5]]), 1)


def se3_log(g):
    """The twist (ω, V⁻¹ t) of a 4x4 pose g, as a 6-vector."""
    a = _se3_log(g)
    return mp.matrix([a[2, 1], a[0, 2], a[1, 0], a[0, 3], a[1, 3], a[2, 3]])


def flat(a):
    """An mp.matrix (any shape) as a list of its entries, row-major."""
    return [a[i, j] for i in range(a.rows) for j in range(a.cols)]


def jacobian(f, x, h="1e-15"):
    """∂f/∂x by central differences: f maps an mp.matrix column x to an mp.matrix; the result
    is a float64 array of shape (f's entries, len(x))."""
    h = mp.mpf(h)
    cols = []
    for j in range(x.rows):
        e = mp.zeros(x.rows, 1)
        e[j] = h
        cols.append(
            [(a - b) / (2 * h) for a, b in zip(flat(f(x + e)), flat(f(x - e)), strict=True)]
        )
    return np.array([[float(c[i]) for c in cols] for i in range(len(cols[0]))])


def to_np(a):
    """An mp.matrix as a float64 array (a column as a 1-D array)."""
    out = _to_np(a)
    return out[:, 0] if a.cols == 1 else out
