"""Frame files for the ``jaxspline`` command: manifold names, reading and checking frames
(JSON, CSV, NPZ), and atomic writing of results.

File schemas
------------
A *frames* file holds n >= 2 frames (t_i, p_i, v_i[, a_i, ...]) and names the manifold.
Points and tangents are stored **flat**: a point of shape ``point_shape`` is its row-major
ravel (a product's factors one after the other), e.g. 9 numbers for a rotation matrix, 12 for
a point (R, x) of ``so3xr3``; a tangent is its coordinates (ω for SO(3), the twist (ω, v) for
SE(3), the ambient vector for spheres; see :func:`parse_manifold`).

* **JSON**: an object ``{"manifold": "so3", "times": [...], "points": [...],
  "velocities": [...]}``; optional ``"accelerations"``, ``"derivatives_3"``, ``"derivatives_4"``,
  ... (higher orders, R^d), ``"m"`` (smoothness order) and ``"convention"`` (``"spatial"``
  or ``"body"``). Each entry of ``points`` (and of the derivative lists) is one frame, flat or
  nested (``[[1, 0, 0], [0, 1, 0], [0, 0, 1]]`` and ``[1, 0, 0, 0, 1, 0, 0, 0, 1]`` are the
  same rotation; a product point may be ``[R, x]``).
* **CSV**: a header row naming the columns ``t``, ``p0 .. p{P-1}`` (the flat point),
  ``v0 .. v{T-1}`` (the velocity), optionally ``a0 ..`` (accelerations) and ``d3_0 ..``,
  ``d4_0 ..`` (higher orders), in any order; one frame per row. Lines starting with ``#`` are
  comments; ``# manifold: sphere2`` (and ``# m: 3``, ``# convention: body``) set the metadata.
  Blank lines are skipped.
* **NPZ**: arrays ``times`` (n,), ``points`` (n, *point_shape) or flat (n, P),
  ``velocities``, optionally ``accelerations``, ``derivatives_3``, ..., and a string array
  ``manifold`` (e.g. ``np.array("so3")``); optional ``m`` and ``convention``.

The same schemas describe the outputs of ``jaxspline sample`` (with the sampled times,
points and, if asked for, derivatives) and ``jaxspline tune`` (the tuned frames), so an output
is a valid input. Outputs are written atomically (:func:`atomic_write`).

Errors are :class:`FrameFileError`: ``FILE: row R: problem`` where R counts frames from 1
(the first data row of a CSV file, ``points[0]`` of a JSON file); CSV messages add the line.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import json
import math
import os
import re
import tempfile
import zipfile

import numpy as np

from . import manifolds as _manifolds
from .manifolds import Euclidean, Manifold, MatrixLieGroup, Product, Sphere

__all__ = [
    "FrameFileError",
    "Frames",
    "parse_manifold",
    "manifold_name",
    "point_size",
    "tangent_size",
    "flatten",
    "unflatten",
    "read_frames",
    "write_frames",
    "atomic_write",
    "FORMATS",
]

#: File formats by extension.
FORMATS = {".json": "json", ".csv": "csv", ".npz": "npz"}

#: Default tolerance for "a point lies on the manifold" (points are then projected exactly).
DEFAULT_TOL = 1e-6

_ORDER_KEYS = {1: "velocities", 2: "accelerations"}
_ORDER_PREFIX = {1: "v", 2: "a"}


def _order_key(j: int) -> str:
    return _ORDER_KEYS.get(j, f"derivatives_{j}")


def _order_prefix(j: int) -> str:
    return _ORDER_PREFIX.get(j, f"d{j}_")


def _order_noun(j: int) -> str:
    return {1: "velocity", 2: "acceleration"}.get(j, f"derivative of order {j}")


class FrameFileError(ValueError):
    """A problem with a frames file: ``str(err)`` is ``FILE: row R: problem``
    (``FILE: problem`` when no row is involved)."""

    def __init__(self, path, problem: str, row: int | None = None, line: int | None = None):
        self.path, self.problem, self.row, self.line = str(path), problem, row, line
        where = ""
        if row is not None:
            where = f"row {row}" + (f" (line {line})" if line is not None else "") + ": "
        elif line is not None:
            where = f"line {line}: "
        super().__init__(f"{self.path}: {where}{problem}")


# --- manifold names ----------------------------------------------------------------------------

_FACTOR_PATTERNS = [
    (re.compile(r"^(?:r|euclidean)(\d+)$"), "euclidean"),
    (re.compile(r"^(?:sphere|s)(\d+)$"), "sphere"),
    (re.compile(r"^so3[-_]?(?:q|quat|quaternion)$"), "so3quat"),
    (re.compile(r"^so(\d+)$"), "so"),
    (re.compile(r"^se3$"), "se3"),
]


def _lie(name: str):
    cls = getattr(_manifolds, name, None)
    if cls is None:  # pragma: no cover - only in a partial installation
        raise ValueError(f"manifold {name} is not available in this version of jaxspline")
    return cls


def _parse_factor(name: str, convention: str, size: int | None) -> Manifold:
    if name == "euclidean" or name == "r":
        if size is None:
            raise ValueError("`euclidean` needs a dimension inside a product (e.g. r3)")
        return Euclidean(int(size))
    for pattern, kind in _FACTOR_PATTERNS:
        match = pattern.match(name)
        if not match:
            continue
        if kind == "euclidean":
            return Euclidean(int(match.group(1)))
        if kind == "sphere":
            return Sphere(int(match.group(1)))
        if kind == "so3quat":
            return _lie("SO3")(convention=convention, representation="quaternion")
        if kind == "so":
            d = int(match.group(1))
            if d == 3:
                return _lie("SO3")(convention=convention)
            return _lie("SO")(d, convention=convention)
        if kind == "se3":
            return _lie("SE3")(convention=convention)
    raise ValueError(
        f"unknown manifold {name!r} (known: euclidean, r<d>, so3, so3-quat, so<d>, se3, "
        "sphere<d>, and products such as so3xr3)"
    )


def parse_manifold(name: str, *, convention: str = "spatial", point_size: int | None = None):
    """The manifold of a name.

    Names (case-insensitive): ``euclidean`` (R^d, d from the number of point columns) or
    ``r<d>`` / ``euclidean<d>``; ``so3`` (3x3 rotation matrices, angular velocities ω);
    ``so3-quat`` (unit quaternions (w, x, y, z), ω); ``so<d>`` (SO(d), d(d−1)/2 coordinates);
    ``se3`` (4x4 homogeneous matrices, twists (ω, v)); ``sphere<d>`` / ``s<d>`` (S^d ⊂
    R^{d+1}, ambient tangent vectors); products joined by ``x`` (``so3xr3`` is the paper's
    SO(3) x R^3 of Fig. 2). ``convention`` (``"spatial"``: ṡ = hat(ξ) s, or ``"body"``) applies
    to every Lie-group factor.

    Examples:
        >>> parse_manifold("so3xr3")
        Product(SO3(convention='spatial', representation='matrix'), Euclidean(d=3))
    """
    if not isinstance(name, str) or not name.strip():
        raise ValueError("the manifold name is empty")
    if convention not in ("spatial", "body"):
        raise ValueError(f"unknown convention {convention!r} (use 'spatial' or 'body')")
    text = name.strip().lower().replace(" ", "").replace("^", "")
    parts = [p for p in re.split(r"[x*×]", text)]
    if any(not p for p in parts):
        raise ValueError(f"malformed manifold name {name!r}")
    if len(parts) == 1:
        return _parse_factor(parts[0], convention, point_size)
    return Product(*(_parse_factor(p, convention, None) for p in parts))


def manifold_name(manifold: Manifold) -> str:
    """The canonical name of a manifold (the inverse of :func:`parse_manifold`)."""
    if isinstance(manifold, Product):
        return "x".join(manifold_name(f) for f in manifold.factors)
    if isinstance(manifold, Euclidean):
        return f"r{manifold.d}"
    if isinstance(manifold, Sphere):
        return f"sphere{manifold.d}"
    if isinstance(manifold, _manifolds.SO3):
        return "so3-quat" if manifold.representation == "quaternion" else "so3"
    if isinstance(manifold, _manifolds.SO):
        return f"so{manifold.d}"
    if isinstance(manifold, _manifolds.SE3):
        return "se3"
    raise ValueError(f"no file name for manifold {manifold!r}")


def manifold_convention(manifold: Manifold) -> str:
    """The convention of the Lie-group factors (``"spatial"`` if there are none)."""
    factors = manifold.factors if isinstance(manifold, Product) else (manifold,)
    for f in factors:
        if isinstance(f, MatrixLieGroup):
            return f.convention
    return "spatial"


# --- flat layout -----------------------------------------------------------------------------


def _shapes(shape) -> list[tuple]:
    if all(isinstance(x, (int, np.integer)) for x in shape):
        return [tuple(int(s) for s in shape)]
    return [leaf for part in shape for leaf in _shapes(part)]


def point_size(manifold: Manifold) -> int:
    """Number of numbers in one flat point."""
    return sum(math.prod(s) for s in _shapes(manifold.point_shape))


def tangent_size(manifold: Manifold) -> int:
    """Number of numbers in one flat tangent vector."""
    return sum(math.prod(s) for s in _shapes(manifold.tangent_shape))


def unflatten(flat: np.ndarray, shape):
    """(n, P) -> (n, *shape), or a tuple of arrays for a product shape."""
    shapes = _shapes(shape)
    if len(shapes) == 1 and all(isinstance(x, (int, np.integer)) for x in shape):
        return flat.reshape(flat.shape[0], *shapes[0])
    out, start = [], 0
    for part in shape:
        size = sum(math.prod(s) for s in _shapes(part))
        out.append(unflatten(flat[:, start : start + size], part))
        start += size
    return tuple(out)


def flatten(tree) -> np.ndarray:
    """(n, *shape) array or tuple of such -> (n, P) float64 numpy array."""
    if isinstance(tree, (tuple, list)):
        return np.concatenate([flatten(x) for x in tree], axis=1)
    a = np.asarray(tree, dtype=np.float64)
    return a.reshape(a.shape[0], -1)


# --- the manifolds' own checks and projections, per point ---------------------------------------


def per_point(method, *trees):
    """``method`` (a manifold's per-point check or projection: ``point_error``,
    ``project_point``, ``tangent_error``, ...) on every point of ``trees`` (numpy arrays with a
    leading axis of points, or tuples of them on a Product), vmapped, in float64 whatever the
    ``jax_enable_x64`` setting (the file's digits are kept), returned as numpy. The file layer
    asks the manifold; it never re-derives its geometry."""
    import jax

    with jax.enable_x64(True):
        args = jax.tree.map(lambda a: np.asarray(a, np.float64), trees)
        return jax.tree.map(np.asarray, jax.vmap(method)(*args))


# --- frames ------------------------------------------------------------------------------------


@dataclasses.dataclass
class Frames:
    """Checked frames read from a file.

    Attributes:
      path: the file the frames came from.
      manifold: the manifold.
      times: ``(n,)`` float64, strictly increasing.
      points: ``(n, *point_shape)`` (a tuple of arrays on products), exactly on the manifold.
      derivatives: tuple over orders 1..k of ``(n, *tangent_shape)`` arrays (tuples on products).
      m: the smoothness order named in the file, or None.
    """

    path: str
    manifold: Manifold
    times: np.ndarray
    points: object
    derivatives: tuple
    m: int | None = None
    #: The position's recorded time derivative ẋ, (n, 3), from a pose file that has it (EuRoC's
    #: ``v_RS_R_*``), for :func:`jaxspline.io.complete_derivatives`; else None.
    linear_velocities: np.ndarray | None = None

    @property
    def k(self) -> int:
        return len(self.derivatives)

    @property
    def name(self) -> str:
        return manifold_name(self.manifold)


def _format_of(path) -> str:
    ext = os.path.splitext(str(path))[1].lower()
    if ext not in FORMATS:
        raise FrameFileError(
            path, f"unsupported file type {ext or '(none)'!r} (use .json, .csv or .npz)"
        )
    return FORMATS[ext]


def _number_list(path, values, what: str, row: int) -> list[float]:
    """Recursively flatten a JSON row to floats, naming the row on a bad entry."""
    out: list[float] = []

    def walk(x):
        if isinstance(x, bool) or x is None or isinstance(x, (str, dict)):
            raise FrameFileError(path, f"{what}: expected numbers, found {json.dumps(x)}", row)
        if isinstance(x, (int, float)):
            out.append(float(x))
        elif isinstance(x, list):
            for y in x:
                walk(y)
        else:  # pragma: no cover - json produces no other types
            raise FrameFileError(path, f"{what}: expected numbers, found {x!r}", row)

    walk(values)
    return out


def _rows(path, data, key: str, n: int, size: int, what: str) -> np.ndarray:
    """A JSON list of n frames -> (n, size) array, checking lengths row by row."""
    rows = data[key]
    if not isinstance(rows, list):
        raise FrameFileError(path, f"{key!r} must be a list with one entry per frame")
    if len(rows) != n:
        raise FrameFileError(path, f"{key!r} has {len(rows)} entries but 'times' has {n}")
    out = np.empty((n, size))
    for i, row in enumerate(rows):
        values = _number_list(path, row, what, i + 1)
        if len(values) != size:
            raise FrameFileError(path, f"{what} has {len(values)} numbers; expected {size}", i + 1)
        out[i] = values
    return out


def _meta_m(path, value):
    if value is None:
        return None
    if isinstance(value, bool):
        raise FrameFileError(path, f"'m' must be an integer >= 1; got {value!r}")
    try:
        m = int(str(value).strip()) if not isinstance(value, (int, np.integer)) else int(value)
    except ValueError:
        raise FrameFileError(path, f"'m' must be an integer >= 1; got {value!r}") from None
    if m < 1:
        raise FrameFileError(path, f"'m' must be an integer >= 1; got {value!r}")
    return m


def _manifold_for(path, name, convention, size_hint):
    if name is None:
        raise FrameFileError(
            path,
            "no manifold named (add it to the file, e.g. '# manifold: so3' in CSV, or "
            "pass --manifold)",
        )
    try:
        return parse_manifold(str(name), convention=convention or "spatial", point_size=size_hint)
    except ValueError as err:
        raise FrameFileError(path, str(err)) from None


def _read_json(path, manifold_override, require_velocities=True):
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except OSError as err:
        raise FrameFileError(path, f"cannot read file: {err.strerror or err}") from None
    except UnicodeDecodeError:
        raise FrameFileError(path, "not a text file (cannot decode as UTF-8)") from None
    except json.JSONDecodeError as err:
        raise FrameFileError(path, f"not valid JSON: {err.msg}", line=err.lineno) from None
    if not isinstance(data, dict):
        raise FrameFileError(
            path, "expected a JSON object with 'manifold', 'times', 'points', 'velocities'"
        )
    for key in ("times", "points", "velocities")[: 3 if require_velocities else 2]:
        if key not in data:
            raise FrameFileError(path, f"missing key {key!r}")
    times = data["times"]
    if not isinstance(times, list):
        raise FrameFileError(path, "'times' must be a list of numbers")
    n = len(times)
    t = np.empty(n)
    for i, x in enumerate(times):
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise FrameFileError(path, f"time: expected a number, found {json.dumps(x)}", i + 1)
        t[i] = float(x)
    hint = None
    if isinstance(data["points"], list) and data["points"]:
        try:
            hint = len(_number_list(path, data["points"][0], "point", 1))
        except FrameFileError:
            hint = None
    name = manifold_override or data.get("manifold")
    man = _manifold_for(path, name, data.get("convention"), hint)
    points = _rows(path, data, "points", n, point_size(man), "point")
    derivs = []
    j = 1
    while _order_key(j) in data:
        derivs.append(_rows(path, data, _order_key(j), n, tangent_size(man), _order_noun(j)))
        j += 1
    extra = sorted(
        k
        for k in data
        if re.fullmatch(r"derivatives_\d+", k) and k not in {_order_key(i) for i in range(1, j)}
    )
    if extra:
        raise FrameFileError(path, f"{extra[0]!r} given without {_order_key(j)!r}")
    return man, t, points, derivs, _meta_m(path, data.get("m")), None


_COLUMN = re.compile(r"^(t|p|v|a|d(\d+)_)(\d*)$")


def _read_csv(path, manifold_override, require_velocities=True):
    try:
        with open(path, encoding="utf-8", newline="") as f:
            text = f.read()
    except OSError as err:
        raise FrameFileError(path, f"cannot read file: {err.strerror or err}") from None
    except UnicodeDecodeError:
        raise FrameFileError(path, "not a text file (cannot decode as UTF-8)") from None
    meta: dict[str, str] = {}
    header = None
    header_line = None
    records = []  # (line number, fields)
    reader = csv.reader(io.StringIO(text))
    try:
        for fields in reader:
            lineno = reader.line_num
            if not fields or all(not x.strip() for x in fields):
                continue
            first = fields[0].lstrip()
            if first.startswith("#"):
                comment = ",".join(fields).lstrip()[1:]
                if ":" in comment:
                    key, value = comment.split(":", 1)
                    meta[key.strip().lower()] = value.strip()
                continue
            if header is None:
                header, header_line = [x.strip().lower() for x in fields], lineno
            else:
                records.append((lineno, fields))
    except csv.Error as err:
        raise FrameFileError(path, f"not valid CSV: {err}", line=reader.line_num) from None
    if header is None:
        raise FrameFileError(path, "no header row (expected columns t, p0, ..., v0, ...)")

    # Columns: kind -> {index: column position}
    columns: dict[tuple, int] = {}
    orders: dict[int, dict[int, int]] = {}
    points: dict[int, int] = {}
    t_col = None
    for pos, name in enumerate(header):
        match = _COLUMN.match(name)
        if not match or (match.group(1) != "t" and match.group(3) == ""):
            raise FrameFileError(
                path,
                f"header: unknown column {name!r} (expected t, p<i>, v<i>, a<i>, d<k>_<i>)",
                line=header_line,
            )
        if name in columns:
            raise FrameFileError(path, f"header: duplicate column {name!r}", line=header_line)
        columns[name] = pos
        kind, idx = match.group(1), match.group(3)
        if kind == "t":
            if idx:
                raise FrameFileError(path, f"header: unknown column {name!r}", line=header_line)
            t_col = pos
        elif kind == "p":
            points[int(idx)] = pos
        else:
            j = 1 if kind == "v" else 2 if kind == "a" else int(match.group(2))
            if j < 1:
                raise FrameFileError(path, f"header: unknown column {name!r}", line=header_line)
            orders.setdefault(j, {})[int(idx)] = pos
    if t_col is None:
        raise FrameFileError(path, "header: missing column 't'", line=header_line)
    if not points:
        raise FrameFileError(path, "header: missing column 'p0'", line=header_line)
    if 1 not in orders and (require_velocities or orders):
        raise FrameFileError(path, "header: missing column 'v0'", line=header_line)
    name = manifold_override or meta.get("manifold")
    man = _manifold_for(path, name, meta.get("convention"), len(points))
    k = max(orders, default=0)
    for j in range(1, k + 1):
        if j not in orders:
            raise FrameFileError(
                path,
                f"header: missing column '{_order_prefix(j)}0' (columns of order {k} are given)",
                line=header_line,
            )

    def check_block(found: dict[int, int], prefix: str, size: int, what: str):
        for i in range(size):
            if i not in found:
                raise FrameFileError(
                    path,
                    f"header: missing column '{prefix}{i}' ({what} on "
                    f"{manifold_name(man)} has {size} numbers)",
                    line=header_line,
                )
        if len(found) > size:
            extra = min(i for i in found if i >= size)
            raise FrameFileError(
                path,
                f"header: unexpected column '{prefix}{extra}' ({what} on "
                f"{manifold_name(man)} has {size} numbers)",
                line=header_line,
            )
        return [found[i] for i in range(size)]

    p_cols = check_block(points, "p", point_size(man), "a point")
    d_cols = [
        check_block(orders[j], _order_prefix(j), tangent_size(man), f"a {_order_noun(j)}")
        for j in range(1, k + 1)
    ]
    n = len(records)
    values = np.empty((n, len(header)))
    lines = np.empty(n, dtype=np.int64)
    for r, (lineno, fields) in enumerate(records):
        lines[r] = lineno
        if len(fields) != len(header):
            raise FrameFileError(
                path, f"expected {len(header)} values, found {len(fields)}", r + 1, lineno
            )
        for c, x in enumerate(fields):
            try:
                values[r, c] = float(x)
            except ValueError:
                raise FrameFileError(
                    path,
                    f"column {header[c]!r}: cannot read {x.strip()!r} as a number",
                    r + 1,
                    lineno,
                ) from None
    t = values[:, t_col]
    pts = values[:, p_cols]
    derivs = [values[:, cols] for cols in d_cols]
    return man, t, pts, derivs, _meta_m(path, meta.get("m")), lines


def _read_npz(path, manifold_override, require_velocities=True):
    try:
        if not zipfile.is_zipfile(path):
            if not os.path.exists(path) or os.path.isdir(path):
                open(path, "rb").close()  # raises the OSError reported below
            raise FrameFileError(path, "not an NPZ file (not a zip archive)")
        with np.load(path, allow_pickle=False) as z:
            data = {key: z[key] for key in z.files}
    except FrameFileError:
        raise
    except OSError as err:
        raise FrameFileError(path, f"cannot read file: {err.strerror or err}") from None
    except (ValueError, zipfile.BadZipFile, EOFError) as err:
        raise FrameFileError(path, f"not a valid NPZ file ({err})") from None
    if not isinstance(data, dict):  # pragma: no cover - np.load of a .npy
        raise FrameFileError(path, "not an NPZ archive")
    for key in ("times", "points", "velocities")[: 3 if require_velocities else 2]:
        if key not in data:
            raise FrameFileError(path, f"missing array {key!r}")

    def numeric(key):
        a = data[key]
        if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
            raise FrameFileError(path, f"array {key!r} must be numeric; got dtype {a.dtype}")
        return a.astype(np.float64)

    def meta(key):
        if key not in data:
            return None
        a = data[key]
        return a.item() if a.ndim == 0 else str(a)

    t = numeric("times")
    if t.ndim != 1:
        raise FrameFileError(path, f"array 'times' must be 1-dimensional; got shape {t.shape}")
    n = t.shape[0]
    p_raw = numeric("points")
    hint = int(np.prod(p_raw.shape[1:])) if p_raw.ndim >= 1 and n else None
    name = manifold_override or meta("manifold")
    man = _manifold_for(path, name, meta("convention"), hint)

    def rows(key, size, what):
        a = numeric(key)
        if a.ndim < 1 or a.shape[0] != n:
            raise FrameFileError(
                path, f"array {key!r} has shape {a.shape}; expected {n} rows (one per time)"
            )
        flat = a.reshape(n, -1)
        if flat.shape[1] != size:
            raise FrameFileError(
                path,
                f"array {key!r} has shape {a.shape}: {what} on {manifold_name(man)} has "
                f"{size} numbers",
            )
        return flat

    pts = rows("points", point_size(man), "a point")
    derivs = []
    j = 1
    while _order_key(j) in data:
        derivs.append(rows(_order_key(j), tangent_size(man), f"a {_order_noun(j)}"))
        j += 1
    m_value = meta("m")
    return man, t, pts, derivs, _meta_m(path, m_value), None


def read_frames(
    path: str | os.PathLike,
    *,
    manifold: str | None = None,
    tol: float = DEFAULT_TOL,
    require_velocities: bool = True,
    format: str | None = None,
) -> Frames:
    """Read and check the frames in ``path`` (JSON, CSV or NPZ, by extension).

    Args:
      path: the file.
      manifold: a manifold name that overrides the one in the file.
      tol: points farther than ``tol`` from the manifold (the manifold's ``point_error``) and
        sphere velocities with |⟨p, v⟩| > tol·(1 + ‖v‖) are errors; points and velocities
        within it are projected exactly onto the manifold and its tangent spaces.
      require_velocities: False also accepts points-only files (e.g. the output of
        ``jaxspline sample`` without ``--derivatives``).
      format: ``"json"``, ``"csv"`` or ``"npz"`` (default: by extension).

    Raises:
      FrameFileError: unreadable file, missing keys or columns, fewer than 2 frames,
        non-finite numbers, times not strictly increasing, a point off the manifold, a
        velocity that is not tangent, derivative orders the manifold does not take.
    """
    path = str(path)
    fmt = _format_of(path) if format is None else format
    reader = {"json": _read_json, "csv": _read_csv, "npz": _read_npz}[fmt]
    man, t, pts, derivs, m, lines = reader(path, manifold, require_velocities)

    def err(problem, i=None):
        line = None if (lines is None or i is None) else int(lines[i])
        return FrameFileError(path, problem, None if i is None else i + 1, line)

    n = t.shape[0]
    if n < 2:
        raise err(f"need at least 2 frames; found {n}")
    if len(derivs) > man.max_order:
        raise err(
            f"{manifold_name(man)} frames take derivatives up to order {man.max_order}; "
            f"the file gives order {len(derivs)}"
        )
    for i in range(n):
        if not math.isfinite(t[i]):
            raise err(f"time is not finite ({t[i]})", i)
        if not np.all(np.isfinite(pts[i])):
            raise err("point is not finite", i)
        for j, d in enumerate(derivs, start=1):
            if not np.all(np.isfinite(d[i])):
                raise err(f"{_order_noun(j)} is not finite", i)
        if i and not t[i] > t[i - 1]:
            raise err(
                f"time {t[i]:g} is not after the previous time {t[i - 1]:g} (times must be "
                "strictly increasing)",
                i,
            )
    points = unflatten(pts, man.point_shape)
    perr = per_point(man.point_error, points)
    bad = np.flatnonzero(~(perr <= tol))
    if bad.size:
        i = int(bad[0])
        raise err(
            f"point is not on {manifold_name(man)} (error {perr[i]:.3g} > tolerance {tol:g})", i
        )
    points = per_point(man.project_point, points)
    derivatives = [unflatten(d, man.tangent_shape) for d in derivs]
    if derivatives:
        v = derivatives[0]
        terr = per_point(man.tangent_error, points, v)
        vnorm = np.linalg.norm(derivs[0], axis=1)
        bad = np.flatnonzero(~(terr <= tol * (1.0 + vnorm)))
        if bad.size:
            i = int(bad[0])
            raise err(
                f"velocity is not tangent to {manifold_name(man)} at its point "
                f"(|<p, v>| = {terr[i]:.3g})",
                i,
            )
        derivatives[0] = per_point(man.project_tangent, points, v)
    if len(derivatives) >= 2:
        derr = per_point(man.derivatives_error, points, tuple(derivatives))
        bad = np.flatnonzero(~(derr <= tol))
        if bad.size:
            i = int(bad[0])
            raise err(
                f"the derivatives of order >= 2 are not ambient derivatives of a curve on "
                f"{manifold_name(man)}: their normal parts must be 0 or those |s| = 1 implies "
                f"(relative error {derr[i]:.3g} > tolerance {tol:g})",
                i,
            )
    return Frames(path, man, t, points, tuple(derivatives), m)


# --- writing -----------------------------------------------------------------------------------


@contextlib.contextmanager
def atomic_write(path, binary: bool = False):
    """Open a temporary file next to ``path`` for writing; on success it replaces ``path``
    (``os.replace``), on any error it is removed, so ``path`` is never half-written."""
    path = os.path.abspath(str(path))
    directory = os.path.dirname(path)
    fd, tmp = tempfile.mkstemp(
        dir=directory, prefix="." + os.path.basename(path) + ".", suffix=".tmp"
    )
    try:
        mode = "wb" if binary else "w"
        kwargs = {} if binary else {"encoding": "utf-8", "newline": ""}
        with os.fdopen(fd, mode, **kwargs) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def check_output_path(path) -> str:
    """The format of an output path (``csv``, ``npz`` or ``json``); raises
    :class:`FrameFileError` for another extension or a missing directory."""
    fmt = _format_of(path)
    directory = os.path.dirname(os.path.abspath(str(path)))
    if not os.path.isdir(directory):
        raise FrameFileError(path, f"cannot write: directory {directory} does not exist")
    return fmt


def _fmt(x: float) -> str:
    return repr(float(x))


def write_frames(
    path,
    manifold: Manifold,
    times,
    points,
    derivatives=(),
    *,
    m=None,
    comment: str | None = None,
    format: str | None = None,
) -> None:
    """Write frames (or samples) in the schema of ``path``'s extension, atomically.

    ``points`` and each of ``derivatives`` (orders 1, 2, ...) are ``(n, *shape)`` arrays (tuples
    on products) or already-flat ``(n, P)`` arrays. Products are stored flat in NPZ files;
    other manifolds keep their point shape.
    """
    fmt = check_output_path(path) if format is None else format
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    pts = flatten(points)
    ders = [flatten(d) for d in derivatives]
    name = manifold_name(manifold)
    convention = manifold_convention(manifold)
    if fmt == "csv":
        header = ["t"] + [f"p{i}" for i in range(pts.shape[1])]
        for j, d in enumerate(ders, start=1):
            header += [f"{_order_prefix(j)}{i}" for i in range(d.shape[1])]
        with atomic_write(path) as f:
            if comment:
                f.write(f"# {comment}\n")
            f.write(f"# manifold: {name}\n")
            if convention != "spatial":
                f.write(f"# convention: {convention}\n")
            if m is not None:
                f.write(f"# m: {int(m)}\n")
            writer = csv.writer(f, lineterminator="\n")
            writer.writerow(header)
            block = np.concatenate([t[:, None], pts, *ders], axis=1)
            for row in block:
                writer.writerow([_fmt(x) for x in row])
    elif fmt == "json":
        data = {"manifold": name}
        if convention != "spatial":
            data["convention"] = convention
        if m is not None:
            data["m"] = int(m)
        data["times"] = t.tolist()
        data["points"] = pts.tolist()
        for j, d in enumerate(ders, start=1):
            data[_order_key(j)] = d.tolist()
        with atomic_write(path) as f:
            json.dump(data, f)
            f.write("\n")
    else:
        arrays = {"manifold": np.array(name), "times": t}
        if convention != "spatial":
            arrays["convention"] = np.array(convention)
        if m is not None:
            arrays["m"] = np.array(int(m))
        product = isinstance(manifold, Product)
        arrays["points"] = pts if product else unflatten(pts, manifold.point_shape)
        for j, d in enumerate(ders, start=1):
            arrays[_order_key(j)] = d if product else unflatten(d, manifold.tangent_shape)
        with atomic_write(path, binary=True) as f:
            np.savez(f, **arrays)
