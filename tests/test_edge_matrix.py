"""The edge-case matrix: every manifold x every public function x {float32, float64} x edge inputs.

Each manifold gets one batch of 4-knot, 3-segment problems (m = 2, k = 1); the edge sits on
the middle segment (knots 1 and 2). One jitted, vmapped report per manifold evaluates, on
every problem, at the 4 knots (ends included, exactly) and at τ = 1/4, 1/2, 3/4 of every
segment:

  spline(t), spline.velocity and spline.covariant_acceleration (the tangent projections of
  spline.derivative(t, 1) and (t, 2), which they call), spline.components,
  js.energy, js.arc_length (js.peak_speed and the penalties use the same velocity and
  acceleration samples), the gradient of a loss of values and velocities
  with respect to the knot times, the points (moved along the manifold) and the velocities,
  and one step of js.tune (default L-BFGS, "acceleration", velocities and times free).

Expected (the stated tolerances are in TOL64 / TOL32 below, with the measured worst cases):

* everything finite, in both dtypes, for every edge input (never a silent NaN);
* float64: the interpolation conditions at every knot (Theorems 3.1, 4.1, 4.2), the points on
  the manifold, and the interior values against the independent mpmath reference of
  tests/_mpref.py (40 digits), except at the cut locus (a rotation by exactly π, antipodal
  points), where the geodesic is not unique and only the knot conditions and finiteness are
  promised (the chosen branch is deterministic);
* float32: values and velocities against the float64 evaluation of the same (float32) data,
  within a tolerance scaled by the conditioning of the case (the angle a component travels);
* a quaternion sign flip between knots (q and −q are one rotation) changes nothing: the
  rotation matrices of the flipped spline equal those of the unflipped one;
* the tuning step never increases the objective and keeps the knot times increasing.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _mpref import Reference
from helpers import geodesic_angle

import jaxspline as js
from jaxspline.manifolds import SE3, SO, SO3, Euclidean, Product, Sphere
from jaxspline.manifolds._so3 import quaternion_to_matrix

MANIFOLDS = {
    "r3": Euclidean(3),
    "so3": SO3(),
    "so3_quat": SO3(representation="quaternion"),
    "so4": SO(4),
    "se3": SE3(),
    "sphere2": Sphere(2),
    "so3xr3": Product(SO3(), Euclidean(3)),
}

CASES = ["generic", "zero_velocity", "identical", "near_identical", "pi_minus", "pi",
         "short", "long", "many_turns"]
#: the cases on the cut locus (no unique geodesic: no interior reference)
CUT_LOCUS = {"pi"}
TURNS = 20 * np.pi + 0.3  # a component rotates by 10 turns and 0.3 rad within one segment

# --- building the edge problems -------------------------------------------------------------


def _kind(man):
    if isinstance(man, Product):
        return tuple(_kind(f) for f in man.factors)
    if isinstance(man, Euclidean):
        return "euclidean"
    if isinstance(man, SO3):
        return "so3_quat" if man.representation == "quaternion" else "so3"
    if isinstance(man, Sphere):
        return "sphere"
    return "se3" if isinstance(man, SE3) else "son"


def _unit_direction(man, rng, p):
    """A unit tangent at p (tangent coordinates) whose rotation part, if any, has norm 1."""
    if isinstance(man, Product):
        return tuple(_unit_direction(f, rng, q) for f, q in zip(man.factors, p, strict=True))
    if isinstance(man, Sphere):
        u = rng.normal(size=man.d + 1)
        u -= np.dot(u, p) * p
        return u / np.linalg.norm(u)
    if isinstance(man, (Euclidean, SO3)):
        u = rng.normal(size=3 if isinstance(man, SO3) else man.d)
        return u / np.linalg.norm(u)
    if isinstance(man, SE3):
        w = rng.normal(size=3)
        return np.concatenate([w / np.linalg.norm(w), 0.5 * rng.normal(size=3)])
    if isinstance(man, SO):  # a rotation in one plane: its angle is the coordinate
        return np.eye(man.tangent_shape[0])[0]
    raise TypeError(man)


def _cut_pair(man, rng):
    """Two points exactly at each other's cut locus (rotation by exactly π; antipodes)."""
    if isinstance(man, Product):
        pairs = [_cut_pair(f, rng) for f in man.factors]
        return tuple(a for a, _ in pairs), tuple(b for _, b in pairs)
    if isinstance(man, Euclidean):
        return np.zeros(man.d), np.pi * np.ones(man.d) / np.sqrt(man.d)
    if isinstance(man, Sphere):
        p = rng.normal(size=man.d + 1)
        p /= np.linalg.norm(p)
        return p, -p
    u = np.array([0.0, 0.6, 0.8])
    half_turn = 2.0 * np.outer(u, u) - np.eye(3)  # exactly symmetric: exactly the cut locus
    if isinstance(man, SO3):
        if man.representation == "quaternion":
            return np.array([1.0, 0, 0, 0]), np.concatenate([[0.0], u])
        return np.eye(3), half_turn
    if isinstance(man, SE3):
        g = np.eye(4)
        g[:3, :3], g[:3, 3] = half_turn, [0.3, -1.0, 2.0]
        return np.eye(4), g
    d = man.d
    return np.eye(d), np.diag([-1.0, -1.0] + [1.0] * (d - 2))


