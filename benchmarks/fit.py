"""``js.fit`` on noisy recorded-style poses against scipy's ``make_smoothing_spline`` (GCV)
(issue 16). Run: ``python -m benchmarks.fit``.

A smooth rigid-body motion (sinusoids of 0.1-0.5 Hz, accelerations of ~1 m/s² and ~1 rad/s²)
sampled at 200 Hz for 20 s, with Gaussian noise of 5 mm per position axis and 0.5° per rotation
axis. scipy: ``make_smoothing_spline`` with its GCV λ on each position axis and on each
rotation-vector coordinate (unwrapped). jaxspline: ``js.fit`` on SO3 x R^3 with knots every
0.2 s, k = 1 and k = 2, the acceleration and the jerk penalty, λ by its default (GCV per
channel). Errors: RMS against the clean motion at the sample times. Times: each fit's first
call (compile included) in this process.
"""

from __future__ import annotations

import time

import numpy as np


def clean(t):
    pos = np.stack([np.sin(0.9 * t), np.cos(0.5 * t) * 1.5, 0.4 * np.sin(1.7 * t + 1)], -1)
    rv = np.stack([0.8 * np.sin(0.6 * t), 0.5 * np.cos(1.1 * t), 0.3 * np.sin(2.1 * t)], -1)
    return pos, rv


def run(rate=200.0, duration=20.0, sigma_pos=0.005, sigma_deg=0.5, spacing=0.2, seed=0):
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    from scipy.interpolate import make_smoothing_spline
    from scipy.spatial.transform import Rotation

    import jaxspline as js

    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 1.0 / rate)
    pos, rv = clean(t)
    rot = Rotation.from_rotvec(rv)
    noisy_pos = pos + rng.normal(scale=sigma_pos, size=pos.shape)
    noisy_rot = rot * Rotation.from_rotvec(rng.normal(scale=np.radians(sigma_deg), size=pos.shape))

    def pos_rms(x):
        return 1e3 * float(np.sqrt(np.mean(np.sum((np.asarray(x) - pos) ** 2, -1))))

    def rot_rms(r):
        return float(np.degrees(np.sqrt(np.mean((r * rot.inv()).magnitude() ** 2))))

    rows = [("noise", pos_rms(noisy_pos), rot_rms(noisy_rot), 0.0)]
    start = time.perf_counter()
    sp = np.stack([make_smoothing_spline(t, noisy_pos[:, i])(t) for i in range(3)], -1)
    rvn = noisy_rot.as_rotvec()
    sr = np.stack([make_smoothing_spline(t, rvn[:, i])(t) for i in range(3)], -1)
    rows.append(
        (
            "scipy make_smoothing_spline (GCV)",
            pos_rms(sp),
            rot_rms(Rotation.from_rotvec(sr)),
            time.perf_counter() - start,
        )
    )
    man = js.Product(js.SO3(), js.Euclidean(3))
    samples = (jnp.asarray(noisy_rot.as_matrix()), jnp.asarray(noisy_pos))
    for penalty in ("acceleration", "jerk"):
        for k in (1, 2):
            start = time.perf_counter()
            s, info = js.fit(
                t,
                samples,
                knot_spacing=spacing,
                manifold=man,
                k=k,
                penalty=penalty,
                info=True,
                steps=300,
            )
            r, x = s(jnp.asarray(t))
            lams = ", ".join(f"{v:.2g}" for v in info.smoothness)
            rows.append(
                (
                    f"jaxspline fit, k = {k}, {penalty} penalty, GCV λ = ({lams})",
                    pos_rms(x),
                    rot_rms(Rotation.from_matrix(np.asarray(r))),
                    time.perf_counter() - start,
                )
            )
    return rows


def main():
    print("| method | position RMS (mm) | rotation RMS (deg) | time (s) |")
    print("|---|---:|---:|---:|")
    for name, p, r, s in run():
        print(f"| {name} | {p:.3f} | {r:.4f} | {s:.1f} |")


if __name__ == "__main__":
    main()
