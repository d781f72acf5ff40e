"""Ragged batches (issue 17, item 3): 10^4 R^3 trajectories of 5–50 waypoints (uniformly
drawn), built with ``js.interpolate`` and padded into one batch by ``js.stack`` (to 50 knots),
then generated (``js.sample_uniform``, 20 samples per segment, as one ``jax.vmap``) and tuned
(``js.tune(s, "acceleration", free=("velocities", "times"), steps=20)`` as one ``jax.vmap``),
each in one call, first call (compile included) and second call.

Baselines, side by side: the same work as a Python loop over the unpadded splines (each knot
count compiles its own program: 46 of them). Generation loops over all the trajectories. The
tuning loop runs twice over the first 500 trajectories (they cover every knot count, so all
its compiles): the whole loop is estimated as the first pass (compiles and runs) plus the
second pass's time per trajectory for the remaining ones (stated in the row). A few tuned
trajectories are checked against their own unpadded tune (relative 1e-8 in the final
objective).
"""

from __future__ import annotations

import time

import jax
import numpy as np

import jaxspline as js

from ._common import Config, Row, block

SAMPLES = 20
STEPS = 20
LOW, HIGH = 5, 50


def _splines(rng, count):
    out = []
    for n in rng.integers(LOW, HIGH + 1, count):
        t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 1.5, n - 1))])
        out.append(js.interpolate(t, rng.normal(size=(n, 3)), np.zeros((n, 3)), m=2))
    return out


def _sample(spline):
    return js.sample_uniform(spline, SAMPLES)


def _tune(spline):
    tuned, history = js.tune(spline, "acceleration", steps=STEPS)
    return history.loss[-1]


def _timed(fn, *args):
    t0 = time.perf_counter()
    block(fn(*args))
    return time.perf_counter() - t0


def run(cfg: Config) -> list[Row]:
    rng = np.random.default_rng(17)
    count = cfg.size(10_000, 12)
    loop = cfg.size(500, 4)
    t0 = time.perf_counter()
    splines = _splines(rng, count)
    built = time.perf_counter() - t0
    t0 = time.perf_counter()
    batch = js.stack(splines, pad_to=HIGH)
    block(batch.times)
    stacked = time.perf_counter() - t0
    real = int(np.sum(np.asarray(batch.count)))
    rows = [
        Row(
            topic="ragged batches",
            name=f"build: {count} x js.interpolate + js.stack(pad_to={HIGH})",
            n=real,
            ours=built + stacked,
            note=f"{real} knots in all; js.stack {stacked:.3g} s of it, first builds included",
            extra={"interpolate_s": built, "stack_s": stacked, "trajectories": count},
        )
    ]

    generate = jax.jit(jax.vmap(_sample))
    first = _timed(generate, batch)
    second = _timed(generate, batch)
    t0 = time.perf_counter()
    for s in splines:
        block(_sample(s))
    looped = time.perf_counter() - t0
    points = (real - count) * SAMPLES + count
    rows.append(
        Row(
            topic="ragged batches",
            name=f"generate: vmap of js.sample_uniform (M={SAMPLES}), first call",
            n=points,
            ours=first,
            base=looped,
            baseline="loop over the unpadded splines",
            note=f"second call {second:.3g} s; {count} trajectories, one program",
            extra={"second_s": second},
        )
    )

    tune = jax.jit(jax.vmap(_tune))
    first = _timed(tune, batch)
    t0 = time.perf_counter()
    losses = block(tune(batch))
    second = time.perf_counter() - t0
    # The loop: a first pass over `loop` trajectories (compiles for their knot counts, then
    # runs) and a second pass (runs only); the whole loop is estimated as the first pass plus
    # the second pass's time per trajectory for the other count − loop trajectories.
    t0 = time.perf_counter()
    own = [float(block(_tune(s))) for s in splines[:loop]]
    compiled = time.perf_counter() - t0
    t0 = time.perf_counter()
    for s in splines[:loop]:
        block(_tune(s))
    per_run = (time.perf_counter() - t0) / loop
    looped = compiled + per_run * (count - loop)
    diff = max(abs(float(losses[i]) - own[i]) / abs(own[i]) for i in range(min(loop, 20)))
    assert diff <= 1e-8, diff
    rows.append(
        Row(
            topic="ragged batches",
            name=f"tune: vmap of js.tune(acceleration, steps={STEPS}), first call",
            n=count,
            ours=first,
            base=looped,
            baseline=f"loop of js.tune (estimated from {loop})",
            note=f"second call {second:.3g} s; loop: {compiled:.3g} s for the first {loop} "
            f"(compiles included), then {per_run * 1e3:.3g} ms each; max rel. diff to the "
            f"unpadded tunes {diff:.1g}",
            extra={
                "second_s": second,
                "loop_first_pass_s": compiled,
                "loop_per_run_s": per_run,
                "max_rel_diff": diff,
            },
        )
    )
    return rows
