"""Scale-out: evaluate (or tune) a batch of splines sharded across all devices.

A batch of splines is one :class:`~jaxspline.Spline` whose array leaves carry a leading
batch axis (``jax.vmap`` of :func:`~jaxspline.interpolate`, or :func:`stack`). The splines
are independent, so the batch axis is split across a 1-D device mesh with ``jax.shard_map``:
every device runs ``jax.vmap(fn)`` on its own slice, with no communication, and the results
are the per-spline results of the single-device ``jax.vmap(fn)`` (tests/test_sharding.py
checks this on 4 simulated CPU devices: bitwise for evaluation; for ``js.tune`` to ~1e-14,
because XLA vectorises the objective's reductions differently for another per-device batch
size, and L-BFGS carries those last-bit differences along).

Multi-host use (several processes, each with its own devices)::

    import jax
    jax.distributed.initialize()          # on every host, first; the coordinator address,
                                          # process count and id come from the environment
                                          # (SLURM, Cloud TPU, ...) or as arguments
    import jaxspline as js
    batch = js.stack(make_my_splines())   # every process builds the SAME full batch
    out = js.shard_batch(lambda s, t: s(t), batch, t)   # a global array over all hosts
    from jax.experimental import multihost_utils
    local = multihost_utils.process_allgather(out)      # the full result on every host

``jax.devices()`` then lists the devices of all hosts, the default mesh spans them, and each
process feeds only the slices that its own devices hold (``jax.make_array_from_callback``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ._compile import jit
from ._spline import Spline, _is_concrete, pad_frames
from ._typing import Data, Tree

__all__ = ["shard_batch", "shard_evaluate", "batch_mesh", "stack"]

_AXIS = "batch"


def stack(splines: Iterable[Spline], pad_to: int | None = None) -> Spline:
    """A batch of splines: one :class:`~jaxspline.Spline` whose array leaves carry a leading
    batch axis, for ``jax.vmap`` (evaluation, objectives, :func:`~jaxspline.tune`) and
    :func:`shard_batch`.

    The splines share the manifold, m, k, the extrapolation policy and the smoothing
    function's shapes. With the same number of knots and ``pad_to=None`` the leaves are
    stacked as they are. Otherwise (a *ragged* batch) every spline is padded to ``pad_to``
    knots (default: the largest knot count): after its last real knot t_end come copies of its
    last frame at t_end + h, t_end + 2h, ... (h its last segment's length), and ``count``
    records its real knot count (``Spline.count``). The padding changes nothing: evaluation,
    the extrapolation policy (applied at the real t_end), derivatives, the objectives and
    ``tune`` of a padded spline are those of the spline of its real knots (to rounding;
    tests/test_ragged.py), and every batch of the same ``pad_to`` and shapes runs one compiled
    program. Batch element i is ``jax.tree.map(lambda x: x[i], batch)``;
    ``Spline.unpad`` drops its padding.

    Args:
      splines: the splines (padded ones are first cut back to their real knots).
      pad_to: the knot count of the padded batch (an int >= every spline's real knot count),
        or None. Give it to pad even a batch of equal counts, so that batches of different
        compositions share one compilation.

    Examples:
        >>> import jax, jax.numpy as jnp, jaxspline as js
        >>> line = js.interpolate(jnp.array([0.0, 2.0]), jnp.array([[0.0, 0.0], [2.0, 0.0]]),
        ...                       jnp.array([[1.0, 0.0], [1.0, 0.0]]), m=2)   # s(t) = (t, 0)
        >>> batch = js.stack([line, line])
        >>> batch.times.shape, jax.vmap(lambda s: s(jnp.array([1.0])))(batch).shape
        ((2, 2), (2, 1, 2))
        >>> bend = js.interpolate([0.0, 1.0, 2.0], [[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]],
        ...                       [[1.0, 0.0]] * 3, m=2)
        >>> ragged = js.stack([line, bend])            # line padded to 3 knots
        >>> ragged.count.tolist(), jax.vmap(js.total_time)(ragged).tolist()
        ([2, 3], [2.0, 2.0])
    """
    splines = list(splines)
    if not splines:
        raise ValueError("stack: need at least one spline")
    first = splines[0]
    for s in splines:
        if not isinstance(s, Spline):
            raise ValueError(f"stack: every element must be a jaxspline Spline; got {type(s)!r}")
        if (s.manifold, s.m, s.k, s.extrapolate) != (
            first.manifold,
            first.m,
            first.k,
            first.extrapolate,
        ):
            raise ValueError(
                "stack: the splines must share manifold, m, k and extrapolate; got "
                f"{first!r} and {s!r}"
            )
    if pad_to is not None and (
        isinstance(pad_to, bool) or not isinstance(pad_to, (int, np.integer))
    ):
        raise ValueError(f"stack: `pad_to` must be None or an integer; got {pad_to!r}")
    if pad_to is None and all(s.count is None and s.num_knots == first.num_knots for s in splines):
        return jax.tree.map(_stack_leaves, *splines)
    for s in splines:
        if s.times.ndim != 1:
            raise ValueError(
                "stack: padding needs single splines (times of shape (n,)); got a batch with "
                f"times of shape {s.times.shape} (batches of equal shapes stack without pad_to)"
            )
    splines = [s.unpad() for s in splines]
    counts = [s.num_knots for s in splines]
    n = max(counts) if pad_to is None else int(pad_to)
    if n < max(counts):
        raise ValueError(f"stack: `pad_to`={pad_to} is below the largest knot count, {max(counts)}")
    batch = jax.tree.map(_stack_leaves, *[pad_frames(s, n) for s in splines])
    return batch.replace(count=jnp.asarray(counts, jnp.int32))


def _stack_leaves(*leaves):
    """One leaf of the batch: stacked in numpy when concrete (one transfer for the whole
    batch, not one per spline), else ``jnp.stack``."""
    if _is_concrete(leaves):
        return jnp.asarray(np.stack([np.asarray(x) for x in leaves]))
    return jnp.stack(leaves)


def batch_mesh(devices: Sequence[jax.Device] | None = None) -> Mesh:
    """A 1-D mesh with axis ``"batch"`` over ``devices`` (default: all, ``jax.devices()``).

    Examples:
        >>> import jaxspline as js
        >>> js.batch_mesh().axis_names
        ('batch',)
    """
    devices = jax.devices() if devices is None else list(devices)
    return Mesh(np.asarray(devices), (_AXIS,))


def _batch_size(batch) -> int:
    leaves = jax.tree.leaves(batch)
    if not leaves:
        raise ValueError("shard_batch: `batch` has no array leaves")
    sizes = {int(np.shape(x)[0]) if np.ndim(x) else -1 for x in leaves}
    if len(sizes) != 1 or -1 in sizes:
        raise ValueError(
            f"shard_batch: every leaf of `batch` needs the same leading batch axis; got {sizes}"
        )
    return sizes.pop()


def _place(x, sharding):
    """A global array from a host-complete value ``x`` (every process holds all of it)."""
    host = np.asarray(x)
    return jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])


@functools.lru_cache(maxsize=64)
def _compiled(fn, mesh, num_args):
    batch_spec = PartitionSpec(_AXIS)

    def local(b, *args):
        return jax.vmap(lambda s: fn(s, *args))(b)

    mapped = jax.shard_map(
        local,
        mesh=mesh,
        in_specs=(batch_spec, *([PartitionSpec()] * num_args)),
        out_specs=batch_spec,
        # Per-device programs are independent; loops whose carries start unbatched (the
        # tune loops) would otherwise need pcast annotations.
        check_vma=False,
    )
    return jit(mapped)


def shard_batch(
    fn: Callable[..., Tree], batch: Tree, *args: Tree, mesh: Mesh | None = None
) -> Tree:
    """``jax.vmap(fn)(batch, *args)`` (``args`` shared by all), sharded over the devices.

    Args:
      fn: ``fn(spline, *args) -> pytree`` for ONE spline, e.g. ``lambda s, t: s(t)`` or
        ``lambda s: js.tune(s, "acceleration", steps=50)``. Reused compilations are keyed on
        the function object: pass the same object to avoid recompiling.
      batch: a pytree (typically a batched Spline) whose array leaves share a leading batch
        axis of size B. B need not divide the device count: the batch is padded with copies
        of its last element, and the padding is dropped from the result.
      *args: arrays passed unchanged to every call (replicated on every device).
      mesh: a 1-D mesh with axis ``"batch"`` (default :func:`batch_mesh`, all devices).

    Returns:
      The pytree of ``jax.vmap(fn)``, leading axis B, sharded over the mesh.

    Examples:
        >>> import jax.numpy as jnp, jaxspline as js
        >>> line = js.interpolate(jnp.array([0.0, 2.0]), jnp.array([[0.0, 0.0], [2.0, 0.0]]),
        ...                       jnp.array([[1.0, 0.0], [1.0, 0.0]]), m=2)   # s(t) = (t, 0)
        >>> out = js.shard_batch(lambda s, t: s(t), js.stack([line, line]), jnp.array([0.5]))
        >>> out.shape, out[0].tolist()
        ((2, 1, 2), [[0.5, 0.0]])
    """
    mesh = batch_mesh() if mesh is None else mesh
    if _AXIS not in mesh.axis_names:
        raise ValueError(f"shard_batch: `mesh` needs an axis named {_AXIS!r}")
    size = _batch_size(batch)
    ndev = mesh.shape[_AXIS]
    pad = (-size) % ndev

    def padded(x):
        x = np.asarray(x)
        return np.concatenate([x, np.repeat(x[-1:], pad, axis=0)]) if pad else x

    shard = NamedSharding(mesh, PartitionSpec(_AXIS))
    replicate = NamedSharding(mesh, PartitionSpec())
    batch = jax.tree.map(lambda x: _place(padded(x), shard), batch)
    args = tuple(jax.tree.map(lambda x: _place(x, replicate), a) for a in args)
    out = _compiled(fn, mesh, len(args))(batch, *args)
    return jax.tree.map(lambda x: x[:size], out) if pad else out


def _evaluate(spline, t):
    return spline(t)


def shard_evaluate(batch: Spline, t: Data, mesh: Mesh | None = None) -> Tree:
    """Every spline of ``batch`` at the times ``t`` (shared), sharded over the devices:
    ``(B, *t.shape, *point_shape)``, the values of ``jax.vmap(lambda s: s(t))(batch)``.

    Examples:
        >>> import jax.numpy as jnp, jaxspline as js
        >>> splines = [js.interpolate(jnp.array([0., 1.]), jnp.array([[0.], [c]]), m=1)
        ...            for c in (1.0, 2.0, 3.0)]
        >>> js.shard_evaluate(js.stack(splines), jnp.array([0.5])).ravel().tolist()
        [0.5, 1.0, 1.5]
    """
    return shard_batch(_evaluate, batch, jnp.asarray(t), mesh=mesh)
