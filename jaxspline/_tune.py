"""Gradient-based tuning of velocities, knot times and the smoothing function with optax.

:func:`tune` minimises an objective of a spline (:mod:`jaxspline._objectives`, or any callable
``spline -> scalar``) over a chosen set of free parameters, keeping every interpolation
condition (the points at the knot times) exact by construction:

* ``"velocities"``: the interior velocities (optionally the end ones too) in tangent
  coordinates. After unflattening, each free velocity u at its point p is mapped to
  ``project(p, to_ambient(p, u))``, the identity on R^d and Lie groups and the orthogonal
  projection onto T_p S^d on spheres, so the spline always receives tangent velocities.
* ``"accelerations"``, ``"derivatives_3"``, ...: the frame derivatives of order 2, 3, ... at
  the interior knots (the ends too with ``free_end_velocities``), in tangent coordinates (on
  Lie groups the time derivatives of the velocity, jaxspline/manifolds/_lie.py). With the
  points fixed, ``"jerk"`` and free accelerations give the analogue of a natural spline.
* ``"times"``: the interior knot times, as
  t_j = t_0 + Σ_{i<j} h_i with h = softmax(θ) · (t_{n−1} − t_0): the endpoints are fixed and
  the times strictly increasing for every θ. θ starts at log h. (Evaluated as the input's
  times plus the change of this map from θ_0, so that the start is the input bit for bit.)
* ``"smoothing"``: the parameters of the learnable family φ' ∝ τ^m (1−τ)^m g(τ)²
  (:func:`jaxspline.learnable_smoothing`); a spline with the paper's φ_m is first converted to
  that family with params [1, 0, ..., 0] (the same φ) of degree ``smoothing_degree``.

The whole optimisation is one ``jax.jit`` program (a ``lax.while_loop`` for the default L-BFGS,
a ``lax.scan`` over ``steps`` for an optax optimizer), compiled once per (objective, free set,
optimizer, steps, reporting period, shapes): objectives given by name map to module-level
functions, so repeated calls reuse the compiled loop. A user callable or optimizer is a static
argument: pass the *same* object to reuse the compilation.
"""

from __future__ import annotations

import functools
import re
import sys
import threading
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ._compile import LOOP_COMPILER_OPTIONS, jit
from ._objectives import get_objective
from ._smoothing import Smoothing, smoothing
from ._spline import Spline, _is_concrete
from .manifolds._euclidean import Euclidean

__all__ = ["tune", "TuneHistory", "FREE_PARAMETERS"]

#: Names accepted in ``free`` (besides ``"derivatives_3"``, ``"derivatives_4"``, ...: the
#: frame derivatives of those orders, named as in the frame files).
FREE_PARAMETERS = ("velocities", "accelerations", "times", "smoothing")


def _derivative_order(name: str) -> int | None:
    """The frame derivative order a ``free`` name stands for (None for times/smoothing)."""
    if name == "velocities":
        return 1
    if name == "accelerations":
        return 2
    match = re.fullmatch(r"derivatives_(\d+)", name)
    if match and int(match.group(1)) >= 3:
        return int(match.group(1))
    return None


class TuneHistory(NamedTuple):
    """Per-step record of a :func:`tune` run (a pytree; batched under ``jax.vmap``).

    Attributes:
      loss: ``(steps + 1,)``: the objective after k steps, k = 0..steps (``loss[0]`` is the
        initial value, ``loss[-1]`` that of the returned spline).
      grad_norm: ``(steps + 1,)``: the global L2 norm of the gradient w.r.t. the free
        parameters, at the same iterates.
      num_steps: ``()`` int: the number of steps that updated the parameters (the loop
        stops early once converged; later entries of ``loss`` repeat the final value).
      converged: ``()`` bool: ``status`` is 1, or 2 with the last step's decrease of the
        objective below ``ftol`` (1 + |f|) (no further decrease is possible in floating point:
        scipy's L-BFGS-B reports this as convergence too).
      status: ``()`` int: why the loop stopped: 0 ``steps`` reached, 1 gradient tolerance
        met, 2 the line search found no decrease (default optimizer only), 3 a non-finite
        objective or gradient (the last finite iterate is returned).
    """

    loss: Any
    grad_norm: Any
    num_steps: Any
    converged: Any
    status: Any


