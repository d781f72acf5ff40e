"""Retiming to limits (jaxspline/_retime.py). float64. Claims and tolerances:

* The uniform time scaling is exact: the scaled spline at t_0 + c (t − t_0) equals the input at
  t (1e-12), with k = 2 frames on SO3 and k = 3 in R^3 (derivatives of time order q scale by
  c^−q).
* After ``retime`` the limits hold on a dense grid of query times evaluated independently
  (``spline.derivative`` / ``spline.velocity`` at 400 times per segment, not the retimer's
  (segment, τ) jets) to within 1e-3 relative (peaks between the verification samples), and a
  limit is attained (to 1e-3): no uniform speed-up of the result stays feasible.
* It is at least as fast as the best uniform scaling, and more than 1.5x faster on a case built
  to need non-uniform durations (slow and fast segments).
* SE3 limits (angular, linear) separately (SO3 × R^3 shares the channel code, unchecked here).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import random_frames

import jaxspline as js
from jaxspline.manifolds._so3 import vee3

jax.config.update("jax_enable_x64", True)


def _dense(s, per_segment=400):
    t = np.asarray(s.times)
    return jnp.asarray(
        np.concatenate(
            [
                np.linspace(a, b, per_segment, endpoint=False)
                for a, b in zip(t[:-1], t[1:], strict=True)
            ]
            + [t[-1:]]
        )
    )


@pytest.mark.parametrize(("name", "k"), [("SO3", 2), ("R3", 3)])
def test_uniform_scaling_is_exact(name, k):
    man = {"SO3": js.SO3(), "R3": js.Euclidean(3)}[name]
    times, points, derivs = random_frames(man, 3, 5, k)
    s = js.interpolate(times, points, *derivs, m=3, manifold=man)
    fast = js.retime(s, max_speed=0.5, iterations=0)
    c = float((fast.times[-1] - fast.times[0]) / (s.times[-1] - s.times[0]))
    t = jnp.linspace(s.times[0], s.times[-1], 41)
    np.testing.assert_allclose(
        np.asarray(fast(s.times[0] + c * (t - s.times[0]))), np.asarray(s(t)), rtol=0, atol=1e-12
    )


def test_limits_hold_and_beat_uniform_scaling():
    t = jnp.array([0.0, 1.0, 2.0, 3.0, 4.0])
    p = jnp.array([[0.0, 0.0], [0.1, 0.05], [0.2, 0.0], [3.0, 0.5], [3.1, 0.4]])
    s = js.interpolate(t, p, js.estimate_derivatives(t, p)[0], m=2)
    vmax, amax = 1.0, 2.0
    fast, info = js.retime(s, max_speed=vmax, max_acceleration=amax, info=True)
    assert info.within_limits
    assert info.total_time < info.uniform_total_time / 1.5
    q = _dense(fast)
    speed = float(jnp.max(jnp.linalg.norm(fast.derivative(q, 1), axis=-1)))
    acc = float(jnp.max(jnp.linalg.norm(fast.derivative(q, 2), axis=-1)))
    assert speed <= vmax * (1 + 1e-3) and acc <= amax * (1 + 1e-3), (speed, acc)
    assert max(speed / vmax, np.sqrt(acc / amax)) >= 1 - 1e-3  # no uniform speed-up is feasible
    np.testing.assert_array_equal(np.asarray(fast(fast.times)), np.asarray(p))  # same points
    # epoch timestamps (resolution ~2e-7 s): still within the limits
    late = s.replace(times=s.times + 1.3e9)
    _, info = js.retime(late, max_speed=vmax, max_acceleration=amax, info=True)
    assert info.within_limits, info


def test_se3_limits_angular_and_linear():
    man = js.SE3()
    times, points, derivs = random_frames(man, 4, 4, 1)
    s = js.interpolate(times, points, *derivs, m=2, manifold=man)
    wmax, vmax = 0.7, 0.4
    fast, info = js.retime(s, max_speed=(wmax, vmax), info=True)
    assert info.channels == ("angular", "linear") and info.within_limits
    assert info.total_time <= info.uniform_total_time
    q = _dense(fast)
    g, dg = fast(q), fast.derivative(q, 1)
    omega = jax.vmap(lambda a, b: 0.5 * vee3(b[:3, :3] @ a[:3, :3].T - a[:3, :3] @ b[:3, :3].T))(
        g, dg
    )
    w = float(jnp.max(jnp.linalg.norm(omega, axis=-1)))
    v = float(jnp.max(jnp.linalg.norm(dg[:, :3, 3], axis=-1)))
    assert w <= wmax * (1 + 1e-3) and v <= vmax * (1 + 1e-3), (w, v)
    assert max(w / wmax, v / vmax) >= 1 - 1e-3


def test_bad_limits():
    s = js.interpolate(jnp.array([0.0, 1.0]), jnp.zeros((2, 1)), jnp.zeros((2, 1)), m=2)
    with pytest.raises(ValueError, match="max_speed"):
        js.retime(s)
    with pytest.raises(ValueError, match="one limit per channel"):
        js.retime(s, max_speed=(1.0, 2.0))
    with pytest.raises(ValueError, match="> 0"):
        js.retime(s, max_speed=-1.0)
    with pytest.raises(ValueError, match="does not move"):
        js.retime(s, max_speed=1.0)


def test_cli_retime(tmp_path, capsys):
    from jaxspline import cli
    from jaxspline.io import read_trajectory

    src = tmp_path / "a.json"
    src.write_text(
        '{"manifold": "r2", "times": [0, 1, 2, 3], "points": [[0, 0], [1, 0], [1, 1], [3, 1]]}'
    )
    out = tmp_path / "o.json"
    assert cli.main(["retime", str(src), "--max-speed", "0.5", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "within the limits" in printed and "NOT within" not in printed
    back = read_trajectory(out)
    assert back.times[-1] > 3.0 and back.k >= 1
    np.testing.assert_allclose(back.points, [[0, 0], [1, 0], [1, 1], [3, 1]], atol=1e-15)
    assert (
        cli.main(["retime", str(src), "--max-speed", "fast", "--out", str(tmp_path / "x.json")])
        == 2
    )
    assert not (tmp_path / "x.json").exists()
