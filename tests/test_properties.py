"""Property tests (hypothesis) of the spline invariants on every manifold, float64.

For random frames (5 knots, k = 1, m = 3, i.e. C³; the edge matrix covers m = 2), random knot
spacings over four decades (h from 1e-2 to 1e2), random speeds (0 to 3 times a standard normal
tangent) and random query times:

* interpolation: s(t_i) = p_i and the velocity at t_i is v_i (Theorems 4.1, 4.2);
* on-manifold: every value lies on the manifold;
* continuity at the interior knots: the left limit (the previous segment at τ = 1) equals the
  value and the velocity of the next segment at τ = 0;
* local support: replacing the frame at knot 2 leaves the values on segments 0 and 3
  bitwise unchanged;
* agreement of paths: SO3 with matrices, with quaternions (the structure-of-arrays kernel) and
  in the body convention (with velocities mapped by Ad) give the same rotations.

Tolerances: values, on-manifold and continuity (1 + Θ)(1e-12 + 100 eps/(π − θ)), velocities
(1 + Θ)(1 + ‖v‖)(1e-10 + 100 eps/(π − θ)²), with Θ = max h‖v‖ the largest angle a component
travels on a segment and θ the largest geodesic angle at a segment's end.
Shapes are fixed so that each manifold compiles once. The CI profile runs a few examples per
test; ``--hypothesis-profile=thorough`` (or HYPOTHESIS_PROFILE=thorough) runs 12000 per test.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import geodesic_angle
from hypothesis import given
from hypothesis import strategies as st

import jaxspline as js
from jaxspline.manifolds import SE3, SO, SO3, Euclidean, Product, Sphere
from jaxspline.manifolds._so3 import matrix_to_quaternion, quaternion_to_matrix

MANIFOLDS = {
    "r3": Euclidean(3),
    "so3": SO3(),
    "so4": SO(4),
    "se3": SE3(),
    "sphere2": Sphere(2),
    "sphere3": Sphere(3),
    "so3xr3": Product(SO3(), Euclidean(3)),
}
N, Q = 5, 16


def _tmap(f, *trees):
    return jax.tree.map(f, *trees)


def _max_abs(tree):
    return max(float(np.max(np.abs(np.asarray(x)))) for x in jax.tree.leaves(tree))


def _diff(a, b):
    return _max_abs(_tmap(lambda x, y: np.asarray(x) - np.asarray(y), a, b))


@functools.partial(jax.jit, static_argnames="manifold")
def _random_frames(key, speed, manifold):
    kp, kv, kn = jax.random.split(key, 3)
    points = manifold.random_point(kp, (N + 1,), dtype=jnp.float64)
    keys = jax.random.split(kv, N + 1)
    vel = jax.vmap(lambda k, p: manifold.random_tangent(k, p, 1.0))(keys, points)
    vel = _tmap(lambda v: speed * v, vel)
    return points, vel


@functools.partial(jax.jit, static_argnames=("manifold", "m"))
def _report(times, points, vel, new_point, new_vel, tq, manifold, m):
    s = js.interpolate(times, points, vel, m=m, manifold=manifold)
    slice2 = lambda a, i: jax.lax.dynamic_slice_in_dim(a, i - 1, 2)  # noqa: E731

    def left_limit(i):  # segment i - 1 alone, evaluated at its right end (τ = 1)
        seg = js.interpolate(slice2(times, i), _tmap(lambda a: slice2(a, i), points),
                             _tmap(lambda a: slice2(a, i), vel), m=m, manifold=manifold)
        t = times[i][None]
        return _tmap(lambda a: a[0], seg(t)), _tmap(lambda a: a[0], seg.velocity(t))

    left_p, left_v = jax.vmap(left_limit)(jnp.arange(1, N - 1))
    # Both splines through one evaluation (vmap over the pair), so the bitwise comparison
    # is of one program on two data sets, as a user's two calls of spline(t) are.
    changed = s.with_frame(2, new_point, new_vel)
    pair = jax.tree.map(lambda a, b: jnp.stack([a, b]), s, changed)
    values, changed_values = (
        _tmap(lambda a, i=i: a[i], jax.vmap(lambda sp: sp(tq))(pair)) for i in (0, 1))
    return dict(
        knot_values=s(times),
        knot_velocities=s.velocity(times),
        left_p=left_p,
        left_v=left_v,
        values=values,
        on_manifold=jax.vmap(manifold.point_error)(values),
        changed=changed_values,
    )


@functools.partial(jax.jit, static_argnames="manifold")
def _segment_ends(times, points, vel, manifold):
    """(l(1), r(1)) = (Exp(p_i, h_i v_i), p_{i+1}) of every segment: the geodesic evaluated
    at each segment's right end, where the knot conditions pass through its log."""
    h = jnp.diff(times)
    start = _tmap(lambda a: a[:-1], points)
    step = _tmap(lambda v: v[:-1] * h.reshape(-1, *([1] * (v.ndim - 1))), vel)
    return jax.vmap(manifold.exp)(start, step), _tmap(lambda a: a[1:], points)


