"""Objectives of a spline (jaxspline/_objectives.py).

Tolerances: float64 throughout except the float32 robustness test. Exact vs quadrature
energies agree to 1e-10 relative; gradients pass ``jax.test_util.check_grads`` (order 1, fwd
and rev, eps = 1e-5, atol = rtol = 1e-5) with respect to points, velocities, knot times and φ
parameters.

Compile budget: every function is jitted (the objectives are stacked into one vector-valued
function per manifold; beyond R^d each grid and order of time jets once, ``_objective_vector``).
On R^d and Product(Euclidean) (the generic manifold code path: time jets, ``project``,
``inner``) gradients are checked in both modes (``check_grads``). On Sphere(2),
SO3 and SE3 the programs are large (every objective is a time jet of the segment formulas), so
only reverse mode, the one ``jax.grad`` and ``js.tune`` use, is checked there, against central
finite differences in one random direction (``jax.test_util.check_vjp``), with the values and
the vjp from one compiled program (``_vjp_check``); the covariant jerk's gradient on SO3 is
checked in tests/test_jets.py.
"""

from __future__ import annotations

import doctest
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads, check_vjp

import jaxspline as js
import jaxspline.manifolds as jm

# --- fixtures ----------------------------------------------------------------------------


def _times(rng, n):
    return np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 1.5, n - 1))])


def _euclidean(seed=0, n=5, d=3, m=2, k=1):
    rng = np.random.default_rng(seed)
    derivs = [rng.normal(size=(n, d)) for _ in range(k)]
    return js.interpolate(_times(rng, n), rng.normal(size=(n, d)), *derivs, m=m)


def _manifold_cases():
    """pytest params (manifold) for the gradient checks."""
    cases = [
        pytest.param(js.Euclidean(2), id="R2"),
        pytest.param(jm.Product(js.Euclidean(2)), id="Product(R2)"),
        pytest.param(jm.Sphere(2), id="S2"),
    ]
    for name in ("SO3", "SE3"):
        cases.append(pytest.param(getattr(jm, name)(), id=name))
    return cases


def _on_manifold(man, seed=0, n=4, m=2, scale=0.7):
    """A spline on ``man`` with random points and tangent velocities (fixed seed)."""
    k1, k2 = jax.random.split(jax.random.PRNGKey(seed))
    points = man.random_point(k1, (n,), dtype=jnp.float64)
    if isinstance(man, jm.Sphere):  # keep neighbours well inside a hemisphere
        base = jnp.array([0.0, 0.0, 1.0])
        points = jax.vmap(lambda p: man.geodesic(base, p, 0.4))(points)
    keys = jax.random.split(k2, n)
    vel = jax.vmap(lambda kk, p: man.random_tangent(kk, p, scale))(keys, points)
    times = jnp.asarray(_times(np.random.default_rng(seed), n))
    return js.interpolate(times, points, vel, m=m, manifold=man)


# --- exact vs quadrature in R^d ------------------------------------------------------------


@jax.jit
def _energies_exact(spline):
    return jnp.stack([js.energy(spline, j) for j in range(5)])


@jax.jit
def _energies_quad(spline):
    return jnp.stack([js.energy(spline, j, nodes=16) for j in range(5)])


@jax.jit
def _energies_reference(spline):
    """Independent of jaxspline._objectives: 16-node Gauss-Legendre of ‖spline.derivative‖²
    (the Leibniz formula, eq. 8, at real times)."""
    x, w = np.polynomial.legendre.leggauss(16)
    h = spline.times[1:] - spline.times[:-1]
    t = spline.times[:-1, None] + h[:, None] * (x + 1) / 2
    out = []
    for j in range(5):
        d = spline.derivative(t.reshape(-1), j).reshape(*t.shape, -1)
        out.append(jnp.sum(h * jnp.sum(jnp.sum(d * d, -1) * w / 2, axis=1)))
    return jnp.stack(out)