def _tmap(f, *trees):
    return jax.tree.map(f, *trees)


def _with(tree, i, value):
    """A copy of the batched tree with entry i replaced."""

    def put(a, v):
        a = np.array(a)
        a[i] = np.asarray(v)
        return a

    return _tmap(put, tree, value)


def _take(tree, i):
    return _tmap(lambda a: np.asarray(a)[i], tree)


def build_cases(name):
    """{case: (times (4,), points, velocities)} in float64 numpy for one manifold."""
    man = MANIFOLDS[name]
    rng = np.random.default_rng(7)
    exp = lambda p, v: _tmap(np.asarray, man.exp(  # noqa: E731
        _tmap(jnp.asarray, p), _tmap(jnp.asarray, v)))

    def transport(p_from, p_to, v):  # a tangent at p_from, made tangent at p_to
        amb = man.to_ambient(_tmap(jnp.asarray, p_from), _tmap(jnp.asarray, v))
        return _tmap(np.asarray, man.project(_tmap(jnp.asarray, p_to), amb))

    kp, kv = jax.random.split(jax.random.PRNGKey(3))
    points = _tmap(np.asarray, man.random_point(kp, (4,), dtype=jnp.float64))
    keys = jax.random.split(kv, 4)
    vel = _tmap(np.asarray, jax.vmap(lambda k, p: man.random_tangent(k, p, 0.5))(
        keys, _tmap(jnp.asarray, points)))
    zero = _tmap(np.zeros_like, vel)
    times = np.array([0.0, 1.0, 2.0, 3.0])
    p1, v1 = _take(points, 1), _take(vel, 1)
    u = _unit_direction(man, rng, p1)
    delta = 1e-7 if isinstance(man, Sphere) else 1e-8

    cases = {"generic": (times, points, vel), "zero_velocity": (times, points, zero)}
    cases["identical"] = (times, _with(points, 2, p1), _with(vel, 2, v1))
    p2 = exp(p1, _tmap(lambda x: delta * x, u))
    cases["near_identical"] = (times, _with(points, 2, p2), _with(vel, 2, transport(p1, p2, v1)))
    p2 = exp(p1, _tmap(lambda x: (np.pi - 1e-6) * x, u))
    still = _with(_with(vel, 1, _take(zero, 1)), 2, _take(zero, 2))
    cases["pi_minus"] = (times, _with(points, 2, p2), still)
    a, b = _cut_pair(man, rng)
    cases["pi"] = (times, _with(_with(points, 1, a), 2, b), still)
    cases["short"] = (np.array([0.0, 1e-6, 1.0, 2.0]), points, vel)
    cases["long"] = (np.array([0.0, 1.0, 1.0 + 1e6, 2.0 + 1e6]), points, vel)
    p2 = _take(points, 2)
    fast1 = _tmap(lambda x: TURNS * x, u)
    fast2 = transport(p1, p2, fast1)
    cases["many_turns"] = (times, points, _with(_with(vel, 1, fast1), 2, fast2))
    if name == "so3_quat":
        cases["sign_flip"] = (times, _tmap(lambda q: q * np.array([1, 1, -1, 1.0])[:, None],
                                           points), vel)
    return cases


