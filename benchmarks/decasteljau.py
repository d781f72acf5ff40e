"""Two-step vs the generalized de Casteljau algorithm (the paper's comparison, Section 5).

One segment between two 1-frames on R^3, SO3 (rotation matrices) and S^2, evaluated at N
values of τ by both algorithms through the *same* generic manifold methods (``jax.vmap`` over
τ of ``_two_step.segment_point`` and of ``_decasteljau.decasteljau_segment``). The control
points of de Casteljau do not depend on τ, so under ``vmap`` they are computed once per
segment; the per-point work is the (2m+1)(m+1) geodesics of the triangle against the two
component exps and one geodesic of the two-step algorithm. exp/log counts per point are
those of :func:`jaxspline._decasteljau.evaluation_counts` (control points excluded).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import jaxspline as js
from jaxspline._decasteljau import decasteljau_segment, evaluation_counts
from jaxspline._two_step import segment_point
from jaxspline.manifolds import SO3, Euclidean, Sphere

from ._common import Config, Row, median, ratio_median, side_by_side

#: Targets on SO3 (two-step speed-up over de Casteljau), from the issue.
TARGETS = {("SO3", 2): 4.0, ("SO3", 4): 10.0}


def _frames(name, rng):
    if name == "R^3":
        man = Euclidean(3)
        p0, p1 = rng.normal(size=3), rng.normal(size=3)
        v0, v1 = rng.normal(size=3), rng.normal(size=3)
    elif name == "SO3":
        man = SO3()
        q = np.asarray(man.random_point(jax.random.key(0), (2,)))
        p0, p1 = q[0], q[1]
        v0, v1 = 0.8 * rng.normal(size=3), 0.8 * rng.normal(size=3)
    else:
        man = Sphere(2)
        q = np.asarray(man.random_point(jax.random.key(1), (2,)))
        p0, p1 = q[0], q[1]
        v0 = np.cross(p0, rng.normal(size=3))
        v1 = np.cross(p1, rng.normal(size=3))
    return man, [jnp.asarray(x) for x in (p0, v0, p1, v1)]


def evaluators(man, m, jit=True):
    """(two-step, de Casteljau) functions of (p0, v0, p1, v1, h, taus), jitted by default."""
    phi = js.smoothing(m)

    def two_step(p0, v0, p1, v1, h, taus):
        return jax.vmap(lambda t: segment_point(man, phi, p0, (v0,), p1, (v1,), h, t))(taus)

    def casteljau(p0, v0, p1, v1, h, taus):
        return jax.vmap(lambda t: decasteljau_segment(man, p0, v0, p1, v1, h, m, t))(taus)

    if not jit:
        return two_step, casteljau
    return jax.jit(two_step), jax.jit(casteljau)


def run(cfg: Config) -> list[Row]:
    rng = np.random.default_rng(0)
    n = cfg.size(20_000, 256)
    if cfg.smoke:  # every code path, few compilations
        cases = [("R^3", 2), ("SO3", 1), ("S^2", 1)]
    else:
        cases = [(name, m) for name in ("R^3", "SO3", "S^2") for m in range(1, 7)]
    taus = jnp.linspace(0.0, 1.0, n)
    h = jnp.asarray(1.3)
    rows = []
    for name in dict.fromkeys(name for name, _ in cases):
        man, (p0, v0, p1, v1) = _frames(name, rng)
        for m in (m for case, m in cases if case == name):
            two, cas = evaluators(man, m)
            args = (p0, v0, p1, v1, h, taus)
            times = side_by_side(
                {"two": lambda f=two, a=args: f(*a), "cas": lambda f=cas, a=args: f(*a)},
                cfg.reps,
            )
            counts = evaluation_counts(m)
            ts, dc = counts["two_step"], counts["decasteljau"]
            rows.append(
                Row(
                    topic="two-step vs de Casteljau",
                    name=f"{name}, m={m}",
                    n=n,
                    ours=median(times["two"]),
                    base=median(times["cas"]),
                    baseline="generalized de Casteljau",
                    target=TARGETS.get((name, m)),
                    note=f"exp/log per point: {ts.exp}/{ts.log} vs {dc.exp}/{dc.log}",
                    extra={
                        "per_round_ratio": ratio_median(times["cas"], times["two"]),
                        "exp_log_two_step": [ts.exp, ts.log],
                        "exp_log_decasteljau": [dc.exp, dc.log],
                        "times_two_step": times["two"],
                        "times_decasteljau": times["cas"],
                    },
                )
            )
    return rows
