"""NaN-safe scalar primitives (the double-``where`` pattern) and dtype-aware thresholds.

Every function here is elementwise, works for any array shape, and has finite values *and*
finite derivatives of every order at the singular point of the naive formula. The pattern
(JAX FAQ, jaxlie ``SO3.exp``): decide ``small = x2 < eps``; feed the singular formula a
*safe* argument (``where(small, 1, x2)``) so that neither branch produces a NaN, then select.

Thresholds are on the squared argument θ² (so no square root is taken before the branch)
and depend on the dtype: a truncated Taylor series through θ⁴ (θ⁶ where noted) is used below
the threshold. They are chosen so that the truncation error of the Taylor branch and the
cancellation error of the closed form are both below the dtype's unit roundoff at the switch.
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = [
    "eps_sq",
    "safe_norm",
    "sinc",
    "one_minus_cos_over_sq",
    "x_minus_sin_over_cube",
    "safe_atan2_angle",
    "cos_sqrt",
    "sinc_sqrt",
    "atan_sqrt_ratio",
    "chord_angle_sq",
    "safe_normalize",
    "antipode_tol",
    "one_minus_cos_over_sq_sqrt",
    "x_minus_sin_over_cube_sqrt",
    "half_cot_ratio_sqrt",
    "atan2_sqrt_ratio",
]


def _is_f32(x) -> bool:
    return jnp.result_type(x) in (jnp.float32, jnp.float16, jnp.bfloat16)


def eps_sq(x, kind: str = "ratio") -> float:
    """Threshold on θ² below which a Taylor branch replaces a closed form.

    ``kind="ratio"``: for well-conditioned ratios such as sin θ/θ (Sophus/jaxlie values,
    1e-10 in float64 and 1e-5 in float32). ``kind="cancel"``: for cancellation-prone ratios
    such as (1 − cos θ)/θ² and (θ − sin θ)/θ³ (θ ≈ 1e-2 in float64, θ ≈ 0.15 in float32; see
    shared/research/numerics-and-edge-cases.md §2).
    """
    if kind == "ratio":
        return 1e-5 if _is_f32(x) else 1e-10
    if kind == "cancel":
        return 2.25e-2 if _is_f32(x) else 1e-4
    raise ValueError(f"unknown threshold kind {kind!r}")


def safe_norm(x, axis=-1, keepdims=False):
    """Euclidean norm along ``axis`` whose gradient at 0 is 0 instead of NaN."""
    sq = jnp.sum(x * x, axis=axis, keepdims=keepdims)
    zero = sq == 0
    return jnp.where(zero, 0.0, jnp.sqrt(jnp.where(zero, 1.0, sq)))


def sinc(theta):
    """sin θ / θ (unnormalised), with a Taylor branch through θ⁶ near 0."""
    t2 = theta * theta
    small = t2 < eps_sq(theta, "cancel")
    safe = jnp.where(small, 1.0, theta)
    taylor = 1.0 - t2 / 6.0 + t2 * t2 / 120.0 - t2 * t2 * t2 / 5040.0
    return jnp.where(small, taylor, jnp.sin(safe) / safe)


def one_minus_cos_over_sq(theta):
    """(1 − cos θ) / θ², with a Taylor branch through θ⁶ near 0."""
    t2 = theta * theta
    small = t2 < eps_sq(theta, "cancel")
    safe = jnp.where(small, 1.0, theta)
    taylor = 0.5 - t2 / 24.0 + t2 * t2 / 720.0 - t2 * t2 * t2 / 40320.0
    # 2 sin²(θ/2) avoids the cancellation of 1 − cos θ.
    closed = 2.0 * jnp.sin(0.5 * safe) ** 2 / (safe * safe)
    return jnp.where(small, taylor, closed)


def x_minus_sin_over_cube(theta):
    """(θ − sin θ) / θ³, with a Taylor branch through θ⁶ near 0."""
    t2 = theta * theta
    small = t2 < eps_sq(theta, "cancel")
    safe = jnp.where(small, 1.0, theta)
    taylor = 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0 - t2 * t2 * t2 / 362880.0
    return jnp.where(small, taylor, (safe - jnp.sin(safe)) / (safe * safe * safe))


def safe_atan2_angle(sin_part, cos_part):
    """atan2(sin_part, cos_part) with a finite gradient when both arguments vanish."""
    both_zero = (sin_part == 0) & (cos_part == 0)
    return jnp.where(both_zero, 0.0, jnp.arctan2(sin_part, jnp.where(both_zero, 1.0, cos_part)))


# --- even functions of an angle, written as functions of its square --------------------------
# A function of θ that is even in θ is a smooth function of x = θ². Taking x (a sum of squares)
# as the argument avoids the square root altogether, so derivatives of *every* order are exact
# at θ = 0, including those that pass through ‖v‖ at v = 0 (where a ``safe_norm`` would give the
# right value but a zero second derivative). Taylor branches run through x⁵ (θ¹⁰), so second
# derivatives are accurate to ~1e-11 (float64) / ~1e-7 (float32) relative at the switch.


def _horner(x, coefficients):
    out = jnp.zeros_like(x) + coefficients[-1]
    for c in coefficients[-2::-1]:
        out = out * x + c
    return out


def _series(small, x2, coefficients):
    """The Taylor branch, fed 0 where it is not selected (the second half of the double
    ``where``): at a large θ² the polynomial overflows (float32 beyond θ ~ 4e4: a component
    rotating for a long segment), and the zero cotangent that ``where`` sends to
    the unselected branch times that inf is a NaN gradient."""
    return _horner(jnp.where(small, x2, 0.0), coefficients)


_COS_SERIES = (1.0, -1.0 / 2, 1.0 / 24, -1.0 / 720, 1.0 / 40320, -1.0 / 3628800)
_SINC_SERIES = (1.0, -1.0 / 6, 1.0 / 120, -1.0 / 5040, 1.0 / 362880, -1.0 / 39916800)
_ATAN_SERIES = (1.0, -1.0 / 3, 1.0 / 5, -1.0 / 7, 1.0 / 9, -1.0 / 11, 1.0 / 13)


def cos_sqrt(x2):
    """cos √x for x ≥ 0 (i.e. cos θ as a function of θ² = x), smooth at 0 to every order."""
    small = x2 < eps_sq(x2, "cancel")
    safe = jnp.where(small, 1.0, x2)
    return jnp.where(small, _series(small, x2, _COS_SERIES), jnp.cos(jnp.sqrt(safe)))


def sinc_sqrt(x2):
    """sin √x / √x for x ≥ 0 (i.e. sin θ / θ as a function of θ² = x), smooth at 0."""
    small = x2 < eps_sq(x2, "cancel")
    safe = jnp.where(small, 1.0, x2)
    root = jnp.sqrt(safe)
    return jnp.where(small, _series(small, x2, _SINC_SERIES), jnp.sin(root) / root)


def atan_sqrt_ratio(x2):
    """atan √x / √x for x ≥ 0 (i.e. atan(t) / t as a function of t² = x), smooth at 0."""
    small = x2 < eps_sq(x2, "cancel")
    safe = jnp.where(small, 1.0, x2)
    root = jnp.sqrt(safe)
    return jnp.where(small, _series(small, x2, _ATAN_SERIES), jnp.arctan(root) / root)


def chord_angle_sq(a2, b2):
    """θ² for the angle θ = 2·atan2(√a2, √b2) ∈ [0, π] between two unit vectors p, q, where
    ``a2 = ‖q − p‖²`` and ``b2 = ‖q + p‖²`` (Kahan's formula: accurate to a few ulps at *both*
    θ ≈ 0 and θ ≈ π, unlike arccos(p·q), and never out of domain).

    For θ < π/2 (a2 < b2) it is computed as 4 t² (atan t / t)² with t² = a2/b2, a smooth
    function of a2 at a2 = 0 (p = q), so derivatives of every order are exact there. At the
    antipode (b2 = 0) the value is π² with a finite (zero) derivative with respect to b2.
    """
    narrow = a2 < b2
    t2 = jnp.where(narrow, a2 / jnp.where(narrow, b2, 1.0), 0.0)
    r = atan_sqrt_ratio(t2)
    narrow_value = 4.0 * t2 * r * r
    a_safe = jnp.sqrt(jnp.where(narrow | (a2 <= 0), 1.0, a2))
    b_pos = b2 > 0
    b_safe = jnp.where(b_pos, jnp.sqrt(jnp.where(narrow | ~b_pos, 1.0, b2)), 0.0)
    wide_value = (2.0 * jnp.arctan2(a_safe, b_safe)) ** 2
    return jnp.where(narrow, narrow_value, wide_value)


def safe_normalize(x, axis=-1):
    """x / ‖x‖ along ``axis``; 0 (with finite derivatives) where x = 0."""
    sq = jnp.sum(x * x, axis=axis, keepdims=True)
    return x / jnp.sqrt(jnp.where(sq > 0, sq, 1.0))


def antipode_tol(x) -> float:
    """Distance ‖p + q‖ below which two unit vectors are treated as antipodal (on the cut
    locus of the sphere): 1e-7 in float64, 1e-3 in float32 (numerics-and-edge-cases.md §4(b)).
    """
    return 1e-3 if _is_f32(x) else 1e-7


# --- Lie-group coefficients (Rodrigues, the SE(3) V matrix and its inverse), as functions of θ²
_VERSINE_SERIES = (1.0 / 2, -1.0 / 24, 1.0 / 720, -1.0 / 40320, 1.0 / 3628800, -1.0 / 479001600)
_X_MINUS_SIN_SERIES = (
    1.0 / 6, -1.0 / 120, 1.0 / 5040, -1.0 / 362880, 1.0 / 39916800, -1.0 / 6227020800
)
_HALF_COT_SERIES = (
    1.0 / 12, 1.0 / 720, 1.0 / 30240, 1.0 / 1209600, 1.0 / 47900160, 691.0 / 1307674368000
)


def one_minus_cos_over_sq_sqrt(x2):
    """(1 − cos θ) / θ² as a function of x = θ² ≥ 0 (Rodrigues' Ω² coefficient; the Ω
    coefficient of the SE(3) V matrix), smooth at 0 to every order. The closed form is
    2 sin²(θ/2) / θ², which has no cancellation."""
    small = x2 < eps_sq(x2, "cancel")
    safe = jnp.where(small, 1.0, x2)
    half = 0.5 * jnp.sqrt(safe)
    return jnp.where(small, _series(small, x2, _VERSINE_SERIES), 2.0 * jnp.sin(half) ** 2 / safe)


def x_minus_sin_over_cube_sqrt(x2):
    """(θ − sin θ) / θ³ as a function of x = θ² ≥ 0 (the Ω² coefficient of the SE(3) V
    matrix), smooth at 0 to every order."""
    small = x2 < eps_sq(x2, "cancel")
    safe = jnp.where(small, 1.0, x2)
    root = jnp.sqrt(safe)
    closed = (root - jnp.sin(root)) / (safe * root)
    return jnp.where(small, _series(small, x2, _X_MINUS_SIN_SERIES), closed)


def half_cot_ratio_sqrt(x2):
    """(1 − (θ/2) cot(θ/2)) / θ² as a function of x = θ², for 0 ≤ θ < 2π: the Ω² coefficient
    of V⁻¹ = I − Ω/2 + c Ω² (SE(3) log) and of the inverse so(3) Jacobian. It is 1/12 at
    θ = 0 and 1/π² at θ = π; smooth at 0 to every order."""
    small = x2 < eps_sq(x2, "cancel")
    safe = jnp.where(small, 1.0, x2)
    half = 0.5 * jnp.sqrt(safe)
    closed = (1.0 - half * jnp.cos(half) / jnp.sin(half)) / safe
    return jnp.where(small, _series(small, x2, _HALF_COT_SERIES), closed)


def atan2_sqrt_ratio(y2, x):
    """atan2(√y2, x) / √y2 for y2 ≥ 0 and x ≥ 0 (the quaternion log's θ/(2‖v‖) with y2 = ‖v‖²
    and x = w ≥ 0), smooth at y2 = 0 to every order.

    For √y2 < x it is atan_sqrt_ratio(y2/x²)/x (a smooth function of y2, exact derivatives at
    y2 = 0); otherwise the closed form, where √y2 ≥ x ≥ 0 keeps the division safe. At
    y2 = x = 0 (no direction at all) it returns 0 with zero derivatives.
    """
    narrow = y2 < x * x
    x_safe = jnp.where(narrow, x, 1.0)
    narrow_value = atan_sqrt_ratio(jnp.where(narrow, y2 / (x_safe * x_safe), 0.0)) / x_safe
    degenerate = ~narrow & (y2 <= 0)
    root = jnp.sqrt(jnp.where(narrow | degenerate, 1.0, y2))
    wide_value = jnp.where(degenerate, 0.0, jnp.arctan2(root, jnp.where(narrow, 1.0, x)) / root)
    return jnp.where(narrow, narrow_value, wide_value)
