"""Time jets (jaxspline/_jets.py): Taylor-mode derivatives of the segment formulas.

float64 throughout. Claims and tolerances:

* ``spline.derivative(t, j)`` for j = 1..3 (j = 1..4 on SO3) equals nested forward mode of
  ``spline(t, layout="rows")`` (an independent differentiation of the same formulas) to 1e-12
  relative to max(1, max |reference|) per order, on random multi-segment data and at the edge
  inputs (zero velocity, identical frames, rotation by ~π, near-antipodal sphere points).

Compile budget: each comparison is one jitted program per manifold, and the nested reference
grows like 2^j, so order 4 is compared on SO3 only (S^2 at order 4 alone compiles for ~1 min
on 2 cores).
* The covariant derivatives V_2, V_3 follow their closed forms, checked through time
  derivatives of the lower order (jvp in t, not the library's recursion): on SO3 with
  spatial velocity V_{j+1} = d/dt V_j + ½ V_j × ω, with body velocity
  V_{j+1} = d/dt V_j + ½ ω × V_j, on spheres V_{j+1} = d/dt V_j + ⟨V_j, ṡ⟩ s, in R^d
  V_j = s^(j). To 1e-10 relative.
* The two Taylor arithmetics (jaxspline/_jets.py: stacked series up to STACKED_MAX_POINTS
  points, jax.experimental.jet above) give the same jets, covariant derivatives and energy
  gradients to 1e-12 relative, on random data and at the edge inputs.
* Energies on the (segment, τ) grid equal the quadrature of ``covariant_derivative`` at the
  same real times (knot search path) to 1e-12, and the gradient of the SO3 jerk energy equals
  central finite differences to 1e-6 relative.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import MANIFOLDS, assert_close, random_frames, random_spline

import jaxspline as js
from jaxspline import _jets
from jaxspline._objectives import _gauss_legendre
from jaxspline.manifolds import SO3, Euclidean, Sphere

jax.config.update("jax_enable_x64", True)

NAMES = ["SO3", "SO3_quat_body", "SO4", "SE3", "S2", "SO3xR3"]


def _nested_derivatives(f, x, order):
    """[f(x), f'(x), ..., f^(order)(x)] by nested jvp (every level keeps the lower)."""

    def lift(g):
        def lifted(y):
            primal, tangent = jax.jvp(g, (y,), (jnp.ones_like(y),))
            return (*primal, tangent[-1])

        return lifted

    g = lambda y: (f(y),)  # noqa: E731
    for _ in range(order):
        g = lift(g)
    return list(g(x))


def _nested(s, t, order):
    """[s, s', ..., s^(order)] by nested jvp of the row layout."""
    return _nested_derivatives(lambda x: s(x, layout="rows"), t, order)


@functools.partial(jax.jit, static_argnums=2)
def _jets_and_reference(s, t, order=3):
    return [s.derivative(t, j) for j in range(1, order + 1)], _nested(s, t, order)[1:]


def _queries(s):
    t0, t1 = float(s.times[0]), float(s.times[-1])
    inner = np.linspace(t0 - 0.1, t1 + 0.1, 29)
    return jnp.asarray(np.concatenate([inner, np.asarray(s.times)]))


@pytest.mark.parametrize("name", NAMES)
def test_jets_match_nested_forward_mode(name):
    s = random_spline(MANIFOLDS[name], 3, n=5, k=1, m=3)
    jets, ref = _jets_and_reference(s, _queries(s))
    for j, (a, b) in enumerate(zip(jets, ref, strict=True), start=1):
        assert_close(a, b, 1e-12), j


def test_snap_matches_nested_forward_mode():
    s = random_spline(MANIFOLDS["SO3"], 3, n=5, k=1, m=3)
    jets, ref = _jets_and_reference(s, _queries(s), 4)
    assert_close(jets[3], ref[3], 1e-12)


def _edge_splines():
    """Splines through the inputs that break naive formulas (numerics-and-edge-cases.md)."""
    times = jnp.array([0.0, 0.7, 1.5])
    so3 = SO3()
    zero = jnp.zeros((3, 3))
    axis = jnp.array([0.0, 0.0, 1.0])
    near_pi = jax.vmap(so3.group_exp)(jnp.stack([0 * axis, (np.pi - 1e-9) * axis, 0 * axis]))
    ident = jnp.broadcast_to(jnp.eye(3), (3, 3, 3))
    s2 = Sphere(2)
    north, south = jnp.array([0.0, 0.0, 1.0]), jnp.array([1e-8, 0.0, -1.0])
    south = south / jnp.linalg.norm(south)
    return {
        "SO3 identical frames, zero velocity": js.interpolate(
            times, ident, zero, m=3, manifold=so3
        ),
        "SO3 rotation by ~pi": js.interpolate(times, near_pi, zero, m=3, manifold=so3),
        "S2 near-antipodal": js.interpolate(
            times, jnp.stack([north, south, north]), jnp.zeros((3, 3)), m=3, manifold=s2
        ),
    }


@pytest.mark.parametrize("case", list(_edge_splines()))
def test_jets_at_edge_inputs(case):
    s = _edge_splines()[case]
    jets, ref = _jets_and_reference(s, _queries(s))
    for a, b in zip(jets, ref, strict=True):
        assert_close(a, b, 1e-12)


# --- closed-form component jets ----------------------------------------------------------------

#: The manifolds whose components have closed-form jets (``Manifold.component_jet``), with the
#: frame order k: 1-frames everywhere, k-frames in R^d.
COMPONENT_CASES = [(name, 1) for name in ("SO3", "SO3_body", "SO3_quat", "SO4", "SE3_body", "S2")]
COMPONENT_CASES += [("SE3", 1), ("SO3xR3", 1), ("R3", 3)]


@functools.partial(jax.jit, static_argnums=(0, 4))
def _component_jets(man, p, d, dt, order):
    """``man.component_jet`` and, as the reference, nested jvp in dt of ``man.component``, at
    a batch of (point, frame, dt)."""

    def nested(a, b, x):
        return _nested_derivatives(lambda y: man.component(a, b, y), x, order)

    closed = jax.vmap(lambda a, b, x: man.component_jet(a, b, x, order))(p, d, dt)
    return closed, jax.vmap(nested)(p, d, dt)


@pytest.mark.parametrize(("name", "k"), COMPONENT_CASES)
def test_component_jets_match_nested_forward_mode(name, k):
    """The closed forms of Manifold.component_jet (Lie groups: d^n l/dt^n = Ξ^n l; spheres: the
    great circle's l^(n+2) = −|v|² l^(n); R^d: the shifted Taylor polynomial) equal nested
    forward mode of the component formula, orders 0–4, to 1e-12 relative to max(1, |ref|),
    at random frames and times of either sign, a zero velocity and a component that turns
    ~10 times."""
    man = MANIFOLDS[name]
    _, p, d = random_frames(man, 11, n=6, k=k)
    d = jax.tree.map(lambda x: x.at[1].set(0.0), d)  # frame 1: zero velocity
    d = jax.tree.map(lambda x: x.at[2].multiply(40.0), d)  # frame 2: |v| ~ 30, ~10 turns at dt 2
    dt = jnp.array([0.0, 0.8, 2.0, -0.45, 1e-9, -1.3])
    closed, ref = _component_jets(man, p, d, dt, 4)
    for n, (a, b) in enumerate(zip(closed, ref, strict=True)):
        assert_close(a, b, 1e-12), n


def test_component_jets_of_higher_frames_fall_back_to_the_series():
    """k-frames (k >= 2) on Lie groups and spheres have no closed form: ``component_jet`` is
    None there and the jets take the Taylor arithmetic (their accuracy: test_kframes.py)."""
    for name in ("SO3", "SE3", "S2", "SO3xR3"):
        man = MANIFOLDS[name]
        _, p, d = random_frames(man, 12, n=1, k=2)
        one = jax.tree.map(lambda x: x[0], (p, d))
        assert man.component_jet(*one, 0.3, 2) is None, name
        assert man.component_jet(one[0], one[1][:1], 0.3, 2) is not None, name


# --- covariant derivatives against their closed forms ----------------------------------------


def _closed_form_next(man, s, t, j):
    """V_{j+1} from V_j by the closed form of the manifold's connection (see the docstring)."""
    v_j, dv_j = jax.jvp(lambda x: s.covariant_derivative(x, j), (t,), (jnp.ones_like(t),))
    if isinstance(man, Euclidean):
        return dv_j
    if isinstance(man, Sphere):
        p, dp = jax.jvp(lambda x: s(x), (t,), (jnp.ones_like(t),))
        return dv_j + jnp.sum(v_j * dp, axis=-1, keepdims=True) * p
    omega = s.velocity(t)
    if man.convention == "spatial":
        return dv_j + 0.5 * jnp.cross(v_j, omega)
    return dv_j + 0.5 * jnp.cross(omega, v_j)


@jax.jit
def _covariant_pairs(s, t):
    man = s.manifold
    return [(s.covariant_derivative(t, j + 1), _closed_form_next(man, s, t, j)) for j in (1, 2)]


@pytest.mark.parametrize("name", ["R3", "SO3", "SO3_quat_body", "S2"])
def test_covariant_derivatives_follow_the_connection(name):
    s = random_spline(MANIFOLDS[name], 4, n=4, k=1, m=3)
    t = _queries(s)
    for j, (got, want) in enumerate(_covariant_pairs(s, t), start=2):
        assert_close(got, want, 1e-10), j


def test_velocity_and_acceleration_names():
    s = random_spline(MANIFOLDS["SO3"], 5, n=4, k=1, m=3)
    t = _queries(s)
    assert_close(s.velocity(t), s.covariant_derivative(t, 1), 0.0)
    assert_close(s.covariant_acceleration(t), s.covariant_derivative(t, 2), 0.0)
    assert_close(s.covariant_jerk(t), s.covariant_derivative(t, 3), 0.0)
    assert s.covariant_jerk(t).shape == t.shape + (3,)
    with pytest.raises(ValueError, match="order"):
        s.covariant_derivative(t, 0)


def test_clamped_derivatives_vanish_outside():
    s = random_spline(MANIFOLDS["SO3"], 6, n=4, k=1, m=3, extrapolate="clamp")
    t = jnp.array([float(s.times[0]) - 0.5, float(s.times[-1]) + 0.5])
    for j in (1, 2, 3):
        assert float(jnp.max(jnp.abs(s.derivative(t, j)))) == 0.0
        assert float(jnp.max(jnp.abs(s.covariant_derivative(t, j)))) == 0.0


# --- energies on the segment grid --------------------------------------------------------------


def _energy_by_queries(s, order, nodes=16):
    tau, w = _gauss_legendre(nodes, s.dtype)
    h = s.times[1:] - s.times[:-1]
    t = (s.times[:-1, None] + h[:, None] * tau[None, :]).reshape(-1)
    v = s.covariant_derivative(t, order).reshape(h.shape[0], nodes, -1)
    return jnp.sum(h * jnp.sum(jnp.sum(v * v, axis=-1) * w, axis=1))


@pytest.mark.parametrize(("name", "orders"), [("SO3", (2, 4)), ("SE3", (3,)), ("S2", (1, 3))])
def test_grid_energies_equal_query_quadrature(name, orders):
    s = random_spline(MANIFOLDS[name], 7, n=4, k=1, m=3)
    for order in orders:
        got = jax.jit(js.energy, static_argnums=1)(s, order)
        want = jax.jit(_energy_by_queries, static_argnums=1)(s, order)
        assert_close(got, want, 1e-12, relative_to=want)


def test_jerk_energy_gradient_matches_finite_differences():
    s = random_spline(MANIFOLDS["SO3"], 8, n=4, k=1, m=2)
    rng = np.random.default_rng(0)
    dv = jnp.asarray(rng.normal(size=s.velocities.shape))
    dt = jnp.asarray(rng.normal(size=s.times.shape)) * 1e-2

    def f(eps):
        return js.energy(s.replace(velocities=s.velocities + eps * dv, times=s.times + eps * dt), 3)

    grad = jax.jit(jax.grad(lambda sp: js.energy(sp, 3)))(s)
    analytic = float(jnp.sum(grad.velocities * dv) + jnp.sum(grad.times * dt))
    f = jax.jit(f)
    eps = 1e-5
    numeric = (float(f(eps)) - float(f(-eps))) / (2 * eps)
    assert abs(analytic - numeric) <= 1e-6 * max(1.0, abs(numeric)), (analytic, numeric)


# --- the two Taylor arithmetics -----------------------------------------------------------------


@functools.partial(jax.jit, static_argnums=(1, 2))
def _segment_jets(s, order, how):
    """Time jets and covariant derivatives at 7 nodes of every segment, in arithmetic ``how``
    (jaxspline/_jets.py: "stacked" or "jet")."""
    man = s.manifold
    p0, d0, p1, d1 = s._frames(jnp.arange(s.num_knots - 1))
    h = s.times[1:] - s.times[:-1]
    tau = jnp.linspace(0.0, 1.0, 7)

    frames, taus = _jets.grid(tau, (p0, d0, p1, d1, h))
    jet = _jets.segment_jet(man, s.smoothing, *frames, taus, order, how)
    return jet, _jets.covariant_derivatives(man, jet, order, how)


@pytest.mark.parametrize("name", ["SO3", "SO3_quat_body", "SE3", "S2", "SO3xR3"])
def test_stacked_arithmetic_equals_jet(name):
    """The stacked series (jaxspline/_series.py) and jax.experimental.jet give the same jets
    and covariant derivatives (orders 1–3; order 4 on SO3) to 1e-12 relative to
    max(1, |jet|)."""
    s = random_spline(MANIFOLDS[name], 9, n=4, k=1, m=3)
    order = 4 if name == "SO3" else 3
    assert_close(_segment_jets(s, order, "stacked"), _segment_jets(s, order, "jet"), 1e-12)


@pytest.mark.parametrize("case", list(_edge_splines()))
def test_stacked_arithmetic_at_edge_inputs(case):
    s = _edge_splines()[case]
    assert_close(_segment_jets(s, 3, "stacked"), _segment_jets(s, 3, "jet"), 1e-12)


def test_stacked_energy_gradient_equals_jet():
    """Gradients of the jerk energy w.r.t. times and velocities agree between the
    arithmetics (the 512-point threshold switched by hand) to 1e-12 relative."""
    s = random_spline(MANIFOLDS["SO3xR3"], 10, n=4, k=1, m=2)

    def grad(limit):
        old = _jets.STACKED_MAX_POINTS
        _jets.STACKED_MAX_POINTS = limit
        try:
            return jax.jit(jax.grad(lambda sp: js.energy(sp, 3)))(s)
        finally:
            _jets.STACKED_MAX_POINTS = old

    stacked, jet = grad(10**9), grad(0)
    pairs = ((stacked.times, jet.times), (stacked.velocities, jet.velocities))
    for a, b in pairs:
        assert_close(a, b, 1e-12)
    # Two programs ran (equal to rounding, not bit for bit), not one cached twice.
    assert any(np.any(np.asarray(a) != np.asarray(b)) for a, b in pairs)


def _every_rule(x):
    """A function through every rule of jaxspline/_series.py that the segment formulas use,
    and a few more (rem, clip, maximum, negative powers, matrix products, pad)."""
    a = jnp.sin(x) * jnp.cos(2 * x) / (1.5 + x * x)
    b = jnp.sqrt(2.0 + x) + jax.lax.rsqrt(3.0 + x) + jnp.log(2.0 + x) + jnp.exp(x) ** 3
    c = jnp.arctan2(x + 0.3, 1.0 - x) + jnp.remainder(5 * x, 2.0) + jnp.abs(x - 0.1)
    d = jnp.maximum(x, 0.2) + jnp.clip(x, -1, 0.5) + x**-2 + jnp.where(x > 0, x**2, -x)
    m = jnp.array([[x, 2 * x], [1.0, x * x]])
    e = (m @ m)[0, 1] + jnp.concatenate([m.ravel(), jnp.zeros(2)]).sum() + jnp.pad(m, 1)[1, 1]
    return [a, b, c, d, e]


def test_stacked_series_rules_equal_jet():
    """Each primitive rule of the stacked series against jax.experimental.jet, orders 1–4, to
    1e-12 relative to max(1, |jet term|)."""
    from jax.experimental import jet

    from jaxspline._series import taylor

    series = [1.0, 0.3, -0.2, 0.1]
    (want0, want), (got0, got) = (f(_every_rule, (0.37,), (series,)) for f in (jet.jet, taylor))
    assert_close(got0, want0, 1e-12)
    for a, b in zip(got, want, strict=True):
        for x, y in zip(a, b, strict=True):
            assert_close(x, y, 1e-12)


def _component_calls(monkeypatch, man, method, s, order):
    """How many times ``segment_jet`` calls ``man``'s ``method`` while it is traced (at
    7 nodes of every segment of ``s``, stacked arithmetic), and the jet."""
    calls = []
    original = getattr(type(man), method)

    def counted(self, *args):
        calls.append(method)
        return original(self, *args)

    monkeypatch.setattr(type(man), method, counted)
    p0, d0, p1, d1 = s._frames(jnp.arange(s.num_knots - 1))
    frames, taus = _jets.grid(jnp.linspace(0.0, 1.0, 7), (p0, d0, p1, d1, jnp.diff(s.times)))
    jet = jax.jit(lambda *a: _jets.segment_jet(man, s.smoothing, *a, order, "stacked"))(
        *frames, taus
    )
    monkeypatch.setattr(type(man), method, original)
    return len(calls), jet


@pytest.mark.parametrize(("k", "method"), [(1, "component_jet"), (2, "component")])
def test_both_components_are_one_batch(monkeypatch, k, method):
    """``segment_jet`` evaluates the component formula ONCE for the left and the right
    components, as one batch of 2B queries (jaxspline/_jets.py, ``_component_jets``): the
    closed form of 1-frames and the Taylor arithmetic of 2-frames alike (SO3). Above
    ``ONE_BATCH_MAX_POINTS`` (set to 0 here) it is called twice, one batch per side, and the
    jets are the same to 1e-15 relative to max(1, |jet|)."""
    man = MANIFOLDS["SO3"]
    s = random_spline(man, 13, n=4, k=k, m=3)
    one, jet = _component_calls(monkeypatch, man, method, s, 2)
    monkeypatch.setattr(_jets, "ONE_BATCH_MAX_POINTS", 0)
    two, ref = _component_calls(monkeypatch, man, method, s, 2)
    assert (one, two) == (1, 2)
    assert_close(jet, ref, 1e-15)


def test_stacked_products_of_one_level_share_a_matrix_product():
    """Independent products of two series in one level of the jaxpr (same shapes) are ONE
    Cauchy product of their stacks (jaxspline/_series.py, ``_eval``): three products, and the
    divisions of three coordinates by one norm (one reciprocal), equal jax.experimental.jet
    (orders 1–4) to 1e-12; the three products alone are one matrix product in the program."""
    from jax.experimental import jet

    from jaxspline._series import taylor

    def products(x, y):
        return [x * y, x * x, y * y]

    def normalized(x, y):
        v = [x, 2.0 * x + y, jnp.sin(y)]
        norm = jnp.sqrt(sum(c * c for c in v))
        return [c / norm for c in v]

    x0, y0 = jnp.linspace(0.1, 0.9, 5), jnp.linspace(-0.4, 0.6, 5)
    sx = [jnp.full(5, c) for c in (1.0, 0.3, -0.2, 0.1)]
    sy = [jnp.full(5, c) for c in (0.5, -0.1, 0.2, 0.05)]
    for fun in (products, normalized):
        (want0, want), (got0, got) = (g(fun, (x0, y0), (sx, sy)) for g in (jet.jet, taylor))
        assert_close(got0, want0, 1e-12)
        for a, b in zip(got, want, strict=True):
            for u, w in zip(a, b, strict=True):
                assert_close(u, w, 1e-12)
    program = jax.make_jaxpr(lambda x, y: taylor(products, (x, y), (sx, sy)))(x0, y0)
    assert str(program).count("dot_general") == 1


def test_taylor_branch_primitive():
    """The Taylor branches' primitive (``taylor_polynomial_p``, jaxspline/_numerics.py): its
    stacked-series rule equals ``jax.experimental.jet`` of Horner's rule, orders 1–4, at 0,
    inside the branch and beyond it, to 1e-12 relative; outside the stacked arithmetic it is
    Horner's rule under jit and vmap (1e-15) and in second derivatives (1e-13)."""
    from jax.experimental import jet

    from jaxspline._numerics import _SINC_SERIES, _horner, taylor_polynomial_p
    from jaxspline._series import taylor

    def prim(x):
        return taylor_polynomial_p.bind(x, coefficients=_SINC_SERIES)

    def horner(x):
        return _horner(x, _SINC_SERIES)

    series = [1.0, 0.3, -0.2, 0.1]
    for x0 in (0.0, 3e-5, 0.7):
        want0, want = jet.jet(horner, (x0,), (series,))
        (got0,), (got,) = taylor(lambda x: [prim(x)], (x0,), (series,))
        assert_close(got0, want0, 1e-12)
        for a, b in zip(got, want, strict=True):
            assert_close(a, b, 1e-12)
    x = jnp.linspace(0.0, 2.0, 5)
    assert_close(jax.jit(jax.vmap(prim))(x), horner(x), 1e-15)
    second = [jax.grad(jax.grad(f))(0.3) for f in (prim, horner)]
    assert_close(second[0], second[1], 1e-13)
