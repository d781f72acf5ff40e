"""Closed splines, ``interpolate(..., periodic=True)`` (issue 16, item 4). float64.

* C^m across the wrap on R^3, SO3, SO3 (quaternions, body), SE3, S^2 and SO3 × R^3: the jets
  from both sides, ``spline.derivative(t, j)`` at t_{n−1} (the last segment at τ = 1) and at
  t_0 (the first at τ = 0), agree for j = 0..m to 1e-10 relative to max(1, |jet|).
* Queries outside [t_0, t_{n−1}] wrap: s(t + T) = s(t) to 1e-12 (T = t_{n−1} − t_0).
* A last point that is not the first is an error; on quaternions −q is accepted.
* ``estimate_derivatives(..., periodic=True)`` equals the centred estimate on the unrolled
  curve (1e-12); ``fit(..., periodic=True)`` is closed and averages the noise.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import MANIFOLDS, derivatives, random_frames

import jaxspline as js

jax.config.update("jax_enable_x64", True)

M = 3


def _jets(s, t, m):
    """[s(t), s'(t), ..., s^(m)(t)] in one program."""
    return derivatives(s, t, tuple(range(m + 1)))


def _closed(man, seed=4):
    times, points, derivs = random_frames(man, seed, 5, 1, scale=0.5)
    points = jax.tree.map(lambda a: a.at[-1].set(a[0]), points)
    return times, points, derivs


@pytest.mark.parametrize("name", ["R3", "SO3", "SO3_quat_body", "SE3", "S2", "SO3xR3"])
def test_closed_spline_is_cm_across_the_wrap(name):
    man = MANIFOLDS[name]
    times, points, derivs = _closed(man)
    s = js.interpolate(times, points, *derivs, m=M, manifold=man, periodic=True)
    ends = jnp.stack([times[-1], times[0]])
    for j, jet in enumerate(_jets(s, ends, M)):
        for leaf in jax.tree.leaves(jet):
            a, b = np.asarray(leaf[0]), np.asarray(leaf[1])
            assert np.max(np.abs(a - b)) <= 1e-10 * max(1.0, np.max(np.abs(b))), (j, a, b)
    period = float(times[-1] - times[0])
    t = jnp.linspace(times[0] + 0.01, times[-1] - 0.01, 7)
    for shift in (period, -2 * period):
        for a, b in zip(jax.tree.leaves(s(t + shift)), jax.tree.leaves(s(t)), strict=True):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=1e-12)


def test_closed_spline_needs_the_first_point_last():
    man = MANIFOLDS["SO3_quat"]
    times, points, derivs = _closed(man)
    flipped = points.at[-1].multiply(-1.0)  # −q: the same rotation
    js.interpolate(times, flipped, *derivs, m=2, manifold=man, periodic=True)
    with pytest.raises(ValueError, match="last point must equal the first"):
        js.interpolate(
            times, points.at[-1].set(points[1]), *derivs, m=2, manifold=man, periodic=True
        )
    with pytest.raises(ValueError, match="periodic"):
        js.interpolate(
            times, points, *derivs, m=2, manifold=man, periodic=True, extrapolate="clamp"
        )


def test_closed_curve_estimates_wrap_around():
    """Periodic stencils equal the ordinary (centred) ones on the curve unrolled over three
    periods, at every knot of the middle copy (1e-12)."""
    th = jnp.array([0.0, 1.0, 2.2, 3.1, 4.4, 5.2, 2 * np.pi])
    p = jnp.stack([jnp.cos(th), jnp.sin(th), 0.1 * jnp.sin(2 * th)], -1)
    got = js.estimate_derivatives(th, p, order=2, periodic=True)
    period = 2 * np.pi
    t3 = jnp.concatenate([th[:-1] - period, th[:-1], th[:-1] + period, th[-1:] + period])
    p3 = jnp.concatenate([p[:-1], p[:-1], p[:-1], p[-1:]])
    want = js.estimate_derivatives(t3, p3, order=2)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(np.asarray(g[:-1]), np.asarray(w[6:12]), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(np.asarray(g[-1]), np.asarray(g[0]))


def test_closed_fit():
    """A fit of noisy samples of a loop with ``periodic=True`` is closed (C^m across the wrap)
    and closer to the loop than the noise."""
    t = jnp.linspace(0.0, 2 * np.pi, 400)
    clean = jnp.stack([jnp.cos(t), jnp.sin(t)], -1)
    noisy = clean + jnp.asarray(np.random.default_rng(3).normal(scale=0.01, size=clean.shape))
    s = js.fit(t, noisy, knot_spacing=2 * np.pi / 8, k=2, steps=200, periodic=True)
    ends = jnp.stack([s.times[-1], s.times[0]])
    for jet in _jets(s, ends, 2):
        np.testing.assert_allclose(np.asarray(jet[0]), np.asarray(jet[1]), rtol=0, atol=1e-12)
    assert float(jnp.sqrt(jnp.mean(jnp.sum((s(t) - clean) ** 2, -1)))) < 0.01


def test_retime_and_min_energy_keep_a_closed_curve_closed():
    th = jnp.array([0.0, 1.0, 2.2, 3.1, 4.4, 5.2, 2 * np.pi])
    p = jnp.stack([jnp.cos(th), 2 * jnp.sin(th)], -1)
    (v,) = js.estimate_derivatives(th, p, method="min-energy", periodic=True, steps=50)
    np.testing.assert_array_equal(np.asarray(v[0]), np.asarray(v[-1]))
    s = js.interpolate(th, p, v, m=2, periodic=True)
    fast = js.retime(s, max_speed=1.0, max_acceleration=1.5)
    assert fast.extrapolate == "periodic"
    ends = jnp.stack([fast.times[-1], fast.times[0]])
    for jet in _jets(fast, ends, 2):
        np.testing.assert_allclose(np.asarray(jet[0]), np.asarray(jet[1]), rtol=0, atol=1e-12)