def query_times(times):
    """The 4 knots (exactly), then τ = 1/4, 1/2, 3/4 on each segment (13 queries)."""
    h = np.diff(times)
    inner = [times[i] + tau * h[i] for i in range(3) for tau in (0.25, 0.5, 0.75)]
    return np.concatenate([times, inner])


def stack_cases(cases):
    names = list(cases)
    times = np.stack([cases[c][0] for c in names])
    points = _tmap(lambda *a: np.stack(a), *[cases[c][1] for c in names])
    vel = _tmap(lambda *a: np.stack(a), *[cases[c][2] for c in names])
    tq = np.stack([query_times(cases[c][0]) for c in names])
    return names, times, points, vel, tq


# --- the report: every public function on every problem, in one compilation ------------------


def _sq(tree):
    return sum(jnp.sum(x * x) for x in jax.tree.leaves(tree))


@functools.partial(jax.jit, static_argnames="manifold")
def report(times, points, vel, tq, manifold):
    man = manifold

    def one(times, points, vel, tq):
        s = js.interpolate(times, points, vel, m=2, manifold=man)

        def loss(times, deltas, vel):
            pts = jax.vmap(man.exp)(points, deltas)
            tangent = jax.vmap(lambda p, v: man.project(p, man.to_ambient(p, v)))(pts, vel)
            sp = js.interpolate(times, pts, tangent, m=2, manifold=man)
            return _sq(sp(tq)) + _sq(sp.velocity(tq))

        deltas = jax.tree.map(jnp.zeros_like, vel)
        grads = jax.grad(loss, argnums=(0, 1, 2))(times, deltas, vel)
        tuned, hist = js.tune(s, "acceleration", steps=1)
        left, right = s.components(tq)
        return dict(
            left=left,
            right=right,
            value=s(tq),
            velocity=s.velocity(tq),
            covariant=s.covariant_acceleration(tq),
            energy=js.energy(s),
            arc_length=js.arc_length(s),
            grads=grads,
            tuned_times=tuned.times,
            tuned_velocities=tuned.velocities,
            tuned_energy=js.energy(tuned),
            tune_loss=hist.loss,
            tune_status=hist.status,
        )

    return jax.vmap(one)(times, points, vel, tq)


@functools.cache
def run(name, dtype_name):
    """(case names, inputs (float64 numpy), report (numpy)) for one manifold and dtype; the
    float32 report comes with the float64 report of the same float32 data (``ref``)."""
    man = MANIFOLDS[name]
    names, times, points, vel, tq = stack_cases(build_cases(name))
    dtype = jnp.dtype(dtype_name)
    cast = lambda tree: _tmap(lambda a: jnp.asarray(a, dtype), tree)  # noqa: E731
    args = cast((times, points, vel, tq))
    out = jax.tree.map(np.asarray, report(*args, manifold=man))
    data = _tmap(lambda a: np.asarray(a, np.float64), args)
    ref = None
    if dtype == jnp.float32:
        ref = jax.tree.map(np.asarray, report(*_tmap(jnp.asarray, data), manifold=man))
    return names, data, out, ref


# --- the checks -------------------------------------------------------------------------------


def _leaves(tree):
    return [np.asarray(x, np.float64) for x in jax.tree.leaves(tree)]


def _per_case_max(tree, n):
    """max |x| per case over every leaf of a batched tree: (n,)."""
    return np.max(np.stack([np.abs(x).reshape(n, -1).max(1) for x in _leaves(tree)]), 0)


def _rotations(name, values):
    """Quaternion values as rotation matrices (the reference's representation)."""
    if name == "so3_quat":
        return np.asarray(quaternion_to_matrix(jnp.asarray(values, jnp.float64)))
    return values


def _angle_scale(times, vel):
    """Θ per case: the largest angle (length) a component travels on a segment, h ‖v‖."""
    h = np.diff(times, axis=-1)
    norms = np.sqrt(sum(np.sum(x.reshape(*x.shape[:2], -1) ** 2, -1) for x in _leaves(vel)))
    return np.max(h * np.maximum(norms[:, :-1], norms[:, 1:]), axis=-1)


