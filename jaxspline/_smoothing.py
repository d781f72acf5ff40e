"""Smoothing functions φ (Lemma 3.2) and a learnable monotone family.

φ_m(τ) = γ Σ_{i=0}^{m} (−1)^i C(m, i) τ^{m+1+i} / (m+1+i),  γ = (2m+1)! / (m!)²   (eq. 9)

γ is the closed form of the paper's γ⁻¹ = 2^{−1−2m} √π m! / Γ(3/2 + m) = B(m+1, m+1) =
(m!)² / (2m+1)!, so every coefficient is an integer and is computed exactly (Python ints)
before it is cast. φ_m' = γ τ^m (1 − τ)^m (property (1)), so φ_m is the regularised incomplete
beta function I_τ(m+1, m+1).

A smoothing function is a pytree: its monomial coefficients are leaves (so gradients flow
into learnable families) and its order m is static. Values and derivatives of any order are
evaluated by Horner's rule on the derivative coefficients (no autodiff).

**The reflection** ψ(σ) = 1 − φ(1 − σ). Near τ = 1 the monomial form of φ cancels: its
coefficients alternate in sign and grow fast (Σ|c_n| = 1.5e10 at m = 12), so φ^(j)(1) comes
out as a rounding residue where conditions (4) want 0 (φ_12^(12)(1) evaluates to −2.0e7), which
the two-step segment multiplies by h^(−j). ψ has the same conditions at σ = 0, where its
monomial form is exact (its coefficients of orders 0..m are zero), so the engine evaluates
the half τ > 1/2 of every segment from its right end with ψ(1 − τ)
(jaxspline/_two_step.py). For φ_m, ψ = φ_m (φ_m(1 − τ) = 1 − φ_m(τ), Lemma 3.2's symmetry);
for the learnable family ψ is the member with parameters (−1)^j params_j, exactly.
"""

from __future__ import annotations

import math
from fractions import Fraction

import jax
import jax.numpy as jnp
import numpy as np

from ._typing import Data

__all__ = ["Smoothing", "smoothing", "smoothing_coefficients", "learnable_smoothing"]


def smoothing_coefficients(m: int) -> list[Fraction]:
    """Exact monomial coefficients of φ_m (eq. 9), increasing powers, length 2m + 2."""
    if not isinstance(m, (int, np.integer)) or isinstance(m, bool) or m < 1:
        raise ValueError(f"smoothing: `m` must be an integer >= 1; got {m!r}")
    m = int(m)
    gamma = Fraction(math.factorial(2 * m + 1), math.factorial(m) ** 2)
    coeffs = [Fraction(0)] * (2 * m + 2)
    for i in range(m + 1):
        coeffs[m + 1 + i] = gamma * (-1) ** i * math.comb(m, i) / (m + 1 + i)
    return coeffs


def _falling(n: int, j: int) -> int:
    """n (n−1) ... (n−j+1)."""
    out = 1
    for a in range(j):
        out *= n - a
    return out


def polyval_derivative(coefficients, tau, order: int = 0):
    """j-th derivative of Σ_n c_n τ^n (c in increasing powers) at ``tau`` by Horner's rule.

    ``coefficients`` has shape ``(N, *batch)``; the result broadcasts ``tau`` against
    ``batch``. Derivative coefficients are c_n n!/(n−j)!, exact integer multipliers.
    """
    N = coefficients.shape[0]
    if order >= N:
        return jnp.zeros(
            jnp.broadcast_shapes(jnp.shape(tau), coefficients.shape[1:]),
            dtype=jnp.result_type(coefficients, tau),
        )
    mult = np.array([_falling(n, order) for n in range(order, N)], dtype=np.float64)
    c = coefficients[order:] * mult.reshape((-1,) + (1,) * (coefficients.ndim - 1)).astype(
        coefficients.dtype
    )
    out = c[-1] * jnp.ones_like(tau)
    for n in range(c.shape[0] - 2, -1, -1):
        out = out * tau + c[n]
    return out


