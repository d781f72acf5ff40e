"""The ``jaxspline`` command."""

from __future__ import annotations

import argparse
import sys

__all__ = ["main"]


def _demo(args) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    from . import interpolate

    times = jnp.array([0.0, 1.0, 2.5, 3.0])
    points = jnp.array([[0.0, 0.0], [1.0, 2.0], [3.0, 1.0], [4.0, 3.0]])
    velocities = jnp.array([[1.0, 3.0], [2.0, 0.0], [0.0, -2.0], [1.0, 1.0]])
    spline = interpolate(times, points, velocities, m=2)
    err_p = float(jnp.max(jnp.abs(spline(times) - points)))
    err_v = float(jnp.max(jnp.abs(spline.derivative(times, 1) - velocities)))
    err_a = float(jnp.max(jnp.abs(spline.derivative(times, 2))))
    print("jaxspline demo: C^2 two-step spline in R^2 through 4 frames (Section 3, Fig. 1)")
    print(f"  max |s(t_i) - p_i|       = {err_p:.2e}")
    print(f"  max |s'(t_i) - v_i|      = {err_v:.2e}")
    print(f"  max |s''(t_i)| (m=2 -> 0) = {err_a:.2e}")
    return 0 if max(err_p, err_v, err_a) < 1e-12 else 1


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="jaxspline", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run the built-in example and print a summary")
    demo.add_argument("--out", default="out", help="directory for figures")
    args = parser.parse_args(argv)
    if args.command == "demo":
        return _demo(args)
    return 2  # pragma: no cover


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
