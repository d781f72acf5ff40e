"""Two-step splines in R^d (Section 3, Theorem 3.1). float64 unless stated; tolerances inline."""

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import derivatives
from hypothesis import example, given
from hypothesis import strategies as st
from jax.experimental import checkify
from jax.test_util import check_grads
from scipy.interpolate import BPoly

import jaxspline as js

CASES = [(2, 1, 1), (2, 1, 2), (3, 2, 3), (3, 3, 4), (1, 2, 5)]  # (d, k, m)


def random_frames(seed, n, d, k, spread=(0.3, 2.0)):
    rng = np.random.default_rng(seed)
    times = np.cumsum(np.concatenate([[rng.uniform(-1, 1)], rng.uniform(*spread, n - 1)]))
    points = rng.normal(size=(n, d))
    derivs = [rng.normal(size=(n, d)) for _ in range(k)]
    return times, points, derivs


def rel_err(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b)))


SPREADS = [(1e-2, 1e-1), (0.3, 2.0), (10.0, 100.0)]  # knot spacings: short, unit, long


def knot_rel_err(got, want):
    """Per knot: max |got − want| / max(1, max |want|) (a row per knot), then the worst knot."""
    got, want = np.asarray(got), np.asarray(want)
    err = np.max(np.abs(got - want), axis=-1) / np.maximum(1.0, np.max(np.abs(want), axis=-1))
    return float(np.max(err))


@pytest.mark.parametrize("spread", SPREADS)
@pytest.mark.parametrize("d,k,m", [*CASES, (2, 1, 12), (3, 4, 9)])
def test_theorem_3_1_interpolation_and_vanishing_derivatives(d, k, m, spread):
    """Conditions (1)/(12) at every knot, the last one (τ = 1) included, for m up to 12 and
    knot spacings 1e-2..1e2: s^(j)(t_i) is the data for j <= k and 0 for k < j <= m, to 1e-12
    relative per knot (README, Numerical guarantees). The right end is evaluated from ψ, the
    reflection of φ, whose derivatives vanish exactly there (jaxspline/_smoothing.py)."""
    times, points, derivs = random_frames(d * 10 + k * 3 + m, 6, d, k, spread)
    s = js.interpolate(times, points, *derivs, m=m)
    frames = [points, *derivs]
    orders = tuple(range(m + 1))
    # from the left: segment i−1 at τ = 1 (a one-segment spline is that segment)
    left = {
        i: derivatives(
            js.interpolate(
                times[i - 1 : i + 1],
                points[i - 1 : i + 1],
                *[dd[i - 1 : i + 1] for dd in derivs],
                m=m,
            ),
            times[i],
            orders,
        )
        for i in (1, len(times) - 1)
    }
    for j, got in zip(orders, derivatives(s, times, orders), strict=True):
        want = frames[j] if j <= k else np.zeros_like(points)
        assert knot_rel_err(got, want) <= 1e-12, j
        for i, got_left in left.items():
            assert knot_rel_err(got_left[j], want[i]) <= 1e-12, (i, j)


