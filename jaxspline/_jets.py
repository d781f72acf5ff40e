"""Time jets: a spline point and its first K time derivatives, without nesting derivatives.

A segment point is s(τ) = geodesic(l(τ), r(τ), φ(τ)) (jaxspline/_two_step.py), a composition
of each manifold's exp, log and product formulas. Its jet takes two steps, as the formula does:

1. The jets of the components l(τ) and r(τ). Where the manifold has them in closed form
   (``Manifold.component_jet``: a 1-frame's component is a geodesic, on a Lie group
   d^n l/dt^n = Ξ^n l, on a sphere l^(n+2) = −|v|² l^(n); R^d's Taylor polynomials of any
   order), they cost K products of plain arrays. Otherwise (k-frames on curved manifolds)
   they run through the component formula as in step 2. The left and the right components
   are one batch (:func:`_component_jets`), so the formula is in the program once.
2. One Taylor-mode pass of the blend (:func:`~jaxspline._two_step.blend_point`) along those
   jets: every primitive maps the truncated Taylor series of its inputs to the series of its
   output by its own closed-form rule (Leibniz for products, the recurrences of sin, cos,
   exp, arctan2, ...). The program therefore grows like K² in the order K at most, where
   nested forward mode (``jvp`` of ``jvp`` ...) grows like 2^K, and the reverse mode that
   tuning takes of it inherits the difference.

The closed forms of step 1 take a third of the segment formula out of the Taylor arithmetic
(two of its exponentials, with their sin/cos and Taylor branches): measured in
benchmarks/README.md, "Closed-form component jets".

Conventions
-----------
* Derivatives are with respect to real time: on segment i, t = t_i + h_i τ, so
  d^j s/dt^j = h_i^{−j} d^j s/dτ^j with h_i fixed along the segment (DESIGN.md, "Real time").
  The jet is taken in τ and scaled.
* Jets are lists ``[s, s^(1), ..., s^(K)]`` of embedded (ambient) points and derivatives, each
  shaped like a batch of points, ``(B, *point_shape)`` (pytrees on products): every function
  here takes a batch of queries, each with its segment's frames (how the batch meets the
  Taylor pass: :func:`_batched_jet`).
* Covariant derivatives (the Levi-Civita connection of the metric induced by the embedding
  that ``manifold.project`` projects from, Section 4.1) of ṡ along s, in tangent coordinates:

    V_1 = project(s, ṡ),   V_2 = project(s, s̈),
    V_{j+1} = project(s, dA_j/dt)  with  A_j = to_ambient(s, V_j)   (j >= 2).

  V_1 is the velocity, V_2 the covariant acceleration D ṡ/dt, V_3 the covariant jerk D²ṡ/dt²,
  V_4 the covariant snap. In R^d they are s', s'', s''', s''''. On SO3, SO(d) (the Frobenius
  metric is bi-invariant) and spheres these are the Riemannian covariant derivatives; SE3 has
  no bi-invariant metric, and there the same formulas with SE3's ``project`` (the se(3) part
  of ṡ p⁻¹, spatial convention) and ``inner`` define a well-posed objective, not a
  Riemannian covariant derivative. The derivatives of A_j come from a second jet of the
  pointwise map (s, a) -> to_ambient(s, project(s, a)) along the jet of s, so no order is
  ever nested.

Two arithmetics of the same formulas
------------------------------------
* ``"jet"``: ``jax.experimental.jet``, each order its own array. Its programs grow like K² in
  the order K but fuse into few, fast loops: the fastest to *run* on many points.
* ``"stacked"``: jaxspline/_series.py, each series one array with the orders on a trailing
  axis and products as one matrix product. Its programs are a small multiple of the formula's
  size at every order: the fastest to *compile*, especially under the reverse mode of tuning,
  but 2–4x slower to run on large grids (measured in benchmarks/README.md, "Derivatives in
  closed form").

:func:`arithmetic` picks one from the static number of points a program evaluates: stacked
up to :data:`STACKED_MAX_POINTS` (the grids of tuning, fitting and retiming a spline of a few
dozen knots, and small query batches, where compile time is the first call's cost), jet
above (evaluation at many queries). Formulas without Taylor rules (``manifold.taylor_mode``
False: SO(d >= 5)) take ``"nested"`` forward mode.

Under :func:`~jaxspline._numerics.taylor_mode` the float64 sin/cos kernel (a custom_jvp,
which jet does not process) gives way to ``jnp.sin``/``jnp.cos``: jet values equal
``spline(t)`` to rounding, not bitwise.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from jax import lax
from jax.experimental import jet as _jet

from ._numerics import scale_rows, taylor_mode
from ._series import taylor as _stacked_taylor
from ._two_step import blend_point, component_time, segment_point

__all__ = [
    "segment_jet",
    "grid",
    "covariant_derivatives",
    "velocity_derivatives",
    "arithmetic",
    "STACKED_MAX_POINTS",
]

#: Programs evaluating at most this many points take the stacked arithmetic (module
#: docstring). At 512 points (32 segments × 16 quadrature nodes) a gradient of the covariant
#: jerk energy on SO3 runs in 16 ms stacked against 7 ms with jet, and compiles ~7 s faster.
STACKED_MAX_POINTS = 512


#: Up to this many queries the jets of the left and right components are one batch
#: (:func:`_component_jets`); above it, two calls. SE3 velocities at 10^6 queries took
#: 3.56–3.61 s in one batch against 3.25–3.54 s in two (the copies in and out), for no
#: measurable gain in compile.
ONE_BATCH_MAX_POINTS = 4096


def arithmetic(manifold, num_points: int) -> str:
    """The Taylor arithmetic for a program evaluating ``num_points`` points (static):
    ``"nested"`` without Taylor rules, else ``"stacked"`` up to :data:`STACKED_MAX_POINTS`,
    else ``"jet"``."""
    if not manifold.taylor_mode:
        return "nested"
    return "stacked" if num_points <= STACKED_MAX_POINTS else "jet"


def _series(x, order):
    """The Taylor input series of the jet variable itself: dx/dx = 1, higher terms 0."""
    return [jnp.ones_like(x)] + [jnp.zeros_like(x)] * (order - 1)


def _tree_jet(fun, primals: tuple, series: tuple, arithmetic: str = "jet"):
    """A Taylor-mode jet for pytree arguments and results, in the given ``arithmetic``
    (module docstring).

    ``series[i]`` is the list of derivative terms of ``primals[i]`` (each term a pytree like
    it). Returns (primal_out, [term_1, ..., term_K]) with each term a pytree like the output.
    ``"nested"``: the same jet by nested forward mode along the polynomial path
    x(u) = Σ_j x_j u^j / j! (whose derivatives at u = 0 are the given terms).
    """
    order = len(series[0])
    if arithmetic not in ("jet", "stacked", "nested"):
        raise ValueError(f"unknown Taylor arithmetic {arithmetic!r}")
    if arithmetic == "nested":

        def along_path(u):
            def path(x0, terms):
                out = x0
                for j, xj in enumerate(terms, start=1):
                    out = jax.tree.map(
                        lambda a, b, j=j: a + b * (u**j / math.factorial(j)), out, xj
                    )
                return out

            return fun(*(path(x0, terms) for x0, terms in zip(primals, series, strict=True)))

        u0 = jnp.zeros((), jax.tree.leaves(primals)[0].dtype)
        return _nested_jet(along_path, u0, order)
    leaves, tree = jax.tree.flatten(primals)
    terms = [jax.tree.leaves(tuple(s[j] for s in series)) for j in range(order)]
    leaf_series = [list(t) for t in zip(*terms, strict=True)]
    out_tree = []

    def flat_fun(*xs):
        out = fun(*jax.tree.unflatten(tree, xs))
        flat, t = jax.tree.flatten(out)
        out_tree.append(t)
        return flat

    run = _stacked_taylor if arithmetic == "stacked" else _jet.jet
    with taylor_mode(arithmetic):
        out, out_series = run(flat_fun, tuple(leaves), tuple(leaf_series))
    t = out_tree[0]
    return (
        jax.tree.unflatten(t, out),
        [jax.tree.unflatten(t, [s[j] for s in out_series]) for j in range(order)],
    )


def _nested_jet(fun, x, order: int):
    """(f(x), [f'(x), ..., f^(K)(x)]) by nested forward mode, for formulas without Taylor-mode
    rules (``manifold.taylor_mode`` False): each level differentiates the whole list below."""

    def lift(g):
        def lifted(y):
            primal, tangent = jax.jvp(g, (y,), (jnp.ones_like(y),))
            return (*primal, tangent[-1])

        return lifted

    f = lambda y: (fun(y),)  # noqa: E731
    for _ in range(order):
        f = lift(f)
    primal, *series = f(x)
    return primal, series


def _arithmetic_of(manifold, arithmetic):
    """``arithmetic``, or ``"nested"`` for formulas without Taylor rules."""
    return arithmetic if manifold.taylor_mode else "nested"


def grid(tau, per_segment):
    """The (segment, τ) grid as one batch, segment-major: ``per_segment`` (a pytree, leading
    axis n − 1) repeated for each of the q nodes ``tau`` (q,), and the nodes tiled; a result
    on the batch reshapes to (n − 1, q)."""
    q = tau.shape[0]
    rows = jax.tree.map(lambda x: jnp.repeat(x, q, axis=0), per_segment)
    return rows, jnp.tile(tau, jax.tree.leaves(per_segment)[0].shape[0])


def _batched_jet(fun, consts, primals: tuple, series: tuple, arithmetic: str):
    """:func:`_tree_jet` of a per-point ``fun(consts, *primals)`` at a batch of points: every
    leaf of ``consts`` (constant along the jet), ``primals`` and their ``series`` has a
    leading axis B, and each point's output depends on its own inputs only.

    ``"stacked"``: ONE Taylor pass over the vmapped ``fun``, so each primitive of the series
    arithmetic is traced once, with no batching layer under it (the stacked series serve the
    small, compile-bound programs: 35–40% less tracing for an SE3 or S^2 tune). ``"jet"`` and
    ``"nested"``: the per-point jet under ``jax.vmap``, whose per-order arrays XLA fuses into
    faster loops at many points (SE3 velocities at 10^5 queries: ~12% faster than the jet of
    the vmapped formula)."""
    if arithmetic == "stacked":
        return _tree_jet(lambda *x: jax.vmap(fun)(consts, *x), primals, series, arithmetic)

    def one(c, p, s):
        return _tree_jet(lambda *x: fun(c, *x), p, s, arithmetic)

    return jax.vmap(one)(consts, primals, series)


def segment_jet(manifold, phi, p0, d0, p1, d1, h, tau, order: int, arithmetic: str = "jet") -> list:
    """[s, ds/dt, ..., d^K s/dt^K] at a batch of B queries, each on its own segment
    (K = ``order``, static).

    Args: as :func:`~jaxspline._two_step.segment_point`, with a leading batch axis B on every
    argument (the frames of each query's segment; ``h`` and ``tau`` of shape (B,)), plus
    ``order`` >= 0 and the Taylor ``arithmetic`` (:func:`arithmetic`; how the batch is laid
    out: :func:`_batched_jet`).
    Returns a list of K + 1 pytrees shaped like a batch of points, ``(B, *point_shape)``.

    The two steps of the segment formula take two passes: the jets in τ of the components
    l(τ) and r(τ) (:func:`_component_jets`: closed form where the manifold has one), then ONE
    Taylor pass of the blend :func:`~jaxspline._two_step.blend_point` along them.
    """
    if order == 0:
        return [jax.vmap(lambda *a: segment_point(manifold, phi, *a))(p0, d0, p1, d1, h, tau)]
    how = _arithmetic_of(manifold, arithmetic)
    left, right = _component_jets(manifold, p0, d0, p1, d1, h, tau, order, how)
    primal, series = _batched_jet(
        lambda _, lv, rv, x: blend_point(manifold, phi, lv, rv, x),
        (),
        (left[0], right[0], tau),
        (left[1:], right[1:], _series(tau, order)),
        how,
    )
    inv_h = 1.0 / h
    scaled = [scale_rows(term, inv_h**j) for j, term in enumerate(series, start=1)]
    return [primal, *scaled]


def _component_jets(manifold, p0, d0, p1, d1, h, tau, order: int, how: str):
    """The jets [c, dc/dτ, ..., d^K c/dτ^K] of both components at a batch of B queries, as
    a pair (left, right) (:func:`~jaxspline._two_step.left_component`, ``right_component``).

    Up to :data:`ONE_BATCH_MAX_POINTS` queries the two components are ONE batch of 2B (the
    left frames, then the right ones), so that the component formula is traced and compiled
    once, not twice (benchmarks/README.md, "Both components in one batch"); above it, two
    calls (the copies into and out of one batch would cost more than the compile saves).
    """
    b = tau.shape[0]
    dt = (component_time("left", h, tau), component_time("right", h, tau))
    if b > ONE_BATCH_MAX_POINTS:
        return tuple(
            _jet_at(manifold, p, d, h, t, order, how)
            for p, d, t in zip((p0, p1), (d0, d1), dt, strict=True)
        )
    both = lambda x, y: jnp.concatenate([x, y])  # noqa: E731
    jet = _jet_at(
        manifold,
        jax.tree.map(both, p0, p1),
        jax.tree.map(both, d0, d1),
        both(h, h),
        both(*dt),
        order,
        how,
    )
    left, right = zip(*(_halves(term, b) for term in jet), strict=True)
    return list(left), list(right)


def _jet_at(manifold, p, d, h, dt, order: int, how: str) -> list:
    """[c, dc/dτ, ..., d^K c/dτ^K] of the components c(τ) =
    :meth:`~jaxspline.manifolds.Manifold.component` ``(p, d, dt(τ))`` of a batch of frames, at
    the real times ``dt`` = :func:`~jaxspline._two_step.component_time` (dt(τ) = τ h + const,
    so d/dτ = h d/dt): ``manifold.component_jet`` where the manifold has a closed form for
    these frames (1-frames everywhere, k-frames in R^d), else the Taylor arithmetic ``how``
    through the component formula along dt's series (h, 0, ..., 0)."""
    closed = jax.vmap(lambda *a: manifold.component_jet(*a, order))(p, d, dt)
    if closed is not None:
        return [closed[0], *(scale_rows(term, h**j) for j, term in enumerate(closed[1:], 1))]
    primal, series = _batched_jet(
        lambda frame, x: manifold.component(*frame, x),
        (p, d),
        (dt,),
        ([h] + [jnp.zeros_like(h)] * (order - 1),),
        how,
    )
    return [primal, *series]


def _halves(tree, b: int):
    """The first and the last b rows of every leaf of ``tree`` (2b rows): one ``split`` per
    leaf, whose transpose in the reverse mode is one concatenate."""
    leaves, treedef = jax.tree.flatten(tree)
    parts = [lax.split(x, (b, b)) for x in leaves]
    return tuple(treedef.unflatten([q[k] for q in parts]) for k in (0, 1))


def covariant_derivatives(manifold, jet: list, order: int, arithmetic: str = "jet") -> list:
    """[V_1, ..., V_J] (J = ``order``) at a batch of points from their time jets
    ``[s, s', ..., s^(J)]`` (leading batch axis B on each entry, as :func:`segment_jet`
    returns them; see the module docstring), each ``(B, *manifold.tangent_shape)``."""
    if not 1 <= order <= len(jet) - 1:
        raise ValueError(f"covariant_derivatives: need 1 <= order <= {len(jet) - 1}; got {order}")
    project = jax.vmap(manifold.project)
    s, s_series = jet[0], list(jet[1:])
    out = [project(s, s_series[0])]
    if order == 1:
        return out
    # A_2 = s̈ (ambient), with its series s''', ..., s^(J).
    a, a_series = s_series[1], s_series[2:]
    out.append(project(s, a))

    def field(_, point, ambient):
        return manifold.to_ambient(point, manifold.project(point, ambient))

    how = _arithmetic_of(manifold, arithmetic)
    for _ in range(3, order + 1):
        n = len(a_series)  # A_j is known to order n = J − j; dA_j/dt needs one order of it
        _, g_series = _batched_jet(field, (), (s, a), (s_series[:n], a_series), how)
        a, a_series = g_series[0], g_series[1:]
        out.append(project(s, a))
    return out


def velocity_derivatives(manifold, jet: list, order: int, arithmetic: str = "jet") -> list:
    """[ξ, ξ', ..., ξ^(order)] at a batch of points from their time jets
    ``[s, s', ..., s^(order+1)]`` (leading batch axis B): the velocity ξ = project(s, ṡ) in
    tangent coordinates and its plain time derivatives (on Lie groups, of the spatial or body
    velocity: angular acceleration, angular jerk, ...; the data of a k-frame), by one jet of
    ``project`` along the jets of s and ṡ."""
    if not 0 <= order <= len(jet) - 2:
        raise ValueError(f"velocity_derivatives: need 0 <= order <= {len(jet) - 2}; got {order}")
    project = jax.vmap(manifold.project)
    s, s_series = jet[0], list(jet[1:])
    if order == 0:
        return [project(s, s_series[0])]
    xi, xi_series = _batched_jet(
        lambda _, p, v: manifold.project(p, v),
        (),
        (s, s_series[0]),
        (s_series[:order], s_series[1 : order + 1]),
        _arithmetic_of(manifold, arithmetic),
    )
    return [xi, *xi_series]
