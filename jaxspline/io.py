"""Trajectory files as robotics tools write them: TUM, EuRoC and KITTI, next to jaxspline's own
frames schema (JSON, CSV, NPZ; jaxspline/_io.py).

Formats
-------
* ``"tum"`` (TUM RGB-D, the format of ``evo_traj tum``): one pose per line,
  ``timestamp tx ty tz qx qy qz qw`` (seconds; a unit quaternion, **scalar last**), separated by
  spaces (or commas); ``#`` starts a comment line.
* ``"euroc"`` (EuRoC MAV ground truth, ``state_groundtruth_estimate0/data.csv``): a CSV file
  whose header names ``#timestamp`` (integer **nanoseconds**), ``p_RS_R_x``, ``p_RS_R_y``,
  ``p_RS_R_z``, ``q_RS_w``, ``q_RS_x``, ``q_RS_y``, ``q_RS_z`` (scalar first) and optionally the
  linear velocity ``v_RS_R_x``, ``v_RS_R_y``, ``v_RS_R_z`` (world frame, m/s), which are read as
  the velocities of the position; further columns (biases) are ignored. Columns are found by
  name, so their order and unit suffixes (``p_RS_R_x [m]``) do not matter.
* ``"kitti"`` (KITTI odometry poses): 12 numbers per line, the row-major 3×4 matrix [R | t]. The
  file has no timestamps: they come from ``times=`` (e.g. KITTI's ``times.txt``, one per line)
  or ``rate=`` (t_i = i / rate).
* ``"json"``, ``"csv"``, ``"npz"``: the frames schema of :mod:`jaxspline._io`.

Detection (:func:`detect_format`): ``.tum`` is TUM, ``.json`` and ``.npz`` are frames; a
``.csv`` file whose header names ``p_RS_R_x`` is EuRoC, another ``.csv`` frames; a ``.txt``
(or other) file is TUM with 8 numbers on its first data line and KITTI with 12.

Poses become points of a pose manifold: ``Product(SO3(), Euclidean(3))`` ("so3xr3", rotation
matrix and position; the default), ``Product(SO3(representation="quaternion"), Euclidean(3))``
("so3-quatxr3") or ``SE3()`` ("se3", 4×4 homogeneous matrices). A quaternion and its negative
are the same rotation: the spline's geodesics take the short way between consecutive knots, so a
sign flip in a file never makes a spin, and written quaternions keep the sign nearest the
previous one (w >= 0 at the first pose).

Tolerance. Files store rotations rounded (quaternions to ~6 decimals, so |q| − 1 ~ 1e-6;
KITTI matrices to ~7 digits). Quaternions with ||q| − 1| <= ``tol`` and matrices with
‖RᵀR − I‖ + |det R − 1| <= ``tol`` (default :data:`POSE_TOL` = 1e-4) are accepted and projected
exactly (normalised; the nearest rotation by SVD); beyond it they are errors naming the line.

Errors are :class:`~jaxspline._io.FrameFileError`: ``FILE: row R (line L): problem``.
"""

from __future__ import annotations

import csv
import math
import os
import re
from collections.abc import Sequence

import numpy as np

from ._io import (
    DEFAULT_TOL,
    FrameFileError,
    Frames,
    atomic_write,
    manifold_name,
    parse_manifold,
    per_point,
    read_frames,
    write_frames,
)
from ._typing import Data, Tree
from .manifolds import SE3, SO3, Euclidean, Manifold, Product

__all__ = [
    "TRAJECTORY_FORMATS",
    "POSE_TOL",
    "detect_format",
    "read_trajectory",
    "write_trajectory",
    "read_times",
    "pose_manifold",
    "complete_derivatives",
    "DERIVATIVE_SOURCES",
]

#: Every format :func:`read_trajectory` and :func:`write_trajectory` know.
TRAJECTORY_FORMATS = ("tum", "euroc", "kitti", "json", "csv", "npz")
#: Pose formats (rotation + position per line).
POSE_FORMATS = ("tum", "euroc", "kitti")
#: Default tolerance on rotations read from pose files (module docstring).
POSE_TOL = 1e-4
#: The manifold poses become by default.
DEFAULT_POSE_MANIFOLD = "so3xr3"