# --- parameterization ----------------------------------------------------------------------


def _is_phi_m(phi: Smoothing) -> bool:
    if phi.params is not None:
        return False
    c = phi.coefficients
    if not _is_concrete(c):
        return True  # cannot check under tracing; documented: converted as if φ_m
    ref = smoothing(phi.m).coefficients
    c = np.asarray(c)
    return c.shape == ref.shape and np.allclose(c, ref, rtol=1e-6, atol=1e-6)


def _prepare(spline: Spline, free, free_ends: bool, smoothing_degree: int):
    """The initial free parameters (a dict) and the base spline they are merged into."""
    params = {}
    if "smoothing" in free:
        phi = spline.smoothing
        if phi.params is None:
            if not _is_phi_m(phi):
                raise ValueError(
                    "tune: free 'smoothing' needs φ_m or a learnable smoothing function; "
                    f"got a fixed smoothing function with coefficients {phi.coefficients!r}"
                )
            p0 = jnp.zeros(smoothing_degree + 1, dtype=spline.dtype).at[0].set(1.0)
            spline = spline.replace(smoothing=Smoothing(phi.m, None, p0))
        params["smoothing"] = spline.smoothing.params
    for name in free:
        j = _derivative_order(name)
        if j is None:
            continue
        if spline.k < j:
            raise ValueError(
                f"tune: free {name!r} needs a spline with derivatives of order {j} (k >= {j}); "
                f"got k = {spline.k}"
            )
        d = spline.derivatives[j - 1]
        params[name] = d if free_ends else jax.tree.map(lambda x: x[1:-1], d)
    if "times" in free:
        params["times"] = jnp.log(spline.times[1:] - spline.times[:-1])
    return params, spline


def _merge(params, params0, base: Spline, free_ends: bool) -> Spline:
    """The spline of the free parameters ``params`` (see the module docstring).

    Knot times and velocities are written as the input's plus the change of their maps from
    ``params0`` (the parameters of ``base``): ``t + (T(u) − T(u0))``, ``v + (P(w) − P(w0))``.
    The maps (gaps from a softmax, then a cumulative sum; the projection onto the tangent
    space) round: written directly, the input came back moved by an ulp (a float32 knot time
    1e-6 as 9.999998e-7, raising an energy ∝ h⁻³ by 1e-6 with no step taken). This form
    gives the input bit for bit at ``params0`` and the same derivatives everywhere."""
    changes = {}
    if "smoothing" in params:
        changes["smoothing"] = Smoothing(base.smoothing.m, None, params["smoothing"])
    derivatives = list(base.derivatives)
    man = base.manifold
    for name, u in params.items():
        j = _derivative_order(name)
        if j is None:
            continue
        pts = base.points if free_ends else jax.tree.map(lambda x: x[1:-1], base.points)
        if j == 1 and not isinstance(man, Euclidean):

            def tangent(w, pts=pts):
                return jax.vmap(lambda p, x: man.project(p, man.to_ambient(p, x)))(pts, w)

            u = jax.tree.map(
                lambda a, b, c: a + (b - c), params0[name], tangent(u), tangent(params0[name])
            )
        if not free_ends:
            u = jax.tree.map(
                lambda v, w: jnp.concatenate([v[:1], w, v[-1:]], axis=0), derivatives[j - 1], u
            )
        derivatives[j - 1] = u
    if any(_derivative_order(name) for name in params):
        changes["derivatives"] = tuple(derivatives)
    if "times" in params:
        t = base.times

        def times_of(u):
            h = jax.nn.softmax(u) * (t[-1] - t[0])
            return t[0] + jnp.concatenate([jnp.zeros((1,), t.dtype), jnp.cumsum(h)])

        times = t + (times_of(params["times"]) - times_of(params0["times"]))
        changes["times"] = times.at[0].set(t[0]).at[-1].set(t[-1])
    return base.replace(**changes)


# --- progress reporting --------------------------------------------------------------------