@pytest.mark.parametrize("m, k", [(1, 1), (2, 1), (3, 2), (4, 3)])
def test_exact_energy_matches_quadrature(m, k):
    """Exact (Gram matrix of the segment polynomial in u = 2τ − 1) vs 16-node Gauss-Legendre
    (exact for these degrees), both ``energy(nodes=16)`` and an independent quadrature of the
    Leibniz derivatives ``spline.derivative``: agreement to 1e-10 relative, orders 0..4."""
    s = _euclidean(seed=m, m=m, k=k)
    exact, quad = np.asarray(_energies_exact(s)), np.asarray(_energies_quad(s))
    np.testing.assert_allclose(exact, quad, rtol=1e-10)
    np.testing.assert_allclose(exact, _energies_reference(s), rtol=1e-10)
    assert np.all(exact > 0)


def test_exact_energy_learnable_smoothing_and_closed_form():
    """With a learnable φ (degree 2m + 2q + 1 = 11) exact and quadrature agree to 1e-10; and
    a straight line at unit speed has E_1 = T, E_j = 0 for j >= 2 (to 1e-12)."""
    s = _euclidean(seed=7, m=3, k=1)
    s = s.replace(smoothing=js.learnable_smoothing(3, jnp.array([1.0, 0.4, -0.3, 0.2])))
    np.testing.assert_allclose(_energies_exact(s), _energies_quad(s), rtol=1e-10)
    np.testing.assert_allclose(_energies_exact(s), _energies_reference(s), rtol=1e-10)
    t = jnp.array([0.0, 0.5, 2.0, 3.5])
    line = js.interpolate(t, jnp.stack([t, 2 * t], -1), jnp.tile(jnp.array([1.0, 2.0]), (4, 1)))
    e = np.asarray(_energies_exact(line))
    np.testing.assert_allclose(e[1], 5.0 * 3.5, rtol=1e-12)
    np.testing.assert_allclose(e[2:], 0.0, atol=1e-12)


def test_euclidean_scaling_with_time():
    """Rescaling time by c (t -> c t, v -> v / c) scales E_j by c^{1 - 2j} (1e-10)."""
    s = _euclidean(seed=3)
    c = 1.7
    s2 = s.replace(times=c * s.times, velocities=s.velocities / c)
    ratio = np.asarray(_energies_exact(s2)) / np.asarray(_energies_exact(s))
    np.testing.assert_allclose(ratio, c ** (1.0 - 2.0 * np.arange(5)), rtol=1e-10)


# --- the covariant path ------------------------------------------------------------------


@jax.jit
def _covariant_energies(spline):
    return jnp.stack([js.energy(spline, j, nodes=16) for j in (1, 2, 3)])


def test_covariant_path_reduces_to_euclidean():
    """Product(Euclidean(3)) takes the generic manifold path (nested jvp, project, inner):
    its energies of orders 1..3 equal the exact Euclidean ones to 1e-10."""
    s = _euclidean(seed=4)
    man = jm.Product(js.Euclidean(3))
    sp = js.interpolate(s.times, (s.points,), (s.velocities,), m=2, manifold=man)
    np.testing.assert_allclose(
        _covariant_energies(sp), np.asarray(_energies_exact(s))[1:4], rtol=1e-10
    )


@jax.jit
def _flat_quantities(spline):
    return jnp.stack([*(js.energy(spline, j) for j in (1, 2, 3)), js.arc_length(spline)])


def test_great_circle_is_covariantly_flat():
    """A great circle at constant speed ω: E_1 = ω² T, covariant acceleration and covariant
    jerk vanish (< 1e-20; the projected ambient third derivative would be −ω² ṡ ≠ 0), and the
    arc length is ω T (1e-12)."""
    t = jnp.array([0.0, 0.7, 1.5, 2.0])
    w = 1.3
    P = jnp.stack([jnp.cos(w * t), jnp.sin(w * t), 0 * t], -1)
    V = w * jnp.stack([-jnp.sin(w * t), jnp.cos(w * t), 0 * t], -1)
    s = js.interpolate(t, P, V, m=2, manifold=jm.Sphere(2))
    e1, e2, e3, length = np.asarray(_flat_quantities(s))
    np.testing.assert_allclose(e1, w * w * 2.0, rtol=1e-12)
    assert e2 < 1e-20 and e3 < 1e-20
    np.testing.assert_allclose(length, w * 2.0, rtol=1e-12)


