"""The optimisation loop of :func:`jaxspline.tune` and :func:`jaxspline.fit`: one driver,
:func:`minimize`, for the default :class:`LBFGS` and for any optax transformation.

A *method* is an optax-shaped pair made ask-and-tell, so that a line search needs no second
call site of the objective:

* ``init(params) -> state`` (a NamedTuple);
* ``trial(state) -> params``: where the objective is evaluated next;
* ``update(state, value, grad) -> (state, accepted, failed)``: told the value and gradient at
  the trial point; ``accepted`` says that the trial point is the next iterate (for an optax
  transformation every evaluation is), ``failed`` that the method cannot go on (a line search
  that found no decrease).

:func:`minimize` holds the stopping rules once: the gradient tolerance, the step limit, a
non-finite objective or gradient, the method's failure. It is ONE ``lax.while_loop`` whose body
evaluates ``value_and_grad`` exactly once, so the objective's value-and-gradient program is
compiled once, whatever the method: for manifold objectives (second-order Taylor programs whose
gradients are ~10^4 HLO operations) that is most of the compile. ``optax.lbfgs()`` with its zoom
line search holds three copies of it (two zoom branches and the ``value_and_grad_from_state``
fallback); it still runs here, as an optax transformation, at about three times the compile.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

__all__ = ["LBFGS", "TuneHistory", "TuneStatus", "minimize"]


class TuneStatus(enum.IntEnum):
    """Why :func:`jaxspline.tune` (or :func:`jaxspline.fit`) stopped: ``TuneHistory.status``.

    An ``IntEnum``: ``history.status == TuneStatus.GRADIENT_TOLERANCE`` works on the traced or
    batched integer array, and ``TuneStatus(int(history.status))`` names a concrete one.

    Examples:
        >>> import jax.numpy as jnp, jaxspline as js
        >>> s = js.interpolate(jnp.arange(4.0), jnp.array([[0.0], [1.0], [3.0], [2.0]]),
        ...                    jnp.zeros((4, 1)), m=2)
        >>> _, hist = js.tune(s, "acceleration", free="velocities", steps=50)
        >>> js.TuneStatus(int(hist.status)), js.TuneStatus(int(hist.status)).description
        (<TuneStatus.GRADIENT_TOLERANCE: 1>, 'gradient tolerance met')
    """

    #: the step limit (``steps``) was reached
    STEP_LIMIT = 0
    #: the gradient tolerance was met (converged)
    GRADIENT_TOLERANCE = 1
    #: the line search found no decrease (:class:`LBFGS` only; converged when the last step's
    #: decrease was below ``ftol`` (1 + |f|))
    NO_DECREASE = 2
    #: a non-finite objective or gradient (the last finite iterate is returned)
    NON_FINITE = 3

    @property
    def description(self) -> str:
        """A short phrase for reports (the command line's summary line)."""
        return _DESCRIPTIONS[self]


_DESCRIPTIONS = {
    TuneStatus.STEP_LIMIT: "step limit reached",
    TuneStatus.GRADIENT_TOLERANCE: "gradient tolerance met",
    TuneStatus.NO_DECREASE: "no further decrease possible",
    TuneStatus.NON_FINITE: "stopped at a non-finite objective",
}


class TuneHistory(NamedTuple):
    """Per-step record of a :func:`jaxspline.tune` run (a pytree; batched under ``jax.vmap``).

    Attributes:
      loss: ``(steps + 1,)``: the objective after k steps, k = 0..steps (``loss[0]`` is the
        initial value, ``loss[-1]`` that of the returned spline).
      grad_norm: ``(steps + 1,)``: the global L2 norm of the gradient w.r.t. the free
        parameters, at the same iterates.
      num_steps: ``()`` int: the number of steps that updated the parameters (the loop
        stops early once converged; later entries of ``loss`` repeat the final value).
      converged: ``()`` bool: ``status`` is ``GRADIENT_TOLERANCE``, or ``NO_DECREASE`` with the
        last step's decrease of the objective below ``ftol`` (1 + |f|) (no further decrease is
        possible in floating point: scipy's L-BFGS-B reports this as convergence too).
      status: ``()`` int32, a :class:`TuneStatus` code: why the loop stopped.
    """

    loss: Any
    grad_norm: Any
    num_steps: Any
    converged: Any
    status: Any


def _tree_where(pred, a, b):
    return jax.tree.map(lambda x, y: jnp.where(pred, x, y), a, b)


def _all_finite(tree):
    leaves = [jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)]
    return jnp.all(jnp.stack(leaves)) if leaves else jnp.ones((), bool)


