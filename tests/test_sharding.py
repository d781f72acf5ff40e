"""Sharded evaluation and tuning of a batch of splines (jaxspline._sharding).

The multi-device check runs in a subprocess with 4 simulated CPU devices
(``XLA_FLAGS=--xla_force_host_platform_device_count=4``), since the device count is fixed
when a process first initialises JAX. Evaluation must equal the single-device ``jax.vmap``
result exactly (every device runs the same per-spline program on its own slice); tuning to
1e-12 relative (see the comment in the test).
"""

import json
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxspline as js

SCRIPT = textwrap.dedent(
    """
    import json, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np
    import jaxspline as js
    from jaxspline.manifolds import SO3

    assert jax.device_count() == 4, jax.devices()
    rng = np.random.default_rng(0)
    B, n = 6, 5  # 6 is not a multiple of 4: padding is exercised
    times = np.cumsum(rng.uniform(0.5, 1.5, (B, n)), axis=1)
    report = {}

    # R^3 batch, evaluation.
    pts = rng.normal(size=(B, n, 3))
    vel = rng.normal(size=(B, n, 3))
    batch = jax.vmap(lambda t, p, v: js.interpolate(t, p, v, m=2))(times, pts, vel)
    t = jnp.linspace(0.0, 6.0, 101)
    got = js.shard_evaluate(batch, t)
    want = jax.vmap(lambda s: s(t))(batch)
    report["devices"] = len(got.sharding.device_set)
    report["eval_r3_equal"] = bool(np.array_equal(np.asarray(got), np.asarray(want)))

    # SO3 batch (quaternions), evaluation.
    man = SO3(representation="quaternion")
    q = man.random_point(jax.random.key(1), (B, n))
    w = 0.5 * rng.normal(size=(B, n, 3))
    sb = jax.vmap(lambda t, p, v: js.interpolate(t, p, v, m=3, manifold=man))(times, q, w)
    got = js.shard_batch(lambda s, tt: s(tt), sb, t)
    want = jax.vmap(lambda s: s(t))(sb)
    report["eval_so3_equal"] = bool(np.array_equal(np.asarray(got), np.asarray(want)))

    # Tuning, if js.tune is available.
    if hasattr(js, "tune"):
        def tune(s):
            return js.tune(s, "acceleration", free="velocities", steps=15)
        tuned, hist = js.shard_batch(tune, batch)
        tuned1, hist1 = jax.jit(jax.vmap(tune))(batch)
        def rel(a, b):
            a, b = np.asarray(a), np.asarray(b)
            return float(np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b))))
        report["tune_velocity_err"] = rel(tuned.velocities, tuned1.velocities)
        report["tune_loss_err"] = rel(hist.loss, hist1.loss)
        report["tune_improved"] = bool(np.all(np.asarray(hist.loss[:, -1] < hist.loss[:, 0])))
    print("REPORT" + json.dumps(report))
    """
)


def test_sharded_equals_single_device_on_4_cpu_devices():
    env = dict(os.environ)
    env["XLA_FLAGS"] = env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4"
    env["JAX_PLATFORMS"] = "cpu"
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = [x for x in proc.stdout.splitlines() if x.startswith("REPORT")][-1]
    report = json.loads(line[len("REPORT") :])
    assert report["devices"] == 4
    assert report["eval_r3_equal"] and report["eval_so3_equal"]
    if "tune_loss_err" in report:
        # Tuning runs the same per-spline program, but XLA vectorises the objective's
        # reductions differently for another per-device batch size (2 here, 6 on one device),
        # so results agree to rounding, not bitwise: 1e-12 relative.
        assert report["tune_velocity_err"] < 1e-12 and report["tune_loss_err"] < 1e-12
        assert report["tune_improved"]


def test_single_device_and_errors():
    splines = [
        js.interpolate(jnp.array([0.0, 1.0, 2.0]), jnp.array([[0.0], [c], [0.0]]), m=2)
        for c in (1.0, 2.0, 3.0)
    ]
    batch = js.stack(splines)
    t = jnp.array([0.25, 1.0, 1.5])
    got = js.shard_evaluate(batch, t, mesh=js.batch_mesh(jax.devices()[:1]))
    for i, s in enumerate(splines):
        np.testing.assert_array_equal(np.asarray(got[i]), np.asarray(s(t)))
    with pytest.raises(ValueError, match="leading batch axis"):
        js.shard_batch(lambda s: s(t), splines[0])  # not a batch: leaves differ in length
    with pytest.raises(ValueError, match="at least one"):
        js.stack([])
