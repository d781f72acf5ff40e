"""First-call time of what tuning users call (issue 12): ``js.tune`` for the acceleration and
jerk energies, and ``jax.grad`` of ``js.energy(spline, 3)``, per manifold, with the time jets
(jaxspline/_jets.py, Taylor mode on the segment grid) side by side with the nested
forward-mode path they replaced (nested ``jvp`` of ``spline(t, layout="rows")`` at the real
quadrature times, re-created here as the baseline).

Every cell runs in a fresh process (``python -m benchmarks.derivatives --cell ...``), so the
time is compile plus run of a first call, as a user meets it: 5 knots, m = 2, float64,
``free=("velocities", "times")``, ``steps=5``, after one warm-up evaluation ``spline(t)``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

from ._common import Config, Row

MANIFOLDS = ("R3", "SO3", "SO3_quat", "SO3xR3", "SE3", "S2")
CASES = ("tune_acceleration", "tune_jerk", "grad_energy3")
TIMEOUT_S = 240


def _nested_sq_norm(spline, tau, order):
    """The replaced path: ‖V_j‖² at the quadrature times by nested jvp of the row layout."""
    import jax
    import jax.numpy as jnp

    man = spline.manifold
    h = spline.times[1:] - spline.times[:-1]
    t = (spline.times[:-1, None] + h[:, None] * tau[None, :]).reshape(-1)

    def lift(f):
        def g(x):
            primal, tangent = jax.jvp(f, (x,), (jnp.ones_like(x),))
            return (*primal, tangent[-1])

        return g

    def jet(x, k):
        f = lambda y: (spline(y, layout="rows"),)  # noqa: E731
        for _ in range(k):
            f = lift(f)
        return f(x)

    vm = jax.vmap
    if order in (1, 2):
        j = jet(t, order)
        v = vm(man.project)(j[0], j[order])
    else:
        def field(x):
            s, _, sdd = jet(x, 2)
            return s, vm(man.to_ambient)(s, vm(man.project)(s, sdd))

        (s0, _), (_, da) = jax.jvp(field, (t,), (jnp.ones_like(t),))
        j, v = (s0,), vm(man.project)(s0, da)
    return vm(man.inner)(j[0], v, v).reshape(h.shape[0], tau.shape[0])


def _cell(manifold: str, case: str, path: str) -> dict:
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    import jaxspline as js
    from jaxspline import _objectives
    from jaxspline.manifolds import SE3, SO3, Euclidean, Product, Sphere

    mans = {"R3": Euclidean(3), "SO3": SO3(), "SO3_quat": SO3(representation="quaternion"),
            "SO3xR3": Product(SO3(), Euclidean(3)), "SE3": SE3(), "S2": Sphere(2)}
    man = mans[manifold]
    if path == "nested":
        jet_path = _objectives._sq_norm_at

        def sq_norm(spline, tau, order):
            if isinstance(spline.manifold, Euclidean):
                return jet_path(spline, tau, order)
            return _nested_sq_norm(spline, tau, order)

        _objectives._sq_norm_at = sq_norm
    n = 5
    key_p, key_v = jax.random.split(jax.random.key(0))
    points = man.random_point(key_p, (n,))
    keys = jax.random.split(key_v, n)
    vel = jax.vmap(lambda k, p: man.random_tangent(k, p, 0.7))(keys, points)
    s = js.interpolate(jnp.arange(n, dtype=float) * 0.8, points, vel, m=2, manifold=man)
    jax.block_until_ready(s(jnp.linspace(0.0, 3.2, 7)))  # warm-up evaluation
    t0 = time.perf_counter()
    if case.startswith("tune_"):
        out = js.tune(s, case[len("tune_"):], free=("velocities", "times"), steps=5)
    else:
        out = jax.jit(jax.grad(lambda sp: js.energy(sp, 3)))(s)
    jax.block_until_ready(out)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    if case.startswith("tune_"):
        jax.block_until_ready(js.tune(s, case[len("tune_"):], free=("velocities", "times"),
                                      steps=5))
    second = time.perf_counter() - t0
    return {"first_s": first, "second_s": second if case.startswith("tune_") else None}


def _run_cell(manifold, case, path):
    cmd = [sys.executable, "-m", "benchmarks.derivatives", "--cell", manifold, case, path]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return None
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr[-2000:])
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run(cfg: Config) -> list[Row]:
    cells = ([("SO3", "tune_acceleration")] if cfg.smoke
             else [(m, c) for c in CASES for m in MANIFOLDS])
    rows = []
    for manifold, case in cells:
        new = _run_cell(manifold, case, "jets")
        old = _run_cell(manifold, case, "nested")
        label = {"tune_acceleration": 'js.tune(s, "acceleration")',
                 "tune_jerk": 'js.tune(s, "jerk")',
                 "grad_energy3": "jax.grad(js.energy(s, 3))"}[case]
        target = 10.0 if case != "tune_acceleration" else 5.0
        note = f"target <= {target:g} s"
        if new and new["second_s"] is not None:
            note += f"; second call {new['second_s'] * 1e3:.0f} ms"
            if old and old["second_s"] is not None:
                note += f" (nested {old['second_s'] * 1e3:.0f} ms)"
        rows.append(Row(
            topic="first call: tune and gradients", name=f"{manifold} {label}", n=5,
            ours=new["first_s"] if new else float(TIMEOUT_S),
            base=old["first_s"] if old else float(TIMEOUT_S),
            baseline="nested jvp" + ("" if old else f" (> {TIMEOUT_S} s, timed out)"),
            unit="s compile", note=note,
        ))
    return rows


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "--cell":
        print(json.dumps(_cell(*sys.argv[2:5])))
    else:
        sys.exit("usage: python -m benchmarks.derivatives --cell MANIFOLD CASE jets|nested")
