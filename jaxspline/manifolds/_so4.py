"""SO(4) as pairs of unit quaternions: the closed-form exp and log of :class:`~.SO` at d = 4.

Identify R⁴ with the quaternions H (x = (x₀, x₁, x₂, x₃) = x₀ + x₁i + x₂j + x₃k). Every
rotation of R⁴ is x ↦ l ⊗ x ⊗ r̄ for a pair (l, r) of unit quaternions, unique up to the
joint sign (l, r) ~ (−l, −r) (Van Elfrinkhof's isoclinic decomposition); the product of
rotations is the product of pairs, (l₁, r₁)(l₂, r₂) = (l₁l₂, r₁r₂), and the inverse is the
pair of conjugates. So SO(4) = (SU(2) × SU(2)) / ±1 and so(4) = so(3) ⊕ so(3).

In the tangent coordinates ξ ∈ R⁶ of :func:`~jaxspline.manifolds._son.skew_pairs`,

    hat(ξ) = ½ (L(u) − R(v)),   u = (ξ₀ + ξ₅, ξ₁ − ξ₄, ξ₂ + ξ₃),   v = (ξ₀ − ξ₅, ξ₁ + ξ₄, ξ₂ − ξ₃),

with L(u) x = (0, u) ⊗ x and R(v) x = x ⊗ (0, v). L and R commute, so

    exp(hat(ξ)) = the pair (qexp(u), qexp(v))

with qexp the unit quaternion of a rotation vector (:func:`~._so3.qexp_columns`,
cos(|u|/2) + sin(|u|/2) u/|u|), and the bracket is [ξ, ξ'] ↔ (u × u', v × v'). hat(ξ) has
the eigenvalues ±i(|u| + |v|)/2 and ±i(|u| − |v|)/2: its rotation angles.

**log.** A matrix is read into a pair through the associate matrix: the entries of
M(l, r) = (x ↦ l x r̄) are bilinear in (l, r), and the linear map l rᵀ ↦ M(l, r) is 2 × an
orthogonal map of R^{4x4}, so l rᵀ = ¼ Cᵀ R with C its table (:func:`_pair_table`, built from
the Hamilton product). l is the column of l rᵀ with the largest norm (|r_b| ≥ ½), normalized,
and r = (l rᵀ)ᵀ l: no square root of a small number, finite gradients everywhere. Then the
joint sign is chosen with w_l + w_r ≥ 0: writing w = cos φ, φ ∈ [0, π], that is
φ_l + φ_r ≤ π, i.e. (|u| + |v|)/2 ≤ π with u, v the full-angle logs of l and r (|u| = 2φ_l ∈
[0, 2π], :func:`qlog_full_columns`): the principal logarithm. At w_l + w_r = 0 (a rotation
angle of exactly π) both signs give a logarithm and the first is kept, deterministically; for
R = −I exactly the pair is (−1, 1) and log R = π in the planes (0, 1) and (2, 3).

Accuracy: a few ulps, as the SO3 quaternion formulas (they are those formulas, twice), also at
rotation angles near π, where the general-d logarithm :func:`~._son.log_orthogonal` loses
digits like eps/(π − θ).

Every formula is written on columns (tuples of arrays; the batched layout of
jaxspline/manifolds/_base.py); :meth:`SO.group_exp` and :meth:`SO.group_log` at d = 4 stack
and unstack them.
"""

from __future__ import annotations

import functools

import jax.numpy as jnp
import numpy as np

from .._numerics import atan2_sqrt_ratio, first_largest, safe_normalize_columns
from ._base import Array
from ._so3 import cross_columns, qconj_columns, qexp_columns, qmul_columns

__all__ = [
    "algebra_pair_columns",
    "matrix_pair_columns",
    "pair_algebra_columns",
    "pair_bracket_columns",
    "pair_conj_columns",
    "pair_matrix_columns",
    "pair_mul_columns",
    "qlog_full_columns",
    "so4_exp_columns",
    "so4_log_columns",
]


@functools.cache
def _pair_table():
    """``table[i][j]`` = the terms (a, b, sign) of M(l, r)[i, j] = Σ sign · l_a r_b, where
    M(l, r) is the matrix of x ↦ l ⊗ x ⊗ r̄ (from the Hamilton product of basis quaternions;
    every entry has exactly four terms, signs ±1)."""
    basis = np.eye(4)
    table = [[[] for _ in range(4)] for _ in range(4)]
    for a in range(4):
        for b in range(4):
            for j in range(4):  # column j of M(e_a, e_b) is e_a ⊗ e_j ⊗ conj(e_b)
                col = qmul_columns(
                    qmul_columns(tuple(basis[a]), tuple(basis[j])), qconj_columns(tuple(basis[b]))
                )
                for i in range(4):
                    if col[i] != 0:
                        table[i][j].append((a, b, float(col[i])))
    return tuple(tuple(tuple(t) for t in row) for row in table)


def _signed_sum(terms) -> Array:
    """Σ sign · x over (sign, x) pairs with signs ±1, as additions and subtractions: each
    step rounds as ``total + sign * x`` would (a product by ±1 is exact), without the
    products."""
    (sign, total), *rest = terms
    total = total if sign > 0 else -total
    for sign, x in rest:
        total = total + x if sign > 0 else total - x
    return total


def pair_matrix_columns(pair: tuple) -> tuple:
    """Pair columns (l, r) (two tuples of four columns) -> the rows of the 4x4 rotation
    x ↦ l ⊗ x ⊗ r̄ (a tuple of four tuples of four columns): signed sums of the 16 products
    l_a r_b, each of which appears in four entries."""
    l, r = pair
    lr = [[l[a] * r[b] for b in range(4)] for a in range(4)]
    return tuple(
        tuple(_signed_sum([(s, lr[a][b]) for a, b, s in entry]) for entry in row)
        for row in _pair_table()
    )