@pytest.mark.parametrize("d,k,m", CASES)
def test_eq_11_and_one_sided_limits(d, k, m):
    times, points, derivs = random_frames(7 + m, 5, d, k)
    s = js.interpolate(times, points, *derivs, m=m)
    gamma_m = math.factorial(2 * m + 1) / math.factorial(m) ** 2 * math.factorial(m)
    jumps = []
    for i in range(1, 4):  # interior knot t_i: segment i-1 from the left, segment i from the right
        left = js.interpolate(
            times[i - 1 : i + 1], points[i - 1 : i + 1], *[dd[i - 1 : i + 1] for dd in derivs], m=m
        )
        right = js.interpolate(
            times[i : i + 2], points[i : i + 2], *[dd[i : i + 2] for dd in derivs], m=m
        )
        t_i = times[i]
        mid = 0.5 * (times[i - 1] + t_i)  # the one-segment spline is the full spline's segment
        np.testing.assert_array_equal(left.derivative(mid, 2), s.derivative(mid, 2))
        orders = tuple(range(m + 2))
        at_left, at_right = derivatives(left, t_i, orders), derivatives(right, t_i, orders)
        at_s = derivatives(s, t_i, orders)
        for j in range(m + 1):  # C^m: one-sided limits agree up to order m
            assert rel_err(at_left[j], at_s[j]) < 1e-12
            assert rel_err(at_right[j], at_s[j]) < 1e-12
        # eq. (11) at tau = 0 of segment i: s^(m+1) = gamma m! (r(0) - l(0)) / h^(m+1)
        h = times[i + 1] - times[i]
        l0, r0 = right.components(t_i)
        want0 = gamma_m * (r0 - l0) / h ** (m + 1)
        assert rel_err(at_right[m + 1], want0) < 1e-10
        # and at tau = 1 of segment i-1: (-1)^m gamma m! (r(1) - l(1)) / h^(m+1).
        # (The paper prints -gamma m!, which is the odd-m case of Lemma 3.2 (5).)
        hl = times[i] - times[i - 1]
        l1, r1 = left.components(t_i)
        want1 = (-1) ** m * gamma_m * (r1 - l1) / hl ** (m + 1)
        assert rel_err(at_left[m + 1], want1) < 1e-10
        jumps.append(np.max(np.abs(at_left[m + 1] - at_right[m + 1])))
    assert max(jumps) > 1e-3  # the (m+1)-th derivative is in general discontinuous


@pytest.mark.parametrize("d,k,m", CASES)
def test_same_knot_derivatives_as_scipy_bpoly(d, k, m):
    times, points, derivs = random_frames(100 + m, 5, d, k)
    s = js.interpolate(times, points, *derivs, m=m)
    ys = []
    for i in range(len(times)):
        frame = [points[i]] + [dd[i] for dd in derivs] + [np.zeros(d)] * (m - k)
        ys.append(np.stack(frame))
    bp = BPoly.from_derivatives(times, ys)
    for j, got in enumerate(derivatives(s, times, tuple(range(m + 1)))):
        ref = bp.derivative(j)(times) if j else bp(times)
        assert rel_err(got, ref) < 1e-9, j


@pytest.mark.parametrize("d,k,m", CASES[:3])
def test_exact_derivative_matches_jacfwd_and_ppoly(d, k, m):
    times, points, derivs = random_frames(3, 4, d, k)
    s = js.interpolate(times, points, *derivs, m=m)
    tq = jnp.linspace(times[0] - 0.5, times[-1] + 0.5, 23)
    got = derivatives(s, tq, tuple(range(max(4, m + 2))))
    f = lambda t: s(t)  # noqa: E731
    for j in range(1, 4):
        f = (lambda g: jax.jacfwd(g))(f)
        ad = jax.vmap(f)(tq)
        assert rel_err(got[j], ad) < 1e-10
    pp = s.to_ppoly()
    coeffs = s.segment_coefficients()
    assert coeffs.shape == (3, 2 * m + k + 2, d)  # degree 2m + k + 1 (Remark 3.2)
    for j in range(m + 2):
        ref = pp.derivative(j)(np.asarray(tq)) if j else pp(np.asarray(tq))
        assert rel_err(got[j], ref) < 1e-9, j


def test_query_shapes_and_extrapolation_policies():
    times, points, derivs = random_frames(5, 4, 2, 1)
    s = js.interpolate(times, points, *derivs, m=2)
    tq = jnp.linspace(times[0] - 1, times[-1] + 1, 24).reshape(2, 3, 4)
    assert s(tq).shape == (2, 3, 4, 2)
    assert s.derivative(tq, 3).shape == (2, 3, 4, 2)
    assert s(times[1]).shape == (2,)
    # extend: the end segments' polynomials; clamp: held at the ends with zero derivatives
    pp = s.to_ppoly()
    np.testing.assert_allclose(s(tq), pp(np.asarray(tq)), rtol=1e-10, atol=1e-10)
    c = js.interpolate(times, points, *derivs, m=2, extrapolate="clamp")
    before, after = jnp.array([times[0] - 3.0]), jnp.array([times[-1] + 2.0])
    np.testing.assert_array_equal(c(before)[0], points[0])
    np.testing.assert_allclose(c(after)[0], points[-1], rtol=1e-14, atol=1e-14)
    assert np.all(c.derivative(before, 1) == 0) and np.all(c.derivative(after, 2) == 0)
    np.testing.assert_allclose(
        c.derivative(before, 1), jax.vmap(jax.jacfwd(lambda t: c(t)))(before), atol=0
    )
    inside = jnp.linspace(times[0], times[-1], 9)
    np.testing.assert_array_equal(c(inside), s(inside))


