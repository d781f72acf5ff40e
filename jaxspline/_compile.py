"""How jaxspline compiles its own programs: :func:`jit`, ``jax.jit`` with :data:`COMPILER_OPTIONS`.

Every program jaxspline jits itself at the top level (an eager ``spline(t)``, ``js.tune``,
``js.fit``, ``js.retime``, ``js.sample_uniform``, ...) is compiled with these XLA options. A
program the user jits (``jax.jit(jax.grad(...))`` around jaxspline calls) is compiled with
the user's options: jaxspline's functions are inlined into it. To give those programs the
same options, pass them to ``jax.jit(f, compiler_options=js.COMPILER_OPTIONS)``, or set
``XLA_FLAGS=--xla_cpu_use_fusion_emitters=false`` before JAX starts.

``xla_cpu_use_fusion_emitters = False``: XLA:CPU's MLIR fusion emitters (its default) build
an MLIR context and pipeline per fused kernel; jaxspline's programs are many small kernels
(a spline's formulas on a few columns), and the classic LLVM IR emitters compile them
25–40% faster and run them as fast or faster. Measured (2-core CPU, float64, first call of
``spline(t)`` on 10^6 queries, 101 knots; SO3 / SE3 / S^2 / R^3): compile plus run 1.57 /
2.63 / 1.86 / 0.56 s with the default, 1.15 / 1.71 / 1.06 / 0.39 s with this option;
steady-state 167 / 312 / 198 / 28 ms against 177 / 264 / 146 / 16 ms (benchmarks/README.md,
"Compile options"). The option is a field of XLA's debug options that only the CPU
compiler reads.
"""

from __future__ import annotations

import functools

import jax

__all__ = ["COMPILER_OPTIONS", "LOOP_COMPILER_OPTIONS", "jit"]

try:  # True when no trace is active (JAX has no public name for it)
    from jax._src.core import trace_state_clean as _at_top_level
except ImportError:  # pragma: no cover - a JAX without it: never pass the options

    def _at_top_level() -> bool:
        return False


#: XLA options for every program jaxspline jits itself (module docstring).
COMPILER_OPTIONS: dict = {"xla_cpu_use_fusion_emitters": False}

#: The options of the optimisation loops (``js.tune``, ``js.fit``): also without XLA's
#: while-loop invariant code motion and while-loop simplifier, whose passes over a loop body
#: that holds an objective's value and gradient cost ~30% of its XLA compile. A first
#: 5-step tune takes 8–24% less (SE3 "acceleration" 12.7 -> 10.4 s, "jerk" 15.9 -> 12.3 s),
#: a 40-step tune the same time (SO3 jerk +2–6%, SE3 −18%) and returns the same result
#: (benchmarks/README.md, "Compile options").
LOOP_COMPILER_OPTIONS: dict = dict(
    COMPILER_OPTIONS,
    xla_disable_hlo_passes="while-loop-invariant-code-motion,simplify-while-loops",
)


def jit(fun=None, /, *, compiler_options: dict | None = None, **kwargs):
    """``jax.jit(fun, **kwargs)`` that compiles with ``compiler_options`` (default
    :data:`COMPILER_OPTIONS`) when called at the top level (no transformation active), and
    as a plain nested ``jax.jit`` when called under one (inside a user's ``jax.jit``,
    ``jax.grad``, ``jax.vmap``, ``lax.cond``, ..., whatever its arguments: closed-over
    concrete arrays included), where JAX does not accept compiler options and the enclosing
    program's options apply. Usable as a decorator with or without arguments (``@jit`` or
    ``@functools.partial(jit, static_argnums=1)``)."""
    if fun is None:
        return functools.partial(jit, compiler_options=compiler_options, **kwargs)
    options = COMPILER_OPTIONS if compiler_options is None else compiler_options
    top = jax.jit(fun, compiler_options=options, **kwargs)
    nested = jax.jit(fun, **kwargs)

    @functools.wraps(fun)
    def call(*args, **kw):
        return (top if _at_top_level() else nested)(*args, **kw)

    call.top, call.nested, call.compiler_options = top, nested, options
    return call
