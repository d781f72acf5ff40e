"""Inputs as users pass them (issue 17, item 1): every public function that takes frame data
takes what numpy takes (lists, tuples of numbers, numpy arrays of any float or int dtype),
gives the same spline as with jax arrays (bitwise), and follows the dtype rule of
``js.interpolate``'s docstring: the promotion of the inputs' dtypes with Python floats
(float64 here, where conftest enables x64; float32 arrays stay float32)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxspline as js
from jaxspline.manifolds import SO3, Euclidean, Product, Sphere

TIMES = [0, 1, 2]
POINTS = [[0, 0], [1, 1], [2, 0]]
VELOCITIES = [[1, 0], [1, 0], [0, -1]]
QUERIES = [0.25, 1.5]


def _same(a, b):
    """Bitwise equal pytrees of arrays, with equal dtypes."""
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    assert len(la) == len(lb)
    for x, y in zip(la, lb, strict=True):
        assert x.dtype == y.dtype, (x.dtype, y.dtype)
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_lists_in_r_d_equal_arrays_bitwise():
    want = js.interpolate(
        jnp.asarray(TIMES, float), jnp.asarray(POINTS, float), jnp.asarray(VELOCITIES, float), m=2
    )
    for got in (
        js.interpolate(TIMES, POINTS, VELOCITIES, m=2),  # nested lists of ints
        js.interpolate(tuple(TIMES), np.array(POINTS), np.array(VELOCITIES, np.int32), m=2),
        js.interpolate(np.arange(3), [tuple(p) for p in POINTS], VELOCITIES, m=2),
    ):
        assert got.dtype == jnp.float64 and isinstance(got.manifold, Euclidean)
        _same((got.times, got.points, got.velocities), (want.times, want.points, want.velocities))
        _same(got(QUERIES), want(jnp.asarray(QUERIES)))
    s = js.interpolate(TIMES, POINTS, VELOCITIES, m=2)
    _same(s.derivative(QUERIES, 1), want.derivative(jnp.asarray(QUERIES), 1))
    _same(s.velocity(QUERIES), want.velocity(jnp.asarray(QUERIES)))
    _same(js.evaluate_chunked(s, QUERIES), want(jnp.asarray(QUERIES)))
    _same(s(1), want(jnp.asarray(1.0)))


def test_lists_of_traced_arrays_under_jit():
    """Under jit a list of traced rows is an array-like too (stacked by jnp, not numpy)."""

    @jax.jit
    def value(p0, p1, p2):
        return js.interpolate(TIMES, [p0, p1, p2], VELOCITIES, m=2)(jnp.asarray(QUERIES))

    want = js.interpolate(TIMES, POINTS, VELOCITIES, m=2)(jnp.asarray(QUERIES))
    rows = [jnp.asarray(p, float) for p in POINTS]
    np.testing.assert_array_equal(np.asarray(value(*rows)), np.asarray(want))


def test_the_spline_does_not_share_the_callers_buffers():
    points = np.stack([np.arange(1024.0), np.zeros(1024)], 1)
    s = js.interpolate(np.arange(1024.0), points, np.zeros((1024, 2)), m=2)
    points[:] = 100.0  # the caller reuses its array
    np.testing.assert_array_equal(np.asarray(s(jnp.asarray([1.5]))), [[1.5, 0.0]])


def test_integers_beyond_int32_without_x64_are_an_error():
    """Without x64 integers are int32: millisecond timestamps would wrap, so they are refused
    (before, jnp.asarray raised OverflowError)."""
    with jax.enable_x64(False):
        with pytest.raises(ValueError, match="integers beyond the range of int32"):
            js.interpolate([1700000000000, 1700000001000], [[0.0], [1.0]], m=1)


def test_unix_timestamps_without_x64_are_an_error():
    """Without x64, times recorded as Unix seconds (TUM, EuRoC: about 1.4e9 s, where float32
    resolves 128 s) collapse onto each other once cast: interpolate, estimate_derivatives and
    fit refuse them and say why (fit used to return a spline of NaN). With x64 they work."""
    t = 1403636580.0 + 0.005 * np.arange(4)
    y = [[0.0], [1.0], [3.0], [2.0]]
    calls = (
        lambda: js.interpolate(t, y, m=1),
        lambda: js.interpolate(list(t), y, m=1),
        lambda: js.estimate_derivatives(t, y),
        lambda: js.fit(t, y, knot_spacing=0.005),
    )
    message = r"knots 0 and 1 \(1403636580.0 and 1403636580.005\) are distinct, but float32"
    with jax.enable_x64(False):
        for call in calls:
            with pytest.raises(ValueError, match=message):
                call()
    s = js.interpolate(t, y, js.estimate_derivatives(t, y)[0], m=2)
    np.testing.assert_array_equal(np.asarray(s(jnp.asarray(t))), np.asarray(y))


def test_eager_checks_see_only_the_real_knots():
    """The eager checks run on the frames padded to a size class (a power of two): the padding
    is never reported, and valid data next to it is accepted."""
    with pytest.raises(ValueError, match=r"`times` must be finite \(knot 2\)"):
        js.interpolate([0.0, 1.0, np.inf], [[0.0], [1.0], [2.0]], m=1)
    with pytest.raises(ValueError, match=r"strictly increasing \(knot 2\)"):
        js.interpolate([0.0, 1.0, 1.0], [[0.0], [1.0], [2.0]], m=1)
    # float32 times where t_end + h rounds to t_end, and times near the float32 maximum.
    for t in ([16777214, 16777215, 16777216], [0.0, 2e38]):
        t = np.asarray(t, np.float32)
        s = js.interpolate(t, np.zeros((t.size, 1), np.float32), m=1)
        assert s.dtype == jnp.float32


def test_dtype_rule():
    f32 = np.float32
    s = js.interpolate(np.arange(3, dtype=f32), np.array(POINTS, f32), m=2)
    assert s.dtype == jnp.float32  # float32 stays float32
    assert s(QUERIES).dtype == jnp.float32  # queries are cast to the spline's dtype
    s = js.interpolate(np.arange(3, dtype=np.int16), np.array(POINTS, np.int64), m=2)
    assert s.dtype == jnp.float64  # integers promoted (x64 on)
    s = js.interpolate(np.arange(3, dtype=f32), np.array(POINTS, np.float64), m=2)
    assert s.dtype == jnp.float64  # a float64 input joins
    d = js.estimate_derivatives(np.arange(3, dtype=f32), np.array(POINTS, f32))
    assert d[0].dtype == jnp.float32
    d = js.estimate_derivatives(TIMES, POINTS)
    assert d[0].dtype == jnp.float64


def test_lists_on_manifolds_and_products():
    rot = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]  # exact rotation by π/2 about x
    eye = np.eye(3, dtype=int).tolist()
    omega = [[0, 0, 1], [1, 0, 0]]
    so3 = js.interpolate([0, 1], [eye, rot], omega, manifold=SO3())
    _same(so3.points, jnp.asarray([eye, rot], float))
    quat = SO3(representation="quaternion")
    sq = js.interpolate([0, 1], [[1, 0, 0, 0], [0, 1, 0, 0]], omega, manifold=quat)
    assert sq.points.shape == (2, 4)
    sphere = js.interpolate(
        [0, 1], [[1, 0, 0], [0, 1, 0]], [[0, 1, 0], [-1, 0, 0]], manifold=Sphere(2)
    )
    np.testing.assert_allclose(sphere(0.5), [np.sqrt(0.5), np.sqrt(0.5), 0], atol=1e-15)
    prod = Product(quat, Euclidean(3))
    pts = ([[1, 0, 0, 0], [0, 1, 0, 0]], [[0, 0, 0], [1, 2, 3]])
    vel = (omega, [[1, 0, 0], [1, 0, 0]])
    want = js.interpolate(
        jnp.asarray([0.0, 1.0]),
        tuple(jnp.asarray(p, float) for p in pts),
        tuple(jnp.asarray(v, float) for v in vel),
        manifold=prod,
    )
    for got in (
        js.interpolate([0, 1], pts, vel, manifold=prod),
        js.interpolate([0, 1], list(pts), list(vel), manifold=prod),
    ):
        _same(got.points, want.points)
        _same(got(QUERIES), want(jnp.asarray(QUERIES)))
    d = js.estimate_derivatives([0, 1, 2], [eye, rot, eye], SO3())
    assert d[0].shape == (3, 3) and d[0].dtype == jnp.float64


def test_fit_takes_lists():
    times = [0, 0.5, 1, 1.5, 2]
    samples = [[0, 0], [0.5, 0.6], [1, 1], [1.5, 0.4], [2, 0]]
    got = js.fit(times, samples, [0, 1, 2], m=2, steps=20)
    want = js.fit(
        np.asarray(times, float), np.asarray(samples, float), np.array([0.0, 1, 2]), m=2, steps=20
    )
    _same(got.points, want.points)


def test_bad_array_likes_are_named():
    with pytest.raises(ValueError, match="`points` must be an array"):
        js.interpolate(TIMES, [[0, 0], [1], [2, 0]], m=2)  # ragged
    with pytest.raises(ValueError, match="`times` must be 1-dimensional"):
        js.interpolate([[0, 1]], POINTS, m=2)
    with pytest.raises(ValueError, match="`points` must have shape"):
        js.interpolate(TIMES, [0, 1, 2], m=2)
    with pytest.raises(ValueError, match="strictly increasing"):
        js.interpolate([0, 2, 1], POINTS, m=2)  # the value checks see list input too
    prod = Product(SO3(representation="quaternion"), Euclidean(3))
    with pytest.raises(ValueError, match=r"`points` must have shape \(2, 4\); got \(4,\)"):
        js.interpolate([0, 1], [[1, 0, 0, 0], [0, 1, 0, 0]], manifold=prod)  # not per factor
    with pytest.raises(ValueError, match="`points` must have 2 parts; got 1"):
        js.interpolate([0, 1], jnp.zeros((2, 4)), manifold=prod)
