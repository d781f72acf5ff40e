"""Derivatives from points (``js.estimate_derivatives``) on recorded-style motion, against
scipy's tools for the same input (issue 14).

A smooth synthetic 6-DoF motion with realistic accelerations (a sum of sinusoids of 0.1-1.3 Hz,
positions of ~1 m, angular rates of ~1 rad/s) is sampled as a motion-capture log is: keyframes
every ``dt`` s, positions rounded to 0.1 mm and quaternions to 6 decimals (as TUM/EuRoC files
store them). The spline through the keyframes is evaluated at 50 held-out times per keyframe
interval and compared with the exact motion: RMS position error (mm) and RMS rotation angle
error (degrees). Peers: scipy ``CubicSpline`` (positions, points only), ``RotationSpline``
(rotations, points only) and ``CubicHermiteSpline`` with the exact velocities (the "recorded
velocities" case). Run: ``python -m benchmarks.estimate``.
"""

from __future__ import annotations

import numpy as np


def motion(t):
    """Exact positions (n, 3), rotation vectors (n, 3) and velocities (n, 3) at times t."""
    f = np.array([[0.13, 0.41, 0.97], [0.21, 0.57, 1.31], [0.17, 0.33, 0.73]])
    a = np.array([[0.8, 0.3, 0.05], [0.6, 0.25, 0.04], [0.3, 0.1, 0.03]])
    w = 2 * np.pi * f
    pos = np.stack([np.sum(a[i] * np.sin(w[i] * t[:, None] + i), -1) for i in range(3)], -1)
    vel = np.stack([np.sum(a[i] * w[i] * np.cos(w[i] * t[:, None] + i), -1) for i in range(3)], -1)
    rv = np.stack(
        [np.sum(a[i] * np.cos(w[i] * t[:, None] * 0.8 + 2 * i), -1) for i in range(3)], -1
    )
    return pos, rv, vel


def run(dt=0.2, duration=20.0, hold=50):
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    from scipy.interpolate import CubicHermiteSpline, CubicSpline
    from scipy.spatial.transform import Rotation, RotationSpline

    import jaxspline as js

    t = np.arange(0.0, duration + 1e-9, dt)
    pos, rv, vel = motion(t)
    pos_rec = np.round(pos, 4)
    quat = np.round(Rotation.from_rotvec(rv).as_quat(), 6)  # x, y, z, w as files store them
    rot_rec = Rotation.from_quat(quat)  # normalises
    tq = np.linspace(t[0], t[-1], (len(t) - 1) * hold + 1)[1:-1]
    tq = tq[np.abs((tq - t[0]) / dt - np.round((tq - t[0]) / dt)) > 1e-6]  # held out
    pos_true, rv_true, _ = motion(tq)
    rot_true = Rotation.from_rotvec(rv_true)

    def pos_rms(x):
        return 1e3 * float(np.sqrt(np.mean(np.sum((np.asarray(x) - pos_true) ** 2, -1))))

    def rot_rms(r):
        return float(np.degrees(np.sqrt(np.mean((r * rot_true.inv()).magnitude() ** 2))))

    rows = []
    tj = jnp.asarray(t)
    r3, so3 = js.Euclidean(3), js.SO3()
    mats = jnp.asarray(rot_rec.as_matrix())
    for method in ("central", "min-energy"):
        for order in (1, 2, 3):
            d = js.estimate_derivatives(tj, jnp.asarray(pos_rec), r3, order=order, method=method)
            s = js.interpolate(tj, jnp.asarray(pos_rec), *d, m=max(2, order))
            e_pos = pos_rms(s(jnp.asarray(tq)))
            d = js.estimate_derivatives(tj, mats, so3, order=order, method=method)
            s = js.interpolate(tj, mats, *d, m=max(2, order), manifold=so3)
            e_rot = rot_rms(Rotation.from_matrix(np.asarray(s(jnp.asarray(tq)))))
            rows.append((f"jaxspline k = {order}, {method}", e_pos, e_rot))
    s = js.interpolate(tj, jnp.asarray(pos_rec), jnp.asarray(vel), m=2)
    rows.append(("jaxspline k = 1, recorded velocities", pos_rms(s(jnp.asarray(tq))), None))
    d = js.estimate_derivatives(tj, jnp.asarray(pos_rec), r3, order=2)
    s = js.interpolate(tj, jnp.asarray(pos_rec), jnp.asarray(vel), d[1], m=2)
    rows.append(
        ("jaxspline k = 2, recorded velocities + central acc.", pos_rms(s(jnp.asarray(tq))), None)
    )
    rows.append(
        (
            "scipy CubicSpline / RotationSpline (points only)",
            pos_rms(CubicSpline(t, pos_rec)(tq)),
            rot_rms(RotationSpline(t, rot_rec)(tq)),
        )
    )
    rows.append(
        (
            "scipy CubicHermiteSpline, recorded velocities",
            pos_rms(CubicHermiteSpline(t, pos_rec, vel)(tq)),
            None,
        )
    )
    return rows


def main():
    rows = run()
    print("| method | position RMS (mm) | rotation RMS (deg) |")
    print("|---|---:|---:|")
    for name, p, r in rows:
        print(f"| {name} | {p:.3f} | {'' if r is None else f'{r:.4f}'} |")


if __name__ == "__main__":
    main()