_LISTENERS: dict[int, Any] = {}
_LISTENER_LOCK = threading.Lock()
_NEXT_TOKEN = [0]


def _register(listener) -> int:
    with _LISTENER_LOCK:
        _NEXT_TOKEN[0] += 1
        token = _NEXT_TOKEN[0]
        _LISTENERS[token] = listener
    return token


def _report(token, step, loss, grad_norm):
    """Host side of ``jax.debug.callback``: dispatch to the listener registered for ``token``."""
    listener = _LISTENERS.get(int(token))
    if listener is not None:
        listener(int(step), np.asarray(loss), np.asarray(grad_norm))


class _Listener:
    def __init__(self, callback, bar):
        self.callback, self.bar = callback, bar

    def __call__(self, step, loss, grad_norm):
        if self.callback is not None:
            self.callback(step, loss, grad_norm)
        if self.bar is not None:
            self.bar.update(max(0, step + 1 - self.bar.n))
            self.bar.set_postfix(loss=f"{float(np.min(loss)):.6g}", refresh=False)


def _interactive() -> bool:
    if "ipykernel" in sys.modules:
        return True
    return bool(getattr(sys.stderr, "isatty", lambda: False)())


def _make_bar(progress, steps):
    if progress is False:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        if progress:
            raise ImportError("tune(progress=True) needs tqdm: pip install tqdm") from None
        return None
    if progress is None and not _interactive():
        return None
    return tqdm(total=steps, desc="tune", leave=False)


# --- the jitted loops -----------------------------------------------------------------------


class _LBFGS(NamedTuple):
    """Settings of the default optimizer (hashable: a static argument of the jitted loop)."""

    memory_size: int = 10
    max_linesearch_steps: int = 30
    c1: float = 1e-4
    c2: float = 0.9


def _tree_where(pred, a, b):
    return jax.tree.map(lambda x, y: jnp.where(pred, x, y), a, b)


def _all_finite(tree):
    leaves = [jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)]
    return jnp.all(jnp.stack(leaves)) if leaves else jnp.ones((), bool)


def _threshold(rtol, atol, f0, g0norm, x0):
    """Gradient tolerance atol + rtol · max(‖∇f(x₀)‖, (1 + |f(x₀)|) / (1 + ‖x₀‖)): relative to
    the initial gradient, but with a floor on the natural gradient scale |f|/‖x‖ so that an
    initial point that is already optimal counts as converged."""
    xnorm = optax.tree_utils.tree_norm(x0)
    scale = jnp.maximum(g0norm, (1.0 + jnp.abs(f0)) / (1.0 + xnorm))
    return atol + rtol * scale


