"""Uniform-grid sampling (many points per segment, no knot search) vs a memory roofline.

``js.sample_uniform(spline, M)`` samples every segment at τ = j/M. Its R^3 kernel is one
broadcast loop over (segment, τ) with no gathers, so its floor is the cost of writing the
output. The roofline is the time to merely write an array of the same size, measured in the
same run two ways, and the faster of the two is used:

* in place (the memory-bandwidth roofline): ``ndarray.fill`` on a preallocated numpy array,
  and a jitted XLA fill into a donated buffer; compared with ``sample_uniform(..., out=buf)``
  writing into a reused (donated) buffer, the streaming use;
* fresh output (allocation + first touch + write): ``np.empty(...).fill`` and a jitted XLA
  broadcast; compared with ``sample_uniform`` returning a new array.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import jaxspline as js
from jaxspline.manifolds import SO3

from ._common import Config, Row, knot_times, median, side_by_side


class _Donated:
    """Holds a buffer that each call donates and gets back."""

    def __init__(self, buf, step):
        self.buf, self.step = buf, step

    def __call__(self):
        self.buf = self.step(self.buf)
        return self.buf


def _roofline_fns(shape, dtype):
    fresh_xla = jax.jit(lambda x: jnp.broadcast_to(x, shape))
    fill_xla = jax.jit(lambda b, x: b.at[...].set(x), donate_argnums=0)
    one = jnp.asarray(1.0, dtype)
    host = np.empty(shape, dtype)

    def fresh_np():
        a = np.empty(shape, dtype)
        a.fill(1.0)
        return a

    return {
        "fill_inplace_np": lambda: host.fill(1.0),
        "fill_inplace_xla": _Donated(jnp.zeros(shape, dtype), lambda b: fill_xla(b, one)),
        "fill_fresh_np": fresh_np,
        "fill_fresh_xla": lambda: fresh_xla(one),
    }


def _case(cfg, spline, num, label, target):
    shape = (spline.num_knots - 1) * num + 1, *jax.tree.leaves(spline.points)[0].shape[1:]
    fns = {
        "grid_fresh": lambda: js.sample_uniform(spline, num),
        "grid_inplace": _Donated(
            jnp.zeros(shape, spline.dtype), lambda b: js.sample_uniform(spline, num, out=b)
        ),
        **_roofline_fns(shape, spline.dtype),
    }
    t = side_by_side(fns, cfg.reps)
    med = {k: median(v) for k, v in t.items()}
    nbytes = int(np.prod(shape)) * jnp.dtype(spline.dtype).itemsize
    inplace = min(med["fill_inplace_np"], med["fill_inplace_xla"])
    fresh = min(med["fill_fresh_np"], med["fill_fresh_xla"])
    gbs = lambda s: f"{nbytes / s / 1e9:.3g} GB/s"  # noqa: E731
    n = shape[0]
    extra = {"bytes": nbytes, "medians": med, "times": t}
    return [
        Row(
            topic="uniform grid vs roofline",
            name=f"{label}, into a reused buffer (out=)",
            n=n,
            ours=med["grid_inplace"],
            base=inplace,
            kind="slowdown",
            baseline="write the same bytes in place",
            target=target,
            note=f"{nbytes / 2**20:.0f} MiB; roofline {gbs(inplace)}, grid "
            f"{gbs(med['grid_inplace'])}",
            extra=extra,
        ),
        Row(
            topic="uniform grid vs roofline",
            name=f"{label}, fresh output",
            n=n,
            ours=med["grid_fresh"],
            base=fresh,
            kind="slowdown",
            baseline="allocate + write the same bytes",
            note=f"XLA fresh {gbs(med['fill_fresh_xla'])}, numpy fresh {gbs(med['fill_fresh_np'])}",
            extra=extra,
        ),
    ]


def run(cfg: Config) -> list[Row]:
    rng = np.random.default_rng(4)
    n_knots = 101
    times = knot_times(rng, n_knots)
    r3 = js.interpolate(times, rng.normal(size=(n_knots, 3)), rng.normal(size=(n_knots, 3)), m=2)
    man = SO3(representation="quaternion")
    so3 = js.interpolate(
        times,
        man.random_point(jax.random.key(5), (n_knots,)),
        0.5 * rng.normal(size=(n_knots, 3)),
        m=2,
        manifold=man,
    )
    rows = _case(cfg, r3, cfg.size(100_000, 1000), "R^3 m=2", 2.0)
    rows += _case(cfg, so3, cfg.size(10_000, 100), "SO3 quaternion m=2", None)
    return rows
