"""Fitting to samples (jaxspline/_fit.py). float64. Claims and tolerances:

* Samples drawn from a known two-step spline, fitted with its knots and λ = 0, give back its
  frames: points to 1e-8, velocities to 1e-7 (the L-BFGS stopping rule, rtol 1e-13), in R^3
  and on SO3 with quaternion samples, some with flipped signs (q and −q are one rotation).
* With Gaussian noise σ per coordinate, the fit is closer to the clean curve than σ/2 (RMS).
* With gross outliers, the Huber loss is closer to the clean curve than the squared loss.
* The CLI fits a TUM file and writes the fitted poses at the sample times.
* GCV (jaxspline/_gcv.py): the block tridiagonal RSS and degrees of freedom equal dense linear
  algebra's to 1e-12 relative; in R^1 the λ that ``fit`` chooses is the minimiser of the GCV
  score of the linear smoother built densely from the spline's design and penalty matrices
  (to 0.02 decades, the search's resolution), and the fit is that smoother's (1e-8); on SO3 the
  GCV λ is closer to the clean curve than λ/10 and 10λ, and per channel on SO3 x R^3.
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
    printed = capsys.readouterr().out
    assert "RMS residual" in printed and "acceleration penalty" in printed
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
    common = ["fit", str(tmp_path / "noisy.txt"), "--knot-spacing", "0.5", "--steps", "20"]
    fixed = [*common, "--smoothness", "1e-5,2e-5", "--out", str(tmp_path / "y.txt")]
    assert cli.main(fixed) == 0  # one λ per channel of so3xr3
    assert "λ = 1e-05, 2e-05" in capsys.readouterr().out
    for bad in ("-1", "1,x"):
        args = [*common, "--smoothness", bad, "--out", str(tmp_path / "z.txt")]
        assert cli.main(args) == 2
    assert not (tmp_path / "z.txt").exists()


def _dense_tridiagonal(rng, n, b):
    """A random positive semi-definite matrix coupling neighbouring blocks only, and its blocks."""
    rows = []
    for i in range(n - 1):
        r = np.zeros((4, n * b))
        r[:, i * b : (i + 2) * b] = rng.normal(size=(4, 2 * b))
        rows.append(r)
    j = np.concatenate(rows)
    m = j.T @ j
    diag = np.stack([m[i * b : (i + 1) * b, i * b : (i + 1) * b] for i in range(n)])
    lower = np.stack([m[(i + 1) * b : (i + 2) * b, i * b : (i + 1) * b] for i in range(n - 1)])
    return m, diag, lower


def test_gcv_block_algebra_against_dense():
    from jaxspline import _gcv

    rng = np.random.default_rng(0)
    n, b, num = 9, 3, 200
    a, a_diag, a_lower = _dense_tridiagonal(rng, n, b)
    bb, b_diag, b_lower = _dense_tridiagonal(rng, n, b)
    x_star = rng.normal(size=n * b)  # D = ½ (x − x*)ᵀ A (x − x*) + 1 at x = 0
    d0 = 0.5 * x_star @ a @ x_star + 1.0
    g_d = -(a @ x_star).reshape(n, b)
    g_p = rng.normal(size=(n, b))
    lams = np.array([1e-3, 0.1, 10.0])
    _, rss, dof = _gcv.gcv_scores(lams, d0, g_d, a_diag, a_lower, g_p, b_diag, b_lower, num)
    ridge = _gcv.RIDGE * np.mean(np.trace(a_diag, axis1=1, axis2=2))
    for lam, r, f in zip(lams, rss, dof, strict=True):
        m = a + lam * bb + ridge * np.eye(n * b)
        dx = -np.linalg.solve(m, (g_d + lam * g_p).ravel())
        assert abs(r - (d0 + g_d.ravel() @ dx + 0.5 * dx @ a @ dx)) <= 1e-12 * d0
        assert abs(f - np.trace(np.linalg.solve(m, a))) <= 1e-12 * n * b


def test_gcv_is_the_linear_smoothers_in_r1():
    """The GCV λ of ``fit`` against GCV computed from the hat matrix of the linear smoother:
    the design matrix X (s(t_j) against the frames, by jax.jacfwd) and the penalty's Hessian
    Ω, dense, H(λ) = X (2XᵀX/N + λΩ/T)⁻¹ 2Xᵀ/N."""
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 4.0, 161)
    y = np.sin(1.3 * t)[:, None] + rng.normal(scale=0.05, size=(t.size, 1))
    knots = np.linspace(0.0, 4.0, 9)
    s, info = js.fit(t, jnp.asarray(y), knots, k=2, info=True, steps=2000, rtol=1e-13)
    n = knots.size

    def curve(theta):
        pts, vel, acc = theta.reshape(3, n, 1)
        return js.interpolate(jnp.asarray(knots), pts, vel, acc, m=2)

    theta0 = jnp.zeros(3 * n)
    x = jax.jacfwd(lambda th: curve(th)(jnp.asarray(t))[:, 0])(theta0)
    omega = jax.hessian(lambda th: js.energy(curve(th), 2))(theta0)
    x, omega, num, span = np.asarray(x), np.asarray(omega), t.size, knots[-1] - knots[0]

    def smoother(lam):
        return x @ np.linalg.solve(2 * x.T @ x / num + lam * omega / span, 2 * x.T / num)

    def gcv(lam):
        h = smoother(lam)
        r = y[:, 0] - h @ y[:, 0]
        return (r @ r / num) / (1 - np.trace(h) / num) ** 2

    grid = 10.0 ** np.arange(-9.0, 1.0, 0.01)
    best = grid[int(np.argmin([gcv(g) for g in grid]))]
    assert abs(np.log10(info.smoothness[0] / best)) <= 0.02, (info.smoothness, best)
    lam = info.smoothness[0]
    np.testing.assert_allclose(
        np.asarray(s(jnp.asarray(t)))[:, 0], smoother(lam) @ y[:, 0], rtol=0, atol=1e-8
    )


def test_gcv_on_rotations_and_per_channel():
    """SO3 x R^3 samples with noise of very different sizes per channel: GCV gives each
    channel its own λ, and on each the fit beats λ/10 and 10λ against the clean curve."""
    t = np.linspace(0.0, 4.0, 401)
    rng = np.random.default_rng(5)
    so3 = js.SO3()
    rv = np.stack([0.8 * np.sin(0.9 * t), 0.5 * np.cos(1.3 * t), 0.3 * t], -1)
    clean_rot = jax.vmap(so3.exp)(jnp.broadcast_to(jnp.eye(3), (t.size, 3, 3)), jnp.asarray(rv))
    clean_pos = _smooth_curve(jnp.asarray(t))
    noisy_rot = jax.vmap(so3.exp)(clean_rot, jnp.asarray(rng.normal(scale=0.02, size=rv.shape)))
    noisy_pos = clean_pos + jnp.asarray(rng.normal(scale=0.002, size=rv.shape))
    man = js.Product(so3, js.Euclidean(3))
    samples = (noisy_rot, noisy_pos)

    def errors(s):
        r, p = s(jnp.asarray(t))
        rot = jax.vmap(so3.log)(r, clean_rot)
        return float(jnp.sqrt(jnp.mean(jnp.sum(rot**2, -1)))), float(
            jnp.sqrt(jnp.mean(jnp.sum((p - clean_pos) ** 2, -1)))
        )

    s, info = js.fit(t, samples, knot_spacing=0.25, manifold=man, k=1, info=True)
    lam = np.asarray(info.smoothness)
    assert lam.shape == (2,) and np.all(lam > 0)
    best = errors(s)
    noise = (0.02 * np.sqrt(3), 0.002 * np.sqrt(3))  # the RMS norms of the noise
    assert best[0] < noise[0] / 3 and best[1] < noise[1] / 1.5, best
    assert lam[0] > 2 * lam[1], lam  # the rotations are the noisier channel: smoothed more
    for factor in (0.1, 10.0):
        for c in range(2):
            other = lam.copy()
            other[c] *= factor
            e = errors(
                js.fit(t, samples, knot_spacing=0.25, manifold=man, k=1, smoothness=tuple(other))
            )
            assert best[c] < e[c], (c, factor, best, e)