_EUROC_POSITION = ("p_RS_R_x", "p_RS_R_y", "p_RS_R_z")
_EUROC_QUATERNION = ("q_RS_w", "q_RS_x", "q_RS_y", "q_RS_z")
_EUROC_VELOCITY = ("v_RS_R_x", "v_RS_R_y", "v_RS_R_z")
_SPLIT = re.compile(r"[\s,]+")


# --- format detection ---------------------------------------------------------------------------


def _first_data_line(path) -> str | None:
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            s = line.strip()
            if s and not s.startswith("#"):
                return s
    return None


def _first_line(path) -> str:
    with open(path, encoding="utf-8", errors="replace") as f:
        return f.readline()


def detect_format(path: str | os.PathLike) -> str:
    """The format of ``path`` by extension and content (module docstring).

    Examples:
        >>> import jaxspline.io as jio
        >>> jio.detect_format("run.tum"), jio.detect_format("frames.json")
        ('tum', 'json')
    """
    path = str(path)
    ext = os.path.splitext(path)[1].lower()
    if ext in (".json", ".npz"):
        return ext[1:]
    if ext == ".tum":
        return "tum"
    if not os.path.isfile(path):
        raise FrameFileError(path, "cannot read file: No such file or directory")
    if ext == ".csv":
        return "euroc" if "p_RS_R_x" in _first_line(path) else "csv"
    line = _first_data_line(path)
    if line is None:
        raise FrameFileError(path, "empty file (no poses)")
    count = len([x for x in _SPLIT.split(line) if x])
    if count == 8:
        return "tum"
    if count == 12:
        return "kitti"
    raise FrameFileError(
        path,
        f"cannot tell the format: the first data line has {count} numbers (TUM has 8, "
        "KITTI 12); name it with format= (--format)",
    )


# --- pose manifolds -----------------------------------------------------------------------------


def pose_manifold(name: str | Manifold | None = None) -> Manifold:
    """The manifold of poses: ``"so3xr3"`` (default), ``"so3-quatxr3"`` or ``"se3"``, or such a
    manifold itself.

    Examples:
        >>> import jaxspline.io as jio
        >>> jio.pose_manifold("se3")
        SE3(convention='spatial')
        >>> jio.pose_manifold()   # the default
        Product(SO3(convention='spatial', representation='matrix'), Euclidean(d=3))
    """
    man = name if isinstance(name, Manifold) else parse_manifold(name or DEFAULT_POSE_MANIFOLD)
    if not _is_pose_manifold(man):
        raise ValueError(f"poses need se3, so3xr3 or so3-quatxr3; got {manifold_name(man)}")
    return man


def _is_pose_manifold(man) -> bool:
    if isinstance(man, SE3):
        return True
    return (
        isinstance(man, Product)
        and len(man.factors) == 2
        and isinstance(man.factors[0], SO3)
        and man.factors[1] == Euclidean(3)
    )


def _quaternion_to_matrix(q):
    """(n, 4) unit quaternions (w, x, y, z) -> (n, 3, 3) rotation matrices, through the
    library's ``quaternion_to_matrix`` (float64: :func:`~jaxspline._io.per_point`)."""
    from .manifolds._so3 import quaternion_to_matrix

    return per_point(quaternion_to_matrix, q)


def _matrix_to_quaternion(r):
    """(n, 3, 3) rotations -> (n, 4) unit quaternions (w, x, y, z), through the library's
    ``matrix_to_quaternion`` (Shepperd/Markley; float64)."""
    from .manifolds._so3 import matrix_to_quaternion

    return per_point(matrix_to_quaternion, r)


def _continuous_signs(q):
    """Flip quaternions so that each has a non-negative dot product with the previous one (and
    w >= 0 at the first)."""
    q = np.array(q, dtype=np.float64)
    if len(q) and q[0, 0] < 0:
        q[0] = -q[0]
    for i in range(1, len(q)):
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    return q


def _poses_to_points(man, rotations, positions, quaternions=None):
    """Rotation matrices (n, 3, 3) (or quaternions (n, 4), w first), positions (n, 3) -> points."""
    if isinstance(man, SE3):
        g = np.zeros((len(positions), 4, 4))
        g[:, :3, :3], g[:, :3, 3], g[:, 3, 3] = rotations, positions, 1.0
        return g
    if man.factors[0].representation == "quaternion":
        q = quaternions if quaternions is not None else _matrix_to_quaternion(rotations)
        return (np.asarray(q, np.float64), np.asarray(positions, np.float64))
    return (np.asarray(rotations, np.float64), np.asarray(positions, np.float64))


