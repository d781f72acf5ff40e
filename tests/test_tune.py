"""Tuning velocities, knot times and φ (jaxspline/_tune.py).

Fixed-seed problems, float64 unless stated. Convergence means ``history.converged``: the
gradient norm fell to <= 1e-9 × its initial value (the default ``rtol``). Interpolation
conditions hold to 1e-12 (points) and 1e-10 (velocities). Each distinct configuration compiles
one tuning loop, so the tests share a few configurations.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import jaxspline as js
import jaxspline.manifolds as jm
from jaxspline import TuneStatus

N = 6


def _problem(seed, m=2, n=N, d=2, dtype=np.float64):
    rng = np.random.default_rng(seed)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 1.5, n - 1))])
    points = rng.normal(size=(n, d))
    velocities = rng.normal(size=(n, d))
    cast = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    return js.interpolate(cast(times), cast(points), cast(velocities), m=m)


def _stack(splines):
    return jax.tree.map(lambda *x: jnp.stack(x), *splines)


def _unstack(batched, i):
    return jax.tree.map(lambda x: x[i], batched)


def _natural_cubic_energy(times, points):
    """∫‖s''‖² of scipy's natural cubic spline (2-point Gauss per segment: exact)."""
    from scipy.interpolate import CubicSpline

    cs = CubicSpline(times, points, bc_type="natural")
    x, w = np.polynomial.legendre.leggauss(2)
    total = 0.0
    for a, b in zip(times[:-1], times[1:], strict=True):
        t = a + (b - a) * (x + 1) / 2
        total += (b - a) / 2 * np.sum(w[:, None] * cs(t, 2) ** 2)
    return total


# --- shared configurations -----------------------------------------------------------------


def _tune_all_velocities(s):
    return js.tune(s, "acceleration", free="velocities", steps=60, free_end_velocities=True)


def _tune_velocities_times(s):
    return js.tune(s, "acceleration", free=("velocities", "times"), steps=80)


_batched_all_velocities = jax.jit(jax.vmap(_tune_all_velocities))
_batched_velocities_times = jax.jit(jax.vmap(_tune_velocities_times))


# --- tests ---------------------------------------------------------------------------------


def test_natural_cubic_lower_bound(capsys):
    """R^2, m = 2, points and times fixed, all velocities free (ends included): the tuned
    acceleration energy converges (status 1: the gradient tolerance) and is never below
    the natural cubic spline's (the minimiser of ∫‖s''‖² over C² interpolants), to 1e-10
    relative. Reports the ratios (about 1.8 to 2.4).

    A fifth problem starts from the three-point derivative estimates (``np.gradient``, chord
    slopes at the ends), which for m = 2 (only) are exactly the minimiser (measured gradient
    ~1e-13): it stops at step 0 with status 1 (the scaled-gradient floor of the tolerance)."""
    seeds = range(4)
    problems = [_problem(seed) for seed in seeds]
    p = problems[0]
    problems.append(
        p.replace(
            velocities=jnp.asarray(np.gradient(np.asarray(p.points), np.asarray(p.times), axis=0))
        )
    )
    tuned, hist = _batched_all_velocities(_stack(problems))
    assert bool(jnp.all(hist.converged)) and bool(jnp.all(hist.status == 1))
    # The documented tolerance: 1e-9 max(‖∇₀‖, (1 + |f₀|) / (1 + ‖x₀‖)), x = all velocities.
    x0 = np.array([np.linalg.norm(np.asarray(s.velocities)) for s in problems])
    scale = np.maximum(hist.grad_norm[:, 0], (1 + np.abs(hist.loss[:, 0])) / (1 + x0))
    assert np.all(np.asarray(hist.grad_norm[:, -1]) <= 1e-9 * scale)
    assert bool(jnp.all(hist.loss[:4, -1] < hist.loss[:4, 0]))
    assert int(hist.num_steps[4]) == 0
    np.testing.assert_allclose(hist.loss[4, -1], hist.loss[0, -1], rtol=1e-12)
    ratios = []
    for i in seeds:
        s = _unstack(tuned, i)
        bound = _natural_cubic_energy(np.asarray(s.times), np.asarray(s.points))
        energy = float(js.energy(s, 2))
        np.testing.assert_allclose(energy, float(hist.loss[i, -1]), rtol=1e-12)
        ratios.append(energy / bound)
    assert min(ratios) >= 1.0 - 1e-10
    with capsys.disabled():
        print(f"\n  tuned / natural-cubic acceleration energy (m=2): {np.round(ratios, 4)}")


