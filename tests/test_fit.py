"""Fitting to samples (jaxspline/_fit.py). float64. Claims and tolerances:

* Samples drawn from a known two-step spline, fitted with its knots and λ = 0, give back its
  frames: points to 1e-8, velocities to 1e-7 (the L-BFGS stopping rule, rtol 1e-13), in R^3
  and on SO3 with quaternion samples, some with flipped signs (q and −q are one rotation).
* With Gaussian noise σ per coordinate, the fit is closer to the clean curve than σ/2 (RMS).
* With gross outliers, the Huber loss is closer to the clean curve than the squared loss.
* The CLI fits a TUM file and writes the fitted poses at the sample times.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import random_frames

import jaxspline as js

jax.config.update("jax_enable_x64", True)


def _max_err(a, b):
    return max(
        float(jnp.max(jnp.abs(x - y)))
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    )


@pytest.mark.parametrize("name", ["R3", "SO3_quat"])
def test_recovers_the_frames_of_its_own_samples(name):
    man = {"R3": js.Euclidean(3), "SO3_quat": js.SO3(representation="quaternion")}[name]
    times, points, derivs = random_frames(man, 3, 5, 1, scale=0.3)
    s = js.interpolate(times, points, *derivs, m=2, manifold=man)
    tq = jnp.linspace(times[0], times[-1], 150)
    ys = s(tq)
    if name == "SO3_quat":
        ys = ys * jnp.where(jnp.arange(150) % 7 == 3, -1.0, 1.0)[:, None]
    f, info = js.fit(tq, ys, times, manifold=man, smoothness=0.0, steps=3000, rtol=1e-13, info=True)
    want_points = s.points
    got_points = f.points
    if name == "SO3_quat":  # ± q
        got_points = got_points * jnp.sign(jnp.sum(got_points * want_points, -1))[:, None]
    assert _max_err(got_points, want_points) <= 1e-8
    assert _max_err(f.derivatives, s.derivatives) <= 1e-7
    assert info.rms_after[0] <= 1e-8 < info.rms_before[0]


def _smooth_curve(t):
    return jnp.stack([jnp.sin(t), jnp.cos(0.7 * t), 0.2 * t], -1)


def test_noise_is_averaged_out_and_huber_resists_outliers():
    t = jnp.linspace(0.0, 6.0, 600)
    clean = _smooth_curve(t)
    rng = np.random.default_rng(1)
    sigma = 0.01
    noisy = clean + jnp.asarray(rng.normal(scale=sigma, size=clean.shape))
    rms = lambda s: float(jnp.sqrt(jnp.mean(jnp.sum((s(t) - clean) ** 2, -1)) / 3))  # noqa: E731
    plain = js.fit(t, noisy, knot_spacing=0.5, k=2, steps=300)
    assert rms(plain) < sigma / 2, rms(plain)
    bad = np.zeros(clean.shape)
    bad[rng.choice(600, 30, replace=False)] = 0.5  # 5% gross outliers
    corrupted = noisy + jnp.asarray(bad)
    e_plain = rms(js.fit(t, corrupted, knot_spacing=0.5, k=2, steps=300))
    e_huber = rms(js.fit(t, corrupted, knot_spacing=0.5, k=2, steps=300, robust="huber"))
    assert e_huber < e_plain / 2, (e_huber, e_plain)


def test_cli_fit(tmp_path, capsys):
    from jaxspline import cli
    from jaxspline.io import read_trajectory

    t = np.arange(0.0, 3.0, 0.02)
    rng = np.random.default_rng(2)
    x = np.asarray(_smooth_curve(jnp.asarray(t))) + rng.normal(scale=0.002, size=(t.size, 3))
    with open(tmp_path / "noisy.txt", "w") as f:
        for i in range(t.size):
            f.write(f"{t[i]:.6f} {x[i, 0]:.6f} {x[i, 1]:.6f} {x[i, 2]:.6f} 0 0 0 1\n")
    out = tmp_path / "fitted.txt"
    assert (
        cli.main(
            [
                "fit",
                str(tmp_path / "noisy.txt"),
                "--knot-spacing",
                "0.5",
                "--steps",
                "100",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert "RMS residual" in capsys.readouterr().out
    back = read_trajectory(out)
    np.testing.assert_allclose(back.times, t, atol=1e-6)
    clean = np.asarray(_smooth_curve(jnp.asarray(t)))
    assert float(np.sqrt(np.mean((back.points[1] - clean) ** 2))) < 0.002  # σ
    assert (
        cli.main(
            [
                "fit",
                str(tmp_path / "noisy.txt"),
                "--knot-spacing",
                "-1",
                "--out",
                str(tmp_path / "x.txt"),
            ]
        )
        == 2
    )
    assert not (tmp_path / "x.txt").exists()