def _lbfgs_loop(loss, params0, steps, rtol, atol, ftol, report, settings: _LBFGS):
    """L-BFGS (optax.scale_by_lbfgs directions) with a weak-Wolfe line search by bisection and
    expansion, written as ONE ``lax.while_loop`` whose body evaluates ``value_and_grad(loss)``
    exactly once (the initial point and every line-search trial share that call site).

    Compared with ``optax.lbfgs()`` + zoom line search (whose jitted step holds three copies of
    the objective's value-and-gradient program: two zoom branches and the
    ``value_and_grad_from_state`` fallback), this compiles the objective once, which matters
    for manifold objectives (the covariant acceleration is a second-order forward-mode program
    whose gradient is ~10^4 HLO ops); under ``vmap`` it also evaluates once per trial.

    Each line search starts at α = 1 (optax's first direction has norm <= 1), halves the
    bracket when the Armijo condition f(x+αd) <= f + c1 α ∇f·d fails (or the value is not
    finite; near the roundoff floor Hager–Zhang's approximate decrease test is accepted too),
    doubles α (or bisects) when the curvature condition ∇f(x+αd)·d >= c2 ∇f·d fails, and
    accepts when both hold, so y·s > 0 for every memory pair. It stops when the gradient
    criterion holds, after ``steps`` accepted steps, or when a line search fails
    (``max_linesearch_steps`` trials: in practice only at the roundoff floor).
    """
    vg = jax.value_and_grad(loss)
    direction = optax.scale_by_lbfgs(memory_size=settings.memory_size)
    vdot, norm = optax.tree_utils.tree_vdot, optax.tree_utils.tree_norm
    zeros = optax.tree_utils.tree_zeros_like(params0)
    # The loss is carried in the parameters' dtype (no trace of the objective to find its
    # own: that trace costs as much as the loop's).
    pdt = jnp.result_type(*jax.tree.leaves(params0))
    inf = jnp.asarray(jnp.inf, pdt)
    nan_hist = jnp.full((steps + 1,), jnp.nan, pdt)
    carry0 = dict(
        x=params0,
        f=inf,
        g=zeros,
        d=zeros,
        gd=jnp.zeros((), pdt),
        lb=direction.init(params0),
        alpha=jnp.zeros((), pdt),
        lo=jnp.zeros((), pdt),
        hi=jnp.asarray(jnp.inf, pdt),
        ls=jnp.zeros((), jnp.int32),
        k=jnp.zeros((), jnp.int32),
        started=jnp.zeros((), bool),
        done=jnp.asarray(steps == 0),
        status=jnp.zeros((), jnp.int32),
        df=inf,
        threshold=jnp.zeros((), pdt),
        loss=nan_hist,
        gnorm=nan_hist,
    )
    if steps == 0:
        f, g = vg(params0)
        f = f.astype(pdt)
        gn = norm(g)
        ok = gn <= _threshold(rtol, atol, f, gn, params0)
        carry0.update(
            f=f,
            g=g,
            loss=nan_hist.at[0].set(f),
            gnorm=nan_hist.at[0].set(gn),
            status=jnp.where(ok, 1, 0).astype(jnp.int32),
            converged=ok,
        )
        return carry0

    def body(c):
        xt = jax.tree.map(lambda x, d: x + c["alpha"] * d, c["x"], c["d"])
        ft, gt = vg(xt)
        ft = ft.astype(pdt)
        finite = jnp.isfinite(ft) & _all_finite(gt)
        gtd = vdot(gt, c["d"])
        started = c["started"]
        # Armijo, or near the roundoff floor the approximate-Wolfe decrease test of Hager &
        # Zhang (2005): f(x+αd) <= f + ε|f| and ∇f(x+αd)·d <= (2 c1 − 1) ∇f·d.
        eps_f = 100.0 * jnp.finfo(pdt).eps * jnp.abs(c["f"])
        armijo = finite & (
            (ft <= c["f"] + settings.c1 * c["alpha"] * c["gd"])
            | ((ft <= c["f"] + eps_f) & (gtd <= (2.0 * settings.c1 - 1.0) * c["gd"]))
        )
        curvature = gtd >= settings.c2 * c["gd"]
        accept = started & armijo & curvature
        take = ~started | accept  # a new iterate: the initial point or an accepted trial
        too_long = started & ~armijo
        too_short = started & armijo & ~curvature
        ls = c["ls"] + 1
        failed = started & ~accept & (ls >= settings.max_linesearch_steps)

        # The new iterate (used where `take`).
        gnorm = norm(gt)
        threshold = jnp.where(started, c["threshold"], _threshold(rtol, atol, ft, gnorm, xt))
        k = jnp.where(started, c["k"] + 1, 0)
        converged = finite & (gnorm <= threshold)
        status = jnp.where(converged, 1, jnp.where(finite, 0, 3)).astype(jnp.int32)
        u, lb = direction.update(gt, c["lb"], xt)
        d = jax.tree.map(jnp.negative, u)
        gd = vdot(gt, d)
        descent = gd < 0
        d = _tree_where(descent, d, jax.tree.map(jnp.negative, gt))
        gd = jnp.where(descent, gd, -(gnorm**2))
        one = jnp.ones((), pdt)
        new = dict(
            x=xt,
            f=ft,
            g=gt,
            d=d,
            gd=gd,
            lb=lb,
            alpha=one,
            lo=jnp.zeros((), pdt),
            hi=jnp.asarray(jnp.inf, pdt),
            ls=jnp.zeros((), jnp.int32),
            k=k,
            started=jnp.ones((), bool),
            done=converged | (k >= steps) | ~finite,
            status=status,
            df=jnp.where(started, c["f"] - ft, inf),
            threshold=threshold,
            loss=c["loss"].at[k].set(ft),
            gnorm=c["gnorm"].at[k].set(gnorm),
        )
        # A rejected trial: shrink or expand the step.
        lo = jnp.where(too_short, c["alpha"], c["lo"])
        hi = jnp.where(too_long, c["alpha"], c["hi"])
        alpha = jnp.where(jnp.isinf(hi), 2.0 * c["alpha"], 0.5 * (lo + hi))
        old = dict(
            c,
            alpha=alpha,
            lo=lo,
            hi=hi,
            ls=ls,
            done=failed,
            status=jnp.where(failed, 2, c["status"]).astype(jnp.int32),
        )
        out = jax.tree.map(lambda a, b: jnp.where(take, a, b), new, old)
        if report is not None:
            report(take & (k % report.every == 0), k, ft, gnorm)
        return out

    c = jax.lax.while_loop(lambda c: ~c["done"], body, carry0)
    stalled = (c["status"] == 2) & (c["df"] <= ftol * (1.0 + jnp.abs(c["f"])))
    c["converged"] = (c["status"] == 1) | stalled
    # Steps after an early stop repeat the final values.
    idx = jnp.arange(steps + 1)
    c["loss"] = jnp.where(idx > c["k"], c["f"], c["loss"])
    c["gnorm"] = jnp.where(idx > c["k"], norm(c["g"]), c["gnorm"])
    return c


