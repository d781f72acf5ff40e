"""Batched generation: 10^4 SE3 trajectories x 10^3 samples, float32 and float64, points/s;
and the same batch through ``js.shard_batch`` (all devices of this machine).

Each trajectory is an 11-knot C^2 (m = 2) SE3 spline (random poses and twists), sampled
at 100 points per segment by ``js.sample_uniform`` (no endpoint: 1000 samples). SE3 has no
structure-of-arrays kernel yet, so this runs the generic engine (``vmap`` of the single-point
SE3 exp/log). The trajectories are generated ``chunk`` at a time (a ``lax.map`` over
trajectories inside one jitted call per chunk), and each chunk's (chunk, 1000, 4, 4) output
is dropped after it is ready, as a streaming consumer would.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxspline as js
from jaxspline import _fast
from jaxspline.manifolds import SE3

from ._common import Config, Row, block

SAMPLES_PER_SEGMENT = 100
KNOTS = 11


def _batch(rng, count, dtype):
    man = SE3()
    times = np.cumsum(rng.uniform(0.5, 1.5, (count, KNOTS)), axis=1)
    pts = np.asarray(man.random_point(jax.random.key(int(rng.integers(1 << 30))), (count, KNOTS)))
    vel = 0.5 * rng.normal(size=(count, KNOTS, 6))
    make = jax.jit(jax.vmap(lambda t, p, v: js.interpolate(t, p, v, m=2, manifold=man)))
    return make(*(jnp.asarray(x, dtype) for x in (times, pts, vel)))


def _sample_one(spline):
    return _fast.sample_value(spline, SAMPLES_PER_SEGMENT, False)


_sample_chunk = jax.jit(lambda b: jax.lax.map(_sample_one, b))


def run(cfg: Config) -> list[Row]:
    rng = np.random.default_rng(6)
    trajectories = cfg.size(10_000, 40)
    chunk = cfg.size(500, 20)
    per_traj = (KNOTS - 1) * SAMPLES_PER_SEGMENT
    rows = []
    for dtype in (jnp.float64,) if cfg.smoke else (jnp.float64, jnp.float32):
        batch = _batch(rng, chunk, dtype)  # one chunk of data, generated repeatedly
        block(_sample_chunk(batch))  # compile
        reps = 1 if not cfg.smoke else 2
        best = np.inf
        for _ in range(reps):
            t0 = time.perf_counter()
            for _ in range(trajectories // chunk):
                block(_sample_chunk(batch))
            best = min(best, time.perf_counter() - t0)
        points = trajectories * per_traj
        rows.append(
            Row(
                topic="batched SE3 generation",
                name=f"SE3 m=2, {jnp.dtype(dtype).name}",
                n=points,
                ours=points / best,
                unit="pts/s",
                note=f"{trajectories} trajectories x {per_traj} samples, {chunk} per call; "
                f"{best:.3g} s total",
                extra={"seconds": best, "trajectories": trajectories, "chunk": chunk},
            )
        )
    # The same work through shard_batch (one chunk), checked against the single-device result.
    batch = _batch(rng, chunk, jnp.float64)
    single = np.asarray(_sample_chunk(batch))
    sharded = np.asarray(js.shard_batch(_sample_one, batch))
    diff = float(np.max(np.abs(sharded - single)))
    assert diff <= 1e-12, diff  # vmap per device vs lax.map: equal up to rounding
    block(js.shard_batch(_sample_one, batch))
    t0 = time.perf_counter()
    block(js.shard_batch(_sample_one, batch))
    sec = time.perf_counter() - t0
    t0 = time.perf_counter()
    block(_sample_chunk(batch))
    sec_single = time.perf_counter() - t0
    rows.append(
        Row(
            topic="batched SE3 generation",
            name=f"js.shard_batch over {jax.device_count()} device(s), float64",
            n=chunk * per_traj,
            ours=sec,
            base=sec_single,
            baseline="lax.map on one device",
            note=f"max |sharded − single-device| = {diff:.1g}",
            extra={"devices": jax.device_count(), "max_abs_diff": diff},
        )
    )
    return rows