def test_per_knot_orders():
    times, points, derivs = random_frames(11, 5, 3, 2)
    orders = np.array([2, 0, 1, 2, 1])
    s = js.interpolate(times, points, *derivs, m=3, orders=orders)
    for i, k_i in enumerate(orders):
        for j in range(1, 4):
            got = s.derivative(times[i], j)
            want = derivs[j - 1][i] if j <= k_i else np.zeros(3)
            assert rel_err(got, want) < 1e-12
        np.testing.assert_allclose(s(times[i]), points[i], rtol=1e-13, atol=1e-13)
    with pytest.raises(ValueError, match="orders"):
        js.interpolate(times, points, *derivs, m=3, orders=np.array([3, 0, 1, 2, 1]))


def test_points_only_k0():
    times, points, _ = random_frames(12, 4, 2, 0)
    s = js.interpolate(times, points, m=2)
    np.testing.assert_allclose(s(times), points, rtol=1e-13)
    for j in (1, 2):
        np.testing.assert_allclose(s.derivative(times, j), 0.0, atol=1e-12)


def test_local_data_other_segments_bitwise_unchanged():
    times, points, derivs = random_frames(21, 8, 3, 2)
    s = js.interpolate(times, points, *derivs, m=3)
    i = 4
    s2 = s.with_frame(i, points[i] + 1.0, derivs[0][i] - 2.0, derivs[1][i] * 3.0)
    c1, c2 = np.asarray(s.segment_coefficients()), np.asarray(s2.segment_coefficients())
    changed = [seg for seg in range(7) if not np.array_equal(c1[seg], c2[seg])]
    assert changed == [i - 1, i]
    tq = jnp.linspace(times[0], times[-1], 301)
    idx = np.asarray(s.locate(tq)[0])
    same = ~np.isin(idx, [i - 1, i])
    np.testing.assert_array_equal(np.asarray(s(tq))[same], np.asarray(s2(tq))[same])
    assert not np.array_equal(np.asarray(s(tq))[~same], np.asarray(s2(tq))[~same])
    # with_frame touches only knot i's frame: O(1) data change, no cached segments.
    np.testing.assert_array_equal(np.delete(np.asarray(s2.points), i, 0), np.delete(points, i, 0))


def test_vmap_jit_and_batches():
    rng = np.random.default_rng(4)
    B, n, d = 3, 5, 2
    times = np.cumsum(rng.uniform(0.5, 1.5, (B, n)), axis=1)
    pts, vel = rng.normal(size=(B, n, d)), rng.normal(size=(B, n, d))
    tq = jnp.linspace(0.0, 5.0, 17)

    def ev(t, p, v):
        return js.interpolate(t, p, v, m=3)(tq)

    batched = jax.vmap(ev)(times, pts, vel)  # per-batch knot times
    loop = np.stack([ev(times[b], pts[b], vel[b]) for b in range(B)])
    np.testing.assert_allclose(batched, loop, rtol=1e-14, atol=1e-14)
    shared = jax.vmap(ev, in_axes=(None, 0, 0))(times[0], pts, vel)
    np.testing.assert_allclose(shared[1], ev(times[0], pts[1], vel[1]), rtol=1e-14, atol=1e-14)
    # a batch of Spline pytrees, vmapped directly
    splines = jax.vmap(lambda t, p, v: js.interpolate(t, p, v, m=3))(times, pts, vel)
    out = jax.vmap(lambda s: s(tq))(splines)
    np.testing.assert_allclose(out, loop, rtol=1e-14, atol=1e-14)
    jitted = jax.jit(lambda s, t: s.derivative(t, 2))
    s0 = js.interpolate(times[0], pts[0], vel[0], m=3)
    np.testing.assert_allclose(jitted(s0, tq), s0.derivative(tq, 2), rtol=1e-13, atol=1e-13)