@jax.tree_util.register_pytree_node_class
class Smoothing:
    """A polynomial smoothing function φ on [0, 1] with φ(0) = 0, φ(1) = 1 and
    φ^(j)(0) = φ^(j)(1) = 0 for j = 1..m (conditions (4) of Lemma 3.1).

    Attributes:
      m: the smoothness order (static).
      coefficients: monomial coefficients in increasing powers, shape ``(N,)``
        (N = 2m + 2 for the paper's φ_m).
      params: the free parameters of a learnable family (``None`` for φ_m).

    Call ``phi(tau, order=j)`` for the j-th derivative at any array of τ; the dtype follows τ.
    ``phi.reflected(sigma, order=j)`` is the j-th derivative of ψ(σ) = 1 − φ(1 − σ), exact at
    σ = 0 (see the module docstring).

    ``symmetric=True`` declares φ(1 − τ) = 1 − φ(τ) (so ψ = φ; true of φ_m). For other fixed
    coefficients ψ's coefficients are computed from φ's by a binomial transform in floating
    point.

    Examples:
        >>> import jax.numpy as jnp, jaxspline as js
        >>> phi = js.smoothing(2)          # φ_2(τ) = 10τ³ − 15τ⁴ + 6τ⁵
        >>> [float(phi(x)) for x in (0.0, 0.5, 1.0)], float(phi(0.5, order=1))
        ([0.0, 0.5, 1.0], 1.875)
    """

    def __init__(self, m: int, coefficients, params=None, symmetric: bool = False):
        self.m = int(m)
        self._coefficients = coefficients
        self.params = params
        self.symmetric = bool(symmetric)

    @property
    def coefficients(self):
        """Monomial coefficients in increasing powers."""
        if self.params is None:
            return self._coefficients
        return _learnable_coefficients(self.m, self.params)

    @property
    def reflection_coefficients(self):
        """Monomial coefficients (increasing powers of σ) of ψ(σ) = 1 − φ(1 − σ)."""
        if self.params is not None:
            signs = (-1.0) ** np.arange(jnp.shape(self.params)[0])
            return _learnable_coefficients(self.m, self.params * signs.astype(self.params.dtype))
        if self.symmetric:
            return self._coefficients
        c = jnp.asarray(self._coefficients)
        n = c.shape[0]
        # ψ_a = [a = 0] − Σ_j c_j C(j, a) (−1)^a
        binom = np.array([[math.comb(j, a) * (-1.0) ** a for j in range(n)] for a in range(n)])
        return jnp.zeros(n, c.dtype).at[0].set(1.0) - jnp.asarray(binom, c.dtype) @ c

    def __call__(self, tau, order: int = 0):
        return _evaluate(self.coefficients, tau, order)

    def reflected(self, sigma, order: int = 0):
        """The ``order``-th derivative of ψ(σ) = 1 − φ(1 − σ) at ``sigma`` (any array)."""
        return _evaluate(self.reflection_coefficients, sigma, order)

    @property
    def gamma(self):
        """φ'(τ) = γ τ^m (1 − τ)^m for φ_m; γ = (2m+1)!/(m!)² (Lemma 3.2)."""
        return math.factorial(2 * self.m + 1) / math.factorial(self.m) ** 2

    def tree_flatten(self):
        return (self._coefficients, self.params), (self.m, self.symmetric)

    @classmethod
    def tree_unflatten(cls, aux, children):
        coefficients, params = children
        m, symmetric = aux
        return cls(m, coefficients, params, symmetric)

    def __repr__(self):
        kind = "learnable" if self.params is not None else "φ_m"
        return f"Smoothing(m={self.m}, {kind})"