def _problem(name, seed, speed, log_gaps, fractions):
    man = MANIFOLDS[name]
    points, vel = _random_frames(jax.random.PRNGKey(seed), speed, manifold=man)
    take = lambda tree, sl: _tmap(lambda a: a[sl], tree)  # noqa: E731
    times = np.concatenate([[0.0], np.cumsum(10.0 ** np.asarray(log_gaps))])
    rng = np.random.default_rng(seed)
    seg = rng.integers(0, N - 1, Q)
    tq = times[seg] + np.asarray(fractions) * np.diff(times)[seg]
    return (man, jnp.asarray(times), take(points, slice(0, N)), take(vel, slice(0, N)),
            take(points, N), take(vel, N), jnp.asarray(tq))


problems = dict(
    seed=st.integers(0, 2**31 - 1),
    speed=st.floats(0.0, 3.0),
    log_gaps=st.lists(st.floats(-2.0, 2.0), min_size=N - 1, max_size=N - 1),
    fractions=st.lists(st.floats(0.0, 1.0), min_size=Q, max_size=Q),
)
M = 3


def _check_invariants(name, seed, speed, log_gaps, fractions):
    man, times, points, vel, new_p, new_v, tq = _problem(name, seed, speed, log_gaps, fractions)
    r = jax.tree.map(np.asarray, _report(times, points, vel, new_p, new_v, tq, manifold=man, m=M))
    vscale = 1.0 + _max_abs(vel)
    # Θ: the largest angle a component travels on a segment (h ‖v‖); exp on SO(d >= 4) is a
    # scaling and squaring whose rounding grows with it (the thorough run found 1.2e-12 off
    # SO(4) at Θ ≈ 400 rad), so the float64 tolerances are relative to 1 + Θ
    norms = np.sqrt(sum(np.sum(np.asarray(x).reshape(N, -1) ** 2, -1)
                        for x in jax.tree.leaves(vel)))
    theta = float(np.max(np.diff(np.asarray(times)) * np.maximum(norms[:-1], norms[1:])))
    # near the cut locus the log's rounding grows like eps/(π − θ) (its derivative, in the
    # velocities, like eps/(π − θ)²; SO(d >= 4) through its square roots), θ the angle of the
    # geodesic at a segment's end (the thorough run found 2e-11 / 7.5e-8 on SO(4) there)
    ends = _tmap(lambda a: np.asarray(a)[None], _segment_ends(times, points, vel, manifold=man))
    gap = max(float(np.min(np.pi - geodesic_angle(man, *ends))), 1e-300)
    eps = np.finfo(np.float64).eps
    tol_p = (1.0 + theta) * (1e-12 + 100 * eps / gap)
    tol_v = (1.0 + theta) * vscale * (1e-10 + 100 * eps / gap**2)
    # interpolation conditions (Theorems 4.1, 4.2)
    assert _diff(r["knot_values"], points) <= tol_p
    assert _diff(r["knot_velocities"], vel) <= tol_v
    # on the manifold
    assert float(np.max(r["on_manifold"])) <= tol_p
    # continuity at the interior knots
    inner = _tmap(lambda a: a[1:N - 1], r["knot_values"])
    inner_v = _tmap(lambda a: a[1:N - 1], r["knot_velocities"])
    assert _diff(r["left_p"], inner) <= tol_p
    assert _diff(r["left_v"], inner_v) <= tol_v
    # local support: segments 0 and 3 do not see knot 2 (bitwise)
    t = np.asarray(tq)
    far = (t < float(times[1])) | (t >= float(times[3]))
    for a, b in zip(jax.tree.leaves(r["values"]), jax.tree.leaves(r["changed"]), strict=True):
        np.testing.assert_array_equal(a[far], b[far])


@pytest.mark.parametrize("name", list(MANIFOLDS))
@given(**problems)
def test_invariants(name, seed, speed, log_gaps, fractions):
    _check_invariants(name, seed, speed, log_gaps, fractions)


# --- agreement of paths on SO3 -------------------------------------------------------------

_QUAT, _BODY = SO3(representation="quaternion"), SO3(convention="body")


@jax.jit
def _so3_paths(times, points, vel, tq):
    matrix = js.interpolate(times, points, vel, m=M, manifold=SO3())(tq)
    quats = matrix_to_quaternion(points)
    quat = quaternion_to_matrix(js.interpolate(times, quats, vel, m=M, manifold=_QUAT)(tq))
    # body velocities: ṡ = ω̂ s = s (sᵀ ω)^ , so ω_body = Rᵀ ω
    body_vel = jnp.einsum("nji,nj->ni", points, vel)
    body = js.interpolate(times, points, body_vel, m=M, manifold=_BODY)(tq)
    l, r = js.interpolate(times, points, vel, m=M, manifold=SO3()).components(tq)
    angle = jnp.linalg.norm(jax.vmap(lambda a, b: SO3().log(a, b))(l, r), axis=-1)
    return matrix, quat, body, jnp.pi - angle


@given(**problems)
def test_so3_matrix_quaternion_and_body_paths_agree(seed, speed, log_gaps, fractions):
    man, times, points, vel, _, _, tq = _problem("so3", seed, speed, log_gaps, fractions)
    matrix, quat, body, gap = (np.asarray(x) for x in _so3_paths(times, points, vel, tq))
    # 1e-12 absolute on the rotation matrices, plus the conditioning of the geodesic's log
    # near the cut locus: eps / (π − θ) with θ the angle between the components l and r
    tol = 1e-12 + 1e-15 / np.maximum(gap, 1e-300)
    assert np.all(np.abs(quat - matrix).max(axis=(1, 2)) <= tol)
    assert np.all(np.abs(body - matrix).max(axis=(1, 2)) <= tol)
