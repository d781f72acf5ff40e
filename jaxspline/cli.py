"""The ``jaxspline`` command.

Sub-commands::

    jaxspline demo [--out DIR] [--no-plots]
        Reproduce Figs. 1-3 of the paper as PNG files, run a short tuning example and print
        a summary of boundary-condition and on-manifold errors against stated tolerances.
        Exit status 1 if an error exceeds its tolerance.

    jaxspline sample FRAMES (--num N | --at TIMES) [--m M] [--derivatives K] --out OUT
                     [--plot FILE.png]
        Sample the spline through the frames in FRAMES at N uniformly spaced times in
        [t_0, t_{n-1}], or at the timestamps of TIMES (another trajectory file, a file of
        times or a comma-separated list), and write the times, points and (K >= 1) derivatives
        to OUT.

    jaxspline fit SAMPLES --knot-spacing DT [--k K] [--smoothness L[,L2]] [--penalty P]
                  [--robust huber|cauchy] --out OUT
        Fit a spline with knots every DT to the (noisy) samples in SAMPLES (js.fit; λ by
        generalised cross-validation unless --smoothness) and write the fitted knot frames
        (frames formats) or the fitted poses at the sample times (TUM, EuRoC, KITTI) to OUT;
        prints the RMS residual before and after and the λ used.

    jaxspline retime FRAMES [--max-speed V[,V2]] [--max-acceleration A[,A2]] --out OUT
        Retime the spline through FRAMES to the shortest total time this search finds within
        the limits (per channel: angular, linear on SE3 and SO3 x R^3; see js.retime) and
        write the retimed frames (new knot times and derivatives, same points) to OUT.

    jaxspline tune FRAMES [--objective acceleration] [--free velocities,times] [--steps S]
                   --out OUT [--plot FILE.png]
        Tune the interior velocities and/or knot times to minimise an objective (the points
        stay interpolated) and write the tuned frames to OUT.

FRAMES is a JSON, CSV or NPZ file of times, points and velocities (and higher derivatives in
R^d and on Lie groups, where they are the velocity's time derivatives) that names its
manifold (see :mod:`jaxspline._io`), or a trajectory file as robotics tools write it: TUM,
EuRoC ground truth or KITTI poses (see :mod:`jaxspline.io`). Where the file has no
derivatives they are estimated from the points (``--derivatives-from``; the command says which
it used). OUT is written in the input's format where its extension allows (``--out-format``
overrides), so every output is a valid FRAMES input. Bad input gives one line,
``jaxspline: error: FILE: row R: problem``, and exit status 2; outputs are written atomically.
Computations run in float64 (the command enables ``jax_enable_x64``).
"""

from __future__ import annotations

import argparse
import sys
import time

__all__ = ["main"]

_EPILOG = """\
formats (detected by extension and content; --format / --out-format override):
  tum    TUM: 'timestamp tx ty tz qx qy qz qw' per line (.txt, .tum; '#' comments)
  euroc  EuRoC ground-truth CSV: #timestamp [ns], p_RS_R_[xyz], q_RS_[wxyz][, v_RS_R_[xyz]]
  kitti  KITTI: 12 numbers per line, a row-major 3x4 pose (.txt; --times FILE or --rate HZ)
  json   {"manifold": "so3", "times": [...], "points": [...], "velocities": [...]}
         optional "accelerations", "derivatives_3", ..., "m", "convention"
  csv    header t,p0,...,v0,...[,a0,...,d3_0,...]; '# manifold: sphere2' comment line
  npz    arrays times, points, velocities[, accelerations, ...] and a string 'manifold'
  (frames files store points and tangents flat, row-major, one frame per row)
manifolds: r<d> (or euclidean), so3, so3-quat, so<d>, se3, sphere<d>, products like so3xr3;
  poses (TUM, EuRoC, KITTI) become so3xr3 (default), so3-quatxr3 or se3 (--manifold)
"""


class _UsageError(Exception):
    """A bad command-line value (reported like a bad file, exit status 2)."""


