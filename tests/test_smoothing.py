"""φ_m of Lemma 3.2 and the learnable family. Exact checks use rational arithmetic;
float64 checks state their tolerances."""

import math
from fractions import Fraction

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxspline as js
from jaxspline._smoothing import smoothing_coefficients

PAPER_TABLE = {
    1: [0, 0, 3, -2],
    2: [0, 0, 0, 10, -15, 6],
    3: [0, 0, 0, 0, 35, -84, 70, -20],
    4: [0, 0, 0, 0, 0, 126, -420, 540, -315, 70],
}


def _exact_derivative(coeffs, x: Fraction, order: int) -> Fraction:
    total = Fraction(0)
    for n, c in enumerate(coeffs):
        if n >= order:
            total += c * math.perm(n, order) * x ** (n - order)
    return total


@pytest.mark.parametrize("m", [1, 2, 3, 4])
def test_paper_table_exact(m):
    assert smoothing_coefficients(m) == [Fraction(c) for c in PAPER_TABLE[m]]
    assert np.array_equal(js.smoothing(m).coefficients, np.array(PAPER_TABLE[m], float))


@pytest.mark.parametrize("m", range(1, 13))
def test_lemma_3_2_exact(m):
    c = smoothing_coefficients(m)
    assert len(c) == 2 * m + 2
    gamma = Fraction(math.factorial(2 * m + 1), math.factorial(m) ** 2)
    # gamma from the paper's Gamma-function closed form: 2^{-1-2m} sqrt(pi) m! / Gamma(3/2+m)
    inv = 2.0 ** (-1 - 2 * m) * math.sqrt(math.pi) * math.factorial(m) / math.gamma(1.5 + m)
    assert abs(float(gamma) * inv - 1.0) < 1e-12
    # (1) phi' = gamma t^m (1-t)^m, exactly, at rational points
    for x in [Fraction(1, 7), Fraction(1, 2), Fraction(5, 6)]:
        assert _exact_derivative(c, x, 1) == gamma * x**m * (1 - x) ** m
    # (3) boundary conditions (4) and (4) j = k+1..m: all derivatives 1..m vanish at 0 and 1
    assert _exact_derivative(c, Fraction(0), 0) == 0
    assert _exact_derivative(c, Fraction(1), 0) == 1
    for j in range(1, m + 1):
        assert _exact_derivative(c, Fraction(0), j) == 0
        assert _exact_derivative(c, Fraction(1), j) == 0
    # (5) phi^(m+1)(0) = (-1)^m phi^(m+1)(1) = gamma m!
    a0 = _exact_derivative(c, Fraction(0), m + 1)
    a1 = _exact_derivative(c, Fraction(1), m + 1)
    assert a0 == gamma * math.factorial(m)
    assert a0 == (-1) ** m * a1


@pytest.mark.parametrize("m", range(1, 13))
def test_lemma_3_2_float64(m):
    phi = js.smoothing(m)
    tau = jnp.linspace(0.0, 1.0, 201)
    scale = float(np.abs(phi.coefficients).sum())  # bound on rounding of the Horner sums
    tol = 64 * np.finfo(np.float64).eps * scale
    dphi = phi(tau, order=1)
    np.testing.assert_allclose(dphi, phi.gamma * tau**m * (1 - tau) ** m, rtol=0, atol=tol)
    # (2) strictly increasing: phi' > 0 inside, where phi' is above the rounding level
    inside = np.asarray(phi.gamma * tau**m * (1 - tau) ** m) > 10 * tol
    assert np.all(np.asarray(dphi)[inside] > 0)
    assert np.all(np.diff(np.asarray(phi(tau))) >= -tol)
    assert abs(float(phi(0.0))) == 0.0 and abs(float(phi(1.0)) - 1.0) <= tol
    for j in range(1, m + 1):
        tol_j = tol * (2 * m + 1) ** j
        assert abs(float(phi(0.0, order=j))) == 0.0
        assert abs(float(phi(1.0, order=j))) <= tol_j
    g_m = phi.gamma * math.factorial(m)
    assert float(phi(0.0, order=m + 1)) == pytest.approx(g_m, rel=1e-12)
    # at tau = 1 the monomial sum cancels: bound its rounding by eps * sum |c_n| n!/(n-m-1)!
    bound = sum(abs(c) * math.perm(n, m + 1) for n, c in enumerate(phi.coefficients))
    assert abs(float(phi(1.0, order=m + 1)) - (-1) ** m * g_m) <= 64 * 2.2e-16 * bound
    assert float(phi(0.5, order=2 * m + 2)) == 0.0  # beyond the degree


