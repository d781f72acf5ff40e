"""SO3, random query times on a 101-knot spline, float64: jaxspline vs the tools a user picks.

* ``scipy.spatial.transform.RotationSpline(times, rotations)``: C^2 rotation spline (rates are
  not prescribed; they come out of its own tridiagonal solve). Evaluation only.
* ``scipy.spatial.transform.Slerp``: piecewise geodesic (C^0).
* The ``splines`` package (``splines.quaternion.CatmullRom``, C^1, natural ends), where it is
  installed: it evaluates point by point in Python, so it is timed on fewer points and the
  ratio is per point.

jaxspline: a C^2 (m = 2) two-step spline through the rotations with prescribed angular
velocities, timed through ``spline(t)`` (the column layout) with quaternion and with matrix
points, and for matrix points also through the row layout ``spline(t, layout="rows")``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial.transform import Rotation, RotationSpline, Slerp

import jaxspline as js
from jaxspline.manifolds import SO3

from ._common import Config, Row, knot_times, median, ratio_median, side_by_side


def _splines_package(quats_wxyz, times):
    try:
        import splines.quaternion as sq
    except ImportError:
        return None
    q = [sq.UnitQuaternion.from_unit_xyzw(np.roll(x, -1)) for x in quats_wxyz]
    return sq.CatmullRom(q, grid=list(times), endconditions="natural")


def run(cfg: Config) -> list[Row]:
    rng = np.random.default_rng(2)
    n_knots, n = 101, cfg.size(10**6, 10**4)
    times = knot_times(rng, n_knots)
    rot = Rotation.random(n_knots, random_state=3)
    quats = rot.as_quat(scalar_first=True)
    vel = 0.5 * rng.normal(size=(n_knots, 3))
    tq = rng.uniform(times[0], times[-1], n)
    tj = jnp.asarray(tq)
    sq = js.interpolate(times, quats, vel, m=2, manifold=SO3(representation="quaternion"))
    sm = js.interpolate(times, rot.as_matrix(), vel, m=2, manifold=SO3())
    call = jax.jit(lambda s, t: s(t))
    rows = jax.jit(lambda s, t: s(t, layout="rows"))
    rs = RotationSpline(times, rot)
    sl = Slerp(times, rot)
    fns = {
        "quat": lambda: call(sq, tj),
        "matrix_fast": lambda: call(sm, tj),
        "matrix_generic": lambda: rows(sm, tj),
        "rotspline": lambda: rs(tq),
        "slerp": lambda: sl(tq),
    }
    t = side_by_side(fns, max(3, cfg.reps // 2) if not cfg.smoke else cfg.reps)
    topic = "SO3 random queries (101 knots)"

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

    rows = [
        row("C^2 quaternion spline(t)", "quat", "rotspline", "scipy RotationSpline (C^2)", 5.0),
        row("C^2 quaternion spline(t)", "quat", "slerp", "scipy Slerp (C^0)"),
        row(
            "C^2 matrix spline(t)",
            "matrix_fast",
            "rotspline",
            "scipy RotationSpline (C^2)",
            5.0,
            note="(N, 3, 3) output",
        ),
        row(
            'C^2 matrix spline(t, layout="rows")',
            "matrix_generic",
            "rotspline",
            "scipy RotationSpline (C^2)",
            note="(N, 3, 3) output",
        ),
    ]
    cr = _splines_package(quats, times)
    if cr is not None:
        n_small = cfg.size(2000, 10)
        t_small = tq[:n_small]
        small = side_by_side({"cr": lambda: cr.evaluate(t_small)}, max(1, cfg.reps // 3))
        per_base = median(small["cr"]) / n_small
        per_ours = median(t["quat"]) / n
        rows.append(
            Row(
                topic=topic,
                name="C^2 quaternion spline(t), per point",
                n=n,
                ours=per_ours * n,
                base=per_base * n,
                baseline="splines.quaternion.CatmullRom (C^1)",
                note=f"splines timed on {n_small} points (Python loop), scaled per point",
                extra={"splines_points": n_small, "splines_times": small["cr"]},
            )
        )
    return rows