def _parser() -> argparse.ArgumentParser:
    from .io import DERIVATIVE_SOURCES, TRAJECTORY_FORMATS

    parser = argparse.ArgumentParser(
        prog="jaxspline",
        description="Two-step splines on R^d, Lie groups and spheres "
        "(Jakubiak, Silva Leite & Rodrigues 2006).",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    demo = sub.add_parser("demo", help="reproduce Figs. 1-3 and print a summary of errors")
    demo.add_argument("--out", default="out", help="directory for the PNG files (default: out)")
    demo.add_argument("--no-plots", action="store_true", help="skip the figures (no matplotlib)")

    def frames_args(p):
        p.add_argument(
            "frames",
            metavar="FRAMES",
            help="input frames or trajectory (TUM, EuRoC, KITTI, .json, .csv, .npz)",
        )
        p.add_argument(
            "--out", required=True, metavar="OUT", help="output (.txt/.tum, .csv, .json or .npz)"
        )
        p.add_argument(
            "--format",
            default=None,
            choices=TRAJECTORY_FORMATS,
            help="format of FRAMES (default: detected)",
        )
        p.add_argument(
            "--out-format",
            default=None,
            choices=TRAJECTORY_FORMATS,
            help="format of OUT (default: the input's where OUT's extension allows, "
            "else by extension)",
        )
        p.add_argument(
            "--times",
            default=None,
            metavar="FILE",
            help="KITTI: timestamps, one per line (as KITTI's times.txt)",
        )
        p.add_argument(
            "--rate", type=float, default=None, metavar="HZ", help="KITTI: timestamps i / HZ"
        )
        p.add_argument(
            "--derivatives-from",
            default=None,
            choices=DERIVATIVE_SOURCES,
            help="where the frames' derivatives come from: the file, central differences of "
            "the points, or a minimum-energy choice (default: the file if it has them, else "
            "central; estimates are velocities and accelerations where the manifold takes "
            "2-frames)",
        )
        p.add_argument(
            "--m",
            type=int,
            default=None,
            help="smoothness order (default: the file's 'm', else max(2, k))",
        )
        p.add_argument(
            "--manifold", default=None, help="manifold name, overriding the one in the file"
        )
        p.add_argument(
            "--tol",
            type=float,
            default=None,
            help="tolerance for points on the manifold (default 1e-6; rotations in pose "
            "files 1e-4)",
        )
        p.add_argument("--plot", default=None, metavar="FILE.png", help="also draw the result")

    sample = sub.add_parser(
        "sample",
        help="sample the spline through FRAMES",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    frames_args(sample)
    when = sample.add_mutually_exclusive_group(required=True)
    when.add_argument(
        "--num",
        type=int,
        metavar="N",
        help="number of uniformly spaced samples in [t_0, t_{n-1}] (>= 2)",
    )
    when.add_argument(
        "--at",
        metavar="TIMES",
        help="sample at these timestamps: a trajectory or frames file (its times), a file of "
        "times (one per line) or a comma-separated list",
    )
    sample.add_argument(
        "--extrapolate",
        default="error",
        choices=("error", "extend", "clamp"),
        help="timestamps outside [t_0, t_{n-1}]: an error (default), the end components "
        "continued, or the end points held",
    )
    sample.add_argument(
        "--derivatives",
        type=int,
        default=0,
        metavar="K",
        help="also write derivatives of orders 1..K, as the frame files take them (Lie "
        "groups: the velocity and its time derivatives; spheres: the ambient derivatives; "
        "any K)",
    )

    fit = sub.add_parser(
        "fit",
        help="fit a smooth spline to noisy samples",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    frames_args(fit)
    fit.add_argument(
        "--knot-spacing", type=float, required=True, metavar="DT", help="time between knots"
    )
    fit.add_argument(
        "--k",
        type=int,
        default=None,
        help="derivative orders per knot (default 2, velocities and accelerations, "
        "where the manifold takes 2-frames, else 1)",
    )
    fit.add_argument(
        "--smoothness",
        default=None,
        metavar="L",
        help="weight λ of the penalty, or one per channel as L1,L2 (default: by "
        "generalised cross-validation, per channel)",
    )
    fit.add_argument(
        "--penalty",
        default="acceleration",
        choices=("velocity", "acceleration", "jerk", "snap"),
        help="the energy weighted by λ (default acceleration; jerk suits smooth motions)",
    )
    fit.add_argument(
        "--robust", default=None, choices=("huber", "cauchy"), help="a robust loss on the residuals"
    )
    fit.add_argument("--steps", type=int, default=300, help="L-BFGS steps (default 300)")

    retime = sub.add_parser(
        "retime",
        help="retime FRAMES to speed and acceleration limits",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    frames_args(retime)
    retime.add_argument(
        "--max-speed",
        default=None,
        metavar="V[,V2]",
        help="speed limit, or one per channel (angular,linear on se3 and "
        "so3xr3); '-' for none in a channel",
    )
    retime.add_argument(
        "--max-acceleration",
        default=None,
        metavar="A[,A2]",
        help="acceleration limit, or one per channel",
    )

    tune = sub.add_parser(
        "tune",
        help="tune velocities and knot times of FRAMES",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    frames_args(tune)
    tune.add_argument(
        "--objective",
        default="acceleration",
        help="objective name (default: acceleration, the energy of the "
        "covariant acceleration); see jaxspline.OBJECTIVES",
    )
    tune.add_argument(
        "--free",
        default="velocities,times",
        help="comma-separated free parameters: velocities, times",
    )
    tune.add_argument("--steps", type=int, default=100, help="optimizer steps (default 100)")
    tune.add_argument(
        "--free-ends",
        action="store_true",
        help="also free the velocities at the first and last knots",
    )
    return parser


def _error(message: str) -> int:
    print(f"jaxspline: error: {message}", file=sys.stderr)
    return 2


def _progress(message: str) -> None:
    print(f"jaxspline: {message}", file=sys.stderr, flush=True)


def main(argv=None) -> int:
    """Run the ``jaxspline`` command with ``argv`` (default ``sys.argv[1:]``); returns the exit
    status (0 success, 1 a demo check failed, 2 bad input)."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        return int(exc.code or 0)

    import jax

    jax.config.update("jax_enable_x64", True)
    from ._io import FrameFileError

    try:
        if args.command == "demo":
            from ._demo import run_demo

            return run_demo(args.out, plots=not args.no_plots)
        if args.command == "sample":
            return _sample(args)
        if args.command == "retime":
            return _retime(args)
        if args.command == "fit":
            return _fit(args)
        return _tune(args)
    except FrameFileError as err:
        return _error(str(err))
    except _UsageError as err:
        return _error(str(err))
    except ImportError as err:
        return _error(str(err))


# --- shared ------------------------------------------------------------------------------------


def _read(args):
    """The frames of FRAMES, with derivatives (the file's or estimated; says which)."""
    from ._io import FrameFileError
    from .io import (
        POSE_FORMATS,
        _is_pose_manifold,
        complete_derivatives,
        output_format,
        read_trajectory,
    )

    if args.m is not None and args.m < 1:
        raise _UsageError(f"--m must be an integer >= 1; got {args.m}")
    if args.tol is not None and not args.tol > 0:
        raise _UsageError(f"--tol must be > 0; got {args.tol}")
    in_format = args.format
    if in_format is None:
        from .io import detect_format

        in_format = detect_format(args.frames)
    args.out_format = output_format(args.out, args.out_format, like=in_format)
    import os

    directory = os.path.dirname(os.path.abspath(args.out))
    if not os.path.isdir(directory):
        raise FrameFileError(args.out, f"cannot write: directory {directory} does not exist")
    if args.plot is not None:
        _check_plot_path(args.plot)
    frames = read_trajectory(
        args.frames,
        in_format,
        manifold=args.manifold,
        times=args.times,
        rate=args.rate,
        tol=args.tol,
    )
    if args.out_format in POSE_FORMATS and not _is_pose_manifold(frames.manifold):
        raise FrameFileError(
            args.out,
            f"{args.out_format.upper()} files hold poses (se3, "
            f"so3xr3, so3-quatxr3); the spline is on {frames.name}",
        )
    completed, text = complete_derivatives(frames, args.derivatives_from, m=args.m)
    if completed is not frames:  # estimated (in part): say how
        _progress(text)
    return completed


def _check_plot_path(path):
    import os

    from ._io import FrameFileError

    if not str(path).lower().endswith(".png"):
        raise FrameFileError(path, "--plot needs a .png file name")
    from ._plots import _matplotlib

    _matplotlib("or leave out --plot")  # before any work, so nothing is written without it
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise FrameFileError(path, f"cannot write: directory {directory} does not exist")


def _spline(frames, m, extrapolate="extend"):
    import jax.numpy as jnp

    from ._io import FrameFileError
    from ._spline import interpolate

    k = frames.k
    m = m if m is not None else (frames.m if frames.m is not None else max(2, k))
    if m < k:
        raise FrameFileError(
            frames.path, f"m = {m} is less than the number of derivative orders given ({k})"
        )
    to_jnp = lambda x: jnp.asarray(x) if not isinstance(x, tuple) else tuple(map(to_jnp, x))  # noqa: E731
    try:
        return interpolate(
            jnp.asarray(frames.times),
            to_jnp(frames.points),
            *(to_jnp(d) for d in frames.derivatives),
            m=m,
            manifold=frames.manifold,
            extrapolate=extrapolate,
        )
    except ValueError as err:
        raise FrameFileError(frames.path, str(err)) from None


def _sample_times(spline, num):
    import numpy as np

    t = np.asarray(spline.times)
    out = np.linspace(t[0], t[-1], num)
    out[-1] = t[-1]
    return out


# --- sample ------------------------------------------------------------------------------------


def _sample(args) -> int:
    import numpy as np

    from ._sampling import sample_spline
    from .io import read_times, write_trajectory

    if args.num is not None and args.num < 2:
        raise _UsageError(f"--num must be >= 2; got {args.num}")
    if args.derivatives < 0:
        raise _UsageError(f"--derivatives must be >= 0; got {args.derivatives}")
    ts = read_times(args.at) if args.at is not None else None
    frames = _read(args)
    if args.derivatives > frames.manifold.max_order:
        raise _UsageError(
            f"--derivatives: {frames.name} frames take derivatives up to order "
            f"{frames.manifold.max_order}; got {args.derivatives}"
        )
    mode = "extend" if args.extrapolate == "error" else args.extrapolate
    spline = _spline(frames, args.m, mode)
    if ts is None:
        ts = _sample_times(spline, args.num)
    elif args.extrapolate == "error":
        t0, t1 = frames.times[0], frames.times[-1]
        outside = np.flatnonzero((ts < t0) | (ts > t1))
        if outside.size:
            i = int(outside[0])
            raise _UsageError(
                f"--at: time {float(ts[i])!r} is outside the knots [{float(t0)!r}, "
                f"{float(t1)!r}] ({outside.size} of {ts.size} times; --extrapolate extend or "
                "clamp to allow)"
            )
    points, derivs = sample_spline(spline, ts, args.derivatives)
    fmt = write_trajectory(
        args.out,
        ts,
        points,
        frames.manifold,
        derivs,
        format=args.out_format,
        comment=f"jaxspline sample: {ts.size} samples of {frames.path}, m = {spline.m}",
    )
    if args.plot:
        from ._plots import plot_spline

        plot_spline(args.plot, [("spline", spline)], frames=frames)
    print(
        f"wrote {ts.size} samples to {args.out} ({fmt})"
        + (f" and {args.plot}" if args.plot else "")
    )
    return 0


# --- fit ---------------------------------------------------------------------------------------


def _channel_text(names, values):
    parts = []
    for name, v in zip(names, values, strict=True):
        parts.append(
            f"{name} {v * 180 / 3.141592653589793:.4g} deg"
            if name == "angular"
            else f"{name} {v:.4g}"
        )
    return ", ".join(parts)


def _smoothness(text):
    """--smoothness: None, one λ, or one per channel ("L1,L2")."""
    if text is None:
        return None
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise _UsageError(f"--smoothness must be a number or L1,L2; got {text!r}") from None
    if not all(v >= 0 for v in values):
        raise _UsageError(f"--smoothness must be >= 0; got {text!r}")
    return values[0] if len(values) == 1 else values


def _fit(args) -> int:
    import numpy as np

    from ._fit import fit
    from ._retime import _factor_name, channel_names
    from ._sampling import sample_spline
    from .io import output_format, read_trajectory, write_trajectory
    from .manifolds import Product

    if not args.knot_spacing > 0:
        raise _UsageError(f"--knot-spacing must be > 0; got {args.knot_spacing}")
    if (args.k is not None and args.k < 1) or args.steps < 0:
        raise _UsageError("--k must be >= 1 and --steps >= 0")
    if args.tol is not None and not args.tol > 0:
        raise _UsageError(f"--tol must be > 0; got {args.tol}")
    from .io import detect_format

    in_format = args.format or detect_format(args.frames)
    out_format = output_format(args.out, args.out_format, like=in_format)
    if args.plot is not None:
        _check_plot_path(args.plot)
    frames = read_trajectory(
        args.frames,
        in_format,
        manifold=args.manifold,
        times=args.times,
        rate=args.rate,
        tol=args.tol,
    )
    man = frames.manifold
    args.k = min(2, man.max_order) if args.k is None else args.k
    if args.k > man.max_order:
        raise _UsageError(f"--k: {frames.name} takes frames up to order {man.max_order}")
    span = frames.times[-1] - frames.times[0]
    if args.knot_spacing > span:
        raise _UsageError(
            f"--knot-spacing {args.knot_spacing} is longer than the samples ({span:g})"
        )
    _progress(f"fit: {frames.times.size} samples, knots every {args.knot_spacing:g}")
    start = time.perf_counter()
    try:
        spline, info = fit(
            frames.times,
            frames.points,
            knot_spacing=args.knot_spacing,
            manifold=man,
            k=args.k,
            m=args.m,
            smoothness=_smoothness(args.smoothness),
            penalty=args.penalty,
            robust=args.robust,
            steps=args.steps,
            info=True,
        )
    except ValueError as err:
        raise _UsageError(str(err)) from None
    if out_format in ("tum", "euroc", "kitti"):
        points, _ = sample_spline(spline, frames.times, 0)
        write_trajectory(args.out, frames.times, points, man, (), format=out_format)
    else:
        write_trajectory(
            args.out,
            np.asarray(spline.times),
            spline.points,
            man,
            spline.derivatives,
            format=out_format,
            m=spline.m,
            comment=f"jaxspline fit of {frames.path}",
        )
    if args.plot:
        from ._plots import plot_spline

        plot_spline(args.plot, [("fit", spline)], frames=frames)
    names = channel_names(man) if isinstance(man, Product) else (_factor_name(man),)
    lams = ", ".join(f"{x:.3g}" for x in info.smoothness)
    status = "converged" if info.converged else "not converged"
    print(
        f"fit: RMS residual {_channel_text(names, info.rms_before)} -> "
        f"{_channel_text(names, info.rms_after)} ({spline.num_knots} knots, {info.penalty} "
        f"penalty, λ = {lams}, {info.num_steps} steps, {status}, "
        f"{time.perf_counter() - start:.1f} s); wrote {args.out}"
        + (f" and {args.plot}" if args.plot else "")
    )
    return 0


def _write_result(args, frames, before, after, comment):
    """Write the knot frames of the new spline (``after = (label, spline)``) to OUT in its
    format (:func:`_storable`) and, with --plot, draw it next to ``before`` (the input)."""
    import numpy as np

    from .io import write_trajectory

    new = after[1]
    write_trajectory(
        args.out,
        np.asarray(new.times),
        new.points,
        frames.manifold,
        _storable(args.out_format, new.derivatives, args.out),
        format=args.out_format,
        m=new.m,
        comment=comment,
    )
    if args.plot:
        from ._plots import plot_spline

        plot_spline(args.plot, [before, after], frames=frames)


def _storable(fmt, derivatives, path):
    """The derivatives a format of knot frames keeps: all in the frames formats; in TUM none
    and in EuRoC the linear velocity only (said on stderr: reading the file back estimates the
    rest again, so the result is only approximately reproduced); KITTI stores no timestamps,
    so new knot times cannot be written to it at all."""
    from ._io import FrameFileError

    if fmt == "kitti":
        raise FrameFileError(
            path,
            "KITTI files have no timestamps, so they cannot hold new "
            "knot times: write .json, .csv, .npz or TUM",
        )
    if fmt in ("tum", "euroc"):
        _progress(
            f"{fmt.upper()} keeps the knot poses and times"
            + (" and linear velocities" if fmt == "euroc" else "")
            + "; the other frame derivatives are in .json, .csv or .npz outputs"
        )
        return tuple(derivatives[:1]) if fmt == "euroc" else ()
    return derivatives


# --- retime ------------------------------------------------------------------------------------


def _limit(text, flag):
    if text is None:
        return None
    parts = [x.strip() for x in text.split(",")]
    try:
        values = [None if x in ("-", "") else float(x) for x in parts]
    except ValueError:
        raise _UsageError(
            f"{flag} must be a number or comma-separated numbers; got {text!r}"
        ) from None
    if any(v is not None and not v > 0 for v in values):
        raise _UsageError(f"{flag} must be > 0; got {text!r}")
    return values[0] if len(values) == 1 else tuple(values)


def _retime(args) -> int:
    from ._retime import retime

    vmax = _limit(args.max_speed, "--max-speed")
    amax = _limit(args.max_acceleration, "--max-acceleration")
    if vmax is None and amax is None:
        raise _UsageError("give --max-speed, --max-acceleration or both")
    frames = _read(args)
    spline = _spline(frames, args.m)
    try:
        fast, info = retime(spline, max_speed=vmax, max_acceleration=amax, info=True)
    except ValueError as err:
        raise _UsageError(str(err)) from None
    _write_result(
        args, frames, ("input", spline), ("retimed", fast), f"jaxspline retime of {frames.path}"
    )
    peaks = ", ".join(
        f"{c} {v:.4g}/{a:.4g}"
        for c, v, a in zip(info.channels, info.peak_speed, info.peak_acceleration, strict=True)
    )
    print(
        f"total time {info.input_total_time:.6g} -> {info.total_time:.6g} s (uniform scaling "
        f"{info.uniform_total_time:.6g} s); peak speed/acceleration {peaks}; "
        f"{'within' if info.within_limits else 'NOT within'} the limits; wrote {args.out}"
        + (f" and {args.plot}" if args.plot else "")
    )
    return 0


# --- tune --------------------------------------------------------------------------------------


def _tune(args) -> int:
    import numpy as np

    try:
        from ._minimize import TuneStatus
        from ._objectives import OBJECTIVES
        from ._tune import tune
    except ImportError:  # pragma: no cover - a partial installation
        raise _UsageError("tuning is not available in this version of jaxspline") from None
    if args.objective not in OBJECTIVES:
        raise _UsageError(
            f"--objective must be one of {', '.join(sorted(OBJECTIVES))}; got {args.objective!r}"
        )
    free = tuple(x.strip() for x in args.free.split(",") if x.strip())
    bad = [x for x in free if x not in ("velocities", "times")]
    if bad or not free:
        raise _UsageError(f"--free must list velocities and/or times; got {args.free!r}")
    if args.steps < 0:
        raise _UsageError(f"--steps must be >= 0; got {args.steps}")
    frames = _read(args)
    if frames.times.shape[0] < 3 and not ("velocities" in free and args.free_ends):
        raise _UsageError(
            "with 2 frames there are no interior velocities or knot times to "
            "tune (free the end velocities: --free velocities --free-ends)"
        )
    spline = _spline(frames, args.m)
    every = max(1, args.steps // 10)
    start = time.perf_counter()

    last = [-1]

    def report(step, loss, grad_norm):
        if step == last[0]:
            return
        last[0] = step
        _progress(
            f"tune: step {step}/{args.steps}  {args.objective} {float(np.min(loss)):.6g}  "
            f"|grad| {float(np.min(grad_norm)):.3g}  ({time.perf_counter() - start:.1f} s)"
        )

    tuned, history = tune(
        spline,
        args.objective,
        free=free,
        steps=args.steps,
        free_end_velocities=args.free_ends,
        callback=report,
        every=every,
        progress=False,
    )
    loss = np.asarray(history.loss)
    _write_result(
        args,
        frames,
        ("before", spline),
        ("tuned", tuned),
        f"jaxspline tune: {args.objective} over {','.join(free)} of {frames.path}",
    )
    status = TuneStatus(int(history.status)).description
    state = "converged" if bool(history.converged) else "not converged"
    print(
        f"{args.objective}: {loss[0]:.6g} -> {loss[-1]:.6g} after {int(history.num_steps)} "
        f"steps ({state}{': ' + status if status else ''}); wrote {args.out}"
        + (f" and {args.plot}" if args.plot else "")
    )
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