def test_gradients_wrt_points_derivatives_times():
    times, points, derivs = random_frames(31, 4, 2, 2)
    tq = jnp.linspace(times[0] + 0.1, times[-1] - 0.1, 9)

    def loss(t, p, v, a):
        s = js.interpolate(t, p, v, a, m=3)
        return jnp.sum(s(tq) ** 2) + jnp.sum(s.derivative(tq, 1) ** 2)

    args = tuple(jnp.asarray(x) for x in (times, points, derivs[0], derivs[1]))
    check_grads(loss, args, order=1, modes=("fwd", "rev"), eps=1e-5, atol=1e-6, rtol=1e-6)
    g = jax.grad(loss, argnums=(0, 1, 2, 3))(*args)
    chex.assert_tree_all_finite(g)


def test_float32_runs_finite():
    times, points, derivs = random_frames(41, 6, 3, 2)
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    s = js.interpolate(f32(times), f32(points), *map(f32, derivs), m=4)
    assert s.dtype == jnp.float32
    tq = jnp.linspace(times[0], times[-1], 50, dtype=jnp.float32)
    assert s(tq).dtype == jnp.float32
    assert np.all(np.isfinite(s(tq))) and np.all(np.isfinite(s.derivative(tq, 4)))
    np.testing.assert_allclose(s(f32(times)), points, rtol=1e-5, atol=1e-5)
    g = jax.grad(lambda p: jnp.sum(js.interpolate(f32(times), p, *map(f32, derivs), m=4)(tq)))
    assert np.all(np.isfinite(g(f32(points))))


def test_bad_input_raises_value_error_naming_argument():
    times, points, derivs = random_frames(51, 4, 2, 1)
    v = derivs[0]
    with pytest.raises(ValueError, match="at least 2"):
        js.interpolate(times[:1], points[:1], v[:1])
    with pytest.raises(ValueError, match="`times` must be strictly increasing"):
        js.interpolate(times[::-1], points, v)
    with pytest.raises(ValueError, match="`times` must be strictly increasing"):
        js.interpolate(np.array([0.0, 1.0, 1.0, 2.0]), points, v)
    with pytest.raises(ValueError, match="`points` must have shape"):
        js.interpolate(times, points[:3], v)
    with pytest.raises(ValueError, match="`velocities` must have shape"):
        js.interpolate(times, points, v[:, :1])
    with pytest.raises(ValueError, match="`m` must be >= k"):
        js.interpolate(times, points, v, v, v, m=2)
    with pytest.raises(ValueError, match="`m` must be an integer >= 1"):
        js.interpolate(times, points, m=0)
    with pytest.raises(ValueError, match="`times` must be 1-dimensional"):
        js.interpolate(times[None], points, v)
    bad = points.copy()
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"`points` must be finite \(knot 2\)"):
        js.interpolate(times, bad, v)
    badv = v.copy()
    badv[1, 0] = np.inf
    with pytest.raises(ValueError, match=r"`velocities` must be finite \(knot 1\)"):
        js.interpolate(times, points, badv)
    with pytest.raises(ValueError, match="extrapolate"):
        js.interpolate(times, points, v, extrapolate="wrap")


def test_validate_under_jit_and_vmap():
    def f(t, p):
        return js.validate(js.interpolate(t, p, m=1))(0.5)

    checked = checkify.checkify(jax.jit(f))
    err, _ = checked(jnp.array([0.0, 1.0, 2.0]), jnp.zeros((3, 2)))
    assert err.get() is None
    err, _ = checked(jnp.array([0.0, 2.0, 1.0]), jnp.zeros((3, 2)))
    assert "strictly increasing (knot 2)" in err.get()
    pts = jnp.zeros((2, 3, 2)).at[1, 1, 0].set(jnp.nan)
    times = jnp.array([0.0, 1.0, 2.0])
    err, _ = jax.vmap(checkify.checkify(f), in_axes=(None, 0))(times, pts)
    msg = err.get()  # vmap of checkify names the batch element
    assert "at mapped index 1: `points` must be finite (knot 1)" in msg, msg
    assert "mapped index 0" not in msg
    err, _ = checkify.checkify(jax.vmap(f, in_axes=(None, 0)))(times, pts)
    assert err.get().startswith("`points` must be finite (knot 1)"), err.get()