@jax.jit
def _limits(spline):
    vmax = js.peak_speed(spline)
    amax = js.peak_acceleration(spline)
    return dict(
        vmax=vmax,
        amax=amax,
        soft_v=js.peak_speed(spline, p=16),
        soft_a=js.peak_acceleration(spline, p=16),
        pen_v_loose=js.speed_limit_penalty(spline, 2 * vmax),
        pen_v_tight=js.speed_limit_penalty(spline, 0.5 * vmax),
        pen_a_loose=js.acceleration_limit_penalty(spline, 2 * amax),
        pen_a_tight=js.acceleration_limit_penalty(spline, 0.5 * amax),
        total=js.total_time(spline),
        named=jnp.stack([js.get_objective(name)(spline) for name in js.OBJECTIVES]),
        accel=js.get_objective("acceleration")(spline) - js.energy(spline, 2),
    )


def test_peaks_penalties_and_names():
    """Hard peaks bound the soft p-norm peaks from below (within N^{1/p}); penalties are 0 for
    generous limits and > 0 for tight ones; names resolve; bad arguments raise ValueError."""
    s = _euclidean(seed=5, d=2)
    r = {k: np.asarray(v) for k, v in _limits(s).items()}
    n_samples = 33 * (s.num_knots - 1)
    assert r["vmax"] <= r["soft_v"] <= r["vmax"] * n_samples ** (1 / 16) * (1 + 1e-12)
    assert r["amax"] <= r["soft_a"] <= r["amax"] * n_samples ** (1 / 16) * (1 + 1e-12)
    assert r["pen_v_loose"] == 0.0 and r["pen_v_tight"] > 0.0
    assert r["pen_a_loose"] == 0.0 and r["pen_a_tight"] > 0.0
    assert r["total"] == float(s.times[-1] - s.times[0])
    assert np.all(np.isfinite(r["named"])) and r["accel"] == 0.0
    with pytest.raises(ValueError, match="objective"):
        js.get_objective("curvature")
    with pytest.raises(ValueError, match="order"):
        js.energy(s, -1)
    with pytest.raises(ValueError, match="nodes"):
        js.energy(s, 2, nodes=0)
    with pytest.raises(ValueError, match="order"):
        js.energy(_on_manifold(jm.Sphere(2)), 0)  # order 0 has no meaning on a manifold
    with pytest.raises(ValueError, match="`p`"):
        js.peak_speed(s, p=1)


# --- gradients ---------------------------------------------------------------------------


def _objective_vector(spline, vmax, amax):
    """Every objective on R^d. The other manifolds share R^d's transforms (quadrature, p-norm
    peaks, penalties) on top of one manifold-dependent function, ‖V_j‖² on a (segment, τ) grid
    (``_sq_norm_at``): a time jet per grid point. So they check what the manifold changes,
    each grid and order once: the energies E_1, E_2 (Gauss–Legendre nodes) and the
    acceleration peak and penalty (the uniform grid, with τ = 0, 1/2 and 1, where the blend
    switches ends); on Product(R^d) (the generic code path) also E_3. Arc length, the speed
    peak and the speed penalty (order 1, the same jets as E_1 and the uniform grid) are
    checked on R^d: on the curved manifolds each would add one more traced and compiled jet
    program to the largest programs of the suite. The covariant jerk on curved manifolds: its
    generic code is checked on Product(R^d), its values on a great circle, and its gradient
    on SO3 in tests/test_jets.py."""
    man = spline.manifold
    flat = isinstance(man, js.Euclidean | jm.Product)
    values = [js.energy(spline, j) for j in ((1, 2, 3) if flat else (1, 2))]
    if isinstance(man, js.Euclidean):
        values += [
            js.energy(spline, 4),
            js.energy(spline, 2, nodes=6),
            js.arc_length(spline),
            js.peak_speed(spline, p=8),
            js.speed_limit_penalty(spline, vmax),
        ]
    values += [
        js.peak_acceleration(spline, p=8),
        js.acceleration_limit_penalty(spline, amax),
        js.total_time(spline),
    ]
    return jnp.stack(values)