def _dtype(params):
    return jnp.result_type(*jax.tree.leaves(params))


# --- the default method: L-BFGS with a weak-Wolfe line search ----------------------------------


class LBFGSState(NamedTuple):
    """The state of :class:`LBFGS`: the iterate, its line search and the curvature memory."""

    x: Any  #: the current iterate
    f: Any  #: the objective at ``x``
    d: Any  #: the search direction from ``x``
    gd: Any  #: ∇f(x)·d (< 0)
    memory: Any  #: ``optax.scale_by_lbfgs``'s state (the curvature pairs)
    alpha: Any  #: the trial step: the next evaluation is at x + alpha d
    lo: Any  #: the bracket of the line search [lo, hi]
    hi: Any
    trials: Any  #: int32, rejected trials of this line search
    started: Any  #: bool, False until the initial point has been evaluated


class LBFGS(NamedTuple):
    """L-BFGS: optax's ``scale_by_lbfgs`` directions and a weak-Wolfe line search by bisection
    and expansion (the default optimizer of :func:`jaxspline.tune` and :func:`jaxspline.fit`).

    Hashable settings (a static argument of the jitted loop: equal settings share a compile):

    Attributes:
      memory_size: the number of curvature pairs kept (optax's ``memory_size``).
      max_linesearch_steps: rejected trials after which a line search fails
        (:attr:`TuneStatus.NO_DECREASE`; in practice only at the roundoff floor).
      c1: the Armijo (sufficient decrease) constant, 0 < c1 < c2.
      c2: the curvature constant of the weak Wolfe conditions, c1 < c2 < 1.

    Each line search starts at α = 1 (optax's first direction has norm <= 1), halves the
    bracket when the Armijo condition f(x+αd) <= f + c1 α ∇f·d fails (or the value is not
    finite; near the roundoff floor Hager & Zhang's approximate decrease test is accepted too),
    doubles α (or bisects) when the curvature condition ∇f(x+αd)·d >= c2 ∇f·d fails, and
    accepts when both hold, so that y·s > 0 for every memory pair.

    Examples:
        >>> import jax.numpy as jnp, jaxspline as js
        >>> s = js.interpolate(jnp.arange(4.0), jnp.array([[0.0], [1.0], [3.0], [2.0]]),
        ...                    jnp.zeros((4, 1)), m=2)
        >>> opt = js.LBFGS(memory_size=3)
        >>> fine, hist = js.tune(s, "acceleration", free="velocities", optimizer=opt)
        >>> bool(hist.converged), bool(hist.loss[-1] < hist.loss[0])
        (True, True)
    """

    memory_size: int = 10
    max_linesearch_steps: int = 30
    c1: float = 1e-4
    c2: float = 0.9

    def validate(self) -> LBFGS:
        """The settings, checked (ValueError names the bad one)."""
        ints = {"memory_size": 1, "max_linesearch_steps": 1}
        for name, low in ints.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"LBFGS: `{name}` must be an integer >= {low}; got {value!r}")
        if not 0.0 < self.c1 < self.c2 < 1.0:
            raise ValueError(f"LBFGS: need 0 < c1 < c2 < 1; got c1={self.c1!r}, c2={self.c2!r}")
        return self

    def _direction(self):
        return optax.scale_by_lbfgs(memory_size=self.memory_size)

    def init(self, params) -> LBFGSState:
        dt = _dtype(params)
        zero = jnp.zeros((), dt)
        return LBFGSState(
            x=params,
            f=jnp.asarray(jnp.inf, dt),
            d=optax.tree_utils.tree_zeros_like(params),
            gd=zero,
            memory=self._direction().init(params),
            alpha=zero,
            lo=zero,
            hi=jnp.asarray(jnp.inf, dt),
            trials=jnp.zeros((), jnp.int32),
            started=jnp.zeros((), bool),
        )

    def trial(self, state: LBFGSState):
        return jax.tree.map(lambda x, d: x + state.alpha * d, state.x, state.d)

    def update(self, state: LBFGSState, value, grad):
        xt, s = self.trial(state), state
        finite = jnp.isfinite(value) & _all_finite(grad)
        gtd = optax.tree_utils.tree_vdot(grad, s.d)
        # Armijo, or near the roundoff floor the approximate-Wolfe decrease test of Hager &
        # Zhang (2005): f(x+αd) <= f + ε|f| and ∇f(x+αd)·d <= (2 c1 − 1) ∇f·d.
        eps_f = 100.0 * jnp.finfo(value.dtype).eps * jnp.abs(s.f)
        armijo = finite & (
            (value <= s.f + self.c1 * s.alpha * s.gd)
            | ((value <= s.f + eps_f) & (gtd <= (2.0 * self.c1 - 1.0) * s.gd))
        )
        curvature = gtd >= self.c2 * s.gd
        accepted = ~s.started | (armijo & curvature)  # the initial point, or a Wolfe step
        trials = s.trials + 1
        failed = ~accepted & (trials >= self.max_linesearch_steps)

        # Accepted: a new direction from the new iterate (steepest descent if not downhill).
        u, memory = self._direction().update(grad, s.memory, xt)
        d = jax.tree.map(jnp.negative, u)
        gd = optax.tree_utils.tree_vdot(grad, d)
        descent = gd < 0
        d = _tree_where(descent, d, jax.tree.map(jnp.negative, grad))
        gd = jnp.where(descent, gd, -(optax.tree_utils.tree_norm(grad) ** 2))
        new = LBFGSState(
            x=xt,
            f=value,
            d=d,
            gd=gd,
            memory=memory,
            alpha=jnp.ones_like(s.alpha),
            lo=jnp.zeros_like(s.lo),
            hi=jnp.full_like(s.hi, jnp.inf),
            trials=jnp.zeros_like(s.trials),
            started=jnp.ones((), bool),
        )
        # Rejected: shrink the step (too long: Armijo failed) or expand it (too short).
        lo = jnp.where(armijo & ~curvature, s.alpha, s.lo)
        hi = jnp.where(~armijo, s.alpha, s.hi)
        alpha = jnp.where(jnp.isinf(hi), 2.0 * s.alpha, 0.5 * (lo + hi))
        old = s._replace(alpha=alpha, lo=lo, hi=hi, trials=trials)
        return _tree_where(accepted, new, old), accepted, failed