@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(2, 6),
    d=st.integers(1, 3),
    k=st.integers(0, 3),
    extra=st.integers(0, 9),
    spread=st.sampled_from([(1e-3, 1e-2), (0.3, 3.0), (10.0, 100.0)]),
)
@example(seed=3, n=5, d=2, k=3, extra=9, spread=(1e-3, 1e-2))  # m = 12, shortest spacing
@example(seed=4, n=6, d=3, k=2, extra=3, spread=(10.0, 100.0))  # long spacing
def test_property_interpolation_conditions(seed, n, d, k, extra, spread):
    """Theorem 3.1 with per-knot orders (Remark 3.3), m <= 12: 1e-12 relative per knot."""
    m = min(12, max(1, k) + extra)
    times, points, derivs = random_frames(seed, n, d, k, spread)
    orders = np.random.default_rng(seed).integers(0, k + 1, n)
    s = js.interpolate(times, points, *derivs, m=m, orders=orders)
    for j, got in enumerate(derivatives(s, times, tuple(range(m + 1)))):
        got = np.asarray(got)
        want = (
            points
            if j == 0
            else np.stack([derivs[j - 1][i] if j <= orders[i] else np.zeros(d) for i in range(n)])
            if j <= k
            else np.zeros_like(points)
        )
        assert knot_rel_err(got, want) <= 1e-12, (j, knot_rel_err(got, want))


def test_validate_names_the_batch_element_and_knot_under_jit_and_vmap():
    """vmap of checkify: one message per failing batch element ("at mapped index b"), each
    naming the condition and the knot; with per-element knot times and the evaluation inside
    (the knot search has no while_loop, which checkify could not batch)."""
    from jaxspline.manifolds import SO3, Sphere

    def f(times, points, vel):
        return js.validate(js.interpolate(times, points, vel, m=2, manifold=Sphere(2)))(
            jnp.array([0.5, 1.5])
        )

    good = jnp.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    times = jnp.array(
        [[0.0, 1.0, 2.0], [0.0, 2.0, 1.0], [0.0, 1.0, 2.0], [0.0, 1.0, 2.0], [0.0, 1.0, 2.0]]
    )
    points = jnp.stack([good, good, good.at[1, 1].set(2.0), good, good.at[2, 2].set(jnp.nan)])
    vel = jnp.zeros((5, 3, 3)).at[3, 0, 0].set(1.0)  # not tangent at (1, 0, 0)
    err, out = jax.jit(jax.vmap(checkify.checkify(f)))(times, points, vel)
    msg = err.get()
    assert "at mapped index 1: `times` must be strictly increasing (knot 2)" in msg
    assert "at mapped index 2: `points` must lie on Sphere(d=2) (knot 1)" in msg
    assert "at mapped index 3: `velocities` must be tangent at their points (knot 0)" in msg
    assert "at mapped index 4: `points` must be finite (knot 2)" in msg
    assert "mapped index 0" not in msg and out.shape == (5, 2, 3)
    # checkify of vmap (batched knots, evaluation inside) also works: the first failure
    err, _ = checkify.checkify(jax.jit(jax.vmap(f)))(times, points, vel)
    assert err.get().startswith("`times` must be strictly increasing (knot 2)"), err.get()

    # a rotation that is not one, on SO3, under jit
    def g(p):
        spline = js.interpolate(jnp.array([0.0, 1.0]), p, jnp.zeros((2, 3)), manifold=SO3())
        return js.validate(spline).points

    err, _ = checkify.checkify(jax.jit(g))(jnp.stack([jnp.eye(3), 1.01 * jnp.eye(3)]))
    assert "`points` must lie on SO3" in err.get() and "(knot 1)" in err.get()
