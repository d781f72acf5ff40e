"""Knot search: the segment index of each query time, by a bucket table (exact).

``segment_index(times, t)`` returns exactly ``clip(searchsorted(times, t, side="right") − 1,
0, n − 2)``, the segment i with t_i <= t < t_{i+1} (t_{n−1} belongs to the last segment, times
outside [t_0, t_{n−1}] to the end segments), but costs O(1) per query instead of O(log n)
dependent gathers:

1. The span [t_0, t_{n−1}] is cut into B = 4 (n − 1) equal buckets, and
   ``bucket(x) = clip(floor((x − t_0) · B / (t_{n−1} − t_0)), 0, B − 1)``. In floating point
   this is a monotone (non-decreasing) function of x: a subtraction, a multiplication by a
   positive constant, ``floor`` and ``clip`` are each monotone.
2. ``table[b]`` = the number of interior knots t_1..t_{n−2} whose bucket is < b (a scatter-add
   and an exclusive cumulative sum, O(n + B)). By monotonicity, a knot in a bucket < bucket(t)
   is < t, so ``table[bucket(t)]`` never exceeds the answer (no rounding margin is needed).
3. The index is then advanced by one step where the next interior knot is <= t. When every
   bucket holds at most one knot (roughly uniform knots) that is the answer; otherwise (some
   query still has its next knot <= t: clustered knots) a ``lax.cond`` takes the exact
   ``searchsorted`` for all queries. A ``cond`` and not a ``while_loop`` because
   ``checkify`` (``js.validate`` under ``vmap``) cannot transform a batched ``while_loop``;
   under ``vmap`` (a batched predicate) the ``cond`` becomes a ``select``, so both branches
   run there.

The result is an exact integer, so ``t_i``, h_i and τ computed from it are bitwise those of
the ``searchsorted`` version. Measured on a 2-core CPU for 10^6 queries on 101 knots: about
3 ms, against 8–27 ms for ``searchsorted(method="scan_unrolled")`` (the O(log n) dependent
gathers) and ~1 s for ``method="sort"``. Why a table and not ``searchsorted`` for it: XLA's
CPU fusion fuses the tail of a ``searchsorted`` over the bucket starts into the consumer
gather, recomputing it per query; a scatter-add/cumsum table is materialised once.

Knot times carry no gradient through the index (it is an integer), as with ``searchsorted``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["segment_index", "locate", "buckets_per_segment"]

#: Buckets per segment of the lookup table (B = buckets_per_segment · (n − 1)).
buckets_per_segment = 4


def segment_index(times, t):
    """Segment index i (int32, shape of ``t``) with t_i <= t < t_{i+1}, clipped to [0, n − 2].

    Args:
      times: knot times ``(n,)``, strictly increasing, n >= 2.
      t: query times, any shape (NaN queries get some index in range).

    Equals ``jnp.clip(jnp.searchsorted(times, t, side="right") - 1, 0, n - 2)`` exactly.

    Examples:
        >>> import jax.numpy as jnp
        >>> segment_index(jnp.array([0.0, 1.0, 3.0]), jnp.array([-1.0, 0.0, 0.5, 1.0, 3.0, 9.0]))
        Array([0, 0, 0, 1, 1, 1], dtype=int32)
    """
    times = jax.lax.stop_gradient(jnp.asarray(times))
    t = jax.lax.stop_gradient(jnp.asarray(t, dtype=times.dtype))
    n = times.shape[-1]
    if n <= 2:
        return jnp.zeros(t.shape, jnp.int32)
    nb = buckets_per_segment * (n - 1)
    t0 = times[0]
    scale = nb / (times[-1] - t0)

    def bucket(x):
        b = jnp.clip(jnp.floor((x - t0) * scale), 0, nb - 1)
        return jnp.where(jnp.isnan(b), 0, b).astype(jnp.int32)

    interior = times[1:-1]
    counts = jnp.zeros((nb,), jnp.int32).at[bucket(interior)].add(1)
    table = jnp.cumsum(counts) - counts  # interior knots in buckets strictly below b
    # nxt[i] = t_{i+1} for i < n − 2; NaN at i = n − 2 stops the scan (NaN <= t is False).
    nxt = jnp.concatenate([interior, jnp.full((1,), jnp.nan, times.dtype)])

    def step(i):
        return i + (nxt[i] <= t).astype(jnp.int32)

    def exact(i):
        return jnp.clip(jnp.searchsorted(times, t, side="right") - 1, 0, n - 2).astype(i.dtype)

    i = step(table[bucket(t)])
    return jax.lax.cond(jnp.any(nxt[i] <= t), exact, lambda i: i, i)


def locate(times, t, clamp: bool = False, periodic: bool = False, count=None):
    """Segment index, local parameter τ and segment length h of query times ``t``.

    The one knot location of the library (``Spline.locate``, the evaluation layer, tests and
    benchmarks call it): i = :func:`segment_index`, τ = (t − t_i)/h_i, h_i = t_{i+1} − t_i.
    With ``clamp`` (static) the queries are first clipped to [t_0, t_end]; with ``periodic``
    (static) those outside are wrapped into it (t_0 + (t − t_0) mod (t_end − t_0); queries
    inside are used as they are, bit for bit). A query exactly at an interior knot t_i belongs
    to segment i (τ = 0); t = t_end to the last (τ = 1).

    Args:
      times: knot times ``(n,)``.
      t: query times, any shape, in the dtype of ``times``.
      count: the number c of real knots of a padded spline (an integer scalar, may be
        traced; ``js.stack(..., pad_to=...)``), or None: all n. The knots after t_{c−1} are
        padding: t_end = t_{c−1} and the index is clipped to c − 2, so every query gets the
        segment, τ and h it has in the spline of the first c knots.

    Returns:
      ``(idx, tau, h)``, each of the shape of ``t``.
    """
    end = times[-1] if count is None else times[count - 1]
    if clamp:
        t = jnp.clip(t, times[0], end)
    if periodic:
        inside = (t >= times[0]) & (t <= end)
        wrapped = times[0] + jnp.mod(t - times[0], end - times[0])
        t = jnp.where(inside, t, wrapped)
    idx = segment_index(times, t)
    if count is not None:
        idx = jnp.minimum(idx, count - 2)
    t0 = times[idx]
    h = times[idx + 1] - t0
    return idx, (t - t0) / h, h