def smoothing(m: int) -> Smoothing:
    """The smoothing function φ_m of Lemma 3.2 (eq. 9), for any integer m >= 1.

    Examples:
        >>> import jaxspline as js
        >>> [int(c) for c in js.smoothing(2).coefficients]
        [0, 0, 0, 10, -15, 6]
        >>> float(js.smoothing(3)(0.5))
        0.5
    """
    exact = smoothing_coefficients(m)
    return Smoothing(m, np.array([float(c) for c in exact], dtype=np.float64), symmetric=True)


def _evaluate(coefficients, tau, order):
    """Horner evaluation of a coefficient vector's ``order``-th derivative; dtype follows τ."""
    if not isinstance(order, (int, np.integer)) or order < 0:
        raise ValueError(f"smoothing: `order` must be an integer >= 0; got {order!r}")
    tau = jnp.asarray(tau)
    if not jnp.issubdtype(tau.dtype, jnp.floating):
        tau = tau.astype(jnp.result_type(float))
    c = jnp.asarray(coefficients, dtype=tau.dtype)
    return polyval_derivative(c, tau, int(order))


# --- the learnable family (beyond the paper) ---------------------------------------------


def _poly_mul(a, b):
    """Product of two coefficient vectors (increasing powers)."""
    return jnp.convolve(a, b)


def _learnable_coefficients(m: int, params):
    """φ' = τ^m (1−τ)^m g(τ)² / ∫₀¹ τ^m (1−τ)^m g², g(τ) = Σ_j params_j P_j(2τ − 1).

    g is expanded in shifted Legendre-like monomials of u = 2τ − 1 for conditioning; any
    parameter vector gives a monotone φ that satisfies conditions (4) exactly. A constant g
    reduces to φ_m.
    """
    params = jnp.asarray(params)
    q = params.shape[0] - 1
    # g(τ) in powers of τ: Σ_j c_j (2τ − 1)^j.
    g = jnp.zeros(q + 1, dtype=params.dtype)
    for j in range(q + 1):
        basis = np.array([math.comb(j, a) * 2.0**a * (-1.0) ** (j - a) for a in range(j + 1)])
        g = g.at[: j + 1].add(params[j] * basis.astype(params.dtype))
    base = np.array(
        [0.0] * m + [math.comb(m, i) * (-1.0) ** i for i in range(m + 1)]
    )  # τ^m (1 − τ)^m
    dphi = _poly_mul(jnp.asarray(base, dtype=params.dtype), _poly_mul(g, g))
    powers = np.arange(1, dphi.shape[0] + 1, dtype=np.float64)
    integral = jnp.concatenate([jnp.zeros(1, dtype=params.dtype), dphi / powers])
    return integral / jnp.sum(integral)


def learnable_smoothing(m: int, params: Data) -> Smoothing:
    """A learnable smoothing function, monotone and satisfying (4) for every ``params``.

    φ'(τ) ∝ τ^m (1−τ)^m g(τ)², with g(τ) = Σ_j params_j (2τ − 1)^j, normalised so φ(1) = 1.
    ``params`` of shape ``(q + 1,)``; ``params = [1, 0, ..., 0]`` gives φ_m exactly. The
    polynomial has degree 2m + 2q + 1. Beyond the paper (Section 5 names the drawback of φ_m
    that this family lets one trade off).

    Examples:
        >>> import jax.numpy as jnp, jaxspline as js
        >>> phi = js.learnable_smoothing(2, jnp.array([1.0, 0.0]))   # [1, 0, ...]: φ_2 itself
        >>> [round(float(phi(x)), 12) for x in (0.0, 0.5, 1.0)]
        [0.0, 0.5, 1.0]
    """
    if not isinstance(m, (int, np.integer)) or m < 1:
        raise ValueError(f"learnable_smoothing: `m` must be an integer >= 1; got {m!r}")
    params = jnp.asarray(params)
    if params.ndim != 1 or params.shape[0] < 1:
        raise ValueError(
            f"learnable_smoothing: `params` must have shape (q+1,); got {params.shape}"
        )
    return Smoothing(int(m), None, params)
