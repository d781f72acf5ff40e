"""Two-step splines on curved spaces through the one engine (Section 4, Theorems 4.1, 4.2).

float64 accuracy claims (tolerances inline); float32 robustness (finite values/gradients).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxspline as js
from jaxspline.manifolds import Sphere

jax_tree = jax.tree


def _max_abs(tree):
    return max(float(jnp.max(jnp.abs(x))) for x in jax_tree.leaves(tree))


def _diff(a, b):
    return _max_abs(jax_tree.map(lambda x, y: x - y, a, b))


def random_problem(manifold, n, seed, speed=1.0, dtype=jnp.float64):
    key = jax.random.PRNGKey(seed)
    kp, kv, kt = jax.random.split(key, 3)
    points = manifold.random_point(kp, (n,), dtype=dtype)
    keys = jax.random.split(kv, n)
    vel = jax.vmap(lambda k, p: manifold.random_tangent(k, p, speed))(keys, points)
    times = jnp.cumsum(jax.random.uniform(kt, (n,), dtype, 0.4, 1.6)) - 1.0
    return times, points, vel


def sphere_fig3():
    """The S^2 segment of Section 4.2 (Fig. 3), on [0, 1]."""
    p = jnp.array([[1.0, 0.0, 0.0], [0.5, np.sqrt(3) / 2, 0.0]])
    v = jnp.array([[0.0, -0.8, 1.2], [-np.sqrt(3) / 4, 0.25, -1.0]])
    return jnp.array([0.0, 1.0]), p, v


@pytest.mark.parametrize("m", [2, 3])
def test_sphere_theorem_4_2_random_multisegment(m):
    man = Sphere(2)
    times, points, vel = random_problem(man, 7, seed=m)
    s = js.interpolate(times, points, vel, m=m, manifold=man)
    assert _diff(s(times), points) < 1e-12
    assert _diff(s.velocity(times), vel) < 1e-10
    assert _max_abs(s.covariant_acceleration(times)) < 1e-9  # D s'/dt = 0 at the knots
    tq = jnp.linspace(times[0], times[-1], 513)
    assert _max_abs(jax.vmap(man.point_error)(s(tq))) < 1e-13


def test_sphere_fig3_example():
    times, p, v = sphere_fig3()
    man = Sphere(2)
    s = js.interpolate(times, p, v, m=2, manifold=man)
    assert _diff(s(times), p) < 1e-14
    assert _diff(s.derivative(times, 1), v) < 1e-12  # eq. (34)
    assert _max_abs(s.covariant_acceleration(times)) < 1e-12
    tq = jnp.linspace(0.0, 1.0, 201)
    speed = jnp.linalg.norm(s.derivative(tq, 1), axis=-1)
    peak = int(jnp.argmax(speed))
    assert 0.25 <= float(tq[peak]) <= 0.75  # the speed peaks in the middle part (Fig. 3)
    assert float(speed[peak]) > 1.2 * max(float(speed[0]), float(speed[-1]))