def test_tuned_curve_interpolates_and_times_stay_ordered():
    """Velocities + knot times: the loss decreases and converges; the curve passes through
    every point at the tuned knot times (1e-12) with the tuned velocities (1e-10); the end
    velocities and the end times are unchanged bitwise; the times stay strictly increasing."""
    s = _problem(10)
    tuned, hist = _tune_velocities_times(s)
    assert bool(hist.converged) and int(hist.status) in (1, 2)
    assert float(hist.loss[-1]) < 0.5 * float(hist.loss[0])
    assert np.all(np.diff(np.asarray(hist.loss)) <= 1e-9 * float(hist.loss[0]))
    t = np.asarray(tuned.times)
    assert t[0] == float(s.times[0]) and t[-1] == float(s.times[-1])
    assert np.all(np.diff(t) > 0) and not np.allclose(t, s.times)
    np.testing.assert_allclose(tuned(tuned.times), s.points, atol=1e-12)
    np.testing.assert_allclose(tuned.derivative(tuned.times, 1), tuned.velocities, atol=1e-10)
    ends = np.array([0, -1])
    np.testing.assert_array_equal(tuned.velocities[ends], s.velocities[ends])
    np.testing.assert_array_equal(tuned.points, s.points)


def test_no_step_returns_the_input_bitwise():
    """When no step changes the parameters (here: converged at the start, rtol = 1e30), tune
    returns its input's knot times and velocities bit for bit, not their round trip through
    the gap parameters (which moved float32 knot times of h = 1e-6 by an ulp and raised
    E ∝ h⁻³; tests/test_edge_matrix.py, case "short")."""
    rng = np.random.default_rng(3)  # the edge matrix's "short" knots, h = 1e-6 first
    short = js.interpolate(
        np.array([0, 1e-6, 1, 2], np.float32),
        rng.normal(size=(4, 2)).astype(np.float32),
        rng.normal(size=(4, 2)).astype(np.float32),
        m=2,
    )
    for s in (_problem(10), short):
        tuned, hist = js.tune(s, "acceleration", free=("velocities", "times"), steps=80, rtol=1e30)
        assert int(hist.num_steps) == 0
        np.testing.assert_array_equal(tuned.times, s.times)
        np.testing.assert_array_equal(tuned.velocities, s.velocities)
        assert float(js.energy(tuned, 2)) == float(js.energy(s, 2))