def _points_to_poses(man, points):
    """Points of a pose manifold -> (rotation matrices (n, 3, 3), positions (n, 3), unit
    quaternions (n, 4) with w first and continuous signs)."""
    if isinstance(man, SE3):
        g = np.asarray(points, np.float64)
        r, x = g[:, :3, :3], g[:, :3, 3]
        return r, x, _continuous_signs(_matrix_to_quaternion(r))
    rot, x = (np.asarray(a, np.float64) for a in points)
    if man.factors[0].representation == "quaternion":
        q = _continuous_signs(rot / np.linalg.norm(rot, axis=-1, keepdims=True))
        return _quaternion_to_matrix(q), x, q
    return rot, x, _continuous_signs(_matrix_to_quaternion(rot))


def _linear_velocities_of(man, points, velocities):
    """The position's time derivative ẋ (n, 3) from velocities in tangent coordinates."""
    amb = per_point(man.to_ambient, points, velocities)
    return amb[:, :3, 3] if isinstance(man, SE3) else amb[1]


def merge_linear_velocities(man, points, velocities, linear):
    """Velocities (tangent coordinates) whose position part is replaced by the recorded ẋ
    (n, 3): the ambient velocity keeps its rotation part and takes ẋ, then is projected back
    (on SE3 the twist's v = ẋ − ω × x in the spatial convention, Rᵀẋ in the body one)."""
    amb = per_point(man.to_ambient, points, velocities)
    lin = np.asarray(linear, np.float64)
    if isinstance(man, SE3):
        amb = amb.copy()
        amb[:, :3, 3] = lin
    else:
        amb = (amb[0], lin)
    return per_point(man.project, points, amb)


# --- reading ------------------------------------------------------------------------------------