def reference_values(name, data, names):
    """mpmath values at the interior queries (9 per case; NaN on the cut locus)."""
    man = MANIFOLDS[name]
    times, points, vel, tq = data
    kinds = _kind(man)
    factors = man.factors if isinstance(man, Product) else (man,)
    kinds = kinds if isinstance(kinds, tuple) else (kinds,)
    refs = [Reference(k, hat=lambda v, f=f: np.asarray(f.hat(jnp.asarray(v))))
            for k, f in zip(kinds, factors, strict=True)]
    pts = points if isinstance(points, tuple) else (points,)
    vls = vel if isinstance(vel, tuple) else (vel,)
    out = []
    for ref, p, v in zip(refs, pts, vls, strict=True):
        shape = (3, 3) if ref.kind == "so3_quat" else p.shape[2:]
        vals = np.full((len(names), 9, *shape), np.nan)
        for c, case in enumerate(names):
            if case in CUT_LOCUS:
                continue
            for j, t in enumerate(tq[c, 4:]):
                vals[c, j] = ref(times[c], p[c], v[c], t).reshape(shape)
        out.append(vals)
    return tuple(out) if isinstance(man, Product) else out[0]


def conditioning(name, data, out64):
    """κ (cases, queries) = 1 + Θ + 1/(π − θ): Θ the angle a component travels on the
    segment (h ‖v‖), θ the angle of the geodesic from l to r at the query."""
    man = MANIFOLDS[name]
    times, _, vel, _ = data
    theta = geodesic_angle(man, _tmap(lambda a: np.asarray(a, np.float64), out64["left"]),
                            _tmap(lambda a: np.asarray(a, np.float64), out64["right"]))
    gap = np.maximum(np.pi - theta, 1e-300)
    return 1.0 + _angle_scale(times, vel)[:, None] + 1.0 / gap


def _query_err(a, b, n):
    """max |a − b| per (case, query) over all point coordinates: (n, 13)."""
    errs = [np.abs(np.asarray(x, np.float64) - y).reshape(n, x.shape[1], -1).max(-1)
            for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)]
    return np.max(np.stack(errs), 0)


def _query_scale(a, n):
    """1 + max |a| per case over queries and coordinates: (n, 1)."""
    return 1.0 + _per_case_max(a, n)[:, None]


EPS = {"float64": float(np.finfo(np.float64).eps), "float32": float(np.finfo(np.float32).eps)}
#: C in   |error| <= C · eps · κ · scale   (κ from :func:`conditioning`; scale = 1 + the size of
#: the quantity in the case). Worst measured ratios |error| / (eps κ scale) over the whole
#: matrix (2026-12-15), which C bounds with a margin of 3-13:
#:   knot values 1.6 (SO(4))              knot velocities 29.9 (SO(4), float64, the last knot
#:   on manifold 10.0 (SO(4), float64)      of a segment whose geodesic angle is near π: the
#:   values vs mpmath 1.3 (SO(4))           velocity goes through the derivative of the log,
#:   float32 vs float64 3.5 (SO(4))         conditioned worse than the log itself); 6.5 else
C = {"knot values": 20.0, "knot velocities": 100.0, "on_manifold": 50.0, "reference": 20.0,
     "float32": 20.0}


#: Known non-finite outputs, (manifold, dtype) -> [(function, case)]: none. The SE3 float32
#: defect listed here until 2026-12-16 (h = 1e6: NaN gradients of a loss of velocities, tune
#: status 3) went with the nested forward mode the time derivatives used (issue 12); the
#: time jets of jaxspline/_jets.py are finite there.
KNOWN_NONFINITE: dict = {}


def _cut_locus(name, dtype):
    """Cases without a unique geodesic: exactly π / antipodal; in float32 on spheres also
    π − 1e-6 (‖p + q‖ < 1e-3 is treated as antipodal there, by policy)."""
    if dtype == "float32" and "sphere" in name:
        return {"pi", "pi_minus"}
    return set(CUT_LOCUS)


def _ratio(err, eps, kappa, scale):
    return err / (eps * kappa * scale)


RATIOS = {}  # (name, dtype, check) -> worst ratio, for the record


def _record(name, dtype, check, ratio, names, mask=None):
    ratio = np.where(mask, ratio, 0.0) if mask is not None else ratio
    worst = float(np.max(ratio))
    RATIOS[(name, dtype, check)] = (worst, names[int(np.argmax(np.max(ratio, -1)))])
    return worst


