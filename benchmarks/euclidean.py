"""R^3, random query times on a 101-knot spline, float64: jaxspline vs scipy.

* ``scipy.interpolate.CubicHermiteSpline(times, points, velocities)``: the C^1 cubic through
  the same points and velocities (a cheaper curve than a C^2 two-step spline).
* ``scipy.interpolate.BPoly.from_derivatives(times, [p, v, 0, ..., 0])``: the lowest-degree
  (2m+1) piecewise polynomial with the same C^m conditions at the knots as the two-step
  spline through 1-frames (s = p, s' = v, s^(j) = 0 for 2 <= j <= m).

jaxspline is timed through the public ``spline(t)`` (the column layout and the bucket knot
search of jaxspline/_fast.py and _knots.py). For context, the row layout
(``spline(t, layout="rows")``: frames gathered as (N, 3) rows + ``vmap`` of the single-point
engine) is timed too.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from scipy.interpolate import BPoly, CubicHermiteSpline

import jaxspline as js

from ._common import Config, Row, knot_times, median, ratio_median, side_by_side


def run(cfg: Config) -> list[Row]:
    rng = np.random.default_rng(1)
    n_knots, n = 101, cfg.size(10**6, 10**4)
    times = knot_times(rng, n_knots)
    points, vel = rng.normal(size=(n_knots, 3)), rng.normal(size=(n_knots, 3))
    tq = rng.uniform(times[0], times[-1], n)
    tj = jnp.asarray(tq)
    splines = {m: js.interpolate(times, points, vel, m=m) for m in (2, 4)}
    call = jax.jit(lambda s, t: s(t))
    generic = jax.jit(lambda s, t: s(t, layout="rows"))
    chs = CubicHermiteSpline(times, points, vel)

    def bpoly(m):
        y = np.concatenate([points[:, None], vel[:, None], np.zeros((n_knots, m - 1, 3))], 1)
        return BPoly.from_derivatives(times, y)

    bp = {m: bpoly(m) for m in (2, 4)}
    # Same curves: the BPoly is a different interpolant, but both meet the C^m conditions.
    for m in (2, 4):
        s = splines[m]
        err = np.max(np.abs(np.asarray(s(jnp.asarray(times))) - points))
        assert err < 1e-12, err
    fns = {
        "js2": lambda: call(splines[2], tj),
        "js4": lambda: call(splines[4], tj),
        "generic2": lambda: generic(splines[2], tj),
        "chs": lambda: chs(tq),
        "bp2": lambda: bp[2](tq),
        "bp4": lambda: bp[4](tq),
    }
    t = side_by_side(fns, cfg.reps)
    topic = "R^3 random queries (101 knots)"

    def row(name, ours, base, baseline, target=None, note=""):
        return Row(
            topic=topic,
            name=name,
            n=n,
            ours=median(t[ours]),
            base=median(t[base]),
            baseline=baseline,
            target=target,
            note=note,
            extra={
                "per_round_ratio": ratio_median(t[base], t[ours]),
                "times_ours": t[ours],
                "times_base": t[base],
            },
        )

    return [
        row("C^2 (m=2) spline(t)", "js2", "chs", "scipy CubicHermiteSpline (C^1)", 2.0),
        row("C^2 (m=2) spline(t)", "js2", "bp2", "scipy BPoly.from_derivatives, C^2", 10.0),
        row("C^4 (m=4) spline(t)", "js4", "bp4", "scipy BPoly.from_derivatives, C^4"),
        row(
            'C^2 spline(t, layout="rows")',
            "generic2",
            "chs",
            "scipy CubicHermiteSpline (C^1)",
            note="the row layout",
        ),
    ]