# --- any optax transformation ----------------------------------------------------------------


class _OptaxState(NamedTuple):
    x: Any
    inner: Any


class _Optax(NamedTuple):
    """An optax transformation as a method: every evaluation is an iterate. ``update`` gets
    ``value=, grad=, value_fn=`` too, so ``optax.lbfgs()`` (zoom line search) works."""

    optimizer: Any
    value_fn: Callable

    def init(self, params) -> _OptaxState:
        return _OptaxState(params, optax.with_extra_args_support(self.optimizer).init(params))

    def trial(self, state: _OptaxState):
        return state.x

    def update(self, state: _OptaxState, value, grad):
        opt = optax.with_extra_args_support(self.optimizer)
        updates, inner = opt.update(
            grad, state.inner, state.x, value=value, grad=grad, value_fn=self.value_fn
        )
        x = optax.apply_updates(state.x, updates)
        return _OptaxState(x, inner), jnp.ones((), bool), jnp.zeros((), bool)


# --- the driver --------------------------------------------------------------------------------


class _Loop(NamedTuple):
    method: Any  #: the method's state
    x: Any  #: the last finite iterate
    g: Any  #: the gradient there
    f: Any  #: the objective there
    gnorm: Any  #: its gradient norm
    k: Any  #: int32, its index (accepted steps since the start)
    started: Any
    threshold: Any  #: the gradient tolerance (fixed at the initial point)
    done: Any
    status: Any
    df: Any  #: the last step's decrease of f
    loss: Any  #: (steps + 1,) records
    grad_norm: Any


def _threshold(rtol, atol, f0, g0norm, x0):
    """Gradient tolerance atol + rtol · max(‖∇f(x₀)‖, (1 + |f(x₀)|) / (1 + ‖x₀‖)): relative to
    the initial gradient, but with a floor on the natural gradient scale |f|/‖x‖ so that an
    initial point that is already optimal counts as converged."""
    xnorm = optax.tree_utils.tree_norm(x0)
    scale = jnp.maximum(g0norm, (1.0 + jnp.abs(f0)) / (1.0 + xnorm))
    return atol + rtol * scale