#: Both dtypes of a manifold run in one xdist worker (``--dist loadgroup``): the float32 cell
#: also needs the float64 report (of its float32 data), the same compiled program as the float64
#: cell's, which the worker's jit cache then compiles once.
CELLS = [pytest.param(name, dtype, marks=pytest.mark.xdist_group(f"edge-{name}"))
         for name in MANIFOLDS for dtype in ("float64", "float32")]


@pytest.mark.parametrize(("name", "dtype"), CELLS)
def test_edge_matrix(name, dtype):
    names, data, out, ref = run(name, dtype)
    n = len(names)
    man = MANIFOLDS[name]
    times, points, vel, _ = data

    # 1. finite values and gradients everywhere, every function (except the known defect
    # below, which must keep failing until it is fixed, then leave this list)
    bad = sorted({(key, names[c]) for key, tree in out.items() for leaf in jax.tree.leaves(tree)
                  for c in np.flatnonzero(~np.isfinite(leaf).reshape(n, -1).all(1))})
    known = [k for k in KNOWN_NONFINITE.get((name, dtype), []) if k[0] != "tune status 3"]
    assert bad == known, f"non-finite outputs (function, case): {bad}; known: {known}"

    # 2. one tuning step: finite, never worse, knot times still increasing
    stopped = [("tune status 3", names[c]) for c in np.flatnonzero(out["tune_status"] == 3)]
    known = [k for k in KNOWN_NONFINITE.get((name, dtype), []) if k[0] == "tune status 3"]
    assert stopped == known, f"tune met a non-finite objective or gradient: {stopped}"
    loss = out["tune_loss"]
    assert np.all(loss[:, -1] <= loss[:, 0]), [names[c] for c in np.flatnonzero(
        loss[:, -1] > loss[:, 0])]
    assert np.all(np.diff(out["tuned_times"], axis=-1) > 0)

    out64 = out if dtype == "float64" else ref
    kappa = conditioning(name, data, out64)
    eps = EPS[dtype]
    cut = np.array([c in _cut_locus(name, dtype) for c in names])[:, None]

    # 3. interpolation conditions at the knots (ends included)
    knot_vals = _rotations(name, _tmap(lambda a: a[:, :4], out["value"]))
    want = _rotations(name, points)
    r = _ratio(_query_err(knot_vals, want, n), eps, kappa[:, :4], _query_scale(want, n))
    assert _record(name, dtype, "knot values", r, names) <= C["knot values"], RATIOS
    knot_vel = _tmap(lambda a: a[:, :4], out["velocity"])
    r = _ratio(_query_err(knot_vel, vel, n), eps, kappa[:, :4], _query_scale(vel, n))
    assert _record(name, dtype, "knot velocities", r, names) <= C["knot velocities"], RATIOS

    # 4. on the manifold
    err = np.asarray(jax.vmap(jax.vmap(man.point_error))(
        _tmap(lambda a: jnp.asarray(a, jnp.float64), out["value"])))
    r = _ratio(err, eps, kappa, 1.0)
    assert _record(name, dtype, "on manifold", r, names) <= C["on_manifold"], RATIOS

    # 5. accuracy: float64 against mpmath, float32 against float64 of the same data
    if dtype == "float64":
        mpv = reference_values(name, data, names)
        inner = _rotations(name, _tmap(lambda a: a[:, 4:], out["value"]))
        err = _query_err(inner, _tmap(lambda a: np.nan_to_num(a), mpv), n)
        r = _ratio(err, eps, kappa[:, 4:], _query_scale(mpv if not cut.any() else inner, n))
        assert _record(name, dtype, "values vs mpmath", r, names, ~cut) <= C["reference"], \
            RATIOS
    else:
        for key in ("value", "velocity"):
            a, b = out[key], ref[key]
            if key == "value":
                a, b = _rotations(name, a), _rotations(name, b)
            r = _ratio(_query_err(a, b, n), eps, kappa, _query_scale(b, n))
            assert _record(name, dtype, f"{key} vs float64", r, names, ~cut) <= C["float32"], \
                RATIOS

    # 6. a quaternion sign flip between knots is the same rotation: the same curve
    if name == "so3_quat":
        g, f = names.index("generic"), names.index("sign_flip")
        rot = _rotations(name, out["value"])
        err = np.abs(rot[f] - rot[g]).max()
        assert err <= C["knot values"] * eps * float(np.max(kappa[g])), err
