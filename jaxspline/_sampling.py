"""Evaluating a spline at many times for files and figures: points and the derivatives the
frame files store, in chunks of one compiled program (with progress on stderr)."""

from __future__ import annotations

import sys
import time

__all__ = ["sample_spline", "CHUNK"]

#: Samples evaluated per compiled call; longer runs are chunked and report progress.
CHUNK = 1 << 16


def _progress(message: str) -> None:
    print(f"jaxspline: {message}", file=sys.stderr, flush=True)


def _evaluate_chunk(spline, t, order):
    """(points, derivatives of orders 1..order) at times t, in one jitted program."""
    from .manifolds import Euclidean, Sphere

    man = spline.manifold
    out = [spline(t)]
    if order == 0:
        return tuple(out)
    if isinstance(man, Euclidean):
        out += [spline.derivative(t, j) for j in range(1, order + 1)]
    elif isinstance(man, Sphere) and man.convention == "covariant":  # its frame convention
        out += [spline.covariant_derivative(t, j) for j in range(1, order + 1)]
    else:  # the frame convention: ξ, ξ', ξ'', ... (one jet); ambient derivatives on spheres
        out += spline.velocity_jet(t, order - 1)
    return tuple(out)


_JIT_EVALUATE = None


def _jit_evaluate():
    global _JIT_EVALUATE
    if _JIT_EVALUATE is None:
        from ._compile import jit

        _JIT_EVALUATE = jit(_evaluate_chunk, static_argnums=2)
    return _JIT_EVALUATE


def sample_spline(spline, times, order: int = 0, progress: bool = True):
    """Evaluate points and derivatives of orders 1..``order`` at ``times`` (numpy, (N,)).

    Runs in chunks of :data:`CHUNK` samples (one compiled program, the last chunk padded),
    reporting progress on stderr when there is more than one chunk. Returns ``(points,
    [derivative_1, ...])`` as numpy arrays (tuples on products) with leading axis N.
    """
    import jax
    import jax.numpy as jnp
    import numpy as np

    fn = _jit_evaluate()
    n = len(times)
    if n <= CHUNK:
        out = fn(spline, jnp.asarray(times), order)
        out = jax.tree.map(np.asarray, out)
        return out[0], list(out[1:])
    chunks = -(-n // CHUNK)
    padded = np.full(chunks * CHUNK, times[-1])
    padded[:n] = times
    parts = []
    start = time.perf_counter()
    for c in range(chunks):
        out = fn(spline, jnp.asarray(padded[c * CHUNK : (c + 1) * CHUNK]), order)
        parts.append(jax.tree.map(np.asarray, out))
        if progress:
            done = min(n, (c + 1) * CHUNK)
            _progress(f"sample: {done}/{n} points ({time.perf_counter() - start:.1f} s)")
    out = jax.tree.map(lambda *xs: np.concatenate(xs)[:n], *parts)
    return out[0], list(out[1:])