def minimize(loss, params0, method, steps: int, rtol, atol, ftol, report=None):
    """Minimise ``loss(params)`` from ``params0`` with ``method`` (:class:`LBFGS` or an optax
    transformation); returns ``(params, TuneHistory, gradient)``, the gradient of the loss at
    ``params`` (a tree like it). To be called under ``jax.jit``.

    Stops when ‖∇f‖ <= :func:`_threshold` (``GRADIENT_TOLERANCE``), after ``steps`` accepted
    steps (``STEP_LIMIT``), when the method fails (``NO_DECREASE``) or at a non-finite objective
    or gradient of an iterate (``NON_FINITE``; the last finite iterate is returned). A batch
    under ``jax.vmap`` runs until every element has stopped; each keeps its own stopping point.
    ``report(flag, k, f, gnorm)``, when given, is called at the accepted iterates with
    ``k % report.every == 0`` and k < steps (the caller reports the final point).
    """
    if not isinstance(method, LBFGS):
        method = _Optax(method, loss)
    vg = jax.value_and_grad(loss)
    norm = optax.tree_utils.tree_norm
    pdt = _dtype(params0)  # the loss is carried in the parameters' dtype (no trace to find it)
    inf = jnp.asarray(jnp.inf, pdt)
    nan_record = jnp.full((steps + 1,), jnp.nan, pdt)
    zero = jnp.zeros((), jnp.int32)
    loop0 = _Loop(
        method=method.init(params0),
        x=params0,
        g=jax.tree.map(jnp.zeros_like, params0),
        f=inf,
        gnorm=inf,
        k=zero,
        started=jnp.zeros((), bool),
        threshold=jnp.zeros((), pdt),
        done=jnp.zeros((), bool),
        status=zero,
        df=inf,
        loss=nan_record,
        grad_norm=nan_record,
    )

    def body(c: _Loop) -> _Loop:
        xt = method.trial(c.method)
        ft, gt = vg(xt)
        ft = ft.astype(pdt)
        state, accepted, failed = method.update(c.method, ft, gt)
        finite = jnp.isfinite(ft) & _all_finite(gt)
        gnorm = norm(gt)
        k = jnp.where(c.started, c.k + 1, 0)
        threshold = jnp.where(c.started, c.threshold, _threshold(rtol, atol, ft, gnorm, xt))
        converged = finite & (gnorm <= threshold)
        keep = finite | ~c.started  # a non-finite initial point is recorded (nothing else is)
        status = jnp.where(converged, 1, jnp.where(finite, 0, 3)).astype(jnp.int32)
        new = c._replace(
            x=_tree_where(keep, xt, c.x),
            g=_tree_where(keep, gt, c.g),
            f=jnp.where(keep, ft, c.f),
            gnorm=jnp.where(keep, gnorm, c.gnorm),
            k=jnp.where(keep, k, c.k),
            started=jnp.ones((), bool),
            threshold=threshold,
            done=converged | (k >= steps) | ~finite,
            status=status,
            df=jnp.where(c.started & finite, c.f - ft, c.df),
            loss=jnp.where(keep, c.loss.at[k].set(ft), c.loss),
            grad_norm=jnp.where(keep, c.grad_norm.at[k].set(gnorm), c.grad_norm),
        )
        rejected = c._replace(done=failed, status=jnp.where(failed, 2, c.status).astype(jnp.int32))
        out = _tree_where(accepted, new, rejected)
        out = out._replace(method=state)
        if report is not None:
            report(accepted & keep & (k < steps) & (k % report.every == 0), k, ft, gnorm)
        return out

    c = jax.lax.while_loop(lambda c: ~c.done, body, loop0)
    stalled = (c.status == 2) & (c.df <= ftol * (1.0 + jnp.abs(c.f)))
    idx = jnp.arange(steps + 1)  # records after an early stop repeat the final values
    history = TuneHistory(
        loss=jnp.where(idx > c.k, c.f, c.loss),
        grad_norm=jnp.where(idx > c.k, c.gnorm, c.grad_norm),
        num_steps=c.k,
        converged=(c.status == 1) | stalled,
        status=c.status,
    )
    return c.x, history, c.g
