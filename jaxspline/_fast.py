"""Fast evaluation paths: structure-of-arrays kernels, uniform-grid sampling, chunked evaluation.

Every function here returns the values of ``spline(t)`` (the two-step engine of
:mod:`jaxspline._two_step`), up to rounding (tested to 1e-12 in ``tests/test_fast.py``); only
the data layout and the knot search differ. On XLA's CPU backend the layout decides the speed:

* **Structure of arrays.** The generic path gathers whole frames per query (``points[idx]``
  of shape ``(N, 3)`` or ``(N, 3, 3)``) and ``vmap``s the single-point formulas, so every
  intermediate is an ``(N, small)`` array whose minor axis XLA cannot vectorise well. The
  kernels below split each frame into scalar fields (one 1-D gather per field: x, y, z of a
  point, each component of a velocity, the four quaternion components, ...) and run the same
  formulas on 1-D arrays of length N, which fuse into a few vectorised loops. Measured on the
  2-core CPU of benchmarks/README.md (10^6 random queries, 101 knots, float64): R^3 about
  2.3x and SO3 about 3x faster than the generic layout. On SO3 the sines and cosines come
  from a vectorisable polynomial :func:`_sincos` (XLA:CPU calls ``sin``/``cos`` element by
  element), accurate to ~1 ulp.
* **Knot search** by a bucket table (:func:`jaxspline._knots.segment_index`), O(1) per query.
* **Uniform grids** (:func:`sample_uniform`): many points per segment, τ on a fixed grid, no
  knot search and no gathers: one broadcast loop over (segment, τ) whose cost is close to that
  of writing the output.
* **Bounded memory** (:func:`evaluate_chunked`): a ``fori_loop`` over chunks of queries that
  writes each chunk into the output in place, so the temporaries are O(chunk) instead of O(N).

Kernels exist for :class:`~jaxspline.manifolds.Euclidean` (any k) and
:class:`~jaxspline.manifolds.SO3` (k = 1, 2; spatial and body; both representations: matrix
points are converted to unit quaternions at the knots and the result back to matrices, so a
matrix point that is orthogonal only to within ε gives results within ~ε of ``spline(t)``).
Other manifolds fall back to the generic engine (with the fast knot search).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from ._knots import segment_index
from ._numerics import (
    _ATAN_SERIES,
    _COS_SERIES,
    _SINC_SERIES,
    _horner,
    _series,
    cos_sqrt,
    eps_sq,
    sinc_sqrt,
)
from ._two_step import segment_point
from .manifolds._euclidean import Euclidean
from .manifolds._so3 import SO3, matrix_to_quaternion

__all__ = [
    "fast_evaluate",
    "sample_uniform",
    "uniform_times",
    "evaluate_chunked",
    "has_kernel",
    "routes",
]


# --- knot search and local parameter (identical to Spline.locate) ---
def _locate(spline, t):
    times = spline.times
    if spline.extrapolate == "clamp":
        t = jnp.clip(t, times[0], times[-1])
    idx = segment_index(times, t)
    t0 = times[idx]
    h = times[idx + 1] - t0
    return idx, (t - t0) / h, h


# --- structure-of-arrays frames ---
def has_kernel(manifold) -> bool:
    """True when ``manifold`` has a structure-of-arrays kernel (R^d, SO3)."""
    return isinstance(manifold, (Euclidean, SO3))


def routes(manifold) -> bool:
    """True when ``Spline.__call__`` itself uses the kernels: R^d, and SO3 with quaternion
    points. (SO3 with matrix points keeps the matrix engine, whose gradient with respect to
    the 3x3 entries of the points is that of the matrix formulas, off the manifold too.)"""
    if isinstance(manifold, Euclidean):
        return True
    return isinstance(manifold, SO3) and manifold.representation == "quaternion"


def _columns(x):
    """(n, c) -> list of c arrays (n,)."""
    return [x[:, j] for j in range(x.shape[1])]


def _soa_frames(spline):
    """Points and derivatives as lists of 1-D columns (SO3: unit quaternions w, x, y, z)."""
    points = spline.points
    if isinstance(spline.manifold, SO3) and spline.manifold.representation == "matrix":
        points = matrix_to_quaternion(points)
    return _columns(points), tuple(_columns(d) for d in spline.derivatives)


# --- R^d ---
def _euclidean_kernel(manifold, phi, p0, d0, p1, d1, h, tau):
    """The two-step point per coordinate: Euclidean.component and .geodesic are elementwise,
    so they run unchanged on columns (any broadcastable shapes)."""
    w = phi(tau)
    dtl, dtr = tau * h, (tau - 1.0) * h
    out = []
    for c in range(len(p0)):
        left = manifold.component(p0[c], tuple(d[c] for d in d0), dtl)
        right = manifold.component(p1[c], tuple(d[c] for d in d1), dtr)
        out.append(manifold.geodesic(left, right, w))
    return out


# --- vectorisable sin/cos (float64) ---
# XLA's CPU backend evaluates jnp.sin / jnp.cos / jnp.arctan element by element (~15-20 ns
# each in float64, against ~1 ns for exp, which it vectorises); they were ~80% of the SO3
# kernel. _sincos computes both from one range reduction with fdlibm's polynomial kernels in
# plain multiply-adds, which XLA vectorises: |error| <= ~2 ulp for |x| < 2^19 π/2 (the
# reduction by π/2 in three parts is exact there; beyond, accuracy degrades gracefully).
_PIO2 = (1.57079632673412561417e00, 6.07710050630396597660e-11, 2.02226624871116645580e-21)
_SIN = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
        2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_COS = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
        -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)


def _poly(z, coefficients):
    out = jnp.full_like(z, coefficients[-1])
    for c in coefficients[-2::-1]:
        out = out * z + c
    return out


@jax.custom_jvp
def _sincos(x):
    """(sin x, cos x) for float64 x, vectorisable (see above)."""
    k = jnp.round(x * (2.0 / jnp.pi))
    r = ((x - k * _PIO2[0]) - k * _PIO2[1]) - k * _PIO2[2]
    z = r * r
    s = r + (r * z) * _poly(z, _SIN)
    c = (1.0 - 0.5 * z) + (z * z) * _poly(z, _COS)
    q = jnp.bitwise_and(k.astype(jnp.int32), 3)
    sin = jnp.where(q == 0, s, jnp.where(q == 1, c, jnp.where(q == 2, -s, -c)))
    cos = jnp.where(q == 0, c, jnp.where(q == 1, -s, jnp.where(q == 2, -c, s)))
    # Division by an exact 1 that XLA cannot fold (x·0 + 1 is not simplified for floats): a
    # divide counts as "expensive" in XLA's fusion heuristics, which then duplicates less of
    # the polynomial into the consumers (measured ~20% faster SO3 kernel on CPU).
    one = x * 0.0 + 1.0
    return sin / one, cos / one


@_sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    sin, cos = _sincos(x)
    return (sin, cos), (cos * dx, -sin * dx)


def _cos_sinc_sqrt(x2):
    """(cos √x, sin √x / √x): :func:`~jaxspline._numerics.cos_sqrt` and ``sinc_sqrt`` (same
    thresholds and Taylor branches) from one square root and one :func:`_sincos`."""
    if x2.dtype != jnp.float64:
        return cos_sqrt(x2), sinc_sqrt(x2)
    small = x2 < eps_sq(x2, "cancel")
    safe = jnp.where(small, 1.0, x2)
    root = jnp.sqrt(safe)
    sin, cos = _sincos(root)
    return (jnp.where(small, _series(small, x2, _COS_SERIES), cos),
            jnp.where(small, _series(small, x2, _SINC_SERIES), sin / root))


def _atan2_sqrt_ratio(y2, x):
    """:func:`~jaxspline._numerics.atan2_sqrt_ratio` (y2 >= 0, x >= 0) with one arctan2
    instead of an arctan and an arctan2: the Taylor branch only where y2/x² is tiny."""
    narrow = y2 < x * x
    x_safe = jnp.where(narrow, x, 1.0)
    u = jnp.where(narrow, y2 / (x_safe * x_safe), 0.0)
    tiny = narrow & (u < eps_sq(u, "cancel"))
    degenerate = ~narrow & (y2 <= 0)
    plain = tiny | degenerate
    root = jnp.sqrt(jnp.where(plain, 1.0, y2))
    general = jnp.arctan2(root, jnp.where(plain, 1.0, x)) / root
    return jnp.where(tiny, _horner(u, _ATAN_SERIES) / x_safe,
                     jnp.where(degenerate, 0.0, general))


# --- SO(3) in unit quaternions ---
# The same formulas as quaternion_multiply / quaternion_exp / quaternion_log of
# manifolds/_so3.py, on tuples of arrays (the trigonometric parts as above).
def _qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def _qconj(q):
    w, x, y, z = q
    return (w, -x, -y, -z)


def _qexp(v):
    vx, vy, vz = v
    quarter = 0.25 * (vx * vx + vy * vy + vz * vz)
    cos, sinc = _cos_sinc_sqrt(quarter)
    s = 0.5 * sinc
    return (cos, s * vx, s * vy, s * vz)


def _qlog(q):
    sign = jnp.where(q[0] < 0, -1.0, 1.0).astype(q[0].dtype)
    w, x, y, z = (sign * c for c in q)
    ratio2 = 2.0 * _atan2_sqrt_ratio(x * x + y * y + z * z, w)
    return (ratio2 * x, ratio2 * y, ratio2 * z)


def _so3_kernel(manifold, phi, p0, d0, p1, d1, h, tau):
    spatial = manifold.convention == "spatial"

    def exp(p, v):
        e = _qexp(v)
        return _qmul(e, p) if spatial else _qmul(p, e)

    def log(p, q):
        return _qlog(_qmul(q, _qconj(p)) if spatial else _qmul(_qconj(p), q))

    def component(p, d, dt):
        if len(d) == 1:
            return exp(p, [dt * v for v in d[0]])
        if len(d) == 2:
            return exp(p, [dt * v + (0.5 * dt * dt) * a for v, a in zip(*d, strict=True)])
        raise ValueError(f"SO3 accepts k <= 2 derivative orders; got {len(d)}")

    left = component(p0, d0, tau * h)
    right = component(p1, d1, (tau - 1.0) * h)
    w = phi(tau)
    return list(exp(left, [w * b for b in log(left, right)]))


def _quaternion_to_matrix_columns(q):
    """The formula of manifolds/_so3.quaternion_to_matrix, on columns; rows of a 3x3."""
    w, x, y, z = q
    n2 = w * w + x * x + y * y + z * z
    s = 2.0 / jnp.where(n2 > 0, n2, 1.0)
    xx, yy, zz = s * x * x, s * y * y, s * z * z
    xy, xz, yz = s * x * y, s * x * z, s * y * z
    wx, wy, wz = s * w * x, s * w * y, s * w * z
    return [
        [1.0 - (yy + zz), xy - wz, xz + wy],
        [xy + wz, 1.0 - (xx + zz), yz - wx],
        [xz - wy, yz + wx, 1.0 - (xx + yy)],
    ]


def _assemble(manifold, cols):
    """Columns -> points with the components on the trailing axes."""
    if isinstance(manifold, SO3) and manifold.representation == "matrix":
        rows = _quaternion_to_matrix_columns(cols)
        return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)
    return jnp.stack(cols, axis=-1)


def _kernel(manifold):
    return _euclidean_kernel if isinstance(manifold, Euclidean) else _so3_kernel


# --- blocking: a fori_loop over chunks, written in place ---
#: Queries per block of :func:`fast_value` (and rows x τ per block of the grid sampler). XLA's
#: CPU backend splits a kernel into several loop fusions that each write an N-sized
#: intermediate; blocks of a few thousand keep those intermediates in cache (measured: SO3
#: 10^6 queries 3x faster with blocks of 4096–32768 than in one piece; 4096 chosen).
BLOCK = 4096


def _zeros(spec):
    return jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), spec)


def _blocked(fn, total: int, block: int, out, offset_scale: int = 1):
    """Apply ``fn(start, size)`` (values for items start..start+size−1, ``size`` static) over
    ``total`` items in blocks of ``block``, written in place into ``out`` (a pytree of arrays
    whose leading axis holds at least ``offset_scale · total`` rows). The last block is
    shifted back to end at ``total`` (it recomputes a few items, with identical values)."""
    num = -(-total // block)

    def body(c, out):
        start = jnp.minimum(c * block, total - block)
        part = fn(start, block)
        return jax.tree.map(
            lambda o, p: jax.lax.dynamic_update_slice_in_dim(o, p, start * offset_scale, 0),
            out, part,
        )

    return jax.lax.fori_loop(0, num, body, out)


# --- random queries ---
def _query_columns(spline, tf):
    """Kernel manifolds: the output columns (1-D arrays) at the 1-D query times ``tf``."""
    idx, tau, h = _locate(spline, tf)
    man, phi = spline.manifold, spline.smoothing
    pts, ders = _soa_frames(spline)
    nxt = idx + 1
    p0 = [c[idx] for c in pts]
    p1 = [c[nxt] for c in pts]
    d0 = tuple([c[idx] for c in d] for d in ders)
    d1 = tuple([c[nxt] for c in d] for d in ders)
    return _kernel(man)(man, phi, p0, d0, p1, d1, h, tau)


#: Blocks per super-block on SO3: columns of SUPER · BLOCK queries are written by the inner
#: blocks into per-component buffers (2 MiB), then interleaved into the output at once.
SUPER = 16


def _columns_blocked(spline, tf, block):
    """The output columns at ``tf``, computed in blocks into per-component buffers."""
    total = tf.shape[0]
    if total <= block:
        return _query_columns(spline, tf)
    spec = jax.eval_shape(lambda x: _query_columns(spline, x), tf[:1])
    spec = [jax.ShapeDtypeStruct((total,), c.dtype) for c in spec]
    return _blocked(
        lambda start, size: _query_columns(spline, jax.lax.dynamic_slice_in_dim(tf, start, size)),
        total, block, _zeros(spec),
    )


def _query_values(spline, tf):
    """Values at the 1-D query times ``tf``, in one piece."""
    man, phi = spline.manifold, spline.smoothing
    if has_kernel(man):
        return _assemble(man, _query_columns(spline, tf))
    idx, tau, h = _locate(spline, tf)
    p0 = jax.tree.map(lambda x: x[idx], spline.points)
    p1 = jax.tree.map(lambda x: x[idx + 1], spline.points)
    d0 = tuple(jax.tree.map(lambda x: x[idx], d) for d in spline.derivatives)
    d1 = tuple(jax.tree.map(lambda x: x[idx + 1], d) for d in spline.derivatives)
    return jax.vmap(lambda *a: segment_point(man, phi, *a))(p0, d0, p1, d1, h, tau)


def fast_value(spline, t, block: int = BLOCK):
    """``spline(t)`` for an array ``t``, in blocks of ``block`` queries (traceable; no jit of
    its own). Temporaries are O(block); the output is written in place.

    On SO3 each block writes its output *columns* into per-component buffers, and the columns
    of :data:`SUPER` blocks are interleaved into ``(N, *point_shape)`` together, after their
    loop: a stack inside the block makes XLA recompute the whole kernel once per output
    component (its concatenate fusion evaluates each output element separately; measured
    1.3-1.5x slower)."""
    shape = t.shape
    tf = t.reshape(-1)
    total = tf.shape[0]
    man = spline.manifold
    if total <= block:
        out = _query_values(spline, tf)
    elif isinstance(man, SO3):  # (R^d: a coordinate needs only its own inputs; stack inside)
        sup = SUPER * block
        if total <= sup:
            out = _assemble(man, _columns_blocked(spline, tf, block))
        else:
            spec = jax.eval_shape(lambda x: _query_values(spline, x), tf[:1])
            spec = jax.ShapeDtypeStruct((total, *spec.shape[1:]), spec.dtype)
            out = _blocked(
                lambda start, size: _assemble(man, _columns_blocked(
                    spline, jax.lax.dynamic_slice_in_dim(tf, start, size), block)),
                total, sup, _zeros(spec),
            )
    else:
        spec = jax.eval_shape(lambda x: _query_values(spline, x), tf[:1])
        spec = jax.tree.map(lambda s: jax.ShapeDtypeStruct((total, *s.shape[1:]), s.dtype), spec)
        out = _blocked(
            lambda start, size: _query_values(
                spline, jax.lax.dynamic_slice_in_dim(tf, start, size)
            ),
            total, block, _zeros(spec),
        )
    return jax.tree.map(lambda x: x.reshape(*shape, *x.shape[1:]), out)


@functools.partial(jax.jit, static_argnums=2)
def _jit_fast_value(spline, t, block):
    return fast_value(spline, t, block)


def fast_evaluate(spline, t):
    """Points s(t), the values of ``spline(t)``, by the structure-of-arrays kernels.

    Args:
      spline: a :class:`~jaxspline.Spline` (any manifold; R^d and SO3 have kernels, others
        use the generic engine).
      t: query times, any shape.

    Returns:
      ``(*t.shape, *point_shape)``, equal to ``spline(t)`` up to rounding (SO3 with matrix
      points: computed in quaternions, see the module docstring). Queries are processed in
      blocks of :data:`BLOCK`, so the memory beyond the output is bounded.

    >>> import jax.numpy as jnp, jaxspline as js
    >>> s = js.interpolate(jnp.array([0., 1., 3.]), jnp.array([[0., 0.], [1., 1.], [2., 0.]]),
    ...                    jnp.array([[1., 0.], [1., 0.], [0., -1.]]), m=2)
    >>> t = jnp.linspace(0.0, 3.0, 7)
    >>> bool(jnp.allclose(js.fast_evaluate(s, t), s(t), rtol=0, atol=1e-6))
    True
    """
    return _jit_fast_value(spline, jnp.asarray(t, dtype=spline.dtype), BLOCK)


def evaluate_chunked(spline, t, chunk: int = 65536):
    """``spline(t)`` in bounded memory: blocks of ``chunk`` queries, written in place.

    The temporaries are O(chunk) (the gathered frames and intermediate columns of one block),
    so the peak memory is the output plus the queries plus O(chunk), whatever ``t.size`` is
    (benchmarks: 10^7 points). :func:`fast_evaluate` is this with ``chunk = BLOCK``.

    Returns:
      ``(*t.shape, *point_shape)``, equal to ``spline(t)`` up to rounding.

    >>> import jax.numpy as jnp, jaxspline as js
    >>> s = js.interpolate(jnp.array([0., 1., 3.]), jnp.array([[0.], [1.], [2.]]),
    ...                    jnp.array([[1.], [1.], [0.]]), m=2)
    >>> t = jnp.linspace(0.0, 3.0, 10)
    >>> bool(jnp.allclose(js.evaluate_chunked(s, t, chunk=4), s(t), rtol=0, atol=1e-6))
    True
    """
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise ValueError(f"`chunk` must be an integer >= 1 (static); got {chunk!r}")
    return _jit_fast_value(spline, jnp.asarray(t, dtype=spline.dtype), chunk)


# --- uniform grids ---
def _check_num(num):
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise ValueError(f"`num_per_segment` must be an integer >= 1 (static); got {num!r}")
    return num


def _grid_tau(num, dtype):
    return jnp.arange(num, dtype=dtype) / num


def uniform_times(spline, num_per_segment: int, endpoint: bool = True):
    """The times sampled by :func:`sample_uniform`: t_i + (j / M) h_i for every segment i and
    j = 0..M−1 (M = ``num_per_segment``), segment by segment, then t_{n−1} if ``endpoint``.
    Shape ``((n − 1) M + endpoint,)``."""
    times = spline.times
    h = times[1:] - times[:-1]
    tau = _grid_tau(_check_num(num_per_segment), spline.dtype)
    grid = (times[:-1, None] + tau[None, :] * h[:, None]).reshape(-1)
    return jnp.concatenate([grid, times[-1:]]) if endpoint else grid


def _rows_columns(spline, start, rows, tau):
    """Kernel manifolds: the output columns ``(rows · M,)`` on segments start..start+rows−1.

    Flat (rows · M,) columns, not (rows, 1) against (1, M): with 2-D broadcasts XLA's CPU
    fusion recomputes the transcendental parts per consumer (measured 15-30x slower for SO3
    with 40 rows per block)."""
    man, phi = spline.manifold, spline.smoothing
    num = tau.shape[0]
    cut = lambda x, off: jax.lax.dynamic_slice_in_dim(x, start + off, rows)  # noqa: E731
    flat = lambda x: jnp.broadcast_to(x[:, None], (rows, num)).reshape(-1)  # noqa: E731
    h = cut(spline.times, 1) - cut(spline.times, 0)
    pts, ders = _soa_frames(spline)
    col = lambda c, off: flat(cut(c, off))  # noqa: E731
    return _kernel(man)(
        man, phi,
        [col(c, 0) for c in pts], tuple([col(c, 0) for c in d] for d in ders),
        [col(c, 1) for c in pts], tuple([col(c, 1) for c in d] for d in ders),
        flat(h), jnp.broadcast_to(tau[None, :], (rows, num)).reshape(-1),
    )


def _rows_values(spline, start, rows, tau):
    """Values on segments start..start+rows−1 at the shared grid ``tau`` (M,), flattened to
    ``(rows · M, *point_shape)``; ``rows`` static, ``start`` may be traced."""
    man, phi = spline.manifold, spline.smoothing
    num = tau.shape[0]
    times = spline.times
    cut = lambda x, off: jax.lax.dynamic_slice_in_dim(x, start + off, rows)  # noqa: E731
    h = cut(times, 1) - cut(times, 0)
    if isinstance(man, Euclidean):
        # Rows (rows, 1, d) against τ (1, M, 1): one broadcast loop writing (rows, M, d)
        # directly (measured faster than columns plus a stack, which interleaves).
        row = lambda x, off: cut(x, off)[:, None, :]  # noqa: E731
        tt = tau[None, :, None]
        hh = h[:, None, None]
        left = man.component(row(spline.points, 0),
                             tuple(row(d, 0) for d in spline.derivatives), tt * hh)
        right = man.component(row(spline.points, 1),
                              tuple(row(d, 1) for d in spline.derivatives), (tt - 1.0) * hh)
        grid = man.geodesic(left, right, phi(tt))
        return grid.reshape(rows * num, grid.shape[-1])
    if has_kernel(man):
        return _assemble(man, _rows_columns(spline, start, rows, tau))  # (rows · M, ...)

    def segment(p0, d0, p1, d1, hh):
        return jax.vmap(lambda tt: segment_point(man, phi, p0, d0, p1, d1, hh, tt))(tau)

    first = lambda x: cut(x, 0)  # noqa: E731
    second = lambda x: cut(x, 1)  # noqa: E731
    grid = jax.vmap(segment)(
        jax.tree.map(first, spline.points),
        tuple(jax.tree.map(first, d) for d in spline.derivatives),
        jax.tree.map(second, spline.points),
        tuple(jax.tree.map(second, d) for d in spline.derivatives),
        h,
    )
    return jax.tree.map(lambda x: x.reshape(rows * num, *x.shape[2:]), grid)


def _grid_spec(spline, num, endpoint):
    """Shapes and dtypes of the :func:`sample_uniform` output (points are shaped like the
    knot points, in the spline's dtype)."""
    total = (spline.times.shape[0] - 1) * num + int(endpoint)
    return jax.tree.map(
        lambda x: jax.ShapeDtypeStruct((total, *x.shape[1:]), spline.dtype), spline.points
    )


def sample_value(spline, num_per_segment: int, endpoint: bool = True, block: int = BLOCK,
                 out=None):
    """:func:`sample_uniform` without its own jit (traceable); ``out`` (optional) is the
    buffer written in place (under a jit that donates it)."""
    num = _check_num(num_per_segment)
    nseg = spline.times.shape[0] - 1
    tau = _grid_tau(num, spline.dtype)
    # R^d: the whole grid is one broadcast fusion (no intermediates), so no blocking.
    rows = nseg if isinstance(spline.manifold, Euclidean) else max(1, min(nseg, block // num))
    total = nseg * num + int(endpoint)
    if isinstance(spline.manifold, SO3) and rows < nseg:
        # Columns of all blocks into per-component buffers, interleaved once (see fast_value).
        spec = [jax.ShapeDtypeStruct((nseg * num,), spline.dtype)] * len(
            jax.eval_shape(lambda: _rows_columns(spline, 0, 1, tau)))
        cols = _blocked(lambda start, size: _rows_columns(spline, start, size, tau),
                        nseg, rows, _zeros(spec), num)
        grid, rows = _assemble(spline.manifold, cols), nseg
    else:
        grid = None
    if rows == nseg:
        grid = _rows_values(spline, 0, nseg, tau) if grid is None else grid
        if not endpoint and out is None:
            return grid
        out = _zeros(_grid_spec(spline, num, endpoint)) if out is None else out
        out = jax.tree.map(lambda o, g: jax.lax.dynamic_update_slice_in_dim(o, g, 0, 0), out, grid)
    else:
        out = _zeros(_grid_spec(spline, num, endpoint)) if out is None else out
        out = _blocked(
            lambda start, size: _rows_values(spline, start, size, tau), nseg, rows, out, num
        )
    if endpoint:
        last = _rows_values(spline, nseg - 1, 1, jnp.ones((1,), spline.dtype))
        out = jax.tree.map(
            lambda o, x: jax.lax.dynamic_update_slice_in_dim(o, x, total - 1, 0), out, last
        )
    return out


@functools.partial(jax.jit, static_argnums=(1, 2))
def _jit_sample(spline, num, endpoint):
    return sample_value(spline, num, endpoint)


@functools.partial(jax.jit, static_argnums=(1, 2), donate_argnums=3)
def _jit_sample_into(spline, num, endpoint, out):
    return sample_value(spline, num, endpoint, out=out)


def sample_uniform(spline, num_per_segment: int, endpoint: bool = True, *, out=None):
    """The spline on a uniform grid of every segment, without knot search.

    Each segment i is sampled at τ = j / M, j = 0..M−1 (M = ``num_per_segment``), i.e. at the
    times of :func:`uniform_times`; with ``endpoint`` the last knot t_{n−1} is appended.
    The grid in τ is shared by all segments, so φ(τ) is computed once per grid point and the
    grid is a broadcast loop over (segment, τ) with no gathers (on R^d one fused loop; on
    other manifolds in blocks of whole segments, about :data:`BLOCK` points each).

    Args:
      spline: a :class:`~jaxspline.Spline`.
      num_per_segment: M >= 1 (static).
      endpoint: append s(t_{n−1}).
      out: optional buffer of the output's shape and dtype, **donated**: the samples are
        written into its memory (``out`` must not be used afterwards). For streaming, pass the
        previous result back in: a fresh output costs page faults for every call, which on
        XLA's CPU runtime is several times the cost of writing it (benchmarks/README.md).

    Returns:
      ``((n − 1) M + endpoint, *point_shape)``, equal to ``spline(uniform_times(spline, M,
      endpoint))`` up to rounding.

    >>> import jax.numpy as jnp, jaxspline as js
    >>> s = js.interpolate(jnp.array([0., 1., 3.]), jnp.array([[0.], [1.], [2.]]),
    ...                    jnp.array([[1.], [1.], [0.]]), m=2)
    >>> js.sample_uniform(s, 2).ravel().round(4).tolist()
    [0.0, 0.5, 1.0, 2.0, 2.0]
    """
    num, endpoint = _check_num(num_per_segment), bool(endpoint)
    if out is None:
        return _jit_sample(spline, num, endpoint)
    spec = _grid_spec(spline, num, endpoint)
    got = jax.tree.map(lambda x: jax.ShapeDtypeStruct(jnp.shape(x), jnp.result_type(x)), out)
    if jax.tree.structure(got) != jax.tree.structure(spec) or any(
        (a.shape, a.dtype) != (b.shape, b.dtype)
        for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(spec), strict=True)
    ):
        raise ValueError(f"sample_uniform: `out` must match the output {spec}; got {got}")
    return _jit_sample_into(spline, num, endpoint, out)