def _parameterized(spline):
    """f(args) -> objective vector, args = points (as tangent offsets δ, p = exp(p0, δ)),
    velocities (projected to T_p), knot times and φ params."""
    man = spline.manifold
    p0 = spline.points
    vmax = 0.8 * float(js.peak_speed(spline)) if isinstance(man, js.Euclidean) else None
    amax = 0.8 * float(js.peak_acceleration(spline))

    def tangent(p, u):
        return man.project(p, man.to_ambient(p, u))

    def f(args):
        points = jax.vmap(lambda p, d: man.exp(p, tangent(p, d)))(p0, args["points"])
        vel = jax.vmap(tangent)(points, args["velocities"])
        phi = js.learnable_smoothing(spline.m, args["phi"])
        s = spline.replace(points=points, velocities=vel, times=args["times"], smoothing=phi)
        return _objective_vector(s, vmax, amax)

    args = {
        "points": jax.tree.map(jnp.zeros_like, spline.velocities),
        "velocities": spline.velocities,
        "times": spline.times,
        "phi": jnp.array([1.0, 0.2, -0.1]),
    }
    return f, args


def _vjp_check(forward, args, **tol):
    """``check_vjp`` at ``args`` with the values and the vjp from ONE compiled program
    ``forward = jax.jit(lambda a: jax.vjp(f, a))`` (under jit the vjp is returned as a pytree);
    the finite differences reuse it."""
    backward = jax.jit(lambda vjp_fn, ct: vjp_fn(ct))

    def f_vjp(a):
        out, vjp_fn = forward(a)
        return out, functools.partial(backward, vjp_fn)

    check_vjp(lambda a: forward(a)[0], f_vjp, (args,), **tol)


@pytest.mark.parametrize("man", _manifold_cases())
def test_gradients(man):
    """Gradients of every objective w.r.t. points, velocities, knot times and φ parameters,
    jointly, against central finite differences (eps = 1e-5, atol = rtol = 1e-5): both modes
    (``check_grads``, whose fwd check compares each objective's directional derivative
    separately) on the flat spaces, reverse mode on the curved ones (see the module
    docstring)."""
    f, args = _parameterized(_on_manifold(man))
    flat = isinstance(man, js.Euclidean | jm.Product)
    f_jit = jax.jit(f)
    forward = jax.jit(lambda a: jax.vjp(f, a))
    values = np.asarray(f_jit(args) if flat else forward(args)[0])
    assert np.all(np.isfinite(values))
    assert values[-2] > 0  # the acceleration-limit penalty is active
    tol = dict(eps=1e-5, atol=1e-5, rtol=1e-5)
    if flat:
        check_grads(f_jit, (args,), order=1, modes=("fwd", "rev"), **tol)
    else:
        _vjp_check(forward, args, **tol)


def test_batched_objectives_vmap():
    """A batch of splines (vmap) gives the per-spline energies (1e-12)."""
    splines = [_euclidean(seed=i, d=2) for i in range(3)]
    batched = jax.tree.map(lambda *x: jnp.stack(x), *splines)
    got = jax.vmap(_energies_exact)(batched)
    want = jnp.stack([_energies_exact(s) for s in splines])
    np.testing.assert_allclose(got, want, rtol=1e-12)


@jax.jit
def _first_order(spline):
    return jnp.stack([js.energy(spline, 1), js.arc_length(spline)])


def test_float32():
    """float32 splines: objectives are float32 and finite; R^d exact energies within 1e-4 of
    float64; on Sphere(2) a great circle at speed ω gives E_1 = ω² T and L = ω T to 1e-5."""
    s64 = _euclidean(seed=6, d=2)
    s32 = jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), s64)
    e32, e64 = _energies_exact(s32), _energies_exact(s64)
    assert e32.dtype == jnp.float32
    np.testing.assert_allclose(e32, e64, rtol=1e-4)
    t = jnp.array([0.0, 0.7, 1.5, 2.0], jnp.float32)
    w = 1.3
    P = jnp.stack([jnp.cos(w * t), jnp.sin(w * t), 0 * t], -1)
    V = w * jnp.stack([-jnp.sin(w * t), jnp.cos(w * t), 0 * t], -1)
    sph = js.interpolate(t, P, V, m=2, manifold=jm.Sphere(2))
    c32 = _first_order(sph)
    assert c32.dtype == jnp.float32
    np.testing.assert_allclose(c32, [w * w * 2.0, w * 2.0], rtol=1e-5)


def test_docstring_examples():
    import jaxspline._objectives as mod

    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0 and result.attempted > 0
