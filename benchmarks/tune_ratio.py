"""Acceleration energy of tuned two-step splines relative to the natural cubic spline, and the
time to tune batches of problems.

Part 1. For m = 1..4, on fixed-seed random planar problems (n = 6 knots, times spaced
uniform(0.5, 1.5), standard-normal points), the acceleration energy ∫‖s''‖² divided by that of
``scipy.interpolate.CubicSpline(bc_type='natural')`` through the same points at the *original*
times (the minimiser over C² interpolants with those times), for:

  * the initial spline (velocities from central differences),
  * all velocities tuned (ends included; points and times fixed),
  * velocities + interior knot times tuned (ends of the time interval fixed),
  * velocities + times + learned φ (degree 2).

With the times free, the energy can go below the bound at the original times, so the last two
rows also give the ratio to the natural cubic at the *tuned* times (always >= 1).

Part 2. Wall time of one ``jax.jit(jax.vmap(tune))`` call (acceleration, all velocities free,
at most 50 steps, m = 2, standard-normal initial velocities) for 1, 100 and 1000 problems:
first call (compile + run) and a second call.

Note: for m = 2 the initial velocities of Part 1 (``np.gradient``: three-point estimates,
chord slopes at the ends) are already the acceleration-optimal ones (gradient ~1e-13), so the
"velocities" row of m = 2 equals "initial" and takes 0 steps.

Run:  python benchmarks/tune_ratio.py
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.interpolate import CubicSpline

import jaxspline as js

jax.config.update("jax_enable_x64", True)

N, D, SEEDS = 6, 2, 8


def problem(seed, m, random_velocities=False):
    rng = np.random.default_rng(seed)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 1.5, N - 1))])
    points = rng.normal(size=(N, D))
    vel = np.gradient(points, times, axis=0)
    if random_velocities:
        vel = rng.normal(size=(N, D))
    return js.interpolate(jnp.asarray(times), jnp.asarray(points), jnp.asarray(vel), m=m)


def natural_energy(times, points):
    cs = CubicSpline(times, points, bc_type="natural")
    x, w = np.polynomial.legendre.leggauss(2)
    total = 0.0
    for a, b in zip(times[:-1], times[1:], strict=True):
        t = a + (b - a) * (x + 1) / 2
        total += (b - a) / 2 * np.sum(w[:, None] * cs(t, 2) ** 2)
    return total


def stack(splines):
    return jax.tree.map(lambda *x: jnp.stack(x), *splines)


def tuner(free):
    def run(s):
        return js.tune(s, "acceleration", free=free, steps=100, free_end_velocities=True)

    return jax.jit(jax.vmap(run))


TUNERS = {
    "velocities": tuner(("velocities",)),
    "velocities + times": tuner(("velocities", "times")),
    "velocities + times + phi": tuner(("velocities", "times", "smoothing")),
}


def part1():
    print(
        "Part 1: acceleration energy / natural cubic (original times); mean [min, max] over "
        f"{SEEDS} seeds; in parentheses: / natural cubic at the tuned times"
    )
    print(f"{'m':>2}  {'configuration':<26} {'ratio':>26} {'(tuned-time bound)':>20}")
    for m in range(1, 5):
        problems = [problem(seed, m) for seed in range(SEEDS)]
        bounds = np.array(
            [natural_energy(np.asarray(s.times), np.asarray(s.points)) for s in problems]
        )
        initial = np.array([float(js.energy(s, 2)) for s in problems])
        r = initial / bounds
        print(f"{m:>2}  {'initial':<26} {r.mean():>9.4f} [{r.min():.4f}, {r.max():.4f}]")
        batched = stack(problems)
        for name, run in TUNERS.items():
            tuned, hist = run(batched)
            energy = np.asarray(hist.loss[:, -1])
            r = energy / bounds
            extra = ""
            if "times" in name:
                tb = np.array(
                    [
                        natural_energy(np.asarray(tuned.times[i]), np.asarray(s.points))
                        for i, s in enumerate(problems)
                    ]
                )
                r2 = energy / tb
                extra = f"({r2.mean():.4f} [{r2.min():.4f}, {r2.max():.4f}])"
            conv = int(np.sum(np.asarray(hist.converged)))
            print(
                f"{m:>2}  {name:<26} {r.mean():>9.4f} [{r.min():.4f}, {r.max():.4f}]"
                f" {extra:>20}  converged {conv}/{SEEDS}"
            )


def part2():
    print("\nPart 2: one jit(vmap(tune)) call, m = 2, all velocities free, 50 steps")
    run = jax.jit(
        jax.vmap(
            lambda s: js.tune(
                s, "acceleration", free="velocities", steps=50, free_end_velocities=True
            )
        )
    )
    print(
        f"{'problems':>9} {'first call s':>13} {'second call s':>14} {'converged':>10} "
        f"{'mean steps':>10}"
    )
    for batch in (1, 100, 1000):
        batched = stack([problem(seed, 2, random_velocities=True) for seed in range(batch)])
        t0 = time.perf_counter()
        _, hist = run(batched)
        jax.block_until_ready(hist)
        t1 = time.perf_counter()
        _, hist = run(batched)
        jax.block_until_ready(hist)
        t2 = time.perf_counter()
        conv = int(np.sum(np.asarray(hist.converged)))
        steps = float(np.mean(np.asarray(hist.num_steps)))
        print(f"{batch:>9} {t1 - t0:>13.2f} {t2 - t1:>14.3f} {conv:>6}/{batch} {steps:>10.1f}")


if __name__ == "__main__":
    import sys

    if "--part2" not in sys.argv:
        part1()
    part2()
    print(f"\n(device: {jax.devices()[0].device_kind}, {jax.device_count()} device(s))")