def _optax_loop(loss, params0, steps, rtol, atol, report, optimizer):
    """A ``lax.scan`` of ``steps`` steps of a user optax optimizer (one value_and_grad per step;
    extra arguments value/grad/value_fn are passed, so ``optax.lbfgs()`` works too).

    The scan runs ``steps + 1`` iterations and the last one only evaluates the final point, so
    the objective's value-and-gradient is compiled once (in the scan body), not a second time
    after it."""
    vg = jax.value_and_grad(loss)
    opt = optax.with_extra_args_support(optimizer)
    norm = optax.tree_utils.tree_norm

    def body(c, i):
        f, g = vg(c["x"])
        gnorm = norm(g)
        finite = jnp.isfinite(f) & _all_finite(g)
        threshold = jnp.where(i == 0, _threshold(rtol, atol, f, gnorm, c["x"]), c["threshold"])
        converged = finite & (gnorm <= threshold)
        stop = c["done"] | converged | ~finite | (i == steps)  # the last: evaluation only
        # A non-finite iterate: go back to the previous one.
        x = _tree_where(finite, c["x"], c["prev"])
        updates, state = opt.update(g, c["state"], x, value=f, grad=g, value_fn=loss)
        x_new = optax.apply_updates(x, updates)
        x_new = _tree_where(stop, x, x_new)
        state = _tree_where(stop, c["state"], state)
        if report is not None:
            report(~c["done"] & (i < steps) & (i % report.every == 0), i, f, gnorm)
        k = c["k"] + jnp.where(stop, 0, 1)
        status = jnp.where(
            c["done"], c["status"], jnp.where(converged, 1, jnp.where(finite, 0, 3))
        ).astype(jnp.int32)
        new = dict(x=x_new, prev=x, state=state, done=stop, k=k, threshold=threshold, status=status)
        return new, (f, gnorm, finite)

    carry0 = dict(
        x=params0,
        prev=params0,
        state=opt.init(params0),
        done=jnp.zeros((), bool),
        k=jnp.zeros((), jnp.int32),
        threshold=jnp.zeros((), rtol.dtype),
        status=jnp.zeros((), jnp.int32),
    )
    c, (fs, gs, ok) = jax.lax.scan(body, carry0, jnp.arange(steps + 1))
    if steps:  # a non-finite final point (reverted to the previous one) repeats its record
        fs = fs.at[-1].set(jnp.where(ok[-1], fs[-1], fs[-2]))
        gs = gs.at[-1].set(jnp.where(ok[-1], gs[-1], gs[-2]))
    out = dict(x=c["x"], k=c["k"], status=c["status"], loss=fs, gnorm=gs)
    out["converged"] = out["status"] == 1
    return out