def matrix_pair_columns(rows: tuple) -> tuple:
    """Rows of a 4x4 rotation (four tuples of four columns) -> a pair (l, r) of unit
    quaternion columns with x ↦ l ⊗ x ⊗ r̄ equal to it (the sign of the pair is that of the
    selected column, below).

    The associate matrix l rᵀ = ¼ Cᵀ R (module docstring); l is its column b of largest norm
    (the first on ties; comparisons, not argmax, so Taylor mode applies), normalized, and
    r = (l rᵀ)ᵀ l, normalized. For a matrix that is not exactly orthogonal the result is
    still a pair of unit quaternions (a nearby rotation)."""
    terms = [[[] for _ in range(4)] for _ in range(4)]  # assoc[a][b] = 4 l_a r_b
    for i, row in enumerate(_pair_table()):
        for j, entry in enumerate(row):
            for a, b, s in entry:
                terms[a][b].append((s, rows[i][j]))
    assoc = [[_signed_sum(terms[a][b]) for b in range(4)] for a in range(4)]
    c0, c1, c2, _ = first_largest(
        tuple(sum(assoc[a][b] * assoc[a][b] for a in range(4)) for b in range(4))
    )
    pick = lambda cs: jnp.where(c0, cs[0], jnp.where(c1, cs[1], jnp.where(c2, cs[2], cs[3])))  # noqa: E731
    l = safe_normalize_columns(tuple(pick(assoc[a]) for a in range(4)))
    r = safe_normalize_columns(tuple(sum(assoc[a][b] * l[a] for a in range(4)) for b in range(4)))
    return l, r


def algebra_pair_columns(xi: tuple) -> tuple:
    """so(4) coordinates ξ (six columns) -> (u, v) with hat(ξ) = ½ (L(u) − R(v))."""
    x0, x1, x2, x3, x4, x5 = xi
    return (x0 + x5, x1 - x4, x2 + x3), (x0 - x5, x1 + x4, x2 - x3)


def pair_algebra_columns(uv: tuple) -> tuple:
    """Inverse of :func:`algebra_pair_columns`: (u, v) -> ξ (six columns)."""
    (u1, u2, u3), (v1, v2, v3) = uv
    return (
        0.5 * (u1 + v1),
        0.5 * (u2 + v2),
        0.5 * (u3 + v3),
        0.5 * (u3 - v3),
        0.5 * (v2 - u2),
        0.5 * (u1 - v1),
    )


def pair_bracket_columns(x: tuple, y: tuple) -> tuple:
    """[x, y] of so(4) coordinates (six columns each): (u × u', v × v') in pair form."""
    (ux, vx), (uy, vy) = algebra_pair_columns(x), algebra_pair_columns(y)
    return pair_algebra_columns((cross_columns(ux, uy), cross_columns(vx, vy)))


def pair_mul_columns(a: tuple, b: tuple) -> tuple:
    """The product of rotations as pairs: (l_a l_b, r_a r_b)."""
    return qmul_columns(a[0], b[0]), qmul_columns(a[1], b[1])


def pair_conj_columns(a: tuple) -> tuple:
    """The inverse rotation: (l̄, r̄)."""
    return qconj_columns(a[0]), qconj_columns(a[1])


def so4_exp_columns(xi: tuple) -> tuple:
    """ξ (six columns) -> the pair (qexp(u), qexp(v)) of exp(hat(ξ)); any ‖ξ‖."""
    u, v = algebra_pair_columns(xi)
    return qexp_columns(u), qexp_columns(v)


def qlog_full_columns(q: tuple) -> tuple:
    """Columns (w, x, y, z) of a nonzero quaternion -> ω with qexp(ω) = q/‖q‖ exactly (not
    up to sign) and ‖ω‖ = 2 atan2(‖(x, y, z)‖, w) ∈ [0, 2π].

    For w ≥ 0 it is :func:`~._so3.qlog_columns`' ratio; for w < 0, θ/‖v‖ = 2(π − atan2(‖v‖,
    −w))/‖v‖ (no cancellation: the difference is at least π/2). At q = −1 (‖v‖ = 0, w < 0;
    every direction is a logarithm) ω = (2π, 0, 0)."""
    w, x, y, z = q
    y2 = x * x + y * y + z * z
    neg = w < 0
    ratio = atan2_sqrt_ratio(y2, jnp.where(neg, -w, w))  # atan2(|v|, |w|)/|v|
    some = y2 > 0
    inv_root = 1.0 / jnp.sqrt(jnp.where(some, y2, 1.0))
    ratio = 2.0 * jnp.where(neg, jnp.where(some, jnp.pi * inv_root - ratio, 0.0), ratio)
    turn = jnp.where(neg & ~some, 2.0 * jnp.pi, 0.0).astype(jnp.result_type(w))
    return (ratio * x + turn, ratio * y, ratio * z)


def so4_log_columns(pair: tuple) -> tuple:
    """A pair (l, r) of unit quaternion columns -> the principal log ξ (six columns) of the
    rotation x ↦ l ⊗ x ⊗ r̄: the joint sign with w_l + w_r ≥ 0, then the full-angle logs u, v
    of l and r (module docstring). Rotation angles (|u| ± |v|)/2 ∈ [−π, π]."""
    l, r = pair
    sign = jnp.where(l[0] + r[0] < 0, -1.0, 1.0).astype(jnp.result_type(l[0]))
    u = qlog_full_columns(tuple(sign * c for c in l))
    v = qlog_full_columns(tuple(sign * c for c in r))
    return pair_algebra_columns((u, v))