def test_any_shape_and_order_and_dtype():
    phi = js.smoothing(3)
    tau = jnp.linspace(0, 1, 24).reshape(2, 3, 4)
    assert phi(tau).shape == (2, 3, 4)
    assert phi(tau, order=5).shape == (2, 3, 4)
    assert phi(tau.astype(jnp.float32)).dtype == jnp.float32
    # derivatives of the Horner evaluator agree with autodiff of the value (float64, 1e-12)
    x = jnp.linspace(0.05, 0.95, 7)
    for j in range(1, 5):
        f = lambda t: phi(t)  # noqa: E731
        for _ in range(j):
            f = jax.grad(f)
        np.testing.assert_allclose(jax.vmap(f)(x), phi(x, order=j), rtol=1e-11, atol=1e-10)
    with pytest.raises(ValueError, match="order"):
        phi(tau, order=-1)
    with pytest.raises(ValueError, match="`m`"):
        js.smoothing(0)


def test_smoothing_is_a_pytree():
    phi = js.smoothing(2)
    leaves, tree = jax.tree.flatten(phi)
    again = jax.tree.unflatten(tree, leaves)
    assert again.m == 2 and np.array_equal(again.coefficients, phi.coefficients)
    out = jax.jit(lambda p, t: p(t, order=1))(phi, jnp.array([0.25, 0.5]))
    np.testing.assert_allclose(out, phi(jnp.array([0.25, 0.5]), order=1), rtol=1e-15)


@pytest.mark.parametrize("m", [1, 2, 4])
def test_learnable_family(m):
    # constant g reproduces phi_m
    base = js.learnable_smoothing(m, jnp.array([2.5, 0.0, 0.0]))
    c = np.asarray(base.coefficients)
    ref = np.zeros_like(c)
    ref[: 2 * m + 2] = js.smoothing(m).coefficients
    np.testing.assert_allclose(c, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    # any parameters: conditions (4) to rounding, and monotone. At τ = 0 the j-th derivative
    # is j! c_j, exactly 0. At τ = 1 it is Σ_i c_i i!/(i − j)!, whose rounding error is
    # bounded by eps · Σ_i |c_i| i!/(i − j)! (the sum's condition number; measured <= 0.67 of
    # it for these parameters, m <= 4); asserted at 4 times that. The reflection
    # ψ(σ) = 1 − φ(1 − σ), which the engine uses for the right end, meets them at σ = 0
    # exactly.
    eps = np.finfo(np.float64).eps
    key = jax.random.PRNGKey(m)
    for params in jax.random.normal(key, (5, 3)):
        phi = js.learnable_smoothing(m, params)
        c = np.abs(np.asarray(phi.coefficients))
        for j in range(m + 1):
            falling = np.array([math.perm(i, j) for i in range(c.size)], float)
            tol = 4 * eps * float(c @ falling)
            assert float(phi(0.0, order=j)) == 0.0
            assert float(phi.reflected(0.0, order=j)) == 0.0
            assert abs(float(phi(1.0, order=j)) - (j == 0)) <= tol, (j, tol)
        tau = jnp.linspace(0, 1, 101)
        slope = np.asarray(phi(tau, order=1))
        assert np.all(slope >= -4 * eps * float(c @ np.arange(c.size)))
    # gradients with respect to the parameters are finite
    g = jax.grad(lambda p: js.learnable_smoothing(m, p)(0.3))(jnp.array([1.0, 0.3, -0.2]))
    assert np.all(np.isfinite(g))