class _Reporter(NamedTuple):
    """Host reporting through ``jax.debug.callback``; the host drops calls with flag False
    (a batched flag cannot gate a ``cond`` under ``vmap``)."""

    token: Any
    every: int

    def __call__(self, flag, step, loss, grad_norm):
        jax.debug.callback(_report_if, flag, self.token, step, loss, grad_norm)


def _report_if(flag, token, step, loss, grad_norm):
    flag = np.asarray(flag)
    if flag.ndim == 0:
        if bool(flag):
            _report(token, step, loss, grad_norm)
    elif flag.any():
        _report(token, np.max(np.asarray(step)), loss, grad_norm)


@functools.partial(
    jit,
    compiler_options=LOOP_COMPILER_OPTIONS,
    static_argnames=("objective", "free_ends", "optimizer", "steps", "every"),
)
def _run(params0, base, rtol, atol, ftol, token, *, objective, free_ends, optimizer, steps, every):
    def loss(params):
        return objective(_merge(params, params0, base, free_ends))

    report = _Reporter(token, every) if every else None
    if optimizer is None or isinstance(optimizer, _LBFGS):
        settings = optimizer if optimizer is not None else _LBFGS()
        c = _lbfgs_loop(loss, params0, steps, rtol, atol, ftol, report, settings)
    else:
        c = _optax_loop(loss, params0, steps, rtol, atol, report, optimizer)
    if report is not None:
        report(jnp.ones((), bool), jnp.asarray(steps), c["loss"][-1], c["gnorm"][-1])
    history = TuneHistory(
        loss=c["loss"],
        grad_norm=c["gnorm"],
        num_steps=c["k"],
        converged=c["converged"],
        status=c["status"],
    )
    return _merge(c["x"], params0, base, free_ends), history


