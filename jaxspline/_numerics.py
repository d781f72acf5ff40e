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

import contextlib
import contextvars
import functools

import jax
import jax.numpy as jnp
from jax.extend.core import Primitive
from jax.interpreters import ad, batching, mlir

__all__ = [
    "where_rows",
    "scale_rows",
    "eps_sq",
    "safe_norm",
    "safe_atan2_angle",
    "sincos",
    "cos_sinc_sqrt",
    "sinc_sqrt",
    "chord_angle_sq",
    "safe_normalize",
    "safe_normalize_columns",
    "first_largest",
    "antipode_tol",
    "x_minus_sin_over_cube",
    "half_cot_ratio",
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


# --- the Taylor branches as one primitive -----------------------------------------------------
# Written as Horner's rule, a Taylor branch of degree D costs D products of series in the
# stacked Taylor arithmetic (jaxspline/_series.py), and 3D more in the reverse mode that tuning
# takes of it. As one primitive it is a univariate function there: its derivatives are
# polynomials of the order-0 value, composed with the powers of its argument's series (K − 1
# products at order K, shared by the branches on the same argument). Everywhere else (plain
# evaluation, jvp, vmap, lowering, ``jax.experimental.jet``) it is Horner's rule.
taylor_polynomial_p = Primitive("jaxspline_taylor_polynomial")


def _derivative_coefficients(coefficients):
    return tuple(i * c for i, c in enumerate(coefficients) if i > 0) or (0.0,)


def _taylor_polynomial_impl(x, *, coefficients):
    return _horner(x, coefficients)


taylor_polynomial_p.def_impl(_taylor_polynomial_impl)
taylor_polynomial_p.def_abstract_eval(lambda x, *, coefficients: x)
mlir.register_lowering(
    taylor_polynomial_p, mlir.lower_fun(_taylor_polynomial_impl, multiple_results=False)
)
batching.defvectorized(taylor_polynomial_p)
ad.defjvp(
    taylor_polynomial_p,
    lambda g, x, *, coefficients: (
        g * taylor_polynomial_p.bind(x, coefficients=_derivative_coefficients(coefficients))
    ),
)


def _taylor_polynomial(x, coefficients):
    """Σ_i c_i x^i: the primitive in the stacked Taylor arithmetic, else Horner's rule."""
    if _TAYLOR_MODE.get() == "stacked":
        return taylor_polynomial_p.bind(x, coefficients=tuple(float(c) for c in coefficients))
    return _horner(x, coefficients)


def _taylor_argument(small, x2):
    """The argument of a Taylor branch, 0 where it is not selected (the second half of the
    double ``where``): at a large θ² the polynomial overflows (float32 beyond θ ~ 4e4: a
    component rotating for a long segment), and the zero cotangent that ``where`` sends to
    the unselected branch times that inf is a NaN gradient."""
    return jnp.where(small, x2, 0.0)


def _series(small, x2, coefficients):
    """The Taylor branch Σ_i c_i x2^i where ``small`` (:func:`_taylor_argument`)."""
    return _taylor_polynomial(_taylor_argument(small, x2), coefficients)


# --- vectorisable sin/cos and atan ------------------------------------------------------------
# XLA's CPU backend evaluates jnp.sin / jnp.cos / jnp.arctan2 element by element (~10-25 ns
# each, in float32 as in float64, against ~1 ns for exp, which it vectorises); they were ~80%
# of the cost of a rotation spline. ``sincos`` computes both from one range reduction with
# fdlibm's polynomial kernels in plain multiply-adds, which XLA vectorises: |error| <= ~2 ulp
# for |x| < 2^19 π/2 in float64 and |x| < 2^12 π/2 in float32 (the reduction by π/2 in three
# parts is exact there; beyond, accuracy degrades gracefully, and values stay finite). Every
# trigonometric function of this module goes through it, and the one arctangent through
# :func:`_atan_sorted` (fdlibm's reduction and odd polynomial, likewise vectorised).
_PIO2 = (1.57079632673412561417e00, 6.07710050630396597660e-11, 2.02226624871116645580e-21)


def _pio2_float32():
    """π/2 in three float32 parts, the first two of 12 bits (k · part exact for |k| < 2^12)."""
    import numpy as np

    pio2 = np.pi / 2
    p1 = np.round(pio2 * 2.0**11) / 2.0**11
    p2 = np.round((pio2 - p1) * 2.0**23) / 2.0**23
    return float(p1), float(p2), float(np.float32(pio2 - p1 - p2))


_PIO2_F32 = _pio2_float32()
_SIN = (
    -1.66666666666666324348e-01,
    8.33333333332248946124e-03,
    -1.98412698298579493134e-04,
    2.75573137070700676789e-06,
    -2.50507602534068634195e-08,
    1.58969099521155010221e-10,
)
_COS = (
    4.16666666666666019037e-02,
    -1.38888888888741095749e-03,
    2.48015872894767294178e-05,
    -2.75573143513906633035e-07,
    2.08757232129817482790e-09,
    -1.13596475577881948265e-11,
)


def _divide_by_one(x, *values):
    """``values`` divided by an exact 1 that XLA cannot fold (x·0 + 1 is not simplified for
    floats): a divide counts as "expensive" in XLA's fusion heuristics, which then duplicates
    less of a polynomial into its consumers (measured ~20% faster rotation kernels on CPU)."""
    one = x * 0.0 + 1.0
    return tuple(v / one for v in values)


@jax.custom_jvp
def _sincos_poly(x):
    parts = _PIO2 if x.dtype == jnp.float64 else _PIO2_F32
    k = jnp.round(x * (2.0 / jnp.pi))
    r = ((x - k * parts[0]) - k * parts[1]) - k * parts[2]
    z = r * r
    s = r + (r * z) * _horner(z, _SIN)
    c = (1.0 - 0.5 * z) + (z * z) * _horner(z, _COS)
    # Quadrant q = k mod 4: (sin, cos) = (s, c), (c, −s), (−s, −c), (−c, s).
    q = k.astype(jnp.int32)
    odd = jnp.bitwise_and(q, 1) == 1
    sin_sign = 1.0 - jnp.bitwise_and(q, 2).astype(x.dtype)
    cos_sign = 1.0 - jnp.bitwise_and(q + 1, 2).astype(x.dtype)
    return _divide_by_one(x, sin_sign * jnp.where(odd, c, s), cos_sign * jnp.where(odd, s, c))


@_sincos_poly.defjvp
def _sincos_poly_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    sin, cos = _sincos_poly(x)
    return (sin, cos), (cos * dx, -sin * dx)


# fdlibm's atan on [0, 1]: t < 7/16 directly; 7/16 <= t < 11/16 through atan(1/2) +
# atan((2t − 1)/(2 + t)); 11/16 <= t through π/4 + atan((t − 1)/(t + 1)); then the odd
# polynomial of degree 21 on the reduced argument (|u| <= 7/16).
_ATAN_POLY = (
    3.33333333333329318027e-01,
    -1.99999999998764832476e-01,
    1.42857142725034663711e-01,
    -1.11111104054623557880e-01,
    9.09088713343650656196e-02,
    -7.69187620504482999495e-02,
    6.66107313738753120669e-02,
    -5.83357013379057348645e-02,
    4.97687799461593236017e-02,
    -3.65315727442169155270e-02,
    1.62858201153657823623e-02,
)
_ATAN_HALF = (4.63647609000806093515e-01, 2.26987774529616870924e-17)  # atan(1/2), hi + lo
_ATAN_ONE = (7.85398163397448278999e-01, 3.06161699786838301793e-17)  # π/4, hi + lo


def _split_float32(hi_lo):
    """A float64 hi + lo constant as float32 hi + lo."""
    import numpy as np

    hi = float(np.float32(hi_lo[0]))
    return hi, float(np.float32((hi_lo[0] - hi) + hi_lo[1]))


_ATAN_CONSTANTS = {
    jnp.dtype(jnp.float64): (_ATAN_HALF, _ATAN_ONE),
    jnp.dtype(jnp.float32): (_split_float32(_ATAN_HALF), _split_float32(_ATAN_ONE)),
}


@jax.custom_jvp
def _atan_unit(t):
    """atan t for 0 <= t <= 1, elementwise, in multiply-adds and one division (~1 ulp)."""
    mid, high = t >= 0.4375, t >= 0.6875
    num = jnp.where(high, t - 1.0, jnp.where(mid, 2.0 * t - 1.0, t))
    den = jnp.where(high, t + 1.0, jnp.where(mid, 2.0 + t, 1.0))
    u = num / den
    z = u * u
    tail = u * (z * _horner(z, _ATAN_POLY))
    half, one = _ATAN_CONSTANTS[jnp.dtype(t.dtype)]
    hi = jnp.where(high, one[0], jnp.where(mid, half[0], 0.0)).astype(t.dtype)
    lo = jnp.where(high, one[1], jnp.where(mid, half[1], 0.0)).astype(t.dtype)
    return hi + (u - (tail - lo))


@_atan_unit.defjvp
def _atan_unit_jvp(primals, tangents):
    (t,), (dt,) = primals, tangents
    return _atan_unit(t), dt / (1.0 + t * t)


def _atan_sorted(y, x):
    """atan2(y, x) for 0 <= y <= x, x > 0 (angles in [0, π/4]): :func:`_atan_unit` of y/x
    in float32 and float64 (``jnp.arctan2`` in other dtypes and under :func:`taylor_mode`)."""
    if _TAYLOR_MODE.get() or jnp.result_type(y, x) not in (jnp.float64, jnp.float32):
        return jnp.arctan2(y, x)
    return _atan_unit(y / x)


# Taylor mode (jax.experimental.jet) does not process custom_jvp rules (it leaks tracers
# through them), so while a function is traced for jet the kernels give way to jnp.sin,
# jnp.cos and jnp.arctan2, which jet expands with its own rules (jaxspline/_jets.py sets this).
_TAYLOR_MODE = contextvars.ContextVar("jaxspline_taylor_mode", default=None)


@contextlib.contextmanager
def taylor_mode(arithmetic: str = "jet"):
    """Trace the formulas for a Taylor ``arithmetic`` (``"jet"``: ``jax.experimental.jet``,
    ``"stacked"``: jaxspline/_series.py): :func:`sincos` uses ``jnp.sin`` and ``jnp.cos`` and
    the arctangent ``jnp.arctan2`` (no custom_jvp) inside this context, and for
    ``"stacked"`` the Taylor branches are one primitive each (``taylor_polynomial_p``)."""
    token = _TAYLOR_MODE.set(arithmetic)
    try:
        yield
    finally:
        _TAYLOR_MODE.reset(token)


def sincos(x):
    """(sin x, cos x), elementwise: the vectorisable kernel above in float64 and float32,
    ``jnp.sin`` and ``jnp.cos`` in other dtypes (and under :func:`taylor_mode`). Derivatives
    of every order (cos, −sin)."""
    x = jnp.asarray(x)
    if x.dtype in (jnp.float64, jnp.float32) and not _TAYLOR_MODE.get():
        return _sincos_poly(x)
    return jnp.sin(x), jnp.cos(x)


_COS_SERIES = (1.0, -1.0 / 2, 1.0 / 24, -1.0 / 720, 1.0 / 40320, -1.0 / 3628800)
_SINC_SERIES = (1.0, -1.0 / 6, 1.0 / 120, -1.0 / 5040, 1.0 / 362880, -1.0 / 39916800)
_ATAN_SERIES = (1.0, -1.0 / 3, 1.0 / 5, -1.0 / 7, 1.0 / 9, -1.0 / 11, 1.0 / 13)


def cos_sinc_sqrt(x2):
    """(cos √x, sin √x / √x) for x ≥ 0 (cos θ and sin θ / θ as functions of θ² = x), smooth
    at 0 to every order, from one square root and one :func:`sincos`."""
    small = x2 < eps_sq(x2, "cancel")
    root = jnp.sqrt(jnp.where(small, 1.0, x2))
    sin, cos = sincos(root)
    x = _taylor_argument(small, x2)  # one argument: the two branches share its powers
    return (
        jnp.where(small, _taylor_polynomial(x, _COS_SERIES), cos),
        jnp.where(small, _taylor_polynomial(x, _SINC_SERIES), sin / root),
    )


def sinc_sqrt(x2):
    """sin √x / √x for x ≥ 0 (i.e. sin θ / θ as a function of θ² = x), smooth at 0."""
    return cos_sinc_sqrt(x2)[1]


def chord_angle_sq(a2, b2):
    """θ² for the angle θ = 2·atan2(√a2, √b2) ∈ [0, π] between two unit vectors p, q, where
    ``a2 = ‖q − p‖²`` and ``b2 = ‖q + p‖²`` (Kahan's formula: accurate to a few ulps at *both*
    θ ≈ 0 and θ ≈ π, unlike arccos(p·q), and never out of domain).

    Computed as θ² = 4 a2 r² with r = atan2(√a2, √b2)/√a2 (:func:`atan2_sqrt_ratio`, one
    arctan2), a smooth function of a2 at a2 = 0 (p = q), so derivatives of every order are
    exact there. At the antipode (b2 = 0) the value is π² with a finite (zero) derivative
    with respect to b2.
    """
    b_pos = b2 > 0
    b = jnp.where(b_pos, jnp.sqrt(jnp.where(b_pos, b2, 1.0)), 0.0)
    r = atan2_sqrt_ratio(a2, b)
    return 4.0 * a2 * r * r


def safe_normalize(x, axis=-1):
    """x / ‖x‖ along ``axis``; 0 (with finite derivatives) where x = 0."""
    sq = jnp.sum(x * x, axis=axis, keepdims=True)
    return x / jnp.sqrt(jnp.where(sq > 0, sq, 1.0))


def safe_normalize_columns(v: tuple) -> tuple:
    """:func:`safe_normalize` of a vector given as columns (a tuple of same-shape arrays)."""
    sq = sum(c * c for c in v)
    inv = 1.0 / jnp.sqrt(jnp.where(sq > 0, sq, 1.0))
    return tuple(c * inv for c in v)


def first_largest(values: tuple) -> tuple:
    """One boolean mask per entry of ``values`` (same-shape arrays): True where that entry is
    the largest, the first one on ties. Comparisons rather than argmax/one_hot, so that every
    transformation applies (Taylor mode, ``jax.experimental.jet``, has no rule for argmax)."""
    masks = []
    taken = None
    for i, v in enumerate(values):
        mask = functools.reduce(jnp.logical_and, [v >= w for w in values[i + 1 :]], True)
        mask = mask if taken is None else ~taken & mask
        masks.append(mask)
        taken = mask if taken is None else taken | mask
    return tuple(masks)


def antipode_tol(x) -> float:
    """Distance ‖p + q‖ below which two unit vectors are treated as antipodal (on the cut
    locus of the sphere): 1e-7 in float64, 1e-3 in float32 (numerics-and-edge-cases.md §4(b)).
    """
    return 1e-3 if _is_f32(x) else 1e-7


# --- Lie-group coefficients (Rodrigues, the SE(3) V matrix and its inverse), as functions of θ²
_VERSINE_SERIES = (1.0 / 2, -1.0 / 24, 1.0 / 720, -1.0 / 40320, 1.0 / 3628800, -1.0 / 479001600)
_X_MINUS_SIN_SERIES = (
    1.0 / 6,
    -1.0 / 120,
    1.0 / 5040,
    -1.0 / 362880,
    1.0 / 39916800,
    -1.0 / 6227020800,
)
_HALF_COT_SERIES = (
    1.0 / 12,
    1.0 / 720,
    1.0 / 30240,
    1.0 / 1209600,
    1.0 / 47900160,
    691.0 / 1307674368000,
)


# The two SE(3) coefficients below take the sines and cosines their formulas have already
# (Rodrigues' sin θ/θ; the quaternion log's ratio), so they need no sincos of their own.
def x_minus_sin_over_cube(x2, sinc):
    """(θ − sin θ) / θ³ (the Ω² coefficient of the SE(3) V matrix) from x = θ² ≥ 0 and
    ``sinc`` = sin θ / θ, which Rodrigues' formula has already (no sincos of its own):
    (1 − sinc)/x away from 0, and the Taylor series in x (smooth to every order, ``sinc``
    unused) where the subtraction cancels. At the switch (θ ≈ 1e-2 in float64) both lose the
    same ~eps/θ² relative."""
    small = x2 < eps_sq(x2, "cancel")
    closed = (1.0 - sinc) / jnp.where(small, 1.0, x2)
    return jnp.where(small, _series(small, x2, _X_MINUS_SIN_SERIES), closed)


def half_cot_ratio(x2, half_cot):
    """(1 − (θ/2) cot(θ/2)) / θ² from x = θ² and y = (θ/2) cot(θ/2), for 0 ≤ θ < 2π: the Ω²
    coefficient of V⁻¹ = I − Ω/2 + c Ω² (SE(3) log). It is 1/12 at θ = 0 and 1/π² at θ = π.
    The quaternion log has y as w · θ/(2‖v‖) (:func:`~jaxspline.manifolds._so3.qlog_columns`'
    ratio), so no sincos is needed: (1 − y)/x away from 0 and the Taylor series in x (smooth
    to every order, ``y`` unused) where the subtraction cancels."""
    small = x2 < eps_sq(x2, "cancel")
    closed = (1.0 - half_cot) / jnp.where(small, 1.0, x2)
    return jnp.where(small, _series(small, x2, _HALF_COT_SERIES), closed)


def atan2_sqrt_ratio(y2, x):
    """atan2(√y2, x) / √y2 for y2 ≥ 0 and x ≥ 0 (the quaternion log's θ/(2‖v‖) with y2 = ‖v‖²
    and x = w ≥ 0), smooth at y2 = 0 to every order, with one arctan2.

    Where u = y2/x² is below the cancellation threshold it is the Taylor series of
    atan(√u)/√u divided by x (a smooth function of y2, exact derivatives at y2 = 0);
    elsewhere the closed form ``arctan2(√y2, x) / √y2``, whose division is safe there. At
    y2 = x = 0 (no direction at all) it returns 0 with zero derivatives.
    """
    narrow = y2 < x * x
    x_safe = jnp.where(narrow, x, 1.0)
    inv_x = 1.0 / x_safe
    u = jnp.where(narrow, y2 * inv_x * inv_x, 0.0)
    tiny = narrow & (u < eps_sq(u, "cancel"))
    degenerate = ~narrow & (y2 <= 0)
    plain = tiny | degenerate
    root = jnp.sqrt(jnp.where(plain, 1.0, y2))
    x_gen = jnp.where(plain, 1.0, x)
    # atan2(√y2, x) from one arctan2 whose second argument is the larger one (π/2 − atan2(x,
    # √y2) above π/4): the same accuracy, and Taylor mode (jet's atan2 rule divides by the
    # second argument) stays finite at x = 0 (rotations by π, antipodal points).
    swap = x_gen < root
    at = _atan_sorted(jnp.where(swap, x_gen, root), jnp.where(swap, root, x_gen))
    general = jnp.where(swap, 0.5 * jnp.pi - at, at) / root
    return jnp.where(
        tiny, _series(tiny, u, _ATAN_SERIES) * inv_x, jnp.where(degenerate, 0.0, general)
    )


def _along_rows(v, a):
    """The 1-D ``v`` shaped to broadcast along the leading axis of ``a``."""
    return v.reshape(-1, *(1,) * (jnp.ndim(a) - 1))


def where_rows(mask, new, old=0.0):
    """Row selection on pytrees: the rows of ``new`` where ``mask`` (1-D, the leading axis) is
    True, those of ``old`` elsewhere (``old`` a pytree like ``new``, or a scalar). The one
    helper for masks over knots, segments and queries (padding, clamping, per-knot orders)."""
    if isinstance(old, (int, float)):
        return jax.tree.map(lambda a: jnp.where(_along_rows(mask, a), a, old), new)
    return jax.tree.map(lambda a, b: jnp.where(_along_rows(mask, a), a, b), new, old)


def scale_rows(tree, factor):
    """Every leaf of ``tree`` times ``factor`` (1-D, one value per row of the leading axis):
    per-query 1/h^j of the time jets, per-knot time scales of retiming."""
    return jax.tree.map(lambda a: a * _along_rows(factor, a), tree)