def _numeric_rows(path, expect: int | None, what: str):
    """(values (n, c), line numbers) of a whitespace/comma separated numeric file."""
    rows, lines = [], []
    with open(path, encoding="utf-8", errors="replace") as f:
        for number, line in enumerate(f, start=1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            fields = [x for x in _SPLIT.split(s) if x]
            if expect is not None and len(fields) != expect:
                raise FrameFileError(
                    path,
                    f"expected {expect} numbers ({what}); found {len(fields)}",
                    len(rows) + 1,
                    number,
                )
            try:
                rows.append([float(x) for x in fields])
            except ValueError:
                bad = next(x for x in fields if not _is_float(x))
                raise FrameFileError(
                    path, f"not a number: {bad!r}", len(rows) + 1, number
                ) from None
            lines.append(number)
    if not rows:
        raise FrameFileError(path, "empty file (no poses)")
    return np.asarray(rows, np.float64), np.asarray(lines)


def _is_float(x) -> bool:
    try:
        float(x)
        return True
    except ValueError:
        return False


def _check_times(path, t, lines):
    for i in range(len(t)):
        if not math.isfinite(t[i]):
            raise FrameFileError(path, f"time is not finite ({t[i]})", i + 1, int(lines[i]))
        if i and not t[i] > t[i - 1]:
            raise FrameFileError(
                path,
                f"time {float(t[i])!r} is not after the previous time "
                f"{float(t[i - 1])!r} (times must be strictly increasing)",
                i + 1,
                int(lines[i]),
            )


def _check_quaternions(path, q, lines, tol):
    norm = np.linalg.norm(q, axis=-1)  # for the message; the check is SO3's own
    err = per_point(SO3(representation="quaternion").point_error, q)
    bad = np.flatnonzero(~(err <= tol))
    if bad.size:
        i = int(bad[0])
        raise FrameFileError(
            path,
            f"quaternion is not a unit quaternion (|q| = {norm[i]:.9g}; tolerance {tol:g}, "
            "--tol to accept more)",
            i + 1,
            int(lines[i]),
        )
    return per_point(SO3(representation="quaternion").project_point, q)


def _check_rotations(path, r, lines, tol):
    err = per_point(SO3().point_error, r)
    bad = np.flatnonzero(~(err <= tol))
    if bad.size:
        i = int(bad[0])
        raise FrameFileError(
            path,
            f"rotation is not orthogonal (error {err[i]:.3g} > tolerance {tol:g}, --tol to "
            "accept more)",
            i + 1,
            int(lines[i]),
        )
    return per_point(SO3().project_point, r)


def _finite(path, values, lines):
    bad = np.flatnonzero(~np.all(np.isfinite(values), axis=1))
    if bad.size:
        i = int(bad[0])
        raise FrameFileError(path, "pose is not finite", i + 1, int(lines[i]))


def _read_tum(path, tol):
    values, lines = _numeric_rows(path, 8, "timestamp tx ty tz qx qy qz qw")
    _finite(path, values, lines)
    t = values[:, 0]
    _check_times(path, t, lines)
    q = _check_quaternions(path, values[:, [7, 4, 5, 6]], lines, tol)
    return t, q, values[:, 1:4], None


def _read_euroc(path, tol):
    with open(path, encoding="utf-8", errors="replace", newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None:
            raise FrameFileError(path, "empty file (no poses)")
        names = [re.sub(r"\s*\[.*\]\s*$", "", h.strip().lstrip("#").strip()) for h in header]

        def column(name):
            if name not in names:
                raise FrameFileError(path, f"EuRoC header has no column {name!r}", line=1)
            return names.index(name)

        if "timestamp" not in names:
            raise FrameFileError(path, "EuRoC header has no column '#timestamp'", line=1)
        cols = [column("timestamp")] + [column(c) for c in _EUROC_POSITION + _EUROC_QUATERNION]
        has_v = all(c in names for c in _EUROC_VELOCITY)
        if has_v:
            cols += [column(c) for c in _EUROC_VELOCITY]
        ns, rows, lines = [], [], []
        for number, row in enumerate(reader, start=2):
            if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
                continue
            where = (len(rows) + 1, number)
            if len(row) < len(header):
                raise FrameFileError(
                    path, f"expected {len(header)} columns; found {len(row)}", *where
                )
            fields = [row[c].strip() for c in cols]
            try:
                ns.append(int(fields[0]))
            except ValueError:
                raise FrameFileError(
                    path, f"timestamp is not an integer (nanoseconds): {fields[0]!r}", *where
                ) from None
            try:
                rows.append([float(x) for x in fields[1:]])
            except ValueError:
                bad = next(x for x in fields[1:] if not _is_float(x))
                raise FrameFileError(path, f"not a number: {bad!r}", *where) from None
            lines.append(number)
    if not rows:
        raise FrameFileError(path, "empty file (no poses)")
    values, lines = np.asarray(rows, np.float64), np.asarray(lines)
    _finite(path, values, lines)
    t = np.array([s // 10**9 + (s % 10**9) * 1e-9 for s in ns], np.float64)
    _check_times(path, t, lines)
    q = _check_quaternions(path, values[:, 3:7], lines, tol)
    return t, q, values[:, 0:3], (values[:, 7:10] if has_v else None)


def _read_kitti(path, tol, times, rate):
    values, lines = _numeric_rows(path, 12, "a row-major 3x4 pose [R | t]")
    _finite(path, values, lines)
    n = len(values)
    if times is not None:
        t = np.asarray(times, np.float64).reshape(-1)
        if t.shape[0] != n:
            raise FrameFileError(path, f"{n} poses but {t.shape[0]} timestamps")
    elif rate is not None:
        if not rate > 0:
            raise FrameFileError(path, f"the rate must be > 0; got {rate}")
        t = np.arange(n, dtype=np.float64) / float(rate)
    else:
        raise FrameFileError(
            path, "KITTI poses have no timestamps: give times= (--times FILE) or rate= (--rate HZ)"
        )
    _check_times(path, t, lines)
    m = values.reshape(n, 3, 4)
    r = _check_rotations(path, m[:, :, :3], lines, tol)
    return t, None, m[:, :, 3], None, r


def read_trajectory(
    path: str | os.PathLike,
    format: str | None = None,
    *,
    manifold: str | Manifold | None = None,
    times: Data | str | os.PathLike | None = None,
    rate: float | None = None,
    tol: float | None = None,
) -> Frames:
    """Read a trajectory or frames file.

    Args:
      path: the file.
      format: one of :data:`TRAJECTORY_FORMATS`; default :func:`detect_format`.
      manifold: for pose files, a pose manifold or its name (:func:`pose_manifold`; default
        "so3xr3"); for frames files, a name overriding the file's.
      times: KITTI timestamps: an array, or a file of one number per line.
      rate: KITTI timestamps from a rate in Hz instead.
      tol: rotation tolerance (default :data:`POSE_TOL` for pose files, 1e-6 for frames).

    Returns:
      :class:`~jaxspline._io.Frames` (times (n,) in seconds, points on the manifold). Pose files
      give no derivatives; an EuRoC file with velocity columns gives ``linear_velocities``
      (n, 3), the recorded ẋ, which :func:`complete_derivatives` merges.

    Examples:
        >>> import os, tempfile, numpy as np, jaxspline.io as jio
        >>> man = jio.pose_manifold("so3xr3")
        >>> times = np.array([0.0, 0.5, 1.0])
        >>> poses = (np.stack([np.eye(3)] * 3), np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]))
        >>> path = os.path.join(tempfile.mkdtemp(), "run.tum")
        >>> _ = jio.write_trajectory(path, times, poses, man)
        >>> frames = jio.read_trajectory(path)
        >>> frames.times.tolist(), frames.points[1][:, 0].tolist(), frames.derivatives
        ([0.0, 0.5, 1.0], [0.0, 1.0, 2.0], ())
    """
    path = str(path)
    fmt = detect_format(path) if format is None else format
    if fmt not in TRAJECTORY_FORMATS:
        raise FrameFileError(
            path, f"unknown format {fmt!r} (one of {', '.join(TRAJECTORY_FORMATS)})"
        )
    if fmt not in POSE_FORMATS:
        name = manifold_name(manifold) if isinstance(manifold, Manifold) else manifold
        return read_frames(
            path,
            manifold=name,
            tol=DEFAULT_TOL if tol is None else tol,
            require_velocities=False,
            format=fmt,
        )
    try:
        man = pose_manifold(manifold)
    except ValueError as err:
        raise FrameFileError(path, str(err)) from None
    if not os.path.isfile(path):
        raise FrameFileError(path, "cannot read file: No such file or directory")
    tol = POSE_TOL if tol is None else float(tol)
    linear, rotations = None, None
    if fmt == "tum":
        t, q, x, linear = _read_tum(path, tol)
    elif fmt == "euroc":
        t, q, x, linear = _read_euroc(path, tol)
    else:
        if isinstance(times, (str, os.PathLike)):
            times = read_times(times)
        t, q, x, linear, rotations = _read_kitti(path, tol, times, rate)
    if t.shape[0] < 2:
        raise FrameFileError(path, f"need at least 2 poses; found {t.shape[0]}")
    if rotations is None:
        rotations = _quaternion_to_matrix(q)
    points = _poses_to_points(man, rotations, x, q)
    return Frames(path, man, t, points, (), None, linear_velocities=linear)


def read_times(spec: str | os.PathLike) -> np.ndarray:
    """Timestamps from ``spec``: a trajectory or frames file (its times), a text file of one
    number per line (``#`` comments; KITTI's times.txt), or a string of comma-separated
    numbers.

    Examples:
        >>> import jaxspline.io as jio
        >>> jio.read_times("0, 0.5, 1.25").tolist()
        [0.0, 0.5, 1.25]
    """
    spec = str(spec)
    if os.path.isfile(spec):
        ext = os.path.splitext(spec)[1].lower()
        if ext in (".json", ".npz", ".tum") or (ext == ".csv"):
            fmt = detect_format(spec)
            if fmt == "euroc":
                return _read_euroc(spec, np.inf)[0]
            if fmt == "tum":
                return _read_tum(spec, np.inf)[0]
            return read_frames(spec, require_velocities=False, format=fmt).times
        line = _first_data_line(spec)
        if line is not None and len([x for x in _SPLIT.split(line) if x]) == 8:
            return _read_tum(spec, np.inf)[0]
        values, lines = _numeric_rows(spec, 1, "a times file has one time per line")
        t = values[:, 0]
        _check_times(spec, t, lines)
        return t
    try:
        t = np.asarray([float(x) for x in spec.split(",") if x.strip()], np.float64)
    except ValueError:
        raise FrameFileError(spec, "neither a file nor a comma-separated list of times") from None
    if t.size == 0:
        raise FrameFileError(spec, "no times given")
    _check_times(spec, t, np.arange(1, t.size + 1))
    return t


# --- derivatives -------------------------------------------------------------------------------

#: Where :func:`complete_derivatives` takes the derivatives from.
DERIVATIVE_SOURCES = ("file", "central", "min-energy")


def complete_derivatives(
    frames: Frames, source: str | None = None, *, order: int | None = None, m: int | None = None
) -> tuple[Frames, str]:
    """``(frames, description)``: the frames with derivatives to interpolate with.

    ``source``: ``"file"`` (the file's derivatives; an EuRoC file's recorded linear velocities
    with the rotation's velocity estimated by central differences), ``"central"`` or
    ``"min-energy"`` (:func:`jaxspline.estimate_derivatives` from the points alone). Default:
    ``"file"`` when the file has derivatives, else ``"central"``. Estimated frames have
    ``order`` derivatives (default 2 where the manifold takes 2-frames, else 1: accelerations
    make a spline through recorded motion markedly more accurate than velocities alone).

    Examples:
        >>> import os, tempfile, numpy as np, jaxspline.io as jio
        >>> man = jio.pose_manifold("so3xr3")
        >>> times = np.array([0.0, 0.5, 1.0])
        >>> poses = (np.stack([np.eye(3)] * 3), np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]))
        >>> path = os.path.join(tempfile.mkdtemp(), "run.tum")
        >>> _ = jio.write_trajectory(path, times, poses, man)
        >>> frames, how = jio.complete_derivatives(jio.read_trajectory(path), order=1)
        >>> how
        'velocities estimated from the points (central differences)'
        >>> [round(float(x), 9) + 0.0 for x in frames.derivatives[0][1][1]]   # ẋ at t = 0.5
        [2.0, 0.0, 0.0]
    """
    import dataclasses

    import jax
    import jax.numpy as jnp

    from ._estimate import estimate_derivatives

    has_file = bool(frames.derivatives) or frames.linear_velocities is not None
    if source is None:
        source = "file" if has_file else "central"
    if source not in DERIVATIVE_SOURCES:
        raise FrameFileError(
            frames.path, f"derivatives from {source!r}: one of {', '.join(DERIVATIVE_SOURCES)}"
        )
    if source == "file" and frames.derivatives:
        return frames, f"derivatives from the file (orders 1..{frames.k})"
    if source == "file" and not has_file:
        raise FrameFileError(
            frames.path, "the file has no derivatives: estimate them (central or min-energy)"
        )
    man = frames.manifold
    order = order if order is not None else min(2, man.max_order)
    method = "central" if source == "file" else source
    with jax.enable_x64(True):  # the file's float64 digits, whatever the session's setting
        pts = jax.tree.map(lambda a: jnp.asarray(a, jnp.float64), frames.points)
        times = jnp.asarray(frames.times, jnp.float64)
        est = estimate_derivatives(times, pts, man, order=order, method=method, m=m)
        est = [jax.tree.map(np.asarray, d) for d in est]
    names = ["velocities", "accelerations"][:order]
    if source == "file":
        est[0] = merge_linear_velocities(man, frames.points, est[0], frames.linear_velocities)
        text = (
            "linear velocities from the file; angular velocities"
            + (" and accelerations" if order > 1 else "")
            + " by central differences"
        )
    else:
        how = {"central": "central differences", "min-energy": "minimum energy"}[source]
        text = f"{' and '.join(names)} estimated from the points ({how})"
    return dataclasses.replace(frames, derivatives=tuple(est)), text


# --- writing ------------------------------------------------------------------------------------


def output_format(path, format: str | None = None, like: str | None = None) -> str:
    """The format to write ``path`` in: ``format`` if given; else ``like`` (an input's format)
    where the extension allows it; else by extension (.tum/.txt TUM, .csv/.json/.npz frames)."""
    path = str(path)
    if format is not None:
        if format not in TRAJECTORY_FORMATS:
            raise FrameFileError(
                path, f"unknown format {format!r} (one of {', '.join(TRAJECTORY_FORMATS)})"
            )
        return format
    ext = os.path.splitext(path)[1].lower()
    by_ext = {".json": "json", ".npz": "npz", ".csv": "csv", ".tum": "tum", ".txt": "tum"}
    if ext not in by_ext:
        raise FrameFileError(
            path,
            f"unsupported file type {ext or '(none)'!r} (use .txt/.tum, "
            ".csv, .json or .npz, or name the format)",
        )
    if like == "kitti" and ext == ".txt":
        return "kitti"
    if like == "euroc" and ext == ".csv":
        return "euroc"
    return by_ext[ext]


def write_trajectory(
    path: str | os.PathLike,
    times: Data,
    points: Tree,
    manifold: Manifold,
    derivatives: Sequence[Tree] = (),
    *,
    format: str | None = None,
    like: str | os.PathLike | None = None,
    comment: str | None = None,
    m: int | None = None,
) -> str:
    """Write a trajectory (times (n,), points on ``manifold``, optional derivatives of orders
    1, 2, ... in tangent coordinates) atomically; returns the format written.

    TUM and KITTI hold poses only (derivatives are an error); EuRoC writes the position's
    velocity ẋ (from the first derivative) in its ``v_RS_R_*`` columns; the frames formats keep
    everything (and ``m``, the smoothness order). Pose formats need a pose manifold
    (:func:`pose_manifold`). ``format``: default :func:`output_format` of ``path`` and ``like``
    (the input's format).

    Examples:
        >>> import os, tempfile, numpy as np, jaxspline.io as jio
        >>> man = jio.pose_manifold("so3xr3")
        >>> times = np.array([0.0, 0.5, 1.0])
        >>> poses = (np.stack([np.eye(3)] * 3), np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]))
        >>> path = os.path.join(tempfile.mkdtemp(), "run.tum")
        >>> jio.write_trajectory(path, times, poses, man)
        'tum'
        >>> open(path).read().splitlines()[2]   # t, x y z, qx qy qz qw (scalar last)
        '0.5 1.0 0.0 0.0 0.0 0.0 0.0 1.0'
    """
    path = str(path)
    fmt = output_format(path, format, like)
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise FrameFileError(path, f"cannot write: directory {directory} does not exist")
    if fmt not in POSE_FORMATS:
        write_frames(path, manifold, times, points, derivatives, comment=comment, format=fmt, m=m)
        return fmt
    if not _is_pose_manifold(manifold):
        raise FrameFileError(
            path,
            f"{fmt.upper()} files hold poses (se3, so3xr3, so3-quatxr3); "
            f"the spline is on {manifold_name(manifold)}",
        )
    limit = 1 if fmt == "euroc" else 0
    if len(derivatives) > limit:
        what = "the linear velocity only" if limit else "poses only"
        raise FrameFileError(
            path, f"{fmt.upper()} files hold {what}; write derivatives to .json, .csv or .npz"
        )
    t = np.asarray(times, np.float64).reshape(-1)
    r, x, q = _points_to_poses(manifold, points)
    rep = lambda a: repr(float(a))  # noqa: E731
    with atomic_write(path) as f:
        if fmt == "tum":
            if comment:
                f.write(f"# {comment}\n")
            f.write("# timestamp tx ty tz qx qy qz qw\n")
            for i in range(len(t)):
                row = [t[i], *x[i], q[i, 1], q[i, 2], q[i, 3], q[i, 0]]
                f.write(" ".join(rep(a) for a in row) + "\n")
        elif fmt == "kitti":
            for i in range(len(t)):
                block = np.concatenate([r[i], x[i][:, None]], axis=1).ravel()
                f.write(" ".join(rep(a) for a in block) + "\n")
        else:
            header = [
                "#timestamp [ns]",
                "p_RS_R_x [m]",
                "p_RS_R_y [m]",
                "p_RS_R_z [m]",
                "q_RS_w []",
                "q_RS_x []",
                "q_RS_y []",
                "q_RS_z []",
            ]
            lin = None
            if derivatives:
                header += ["v_RS_R_x [m s^-1]", "v_RS_R_y [m s^-1]", "v_RS_R_z [m s^-1]"]
                lin = _linear_velocities_of(manifold, points, derivatives[0])
            f.write(",".join(header) + "\n")
            for i in range(len(t)):
                ns = int(round(t[i] * 1e9))
                row = [str(ns)] + [rep(a) for a in (*x[i], *q[i])]
                if lin is not None:
                    row += [rep(a) for a in lin[i]]
                f.write(",".join(row) + "\n")
    return fmt
