"""The edge-case matrix: every manifold x every public function x {float32, float64} x edge inputs.

Each manifold gets one batch of 4-knot, 3-segment problems (m = 2, k = 1); the edge sits on
the middle segment (knots 1 and 2). One jitted, vmapped report per manifold evaluates, on
every problem, at the 4 knots (ends included, exactly) and at τ = 1/4, 1/2, 3/4 of every
segment:

  spline(t) (at these 13 queries the row layout, ``layout="auto"``) and
  spline(t, layout="columns") (the column formulas of larger batches), spline.velocity and
  spline.covariant_acceleration (the tangent projections of
  spline.derivative(t, 1) and (t, 2), which they call), spline.components,
  js.energy, js.arc_length (js.peak_speed and the penalties use the same velocity and
  acceleration samples), the gradient of a loss of values and velocities
  with respect to the knot times, the points (moved along the manifold) and the velocities,
  and one step of js.tune (default L-BFGS, "acceleration", velocities and times free).

Expected (the constants C below state the tolerances, with the measured worst cases):

* everything finite, in both dtypes, for every edge input (never a silent NaN);
* float64: the interpolation conditions at every knot (Theorems 3.1, 4.1, 4.2), the points on
  the manifold, and the interior values against the independent mpmath reference of
  tests/_mpref.py (40 digits), except on a segment at the cut locus (a rotation by exactly
  π, antipodal points: the middle segment of "pi"), where the geodesic is not unique and only
  the knot conditions and finiteness are promised (the chosen branch is deterministic); the
  other segments of that case are checked like any other;
* float32: values and velocities against the float64 evaluation of the same (float32) data;
* every tolerance is C eps κ (size), with κ = 1 + Θ + 1/(π − θ) and the size of the quantity
  taken per segment from the input data and the mpmath components (``segments``), so the
  ordinary segments of a case with one ill-conditioned segment keep ordinary tolerances;
* a quaternion sign flip between knots (q and −q are one rotation) changes nothing: the
  rotation matrices of the flipped spline equal those of the unflipped one;
* the tuning step never increases the objective (js.energy recomputed before and after, not
  the tuner's record) and keeps the knot times increasing.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _mpref import Reference
from helpers import rotation_angle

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

CASES = [
    "generic",
    "zero_velocity",
    "identical",
    "near_identical",
    "pi_minus",
    "pi",
    "short",
    "long",
    "many_turns",
]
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

    def exp(p, v):
        return _tmap(np.asarray, man.exp(_tmap(jnp.asarray, p), _tmap(jnp.asarray, v)))

    def transport(p_from, p_to, v):  # a tangent at p_from, made tangent at p_to
        amb = man.to_ambient(_tmap(jnp.asarray, p_from), _tmap(jnp.asarray, v))
        return _tmap(np.asarray, man.project(_tmap(jnp.asarray, p_to), amb))

    kp, kv = jax.random.split(jax.random.PRNGKey(3))
    points = _tmap(np.asarray, man.random_point(kp, (4,), dtype=jnp.float64))
    keys = jax.random.split(kv, 4)
    vel = _tmap(
        np.asarray,
        jax.vmap(lambda k, p: man.random_tangent(k, p, 0.5))(keys, _tmap(jnp.asarray, points)),
    )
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
        cases["sign_flip"] = (
            times,
            _tmap(lambda q: q * np.array([1, 1, -1, 1.0])[:, None], points),
            vel,
        )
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
            value_columns=s(tq, layout="columns"),
            velocity=s.velocity(tq),
            covariant=s.covariant_acceleration(tq),
            energy=js.energy(s),
            arc_length=js.arc_length(s),
            grads=grads,
            tuned_times=tuned.times,
            tuned_velocities=tuned.velocities,
            tuned_energy=js.energy(tuned),
            tune_status=hist.status,
            tune_steps=hist.num_steps,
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


def _rotations(name, values):
    """Quaternion values as rotation matrices (the reference's representation)."""
    if name == "so3_quat":
        return np.asarray(quaternion_to_matrix(jnp.asarray(values, jnp.float64)))
    return values


def reference_values(name, data, cut):
    """mpmath values at the interior queries (9 per case; NaN on the cut-locus segments,
    ``cut`` (cases, 3))."""
    times, points, vel, tq = data
    out = []
    for (ref, kind), p, v in zip(
        _references(name), _factor_leaves(name, points), _factor_leaves(name, vel), strict=True
    ):
        shape = (3, 3) if kind == "so3_quat" else p.shape[2:]
        vals = np.full((times.shape[0], 9, *shape), np.nan)
        for c in range(times.shape[0]):
            for j, t in enumerate(tq[c, 4:]):
                if not cut[c, SEGMENT[4 + j]]:
                    vals[c, j] = ref(times[c], p[c], v[c], t).reshape(shape)
        out.append(vals)
    return tuple(out) if isinstance(MANIFOLDS[name], Product) else out[0]


#: the segment each of the 13 queries is evaluated on (the library's convention,
#: ``Spline.__call__``: knot t_i belongs to segment i at τ = 0, the last knot to the last
#: segment at τ = 1), then the 3 interior queries of each segment
SEGMENT = np.array([0, 1, 2, 2] + [i for i in range(3) for _ in range(3)])
QUERY = [f"t{i}" for i in range(4)] + [
    f"seg{i} τ={t}" for i in range(3) for t in ("1/4", "1/2", "3/4")
]
TAUS = (0.0, 0.25, 0.5, 0.75, 1.0)  # where θ is sampled: the queries of a segment


def _references(name):
    """[(Reference, kind)] per factor of the manifold."""
    man = MANIFOLDS[name]
    kinds = _kind(man)
    factors = man.factors if isinstance(man, Product) else (man,)
    kinds = kinds if isinstance(kinds, tuple) else (kinds,)
    return [
        (Reference(k, hat=lambda v, f=f: np.asarray(f.hat(jnp.asarray(v)))), k)
        for k, f in zip(kinds, factors, strict=True)
    ]


def _factor_leaves(name, tree):
    return tree if isinstance(MANIFOLDS[name], Product) else (tree,)


def _angle_length(kind, a, b):
    """(θ, length) from point a to point b, both 2-d float64 arrays from the reference's
    components: θ the geodesic angle of the rotation part (0 in R^d; the sphere's angle), the
    length that angle plus the distance of the translation part (R^d, SE3)."""
    if kind == "euclidean":
        return 0.0, float(np.linalg.norm(b - a))
    if kind == "sphere":
        a, b = a[:, 0], b[:, 0]
        c = float(np.dot(a, b))
        th = float(np.arctan2(np.linalg.norm(b - c * a), c))
        return th, th
    k = 3 if kind == "se3" else a.shape[0]
    th = float(rotation_angle(b[:k, :k] @ a[:k, :k].T))
    return th, th + (float(np.linalg.norm(b[:3, 3] - a[:3, 3])) if kind == "se3" else 0.0)


def segments(name, data):
    """Per-segment conditioning and sizes (cases, 3), from the input data (float64 numbers of
    the cell's data) and the mpmath components l, r, never from the library's output:

    * κ = 1 + Θ + 1/(π − θ) (README "Numerical guarantees"): Θ = h max(‖v_i‖, ‖v_{i+1}‖)
      the largest angle (length) a Taylor component travels on the segment, θ the largest
      geodesic angle from l(τ) to r(τ) over the segment's query points τ = 0, 1/4, 1/2, 3/4, 1
      (the rotation part; the largest factor on products; 0 in R^d);
    * ``value``: 1 + the largest entry of the points: in R^d of the segment's two data points
      (|s| <= |p| + Θ, and Θ is in κ already), elsewhere of the components l(τ), r(τ)
      (rotation matrices for quaternions): on SE3 the translation grows along the screw by up
      to h‖v‖ and the rotation's error eps Θ acts on it (1.5e5 on the h = 1e6 segment);
    * ``knot_velocity``: 1 + max(‖v_i‖, ‖v_{i+1}‖), the data velocities (README's 1 + ‖v‖);
    * ``velocity``: (1 + 3 max ‖v‖ + 2 L/h)(1 + T), a bound on the speed on the segment
      (|ṡ| <= ‖v‖ + φ'max (L + Θ)/h, φ'max = 15/8, L the length from p_i to p_{i+1}) times,
      on SE3, 1 + T with T the largest translation of the components (the spatial twist
      carries ω × t).
    """
    times, points, vel, _ = data
    n = times.shape[0]
    h = np.diff(times, axis=-1)
    vnorm = np.sqrt(sum(np.sum(x.reshape(n, 4, -1) ** 2, -1) for x in _leaves(vel)))
    vmax = np.maximum(vnorm[:, :-1], vnorm[:, 1:])
    theta, length, size, trans = (np.zeros((n, 3)) for _ in range(4))
    for (ref, kind), p, v in zip(
        _references(name), _factor_leaves(name, points), _factor_leaves(name, vel), strict=True
    ):
        for c in range(n):
            for i in range(3):
                comps = [
                    ref.components(p[c, i], v[c, i], p[c, i + 1], v[c, i + 1], h[c, i], tau)
                    for tau in TAUS
                ]
                th = max(_angle_length(kind, lt, rt)[0] for lt, rt in comps)
                start, end = comps[0][0], comps[-1][1]  # l(0) = p_i, r(1) = p_{i+1}
                theta[c, i] = max(theta[c, i], th)
                length[c, i] += _angle_length(kind, start, end)[1]
                pts = [start, end] if kind == "euclidean" else [x for lr in comps for x in lr]
                size[c, i] = max([size[c, i]] + [np.abs(x).max() for x in pts])
                if kind == "se3":
                    trans[c, i] = max(np.linalg.norm(x[:3, 3]) for x in pts)
    angle = h * vmax
    gap = np.maximum(np.pi - theta, 1e-300)
    return dict(
        kappa=1.0 + angle + 1.0 / gap,
        value=1.0 + size,
        knot_velocity=1.0 + vmax,
        velocity=(1.0 + 3.0 * vmax + 2.0 * length / h) * (1.0 + trans),
        theta=theta,
        Theta=angle,
    )


def _per_query(seg):
    """A per-segment array (cases, 3) at the 13 queries (cases, 13)."""
    return seg[:, SEGMENT]


def _query_err(a, b, n):
    """max |a − b| per (case, query) over all point coordinates: (n, queries)."""
    errs = [
        np.abs(np.asarray(x, np.float64) - y).reshape(n, x.shape[1], -1).max(-1)
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    ]
    return np.max(np.stack(errs), 0)


EPS = {"float64": float(np.finfo(np.float64).eps), "float32": float(np.finfo(np.float32).eps)}
#: C in   |error| <= C · eps · κ · scale, README's bounds (κ and the scales per segment, from
#: the data and the mpmath components: :func:`segments`; knots with the segment they are
#: evaluated on). Worst measured ratios |error| / (eps κ scale) over the whole matrix
#: (2026-12-16; cell, case, query):
#:   knot values         0.41 (SO3 float64, pi_minus, t2)
#:   knot velocities     0.53 (SO3 x R3 float64, short, t0)
#:   on manifold         9.4  (SO(4) float64, short, seg0 τ=1/2; 6.5 in float32)
#:   values vs mpmath    1.1  (SO(4), short, seg0 τ=1/2)
#:   float32 vs float64  2.2  (SO(4), long, seg1 τ=1/4, values; velocities 1.4, SO(4) short)
#: (with κ and scales per case, taken from the output, until 2026-12-15: 1.6, 29.9, 10.0, 1.3
#: and 3.5).
C = {
    "knot values": 20.0,
    "knot velocities": 100.0,
    "on_manifold": 50.0,
    "reference": 20.0,
    "float32": 20.0,
}


#: The report's two value keys (``spline(t)``, the rows at its 13 queries, and the column
#: layout) and the suffix of their checks' names.
VALUE_LAYOUTS = {"value": "", "value_columns": " (columns)"}


#: Known non-finite outputs, (manifold, dtype) -> [(function, case)]: none. The SE3 float32
#: defect listed here until 2026-12-16 (h = 1e6: NaN gradients of a loss of velocities, tune
#: status 3) went with the nested forward mode the time derivatives used (issue 12); the
#: time jets of jaxspline/_jets.py are finite there.
KNOWN_NONFINITE: dict = {}

#: Known increases of js.energy by the tuning step, (manifold, dtype) -> [case]: none. Every
#: float32 "short" cell (h = 1e-6) was listed here on 2026-12-16: with no step taken, tune
#: returned its input moved by the round trip of `_tune._merge` (knot time 1e-6 ->
#: 9.999998e-07, velocities re-projected), and E ∝ h^-3 rose by 7e-7..9e-7 relative; tune now
#: returns the input bit for bit when no step changed the parameters.
KNOWN_TUNE_WORSE: dict = {}


def cut_segments(name, dtype, names):
    """(cases, 3): the segments without a unique geodesic, the middle segment of "pi" (exactly
    π / antipodal); in float32 on spheres also of "pi_minus" (π − 1e-6: ‖p + q‖ < 1e-3 is
    treated as antipodal there, by policy). None in R^d. The other two segments of these
    cases are ordinary and checked as such."""
    cases = {"pi", "pi_minus"} if dtype == "float32" and "sphere" in name else set(CUT_LOCUS)
    if isinstance(MANIFOLDS[name], Euclidean):
        cases = set()
    out = np.zeros((len(names), 3), bool)
    out[:, 1] = [c in cases for c in names]
    return out


def _ratio(err, eps, kappa, scale):
    return err / (eps * kappa * scale)


RATIOS = {}  # (name, dtype, check) -> (worst ratio, case, query), for the record


def _record(name, dtype, check, ratio, names, mask=None):
    ratio = np.where(mask, ratio, 0.0) if mask is not None else ratio
    c, q = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    worst = float(ratio[c, q])
    RATIOS[(name, dtype, check)] = (worst, names[c], QUERY[q + (4 if ratio.shape[1] == 9 else 0)])
    return worst


#: Both dtypes of a manifold run in one xdist worker (``--dist loadgroup``): the float32 cell
#: also needs the float64 report (of its float32 data), the same compiled program as the float64
#: cell's, which the worker's jit cache then compiles once.
CELLS = [
    pytest.param(name, dtype, marks=pytest.mark.xdist_group(f"edge-{name}"))
    for name in MANIFOLDS
    for dtype in ("float64", "float32")
]


@pytest.mark.parametrize(("name", "dtype"), CELLS)
def test_edge_matrix(name, dtype, request):
    """Every check of the module docstring on one (manifold, dtype) cell; the checks after the
    finiteness one all run, and the cell fails with the list of those that failed. The worst
    ratios go to the junit record (``--junitxml``) as ``ratios``."""
    names, data, out, ref = run(name, dtype)
    n = len(names)
    man = MANIFOLDS[name]
    times, points, vel, _ = data
    failed = []

    def bound(check, ratio, c, mask=None):
        worst = _record(name, dtype, check, ratio, names, mask)
        if not worst <= c:
            failed.append((check, RATIOS[(name, dtype, check)], f"bound {c}"))

    # 1. finite values and gradients everywhere, every function (an entry in KNOWN_NONFINITE
    # must keep failing until it is fixed, then leave the list)
    bad = sorted(
        {
            (key, names[c])
            for key, tree in out.items()
            for leaf in jax.tree.leaves(tree)
            for c in np.flatnonzero(~np.isfinite(leaf).reshape(n, -1).all(1))
        }
    )
    known = [k for k in KNOWN_NONFINITE.get((name, dtype), []) if k[0] != "tune status 3"]
    assert bad == known, f"non-finite outputs (function, case): {bad}; known: {known}"

    # 2. one tuning step: finite, never worse, knot times still increasing. "Never worse" is
    # js.energy (the "acceleration" objective) recomputed in the report's program on the input
    # and on the returned spline, not the tuner's own loss record; exactly, no slack.
    stopped = [("tune status 3", names[c]) for c in np.flatnonzero(out["tune_status"] == 3)]
    known = [k for k in KNOWN_NONFINITE.get((name, dtype), []) if k[0] == "tune status 3"]
    if stopped != known:
        failed.append(("tune met a non-finite objective or gradient", stopped))
    before, after = out["energy"].astype(np.float64), out["tuned_energy"].astype(np.float64)
    worse = [names[c] for c in np.flatnonzero(~(after <= before))]
    if worse != KNOWN_TUNE_WORSE.get((name, dtype), []):
        failed.append(
            (
                "tune increased js.energy",
                [
                    (names[c], before[c], after[c], int(out["tune_steps"][c]))
                    for c in np.flatnonzero(~(after <= before))
                ],
            )
        )
    if not np.all(np.diff(out["tuned_times"], axis=-1) > 0):
        failed.append(("tuned knot times not increasing", out["tuned_times"]))

    geo = segments(name, data)
    kappa = _per_query(geo["kappa"])
    eps = EPS[dtype]
    cut = _per_query(cut_segments(name, dtype, names))

    # 3. interpolation conditions at the knots (ends included), each with the κ and sizes of
    # the segment it is evaluated on (SEGMENT)
    for key, suffix in VALUE_LAYOUTS.items():
        knot_vals = _rotations(name, _tmap(lambda a: a[:, :4], out[key]))
        want = _rotations(name, points)
        bound(
            "knot values" + suffix,
            _ratio(
                _query_err(knot_vals, want, n),
                eps,
                kappa[:, :4],
                _per_query(geo["value"])[:, :4],
            ),
            C["knot values"],
        )
    knot_vel = _tmap(lambda a: a[:, :4], out["velocity"])
    bound(
        "knot velocities",
        _ratio(
            _query_err(knot_vel, vel, n), eps, kappa[:, :4], _per_query(geo["knot_velocity"])[:, :4]
        ),
        C["knot velocities"],
    )

    # 4. on the manifold
    for key, suffix in VALUE_LAYOUTS.items():
        err = np.asarray(
            jax.vmap(jax.vmap(man.point_error))(
                _tmap(lambda a: jnp.asarray(a, jnp.float64), out[key])
            )
        )
        bound("on manifold" + suffix, _ratio(err, eps, kappa, 1.0), C["on_manifold"])

    # 5. accuracy: float64 against mpmath (scale 1 + the largest reference entry on the
    # segment), float32 against float64 of the same data (sizes from the data, `segments`)
    if dtype == "float64":
        mpv = _tmap(np.nan_to_num, reference_values(name, data, cut_segments(name, dtype, names)))
        size = np.max(np.stack([np.abs(x).reshape(n, 3, -1).max(-1) for x in _leaves(mpv)]), 0)
        for key, suffix in VALUE_LAYOUTS.items():
            inner = _rotations(name, _tmap(lambda a: a[:, 4:], out[key]))
            bound(
                "values vs mpmath" + suffix,
                _ratio(
                    _query_err(inner, mpv, n), eps, kappa[:, 4:], 1.0 + np.repeat(size, 3, axis=1)
                ),
                C["reference"],
                ~cut[:, 4:],
            )
    else:
        for key, scale in (
            ("value", geo["value"]),
            ("value_columns", geo["value"]),
            ("velocity", geo["velocity"]),
        ):
            a, b = out[key], ref[key]
            if key != "velocity":
                a, b = _rotations(name, a), _rotations(name, b)
            bound(
                f"{key} vs float64",
                _ratio(_query_err(a, b, n), eps, kappa, _per_query(scale)),
                C["float32"],
                ~cut,
            )

    # 6. a quaternion sign flip between knots is the same rotation: the same curve
    if name == "so3_quat":
        g, f = names.index("generic"), names.index("sign_flip")
        rot = _rotations(name, out["value"])
        err = np.abs(rot[f] - rot[g]).reshape(1, 13, -1).max(-1)
        bound("sign flip", _ratio(err, eps, kappa[g : g + 1], 1.0), C["knot values"])

    request.node.user_properties.append(
        ("ratios", {k[2]: v for k, v in RATIOS.items() if k[:2] == (name, dtype)})
    )
    assert not failed, failed