def test_vmap_equals_individual_runs():
    """Three problems tuned in one vmapped call equal the three single runs (1e-9)."""
    problems = [_problem(seed) for seed in (20, 21, 22)]
    tuned_b, hist_b = _batched_velocities_times(_stack(problems))
    for i, s in enumerate(problems):
        tuned, hist = _tune_velocities_times(s)
        np.testing.assert_allclose(tuned_b.times[i], tuned.times, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(tuned_b.velocities[i], tuned.velocities, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(hist_b.loss[i], hist.loss, rtol=1e-9)
        assert int(hist_b.num_steps[i]) == int(hist.num_steps)


def test_smoothing_jointly_with_velocities_and_times():
    """φ_m is converted to the learnable family (params [1, 0, 0] first, the same φ), then tuned
    with velocities and times: the loss at step 0 equals the φ_m energy (1e-12), decreases
    below the velocities + times optimum, and the tuned φ keeps φ(0)=0, φ(1)=1, φ' >= 0."""
    s = _problem(10)
    tuned, hist = js.tune(s, "acceleration", free=("velocities", "times", "smoothing"), steps=100)
    _, hist_vt = _tune_velocities_times(s)
    np.testing.assert_allclose(hist.loss[0], js.energy(s, 2), rtol=1e-12)
    assert float(hist.loss[-1]) < float(hist_vt.loss[-1])
    phi = tuned.smoothing
    assert phi.params is not None and phi.params.shape == (3,)
    tau = jnp.linspace(0.0, 1.0, 201)
    np.testing.assert_allclose(phi(jnp.array([0.0, 1.0])), [0.0, 1.0], atol=1e-12)
    assert float(jnp.min(phi(tau, order=1))) >= -1e-12
    np.testing.assert_allclose(tuned(tuned.times), s.points, atol=1e-12)


_NORTH = jnp.array([0.0, 0.0, 1.0])


def _pull_midpoints_north(spline):
    """A callable objective: Σ_i ‖s(mid_i) − north‖² over the segment midpoints plus
    0.1 Σ_i ‖v_i‖² (cheap to compile on a sphere: no time derivatives)."""
    mid = 0.5 * (spline.times[1:] + spline.times[:-1])
    return jnp.sum((spline(mid) - _NORTH) ** 2) + 0.1 * jnp.sum(spline.velocities**2)


def test_sphere_velocities_stay_tangent():
    """Sphere(2), interior velocities free, a callable objective: converges, the tuned
    velocities are tangent (|⟨p, v⟩| < 1e-12), the curve interpolates the points (1e-12) and
    the end velocities are unchanged."""
    man = jm.Sphere(2)
    k1, k2 = jax.random.split(jax.random.PRNGKey(3))
    base = jnp.array([0.0, 0.0, 1.0])
    points = jax.vmap(lambda p: man.geodesic(base, p, 0.4))(man.random_point(k1, (5,)))
    vel = jax.vmap(lambda k, p: man.random_tangent(k, p, 0.7))(jax.random.split(k2, 5), points)
    s = js.interpolate(jnp.arange(5.0), points, vel, m=2, manifold=man)
    tuned, hist = js.tune(s, _pull_midpoints_north, free="velocities", steps=40)
    assert bool(hist.converged) and float(hist.loss[-1]) < 0.9 * float(hist.loss[0])
    assert float(jnp.max(jnp.abs(jnp.sum(tuned.velocities * tuned.points, -1)))) < 1e-12
    np.testing.assert_allclose(tuned(tuned.times), points, atol=1e-12)
    ends = np.array([0, -1])
    np.testing.assert_array_equal(tuned.velocities[ends], s.velocities[ends])


def test_optax_optimizer_and_callbacks():
    """An optax optimizer (adam) decreases the loss; callbacks fire every `every` steps plus
    once at the end, on both the optax and the default L-BFGS paths (float32 for the latter:
    it returns float32 and reduces the gradient norm by 1e-5 within 20 steps)."""
    calls = []

    def callback(step, loss, grad_norm):
        calls.append((step, float(loss), float(grad_norm)))

    s = _problem(30)
    _, hist = js.tune(
        s,
        "acceleration",
        free="velocities",
        optimizer=optax.adam(0.05),
        steps=20,
        callback=callback,
        every=5,
    )
    assert float(hist.loss[-1]) < float(hist.loss[0])
    assert [c[0] for c in calls] == [0, 5, 10, 15, 20]
    np.testing.assert_allclose(calls[0][1], hist.loss[0], rtol=1e-12)

    calls.clear()
    s32 = _problem(30, dtype=np.float32)
    tuned, hist = js.tune(
        s32, "acceleration", free="velocities", steps=20, callback=callback, every=5
    )
    assert tuned.velocities.dtype == jnp.float32 and hist.loss.dtype == jnp.float32
    assert float(hist.loss[-1]) < 0.7 * float(hist.loss[0])
    assert float(hist.grad_norm[-1]) <= 1e-5 * float(hist.grad_norm[0])
    steps = [c[0] for c in calls]
    assert steps[0] == 0 and steps[-1] == 20 and all(k % 5 == 0 for k in steps[:-1])


def test_lbfgs_settings_and_status_codes():
    """``js.LBFGS`` settings are the default optimizer's: ``LBFGS()`` gives the result of
    ``optimizer=None`` bit for bit; other settings (2 curvature pairs, c2 = 0.5) take other
    steps to the same energy (1e-10 relative) on this convex problem; bad settings are
    refused. The status codes are ``js.TuneStatus`` members, which compare with the history's
    integer array."""
    s = _problem(31)
    default, h0 = js.tune(s, "acceleration", free="velocities", steps=40)
    same, h1 = js.tune(s, "acceleration", free="velocities", steps=40, optimizer=js.LBFGS())
    np.testing.assert_array_equal(same.velocities, default.velocities)
    np.testing.assert_array_equal(h1.loss, h0.loss)
    short, h2 = js.tune(
        s, "acceleration", free="velocities", steps=40, optimizer=js.LBFGS(memory_size=2, c2=0.5)
    )
    assert bool(h0.converged) and bool(h2.converged)
    assert h0.status == js.TuneStatus.GRADIENT_TOLERANCE == h2.status
    assert not np.array_equal(h2.loss, h0.loss)  # the settings reach the loop
    np.testing.assert_allclose(h2.loss[-1], h0.loss[-1], rtol=1e-10)
    _, h3 = js.tune(s, "acceleration", free="velocities", steps=2)
    assert TuneStatus(int(h3.status)) is js.TuneStatus.STEP_LIMIT and not bool(h3.converged)
    assert js.TuneStatus.STEP_LIMIT.description == "step limit reached"
    assert [int(x) for x in js.TuneStatus] == [0, 1, 2, 3]
    for bad in (
        js.LBFGS(memory_size=0),
        js.LBFGS(max_linesearch_steps=2.5),
        js.LBFGS(c1=0.95),
        js.LBFGS(c2=1.0),
    ):
        with pytest.raises(ValueError, match="LBFGS"):
            js.tune(s, "acceleration", free="velocities", optimizer=bad)
    with pytest.raises(ValueError, match="optimizer"):
        js.tune(s, "acceleration", free="velocities", optimizer="adam")


def test_bad_arguments():
    s = _problem(0)
    with pytest.raises(ValueError, match="free"):
        js.tune(s, "acceleration", free="points")
    with pytest.raises(ValueError, match="steps"):
        js.tune(s, "acceleration", steps=-1)
    with pytest.raises(ValueError, match="objective"):
        js.tune(s, "curvature")
    fixed = s.replace(smoothing=js.Smoothing(2, np.array([0, 0, 0, 3.0, -2.0, 0.0])))
    with pytest.raises(ValueError, match="smoothing"):
        js.tune(fixed, "acceleration", free="smoothing")
    bare = js.interpolate(s.times, s.points, m=2)
    with pytest.raises(ValueError, match="velocities"):
        js.tune(bare, "acceleration", free="velocities")


def test_docstring_examples():
    import doctest

    import jaxspline._tune as mod

    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0 and result.attempted > 0


# --- tuning on curved manifolds (default run: the time jets keep the compile in seconds) -------


def _manifold_problem(man, seed=11, n=5):
    key_p, key_v = jax.random.split(jax.random.PRNGKey(seed))
    points = man.random_point(key_p, (n,), dtype=jnp.float64)
    if isinstance(man, jm.Sphere):  # neighbours well inside a hemisphere
        points = jax.vmap(lambda p: man.geodesic(jnp.array([0.0, 0.0, 1.0]), p, 0.4))(points)
    vel = jax.vmap(lambda k, p: man.random_tangent(k, p, 0.7))(jax.random.split(key_v, n), points)
    return js.interpolate(jnp.arange(n, dtype=jnp.float64) * 0.8, points, vel, m=2, manifold=man)


@pytest.mark.parametrize(
    ("name", "objective"),
    [
        (name, objective)
        for name in ("SO3", "SE3", "S2", "SO3xR3")
        for objective in ("acceleration", "jerk")
    ],
)
def test_manifold_tuning(name, objective):
    """Velocities + knot times, 8 L-BFGS steps for a covariant energy on a curved manifold:
    the loss never increases and ends below 90% of the start; the tuned spline passes through
    the unchanged points at the tuned (still increasing) knot times (1e-12), and the loss
    history equals ``js.energy`` of the tuned spline (1e-12 relative)."""
    man = {
        "SO3": jm.SO3(),
        "SE3": jm.SE3(),
        "S2": jm.Sphere(2),
        "SO3xR3": jm.Product(jm.SO3(), js.Euclidean(3)),
    }[name]
    s = _manifold_problem(man)
    tuned, hist = js.tune(s, objective, free=("velocities", "times"), steps=8)
    loss = np.asarray(hist.loss)
    assert np.all(np.isfinite(loss)) and int(hist.status) != 3
    assert np.all(np.diff(loss) <= 1e-9 * loss[0]) and loss[-1] < 0.9 * loss[0]
    assert np.all(np.diff(np.asarray(tuned.times)) > 0)
    for got, want in zip(
        jax.tree.leaves(tuned(tuned.times)), jax.tree.leaves(s.points), strict=True
    ):
        np.testing.assert_allclose(got, want, atol=1e-12)
    order = {"acceleration": 2, "jerk": 3}[objective]
    final = float(js.energy(tuned, order))
    assert abs(final - loss[-1]) <= 1e-12 * abs(loss[-1])


def test_free_accelerations_on_so3():
    """2-frames on SO3 with free velocities and angular accelerations (issue 13), 8 L-BFGS
    steps of the covariant jerk energy: the loss never increases and ends below 90% of the
    start; the points stay exact (1e-12) and the tuned spline's velocity derivatives at the
    knots are the tuned accelerations (1e-10); the end frames are untouched."""
    s = _manifold_problem(jm.SO3())
    s = js.interpolate(
        s.times, s.points, s.velocities, jnp.zeros_like(s.velocities), m=3, manifold=s.manifold
    )
    tuned, hist = js.tune(s, "jerk", free=("velocities", "accelerations"), steps=8)
    loss = np.asarray(hist.loss)
    assert np.all(np.isfinite(loss)) and int(hist.status) != 3
    assert np.all(np.diff(loss) <= 1e-9 * loss[0]) and loss[-1] < 0.9 * loss[0]
    np.testing.assert_allclose(tuned(tuned.times), s.points, atol=1e-12)
    acc = np.asarray(tuned.derivatives[1])
    assert np.abs(acc[1:-1]).max() > 1e-3  # the interior accelerations moved
    np.testing.assert_array_equal(acc[[0, -1]], 0.0)
    np.testing.assert_allclose(tuned.velocity_derivative(tuned.times, 1), acc, atol=1e-10)
    with pytest.raises(ValueError, match="derivatives of order 3"):
        js.tune(s, "jerk", free="derivatives_3")
    with pytest.raises(ValueError, match="`free` must be"):
        js.tune(s, "jerk", free="derivatives_1")