def tune(
    spline: Spline,
    objective,
    free=("velocities", "times"),
    optimizer: optax.GradientTransformation | None = None,
    steps: int = 100,
    *,
    rtol: float = 1e-9,
    atol: float = 0.0,
    ftol: float | None = None,
    free_end_velocities: bool = False,
    smoothing_degree: int = 2,
    callback=None,
    progress: bool | None = None,
    every: int | None = None,
):
    """Minimise ``objective(spline)`` over the free parameters; returns ``(tuned, history)``.

    Args:
      spline: the initial :class:`~jaxspline.Spline` (its points and knot times are the
        interpolation conditions; they stay exact).
      objective: a callable ``spline -> scalar`` or a name from
        :data:`jaxspline.OBJECTIVES` (``"acceleration"``, ``"jerk"``, ``"velocity"``, ``"snap"``,
        ``"arc_length"``, ``"peak_speed"``, ``"peak_acceleration"``, ``"total_time"``).
      free: a subset of ``("velocities", "accelerations", "derivatives_3", ...,
        "times", "smoothing")`` (a string is one name): the frame derivatives of those
        orders at the interior knots (in tangent coordinates; on Lie groups the velocity's
        time derivatives, issue 13), the interior knot times, the smoothing function.
      optimizer: ``None`` (default): L-BFGS, with optax's ``scale_by_lbfgs`` directions
        (memory 10) and a weak-Wolfe line search (c1 = 1e-4, c2 = 0.9), in a loop that
        compiles the objective's value-and-gradient once (see ``_lbfgs_loop``). Or any optax
        transformation, run for ``steps`` steps in a ``lax.scan``; it is passed
        ``value=, grad=, value_fn=`` too, so ``optax.lbfgs()`` (zoom line search) works, at
        about three times the compile time.
      steps: the number of optimizer steps (static; the loop is a ``lax.scan`` of this length).
      rtol, atol: convergence: the loop stops once
        ‖∇f‖ <= atol + rtol · max(‖∇f(x₀)‖, (1 + |f(x₀)|) / (1 + ‖x₀‖)) (global L2 norms over
        the free parameters x; x₀ the initial ones), so an already optimal start converges.
      ftol: with the default optimizer, a line search that finds no decrease counts as
        converged when the last accepted step decreased f by <= ftol (1 + |f|); default
        √eps of the dtype (1.5e-8 in float64, 3.5e-4 in float32).
      free_end_velocities: also free the free derivatives (velocities, accelerations, ...) at
        the first and last knots.
      smoothing_degree: degree q of g when φ_m is converted to the learnable family
        (``q + 1`` parameters; φ then has degree 2m + 2q + 1).
      callback: ``callback(step, loss, grad_norm)`` called on the host every ``every`` steps
        (through ``jax.debug.callback``; under ``jax.vmap`` once per batch element).
      progress: a tqdm progress bar: ``None`` shows one when tqdm is installed and the session
        is interactive (a terminal or a notebook), ``True`` forces it, ``False`` never.
      every: reporting period in steps; default ``max(1, steps // 100)`` when a callback or a
        bar is active (no host callbacks are compiled in otherwise).

    Returns:
      ``(tuned_spline, history)``: the spline at the final parameters (with the learnable φ if
      ``"smoothing"`` was free) and a :class:`TuneHistory`.

    A batch of independent problems tunes in one call with ``jax.vmap`` over a batched spline
    (every problem runs the same number of steps; each freezes at its own convergence)::

        batched = jax.vmap(lambda t, p, v: js.interpolate(t, p, v, m=2))(T, P, V)
        tuned, hist = jax.vmap(lambda s: js.tune(s, "acceleration", steps=50))(batched)

    >>> import jax.numpy as jnp, jaxspline as js
    >>> t = jnp.array([0., 1., 2., 3.])
    >>> p = jnp.array([[0., 0.], [1., 1.], [2., 0.], [3., 1.]])
    >>> s = js.interpolate(t, p, jnp.zeros((4, 2)), m=2)
    >>> tuned, hist = js.tune(s, "acceleration", free="velocities", steps=30)
    >>> bool(hist.loss[-1] < hist.loss[0]), bool(hist.converged), hist.loss.shape
    (True, True, (31,))
    """
    if not isinstance(spline, Spline):
        raise ValueError(f"tune: `spline` must be a jaxspline Spline; got {type(spline)!r}")
    if isinstance(free, str):
        free = (free,)
    free = tuple(free)
    unknown = [f for f in free if f not in FREE_PARAMETERS and _derivative_order(f) is None]
    if unknown or not free:
        raise ValueError(
            f"tune: `free` must be a non-empty subset of {FREE_PARAMETERS}; got {free!r}"
        )
    if not isinstance(steps, (int, np.integer)) or isinstance(steps, bool) or steps < 0:
        raise ValueError(f"tune: `steps` must be an integer >= 0; got {steps!r}")
    steps = int(steps)
    if not isinstance(smoothing_degree, (int, np.integer)) or smoothing_degree < 0:
        raise ValueError(
            f"tune: `smoothing_degree` must be an integer >= 0; got {smoothing_degree!r}"
        )
    objective = get_objective(objective)

    params0, base = _prepare(spline, free, bool(free_end_velocities), int(smoothing_degree))

    concrete = _is_concrete(params0)
    # A bar needs a host-side close after the run: only for eager (not traced) calls.
    bar = _make_bar(progress, steps) if concrete else None
    active = callback is not None or bar is not None
    if every is None:
        every = max(1, steps // 100) if active else 0
    elif not isinstance(every, (int, np.integer)) or every < 0:
        raise ValueError(f"tune: `every` must be an integer >= 0; got {every!r}")
    every = int(every) if active else 0
    token = _register(_Listener(callback, bar)) if every else 0

    dtype = spline.dtype
    try:
        tuned, history = _run(
            params0,
            base,
            jnp.asarray(rtol, dtype),
            jnp.asarray(atol, dtype),
            jnp.asarray(np.sqrt(np.finfo(dtype).eps) if ftol is None else ftol, dtype),
            np.int32(token),
            objective=objective,
            free_ends=bool(free_end_velocities),
            optimizer=optimizer,
            steps=steps,
            every=every,
        )
        if every and concrete:
            jax.block_until_ready(history)
            jax.effects_barrier()
    finally:
        if bar is not None:
            bar.close()
    if token and concrete:
        _LISTENERS.pop(token, None)
    return tuned, history
