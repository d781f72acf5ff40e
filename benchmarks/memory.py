"""Peak memory for 10^7 points: evaluation in bounded memory.

``spline(t)`` on R^3 and SO3 (quaternions) runs the structure-of-arrays kernels in blocks of
``jaxspline._fast.BLOCK`` queries written in place into the output, so its temporaries do not
grow with N. Two measurements:

* XLA's own accounting (``compiled.memory_analysis().temp_size_in_bytes``) of ``spline(t)``,
  of ``js.evaluate_chunked`` (65536 per chunk), and of the same kernel in one piece (no
  blocks) and, on R^3, of the row layout (``spline(t, layout="rows")``: row gathers + ``vmap``);
  compiled, not run.
* The resident-set increase of this process while ``spline(t)`` runs on 10^7 points
  (sampled every 2 ms), against the size of the output itself.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxspline as js
from jaxspline import _fast
from jaxspline.manifolds import SO3

from ._common import Config, PeakRSS, Row, block, knot_times


def _temp_bytes(fn, *args) -> int:
    analysis = jax.jit(fn).lower(*args).compile().memory_analysis()
    return int(analysis.temp_size_in_bytes) if analysis is not None else 0


def run(cfg: Config) -> list[Row]:
    rng = np.random.default_rng(7)
    n_knots, n = 101, cfg.size(10**7, 10**5)
    times = knot_times(rng, n_knots)
    tj = jnp.asarray(rng.uniform(times[0], times[-1], n))
    man = SO3(representation="quaternion")
    cases = {
        "R^3 m=2": js.interpolate(
            times, rng.normal(size=(n_knots, 3)), rng.normal(size=(n_knots, 3)), m=2
        ),
        "SO3 quaternion m=2": js.interpolate(
            times,
            man.random_point(jax.random.key(8), (n_knots,)),
            0.5 * rng.normal(size=(n_knots, 3)),
            m=2,
            manifold=man,
        ),
    }
    if cfg.smoke:
        cases = {k: v for k, v in cases.items() if k.startswith("R^3")}
    rows = []
    for label, spline in cases.items():
        temps = {
            "spline(t)": _temp_bytes(lambda s, t: s(t), spline, tj),
            "evaluate_chunked": _temp_bytes(lambda s, t: _fast.value(s, t, 65536), spline, tj),
            "one piece": _temp_bytes(_fast._query_values, spline, tj),
        }
        if label.startswith("R^3"):
            temps["row layout"] = _temp_bytes(lambda s, t: s(t, layout="rows"), spline, tj)
        out_bytes = n * int(np.prod(spline.points.shape[1:])) * 8
        rows.append(
            Row(
                topic="memory, 10^7 points",
                name=f"{label}: XLA temporaries of spline(t)",
                n=n,
                ours=temps["spline(t)"],
                base=temps["one piece"],
                unit="B",
                baseline="the same kernel in one piece",
                note=", ".join(f"{k} {v / 2**20:.4g} MiB" for k, v in temps.items())
                + f"; output {out_bytes / 2**20:.4g} MiB",
                extra={"temp_bytes": temps, "output_bytes": out_bytes},
            )
        )
        call = jax.jit(lambda s, t: s(t))
        compiled = call.lower(spline, tj).compile()
        t0 = time.perf_counter()
        with PeakRSS() as rss:
            out = block(compiled(spline, tj))
        sec = time.perf_counter() - t0
        del out
        rows.append(
            Row(
                topic="memory, 10^7 points",
                name=f"{label}: peak RSS increase running spline(t)",
                n=n,
                ours=rss.peak_delta,
                base=out_bytes,
                unit="B",
                kind="slowdown",
                baseline="size of the output array",
                note=f"ratio = peak increase / output size; ran in {sec:.3g} s",
                extra={"seconds": sec},
            )
        )
    return rows
