"""Does a tuned smoothing function reduce the "higher acceleration in the intermediate phase"?

The paper's conclusion (Section 5) names the drawback of φ_m: the zero-acceleration conditions
at the knots concentrate the acceleration in the middle of each segment. The learnable family
φ' ∝ τ^m (1−τ)^m g(τ)² (jaxspline.learnable_smoothing) keeps conditions (4) and monotonicity
for every parameter, so a tuned φ can only redistribute the acceleration inside a segment.

For a planar example (R^2) and an SO(3) example, with m = 2 and the frames fixed, this prints
the acceleration energy E = ∫‖D ṡ/dt‖² dt and the peak (covariant) acceleration
max_t ‖D ṡ/dt‖ (201 samples per segment) for

  * φ_2 (the paper),
  * φ tuned for E (g of degree 2 and 4),
  * φ tuned for the peak acceleration (smooth p-norm surrogate, p = 16, degree 4),
  * interior velocities tuned for E with φ_2, and velocities + φ (degree 4) tuned for E.

Run:  python benchmarks/tuned_phi.py        (float64; a few minutes on 2 CPU cores, most of
it compiling the SO(3) second-order objectives)
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxspline as js
import jaxspline.manifolds as jm

jax.config.update("jax_enable_x64", True)

SAMPLES = 201


def planar():
    """A zig-zag through 6 points in the plane, velocities by central differences."""
    times = jnp.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    points = jnp.array([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0], [3.0, 1.0], [4.0, 0.0], [5.0, 1.0]])
    vel = jnp.gradient(points, times, axis=0)
    return js.interpolate(times, points, vel, m=2)


def so3():
    """A rotation sequence about changing axes, velocities by central differences of log."""
    man = jm.SO3()
    angles = np.array(
        [[0.0, 0.0, 0.0], [0.9, 0.2, 0.0], [0.9, 1.0, 0.4], [0.2, 1.4, 1.2], [-0.5, 1.0, 1.6]]
    )
    rotations = jax.vmap(lambda w: man.exp(jnp.eye(3), w))(jnp.asarray(angles))
    times = jnp.array([0.0, 1.0, 2.0, 3.0, 4.0])
    n = len(times)
    vel = []
    for i in range(n):
        a, b = max(i - 1, 0), min(i + 1, n - 1)
        # spatial velocity ξ with R_b ≈ exp(ξ (t_b − t_a)) R_a
        vel.append(man.log(rotations[a], rotations[b]) / (times[b] - times[a]))
    return js.interpolate(times, rotations, jnp.stack(vel), m=2, manifold=man)


def _peak_objective(spline):
    return js.peak_acceleration(spline, samples=65, p=16)


@jax.jit
def measure(spline):
    return js.energy(spline, 2), js.peak_acceleration(spline, samples=SAMPLES)


def rows(name, spline):
    out = []

    def add(label, s, seconds, steps=None):
        e, a = (float(x) for x in measure(s))
        out.append((name, label, e, a, seconds, steps))

    add("phi_2 (paper)", spline, 0.0)
    configs = [
        ("phi tuned for E, deg 2", "acceleration", ("smoothing",), 2),
        ("phi tuned for E, deg 4", "acceleration", ("smoothing",), 4),
        ("phi tuned for peak, deg 4", _peak_objective, ("smoothing",), 4),
        ("velocities tuned for E", "acceleration", ("velocities",), 2),
        ("velocities + phi (deg 4) for E", "acceleration", ("velocities", "smoothing"), 4),
    ]
    for label, objective, free, degree in configs:
        t0 = time.perf_counter()
        tuned, hist = js.tune(spline, objective, free=free, steps=100, smoothing_degree=degree)
        jax.block_until_ready(hist)
        add(label, tuned, time.perf_counter() - t0, int(hist.num_steps))
        if "smoothing" in free:
            print(f"  {name}: {label}: g params {np.round(np.asarray(tuned.smoothing.params), 4)}")
    return out


def main():
    table = rows("planar R^2", planar()) + rows("SO(3)", so3())
    header = (
        f"{'example':<11} {'configuration':<32} {'E (accel.)':>11} {'E/E_phi2':>8} "
        f"{'peak acc.':>10} {'peak/phi2':>9} {'steps':>5} {'time s':>7}"
    )
    print()
    print(header)
    print("-" * len(header))
    base = {}
    for name, label, e, a, seconds, steps in table:
        base.setdefault(name, (e, a))
        e0, a0 = base[name]
        st = "" if steps is None else str(steps)
        print(
            f"{name:<11} {label:<32} {e:>11.5g} {e / e0:>8.4f} {a:>10.5g} {a / a0:>9.4f} "
            f"{st:>5} {seconds:>7.1f}"
        )
    print(
        "\n(time includes compilation; E and peak from 201 samples / exact or 16-node quadrature)"
    )


if __name__ == "__main__":
    main()
