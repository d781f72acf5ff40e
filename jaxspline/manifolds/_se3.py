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

* exp(ξ) = [[R, V v], [0, 1]] with Rodrigues' R and V = I + ((1 − cos θ)/θ²) Ω
  + ((θ − sin θ)/θ³) Ω².
* log(g) = (ω, V⁻¹ t) with ω the SO3 log of R (through the quaternion; ‖ω‖ ≤ π) and
  V⁻¹ = I − Ω/2 + ((1 − (θ/2) cot(θ/2))/θ²) Ω². The Taylor branches use the right series
  (V = I + Ω/2 + Ω²/6 + ..., not R), so at ω = 0 the translation of exp has ∂t/∂ω = −hat(v)/2
  (the slip noted for jaxlie in shared/research/numerics-and-edge-cases.md §2).

``project(p, a)`` (spatial) takes the se(3) part of a p⁻¹: ω from the skew part of its
rotation block, v its translation column (body: of p⁻¹ a). It inverts ``to_ambient``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from .._numerics import (
    half_cot_ratio_sqrt,
    one_minus_cos_over_sq_sqrt,
    safe_norm,
    safe_normalize,
    x_minus_sin_over_cube_sqrt,
)
from ._base import Array
from ._lie import MatrixLieGroup, matmul, rotation_error
from ._so3 import _skew_vee3, hat3, quaternion_to_matrix, so3_exp, so3_log, vee3

__all__ = ["SE3", "se3_exp", "se3_log"]


def _homogeneous(r: Array, t: Array) -> Array:
    bottom = jnp.asarray([0.0, 0.0, 0.0, 1.0], dtype=r.dtype)
    return jnp.concatenate([jnp.concatenate([r, t[:, None]], axis=1), bottom[None]], axis=0)


def se3_exp(xi: Array) -> Array:
    """(6,) twist (ω, v) -> (4, 4) homogeneous matrix exp(hat(ξ))."""
    omega, v = xi[:3], xi[3:]
    t2 = jnp.sum(omega * omega)
    eye = jnp.eye(3, dtype=xi.dtype)
    big_omega = hat3(omega)
    omega_sq = omega[:, None] * omega[None, :] - t2 * eye
    vmat = (
        eye
        + one_minus_cos_over_sq_sqrt(t2) * big_omega
        + x_minus_sin_over_cube_sqrt(t2) * omega_sq
    )
    return _homogeneous(so3_exp(omega), matmul(vmat, v))


def se3_log(g: Array) -> Array:
    """(4, 4) homogeneous matrix -> (6,) twist (ω, v), ‖ω‖ ∈ [0, π] (principal)."""
    omega = so3_log(g[:3, :3])
    t2 = jnp.sum(omega * omega)
    eye = jnp.eye(3, dtype=g.dtype)
    omega_sq = omega[:, None] * omega[None, :] - t2 * eye
    vinv = eye - 0.5 * hat3(omega) + half_cot_ratio_sqrt(t2) * omega_sq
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

    # --- sampling and checks ---
    def random_point(self, key, shape=(), dtype=None):
        """Haar-uniform rotation and standard-normal translation."""
        dtype = dtype or jnp.result_type(float)
        kr, kt = jax.random.split(key)
        r = quaternion_to_matrix(safe_normalize(jax.random.normal(kr, (*shape, 4), dtype=dtype)))
        t = jax.random.normal(kt, (*shape, 3, 1), dtype=dtype)
        bottom = jnp.broadcast_to(jnp.asarray([0.0, 0.0, 0.0, 1.0], dtype=dtype), (*shape, 1, 4))
        return jnp.concatenate([jnp.concatenate([r, t], axis=-1), bottom], axis=-2)

    def point_error(self, p):
        """Rotation error of the 3x3 block (‖RᵀR − I‖_F + |det R − 1|) plus the distance of
        the bottom row from (0, 0, 0, 1)."""
        bottom = p[3] - jnp.asarray([0.0, 0.0, 0.0, 1.0], dtype=p.dtype)
        return rotation_error(p[:3, :3]) + safe_norm(bottom)
