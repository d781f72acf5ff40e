"""SE(3), rigid motions, as 4x4 homogeneous matrices (Section 4.1, Fig. 2).

A point is g = [[R, t], [0, 1]] (R ∈ SO(3), t ∈ R³). Tangent coordinates are twists
ξ = (ω, v) ∈ R⁶, **ω first**, with hat(ξ) = [[hat(ω), v], [0, 0]]; in the spatial convention
(default) ṡ = hat(ξ) s, in the body convention ṡ = s hat(ξ) (:mod:`jaxspline.manifolds._lie`).
The "geodesics" ``exp``/``geodesic`` are the one-parameter subgroup translates e^{t hat(ξ)} g
(screw motions), which is eq. (15)–(17) read literally for SE(3). SE(3) has no bi-invariant
metric, so unlike on SO(d) these are the geodesics of the group's canonical (Cartan–Schouten)
connection, not of a Riemannian metric. (The paper's Fig. 2 example treats a pose as a point
of SO(3) × R³ instead: ``Product(SO3(), Euclidean(3))``.) ``inner`` is the Euclidean product
of twists.

Closed forms (θ = ‖ω‖, Ω = hat(ω); all coefficients are functions of θ² with Taylor branches,
so values and derivatives of every order are exact at ω = 0):

* exp(ξ) = [[R, V v], [0, 1]] with R the rotation of the unit quaternion qexp(ω) and
  V = I + ((1 − cos θ)/θ²) Ω + ((θ − sin θ)/θ³) Ω² (all from one sincos of θ/2).
* log(g) = (ω, V⁻¹ t) with ω the SO3 log of R (through the quaternion; ‖ω‖ ≤ π) and
  V⁻¹ = I − Ω/2 + ((1 − (θ/2) cot(θ/2))/θ²) Ω². The Taylor branches use the right series
  (V = I + Ω/2 + Ω²/6 + ..., not R), so at ω = 0 the translation of exp has ∂t/∂ω = −hat(v)/2
  (the slip noted for jaxlie in shared/research/numerics-and-edge-cases.md §2).

The formulas are written once, on columns: a pose is (q, t), a unit quaternion and a
translation, each a tuple of arrays (:func:`se3_exp_columns`, :func:`se3_log_columns`,
:func:`se3_compose_columns`) for the batched evaluation layer. The single-point interface
keeps the homogeneous-matrix forms (``se3_exp``/``se3_log`` with Rodrigues' R, ``compose``,
``inverse``, ``to_ambient``, ``project``): written through quaternions, ``se3_log`` lost an
order of magnitude of float32 Jacobian accuracy at the Taylor switch
(tests/test_lie_groups.py::test_taylor_switches_are_continuous_in_float32), so both forms
stay, and tests/test_layouts.py holds them equal to 1e-12 in float64.

``project(p, a)`` (spatial) takes the se(3) part of a p⁻¹: ω from the skew part of its
rotation block, v its translation column (body: of p⁻¹ a). It inverts ``to_ambient``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from .._numerics import (
    half_cot_ratio,
    safe_norm,
    safe_normalize,
    x_minus_sin_over_cube,
)
from ._base import Array
from ._lie import MatrixLieGroup, matmul, nearest_rotation, rotation_error
from ._so3 import (
    _skew_vee3,
    cross_columns,
    half_angle,
    hat3,
    hat_quadratic,
    matrix_to_quaternion,
    norm_sq_columns,
    qconj_columns,
    qexp_columns,
    qlog_half_cot_columns,
    qmul_columns,
    quaternion_matrix_columns,
    quaternion_to_matrix,
    rodrigues_coefficients,
    rotate_columns,
    shepperd_quaternion,
    stack_matrix,
    unstack,
    vee3,
)

__all__ = ["SE3", "se3_exp", "se3_log"]


def _homogeneous(r: Array, t: Array) -> Array:
    bottom = jnp.asarray([0.0, 0.0, 0.0, 1.0], dtype=r.dtype)
    return jnp.concatenate([jnp.concatenate([r, t[:, None]], axis=1), bottom[None]], axis=0)


# --- the formulas on columns: a pose is (q, t), a unit quaternion and a translation ----------
def se3_exp_columns(xi: tuple) -> tuple:
    """Twist columns (ω₁, ω₂, ω₃, v₁, v₂, v₃) -> pose columns (q, t) of exp(hat(ξ)):
    q = qexp(ω) and t = V v = v + a (ω × v) + b (ω × (ω × v)), a = (1 − cos θ)/θ²,
    b = (θ − sin θ)/θ³ (functions of θ²: :func:`~._so3.rodrigues_coefficients` gives a and
    sin θ/θ, from which b needs no sincos of its own; q and those coefficients share one
    half-angle sincos, :func:`~._so3.half_angle`)."""
    omega, v = xi[:3], xi[3:]
    t2 = norm_sq_columns(omega)
    half = half_angle(t2)  # q's and V's one sincos
    sinc, a = rodrigues_coefficients(t2, half)
    b = x_minus_sin_over_cube(t2, sinc)
    c = cross_columns(omega, v)
    d = cross_columns(omega, c)
    t = tuple(vi + a * ci + b * di for vi, ci, di in zip(v, c, d, strict=True))
    return qexp_columns(omega, half), t


def se3_log_columns(g: tuple) -> tuple:
    """Pose columns (q, t) -> twist columns (ω, v), ‖ω‖ ∈ [0, π]: ω = qlog(q) and
    v = V⁻¹ t = t − (ω × t)/2 + c (ω × (ω × t)), c = (1 − (θ/2) cot(θ/2))/θ²."""
    q, t = g
    omega, half_cot = qlog_half_cot_columns(q)
    c2 = half_cot_ratio(norm_sq_columns(omega), half_cot)
    c = cross_columns(omega, t)
    d = cross_columns(omega, c)
    return (*omega, *(ti - 0.5 * ci + c2 * di for ti, ci, di in zip(t, c, d, strict=True)))


def se3_compose_columns(a: tuple, b: tuple) -> tuple:
    """(q_a, t_a) · (q_b, t_b) = (q_a ⊗ q_b, R_a t_b + t_a)."""
    (qa, ta), (qb, tb) = a, b
    moved = rotate_columns(qa, tb)
    return qmul_columns(qa, qb), tuple(x + y for x, y in zip(moved, ta, strict=True))


def se3_inverse_columns(g: tuple) -> tuple:
    """(q, t)⁻¹ = (q*, −R(q*) t)."""
    qc = qconj_columns(g[0])
    return qc, tuple(-x for x in rotate_columns(qc, g[1]))


def _pose_columns(g: Array) -> tuple:
    """(..., 4, 4) -> pose columns (q, t)."""
    return unstack(matrix_to_quaternion(g[..., :3, :3])), unstack(g[..., :3, 3])


def _pose_matrix(g: tuple) -> Array:
    """Pose columns (q, t) -> (..., 4, 4) homogeneous matrices."""
    (r0, r1, r2), t = quaternion_matrix_columns(g[0]), g[1]
    zero, one = jnp.zeros_like(t[0]), jnp.ones_like(t[0])
    return stack_matrix(((*r0, t[0]), (*r1, t[1]), (*r2, t[2]), (zero, zero, zero, one)))


def se3_exp(xi: Array) -> Array:
    """(6,) twist (ω, v) -> (4, 4) homogeneous matrix exp(hat(ξ)) (matrix form for one point:
    Rodrigues' R and the V matrix; :func:`se3_exp_columns` is the batched form, same maths).
    R's Ω² coefficient (1 − cos θ)/θ² is V's Ω coefficient, and V's Ω² coefficient
    (θ − sin θ)/θ³ follows from R's sin θ/θ: one half-angle sincos for all three."""
    omega, v = xi[:3], xi[3:]
    t2 = jnp.sum(omega * omega)
    a, b = rodrigues_coefficients(t2)
    rotation = hat_quadratic(omega, t2, a, b)
    vmat = hat_quadratic(omega, t2, b, x_minus_sin_over_cube(t2, a))
    return _homogeneous(rotation, matmul(vmat, v))


def se3_log(g: Array) -> Array:
    """(4, 4) homogeneous matrix -> (6,) twist (ω, v), ‖ω‖ ∈ [0, π] (principal)."""
    omega, half_cot = qlog_half_cot_columns(unstack(shepperd_quaternion(g[:3, :3])))
    omega = jnp.stack(omega)
    t2 = jnp.sum(omega * omega)
    vinv = hat_quadratic(omega, t2, jnp.asarray(-0.5, g.dtype), half_cot_ratio(t2, half_cot))
    return jnp.concatenate([omega, matmul(vinv, g[:3, 3])])


@dataclasses.dataclass(frozen=True)
class SE3(MatrixLieGroup):
    """The group of rigid motions SE(3), points (4, 4) homogeneous, twists ξ = (ω, v) ∈ R⁶.

    Attributes:
      convention: ``"spatial"`` (default, ṡ = hat(ξ) s, eq. 15) or ``"body"`` (ṡ = s hat(ξ)).
        Keyword-only.

    Example:
      >>> import jax.numpy as jnp
      >>> from jaxspline.manifolds import SE3
      >>> se3 = SE3()
      >>> g = se3.exp(jnp.eye(4), jnp.array([0.0, 0.0, 0.0, 1.0, 2.0, 3.0]))
      >>> g[:3, 3].tolist()
      [1.0, 2.0, 3.0]
    """

    @property
    def point_shape(self):
        return (4, 4)

    @property
    def tangent_shape(self):
        return (6,)

    @property
    def dim(self):
        return 6

    # --- the group ---
    def hat(self, xi):
        top = jnp.concatenate([hat3(xi[:3]), xi[3:, None]], axis=1)
        return jnp.concatenate([top, jnp.zeros((1, 4), dtype=xi.dtype)], axis=0)

    def vee(self, x):
        return jnp.concatenate([vee3(x[:3, :3]), x[:3, 3]])

    def bracket_columns(self, x, y):
        """[(ω₁, v₁), (ω₂, v₂)] = (ω₁ × ω₂, ω₁ × v₂ − ω₂ × v₁), the commutator of the hats."""
        w1, v1, w2, v2 = x[:3], x[3:], y[:3], y[3:]
        a, b = cross_columns(w1, v2), cross_columns(w2, v1)
        return (*cross_columns(w1, w2), *(p - q for p, q in zip(a, b, strict=True)))

    def bracket(self, x, y):
        cols = self.bracket_columns(unstack(x), unstack(y))
        return jnp.stack(cols, axis=-1)

    def project_algebra(self, a):
        """(vee of the skew part of the rotation block, the translation column)."""
        return jnp.concatenate([_skew_vee3(a[:3, :3]), a[:3, 3]])

    def group_exp(self, xi):
        return se3_exp(xi)

    def group_log(self, g):
        return se3_log(g)

    def compose(self, a, b):
        return matmul(a, b)

    def inverse(self, g):
        rt = g[:3, :3].T
        return _homogeneous(rt, -matmul(rt, g[:3, 3]))

    def identity(self, dtype=None):
        return jnp.eye(4, dtype=dtype or jnp.result_type(float))

    # --- columns (the batched layout; manifolds/_base.py): poses as (quaternion, translation)
    def to_columns(self, points):
        """Pose columns ((q_w, q_x, q_y, q_z), (t_x, t_y, t_z)) of ``(..., 4, 4)`` points
        (the rotation block through :func:`~jaxspline.manifolds._so3.matrix_to_quaternion`)."""
        return _pose_columns(points)

    def from_columns(self, columns):
        return _pose_matrix(columns)

    def _exp_columns(self, p, xi):
        e = se3_exp_columns(xi)
        return se3_compose_columns(e, p) if self._spatial else se3_compose_columns(p, e)

    def component_columns(self, p, derivatives, dt):
        """exp(p, dt V) or, for k = 2, exp(p, dt V + dt² W / 2) (see :meth:`component`)."""
        return self._exp_columns(p, self.algebra_argument(derivatives, dt))

    def geodesic_columns(self, p, q, w):
        """exp(p, w log(p, q)): e^{w B} p with B = Log(q p⁻¹) (spatial) or p e^{w B} with
        B = Log(p⁻¹ q) (body)."""
        pinv = se3_inverse_columns(p)
        rel = se3_compose_columns(q, pinv) if self._spatial else se3_compose_columns(pinv, q)
        return self._exp_columns(p, tuple(w * b for b in se3_log_columns(rel)))

    # --- sampling and checks ---
    def random_point(self, key, shape=(), dtype=None):
        """Haar-uniform rotation and standard-normal translation."""
        dtype = dtype or jnp.result_type(float)
        kr, kt = jax.random.split(key)
        r = quaternion_to_matrix(safe_normalize(jax.random.normal(kr, (*shape, 4), dtype=dtype)))
        t = jax.random.normal(kt, (*shape, 3, 1), dtype=dtype)
        bottom = jnp.broadcast_to(jnp.asarray([0.0, 0.0, 0.0, 1.0], dtype=dtype), (*shape, 1, 4))
        return jnp.concatenate([jnp.concatenate([r, t], axis=-1), bottom], axis=-2)

    def project_point(self, p):
        """The nearest rotation in the 3x3 block, the bottom row set to (0, 0, 0, 1)."""
        p = p.at[:3, :3].set(nearest_rotation(p[:3, :3]))
        return p.at[3].set(jnp.asarray([0.0, 0.0, 0.0, 1.0], dtype=p.dtype))

    def point_error(self, p):
        """Rotation error of the 3x3 block (‖RᵀR − I‖_F + |det R − 1|) plus the distance of
        the bottom row from (0, 0, 0, 1)."""
        bottom = p[3] - jnp.asarray([0.0, 0.0, 0.0, 1.0], dtype=p.dtype)
        return rotation_error(p[:3, :3]) + safe_norm(bottom)
