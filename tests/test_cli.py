"""The ``jaxspline`` command: the demo, round trips of every file format and manifold, and bad
input (one-line message naming file and row, exit status 2, no partial output).

Everything runs in-process through ``jaxspline.cli.main`` (no subprocess start-up). Each
manifold's evaluation is compiled once and reused across formats (same spline structure and
sample count), so the round trips cost about one compilation per manifold.
Tolerances (float64): interpolation conditions at the knots 1e-12 (points) and 1e-10
(velocities); formats agree to 1e-15 (CSV stores 17 significant digits).
"""

from __future__ import annotations

import json
import os
import re

import jax.numpy as jnp
import numpy as np
import pytest

from jaxspline import _io
from jaxspline.cli import main

ERROR = re.compile(r"^jaxspline: error: (?P<file>[^:]+): (?P<rest>.+)$")


# --- data ------------------------------------------------------------------------------------


def _rot(axis, angle):
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def _frames(name):
    """(manifold name, times (3,), flat points (3, P), flat velocities (3, T)), knots at
    0, 1, 2 so that ``--num 5`` samples every knot."""
    times = np.array([0.0, 1.0, 2.0])
    rots = np.stack([np.eye(3), _rot(2, 0.7), _rot(0, 1.1) @ _rot(1, 0.4)])
    omega = np.array([[0.0, 0.3, 0.5], [0.2, -0.1, 0.4], [-0.3, 0.2, 0.1]])
    x = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 0.5], [3.0, 1.0, -1.0]])
    xdot = np.array([[1.0, 0.0, 0.5], [1.0, 1.0, 0.0], [0.0, -1.0, 1.0]])
    if name == "r3":
        return name, times, x, xdot
    if name == "so3":
        return name, times, rots.reshape(3, 9), omega
    if name == "so3-quat":
        q = np.asarray(_io.parse_manifold("so3").matrix_to_quaternion(jnp.asarray(rots)))
        return name, times, q, omega
    if name == "se3":
        g = np.zeros((3, 4, 4))
        g[:, :3, :3], g[:, :3, 3], g[:, 3, 3] = rots, x, 1.0
        return name, times, g.reshape(3, 16), np.concatenate([omega, xdot], axis=1)
    if name == "sphere2":
        p = np.array([[1.0, 0.0, 0.0], [0.0, 0.6, 0.8], [0.0, -1.0, 0.0]])
        v = np.array([[0.0, 1.0, 0.5], [1.0, 0.4, -0.3], [0.5, 0.0, 1.0]])
        v -= np.sum(p * v, axis=1, keepdims=True) * p
        return name, times, p, v
    if name == "so3xr3":
        return (
            name,
            times,
            np.concatenate([rots.reshape(3, 9), x], axis=1),
            np.concatenate([omega, xdot], axis=1),
        )
    raise KeyError(name)


MANIFOLDS = ["r3", "so3", "se3", "sphere2", "so3xr3"]  # sampled through the CLI
FILE_ONLY = ["so3-quat"]  # read and written (no sampling: one compilation less)


def _write_input(path, name, times, points, vel, fmt):
    """Hand-written files in the documented schemas (not through jaxspline's writer)."""
    if fmt == "json":
        pts = points.tolist()
        if name == "so3":  # nested rows are accepted too
            pts = points.reshape(-1, 3, 3).tolist()
        data = {
            "manifold": name,
            "times": times.tolist(),
            "points": pts,
            "velocities": vel.tolist(),
        }
        path.write_text(json.dumps(data))
    elif fmt == "csv":
        header = ["t"] + [f"p{i}" for i in range(points.shape[1])]
        header += [f"v{i}" for i in range(vel.shape[1])]
        rows = np.concatenate([times[:, None], points, vel], axis=1)
        lines = ["# frames for a test", f"# manifold: {name}", ",".join(header)]
        lines += [",".join(repr(float(x)) for x in row) for row in rows]
        path.write_text("\n".join(lines) + "\n")
    else:
        man = _io.parse_manifold(name)
        pts = points if name == "so3xr3" else points.reshape(3, *man.point_shape)
        np.savez(path, manifold=np.array(name), times=times, points=pts, velocities=vel)


def _read_output(path):
    frames = _io.read_frames(path, require_velocities=False)
    return (frames.times, _io.flatten(frames.points), [_io.flatten(d) for d in frames.derivatives])


# --- the demo ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    import contextlib
    import io

    out = tmp_path_factory.mktemp("demo")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["demo", "--out", str(out)])
    return code, buf.getvalue(), out


def test_demo_writes_figures_and_passes_its_checks(demo_run):
    code, text, out = demo_run
    assert code == 0, text
    names = ["fig1_euclidean.png", "fig2_rigid_body.png", "fig3_sphere.png", "tuning.png"]
    for name in names:
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, name
    # every check line: value <= tol (or >= for a lower bound) and "ok"
    rows = re.findall(r"^\s+(.+?)\s+(\S+)\s+(<=|>=) (\S+)\s+(ok|FAILED)$", text, flags=re.M)
    assert len(rows) >= 18
    for name, value, bound, tol, status in rows:
        v, t = float(value), float(tol)
        assert status == "ok" and (v <= t if bound == "<=" else v >= t), name
    # the stated tolerances are float64 accuracy claims
    assert all(float(tol) <= 1e-9 for name, _, _, tol, _ in rows if "|" in name)
    assert "all" in text and "within tolerance" in text
    assert "Tuning" in text and "energy" in text


def test_demo_checks_compare_against_their_tolerance():
    from jaxspline import _demo

    check = _demo.Check("s", "x", 1.0, 0.5)
    assert not check.ok and _demo.Check("s", "x", 1.0, 2.0).ok
    assert _demo.Check("s", "x", 1.0, 0.5, lower=True).ok
    assert not _demo.Check("s", "x", float("nan"), 1.0).ok


# --- round trips -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", MANIFOLDS)
def test_sample_round_trips_every_format(tmp_path, name, capsys):
    name, times, points, vel = _frames(name)
    results = {}
    for fin in ("json", "csv", "npz"):
        src = tmp_path / f"frames.{fin}"
        _write_input(src, name, times, points, vel, fin)
        for fout in ("csv", "npz"):
            dst = tmp_path / f"out_{fin}.{fout}"
            assert (
                main(["sample", str(src), "--num", "5", "--derivatives", "1", "--out", str(dst)])
                == 0
            )
            t, p, (v,) = _read_output(dst)
            results[fin, fout] = (t, p, v)
    t, p, v = results["json", "csv"]
    np.testing.assert_allclose(t, np.linspace(0.0, 2.0, 5), rtol=0, atol=1e-15)
    # the interpolation conditions at the knots (samples 0, 2, 4)
    np.testing.assert_allclose(p[::2], points, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v[::2], vel, rtol=0, atol=1e-10)
    for key, (t2, p2, v2) in results.items():
        for a, b in ((t, t2), (p, p2), (v, v2)):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-15, err_msg=str(key))
    # the output names its manifold and is a valid input: sample it again
    again = tmp_path / "again.csv"
    assert main(["sample", str(tmp_path / "out_csv.npz"), "--num", "5", "--out", str(again)]) == 0
    assert f"# manifold: {name}\n" in again.read_text()
    assert capsys.readouterr().err == ""  # no progress lines for short runs


@pytest.mark.parametrize("name", MANIFOLDS + FILE_ONLY)
def test_frames_files_round_trip_without_sampling(tmp_path, name):
    name, times, points, vel = _frames(name)
    man = _io.parse_manifold(name)
    for fmt in ("json", "csv", "npz"):
        src = tmp_path / f"in.{fmt}"
        _write_input(src, name, times, points, vel, fmt)
        f = _io.read_frames(src)
        assert f.name == name and f.k == 1 and f.m is None
        np.testing.assert_allclose(_io.flatten(f.points), points, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(_io.flatten(f.derivatives[0]), vel)
        for out_fmt in ("json", "csv", "npz"):
            dst = tmp_path / f"out_{fmt}.{out_fmt}"
            _io.write_frames(dst, man, f.times, f.points, f.derivatives, m=3)
            g = _io.read_frames(dst)
            assert g.name == name and g.m == 3
            np.testing.assert_array_equal(g.times, f.times)
            # reading projects onto the manifold again: equal up to an ulp
            np.testing.assert_allclose(
                _io.flatten(g.points), _io.flatten(f.points), rtol=0, atol=1e-15
            )
            np.testing.assert_array_equal(
                _io.flatten(g.derivatives[0]), _io.flatten(f.derivatives[0])
            )


def test_sample_matches_the_library_and_writes_derivatives(tmp_path, capsys):
    import jaxspline as js

    src = tmp_path / "r3.json"
    name, times, points, vel = _frames("r3")
    acc = np.array([[0.0, 1.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 1.0]])
    src.write_text(
        json.dumps(
            {
                "manifold": "euclidean",
                "m": 3,
                "times": times.tolist(),
                "points": points.tolist(),
                "velocities": vel.tolist(),
                "accelerations": acc.tolist(),
            }
        )
    )
    out = tmp_path / "s.npz"
    assert main(["sample", str(src), "--num", "9", "--derivatives", "3", "--out", str(out)]) == 0
    z = np.load(out)
    assert set(z.files) >= {"times", "points", "velocities", "accelerations", "derivatives_3"}
    s = js.interpolate(
        jnp.asarray(times), jnp.asarray(points), jnp.asarray(vel), jnp.asarray(acc), m=3
    )
    tq = jnp.asarray(z["times"])
    np.testing.assert_allclose(z["points"], s(tq), rtol=0, atol=1e-13)
    for j, key in enumerate(["velocities", "accelerations", "derivatives_3"], start=1):
        np.testing.assert_allclose(z[key], s.derivative(tq, j), rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(z["accelerations"][::4], acc, rtol=0, atol=1e-10)
    # --m overrides the file's m; the CSV output carries the header of the schema
    out_csv = tmp_path / "s.csv"
    assert main(["sample", str(src), "--num", "3", "--m", "4", "--out", str(out_csv)]) == 0
    header = [ln for ln in out_csv.read_text().splitlines() if not ln.startswith("#")][0]
    assert header == "t,p0,p1,p2"


def test_sample_writes_lie_group_frames_of_any_order(tmp_path):
    """SO3 frames with angular accelerations (issue 13): ``sample --derivatives 3`` writes
    the velocity and its first two time derivatives (the frame-file convention), equal to
    ``velocity_derivative`` (1e-12 relative) and to the data at the knots (1e-10), and the
    output reads back as a frame file."""
    import jaxspline as js

    name, times, points, omega = _frames("so3")
    acc = np.array([[0.0, 1.0, 0.0], [0.5, 0.0, -0.2], [0.0, 0.3, 1.0]])
    src = tmp_path / "so3.json"
    src.write_text(
        json.dumps(
            {
                "manifold": "so3",
                "m": 3,
                "times": times.tolist(),
                "points": points.tolist(),
                "velocities": omega.tolist(),
                "accelerations": acc.tolist(),
            }
        )
    )
    out = tmp_path / "s.npz"
    assert main(["sample", str(src), "--num", "9", "--derivatives", "3", "--out", str(out)]) == 0
    z = np.load(out)
    s = js.interpolate(
        jnp.asarray(times),
        jnp.asarray(points).reshape(3, 3, 3),
        jnp.asarray(omega),
        jnp.asarray(acc),
        m=3,
        manifold=js.manifolds.SO3(),
    )
    tq = jnp.asarray(z["times"])
    for j, key in enumerate(["velocities", "accelerations", "derivatives_3"], start=1):
        np.testing.assert_allclose(z[key], s.velocity_derivative(tq, j - 1), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(z["accelerations"][::4], acc, rtol=0, atol=1e-10)
    np.testing.assert_allclose(z["derivatives_3"][::4], 0.0, rtol=0, atol=1e-10)  # k < 3
    again = tmp_path / "again.npz"
    assert main(["sample", str(out), "--num", "3", "--out", str(again)]) == 0


def test_sample_writes_sphere_frames_of_any_order(tmp_path):
    """Sphere frames with tangential accelerations (issue 13): ``sample --derivatives 3``
    writes the ambient derivatives ṡ, s̈, s⃛ (``spline.derivative``, 1e-12), at the knots
    the accelerations completed with the normal part p·s̈ = −|v|² (1e-10), and the output,
    normal parts included, reads back as a frame file."""
    import jaxspline as js

    name, times, points, vel = _frames("sphere2")
    acc = np.array([[0.0, 0.2, -0.4], [0.3, 0.0, 0.0], [0.0, 0.0, 0.5]])
    acc -= np.sum(points * acc, axis=1, keepdims=True) * points
    src = tmp_path / "s2.json"
    src.write_text(
        json.dumps(
            {
                "manifold": "sphere2",
                "m": 3,
                "times": times.tolist(),
                "points": points.tolist(),
                "velocities": vel.tolist(),
                "accelerations": acc.tolist(),
            }
        )
    )
    out = tmp_path / "s.npz"
    assert main(["sample", str(src), "--num", "9", "--derivatives", "3", "--out", str(out)]) == 0
    z = np.load(out)
    s = js.interpolate(
        jnp.asarray(times),
        jnp.asarray(points),
        jnp.asarray(vel),
        jnp.asarray(acc),
        m=3,
        manifold=js.manifolds.Sphere(2),
    )
    tq = jnp.asarray(z["times"])
    for j, key in enumerate(["velocities", "accelerations", "derivatives_3"], start=1):
        np.testing.assert_allclose(z[key], s.derivative(tq, j), rtol=1e-12, atol=1e-12)
    completed = acc - np.sum(vel**2, axis=1, keepdims=True) * points
    np.testing.assert_allclose(z["accelerations"][::4], completed, rtol=0, atol=1e-10)
    again = tmp_path / "again.npz"
    assert main(["sample", str(out), "--num", "3", "--out", str(again)]) == 0


def test_sample_long_run_reports_progress_and_plot(tmp_path, capsys, monkeypatch):

    pytest.importorskip("matplotlib")
    from jaxspline import _sampling

    monkeypatch.setattr(_sampling, "CHUNK", 64)
    _, times, points, vel = _frames("sphere2")
    src = tmp_path / "f.csv"
    _write_input(src, "sphere2", times, points, vel, "csv")
    out, png = tmp_path / "s.csv", tmp_path / "s.png"
    assert main(["sample", str(src), "--num", "200", "--out", str(out), "--plot", str(png)]) == 0
    err = capsys.readouterr().err
    assert "sample: 64/200" in err and "sample: 200/200" in err
    t, p, _ = _read_output(out)
    assert t.shape == (200,) and np.max(np.abs(np.linalg.norm(p, axis=1) - 1)) < 1e-14
    assert png.read_bytes()[:4] == b"\x89PNG" and png.stat().st_size > 5000


def test_tune_writes_tuned_frames(tmp_path, capsys):
    pytest.importorskip("jaxspline._tune")
    import jaxspline as js

    src = tmp_path / "f.csv"
    times = np.array([0.0, 0.5, 1.0, 2.5, 4.0])
    points = np.array([[0, 0, 0], [1, 1, 0.5], [2, 0, 1], [3, 1.5, 0.5], [5, 1, 1]], float)
    _write_input(src, "r3", times, points, np.zeros_like(points), "csv")
    out = tmp_path / "tuned.json"
    assert main(["tune", str(src), "--steps", "20", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "tune: step 0/20" in captured.err  # progress on stderr
    assert re.search(r"acceleration: \S+ -> \S+ after \d+ steps", captured.out)
    f = _io.read_frames(out)
    assert f.m == 2 and f.name == "r3"
    np.testing.assert_array_equal(f.points, points)
    assert f.times[0] == 0.0 and f.times[-1] == 4.0 and np.all(np.diff(f.times) > 0)
    before = js.interpolate(jnp.asarray(times), jnp.asarray(points), jnp.zeros((5, 3)), m=2)
    after = js.interpolate(
        jnp.asarray(f.times), jnp.asarray(f.points), jnp.asarray(f.derivatives[0]), m=2
    )
    assert float(js.energy(after, 2)) < 0.5 * float(js.energy(before, 2))
    # velocities only, times fixed
    out2 = tmp_path / "tuned.csv"
    assert main(["tune", str(out), "--free", "velocities", "--steps", "5", "--out", str(out2)]) == 0
    np.testing.assert_array_equal(_io.read_frames(out2).times, f.times)


# --- bad input ---------------------------------------------------------------------------------

_SPHERE_HEADER = "# manifold: sphere2\nt,p0,p1,p2,v0,v1,v2\n"
_GOOD_ROW = "0,1,0,0,0,1,0\n"

BAD_INPUTS = {
    # name: (file name, content, expected row or None, regex for the problem)
    "missing column": (
        "f.csv",
        "# manifold: sphere2\nt,p0,p1,v0,v1,v2\n0,1,0,0,1,0\n1,0,1,1,0,0\n",
        None,
        r"header: missing column 'p2'",
    ),
    "unknown column": (
        "f.csv",
        "# manifold: r1\nt,p0,v0,w\n0,0,0,0\n1,1,1,1\n",
        None,
        r"unknown column 'w'",
    ),
    "unsorted times": (
        "f.csv",
        _SPHERE_HEADER + _GOOD_ROW + "2,0,1,0,-1,0,0\n1,0,0,1,0,1,0\n",
        3,
        r"not after the previous time",
    ),
    "repeated time": (
        "f.csv",
        _SPHERE_HEADER + _GOOD_ROW + "0,0,1,0,-1,0,0\n",
        2,
        r"strictly increasing",
    ),
    "point off the manifold": (
        "f.csv",
        _SPHERE_HEADER + _GOOD_ROW + "1,0,1.01,0,-1,0,0\n",
        2,
        r"point is not on sphere2",
    ),
    "velocity not tangent": (
        "f.csv",
        _SPHERE_HEADER + _GOOD_ROW + "1,0,1,0,0,1,0\n",
        2,
        r"velocity is not tangent",
    ),
    "not finite": (
        "f.csv",
        _SPHERE_HEADER + _GOOD_ROW + "1,0,1,0,-1,inf,0\n",
        2,
        r"velocity is not finite",
    ),
    "nan time": (
        "f.csv",
        _SPHERE_HEADER + _GOOD_ROW + "nan,0,1,0,-1,0,0\n",
        2,
        r"time is not finite",
    ),
    "not a number": (
        "f.csv",
        _SPHERE_HEADER + _GOOD_ROW + "1,0,1,0,-1,zero,0\n",
        2,
        r"column 'v1': cannot read 'zero' as a number",
    ),
    "short row": (
        "f.csv",
        _SPHERE_HEADER + _GOOD_ROW + "1,0,1,0,-1,0\n",
        2,
        r"expected 7 values, found 6",
    ),
    "no manifold": ("f.csv", "t,p0,v0\n0,0,0\n1,1,1\n", None, r"no manifold named"),
    "unknown manifold": (
        "f.csv",
        "# manifold: torus\nt,p0,v0\n0,0,0\n1,1,1\n",
        None,
        r"unknown manifold 'torus'",
    ),
    "one frame": ("f.csv", _SPHERE_HEADER + _GOOD_ROW, None, r"at least 2 frames"),
    "sphere acceleration's normal part": (  # row 2: p·a must be 0 or −|v|² = −1, not 0.5
        "f.csv",
        "# manifold: sphere2\nt,p0,p1,p2,v0,v1,v2,a0,a1,a2\n"
        "0,1,0,0,0,1,0,-1,0,0\n1,0,1,0,-1,0,0,0,0.5,0\n",
        None,
        r"row 2.*normal parts must be 0 or those \|s\| = 1 implies",
    ),
    "json missing key": (
        "f.json",
        '{"manifold": "r2", "times": [0, 1], "velocities": [[0, 0], [1, 1]]}',
        None,
        r"missing key 'points'",
    ),
    "json point off so3": (
        "f.json",
        '{"manifold": "so3", "times": [0, 1], "points": '
        "[[1,0,0,0,1,0,0,0,1], [[1,0,0],[0,1,0],[0,0,1.5]]], "
        '"velocities": [[0,0,0],[0,0,0]]}',
        2,
        r"point is not on so3",
    ),
    "json wrong length": (
        "f.json",
        '{"manifold": "sphere2", "times": [0, 1], "points": '
        '[[1,0,0],[0,1]], "velocities": [[0,1,0],[1,0,0]]}',
        2,
        r"point has 2 numbers; expected 3",
    ),
    "json unsorted": (
        "f.json",
        '{"manifold": "r1", "times": [0, 2, 1], "points": [[0],[1],'
        '[2]], "velocities": [[0],[0],[0]]}',
        3,
        r"strictly increasing",
    ),
    "json NaN": (
        "f.json",
        '{"manifold": "r1", "times": [0, 1], "points": [[0],[NaN]], "velocities": [[0],[0]]}',
        2,
        r"point is not finite",
    ),
    "json text": (
        "f.json",
        '{"manifold": "r1", "times": [0, 1], "points": [[0],["a"]], "velocities": [[0],[0]]}',
        2,
        r"expected numbers",
    ),
    "invalid json": (
        "f.json",
        '{"manifold": "r1", "times": [0, 1],',
        None,
        r"line 1: not valid JSON",
    ),
    "garbage npz": ("f.npz", "not a zip archive", None, r"not an NPZ file"),
    "unknown format": ("f.txt", "t,p0\n", None, r"cannot tell the format"),
}


def _npz_cases(tmp_path):
    cases = {}
    p = tmp_path / "missing.npz"
    np.savez(p, manifold=np.array("r2"), times=np.arange(2.0), velocities=np.zeros((2, 2)))
    cases["npz missing array"] = (p, None, r"missing array 'points'")
    p = tmp_path / "unsorted.npz"
    np.savez(
        p,
        manifold=np.array("sphere2"),
        times=np.array([0.0, 1.0, 1.0]),
        points=np.eye(3),
        velocities=np.zeros((3, 3)),
    )
    cases["npz unsorted"] = (p, 3, r"strictly increasing")
    p = tmp_path / "off.npz"
    np.savez(
        p,
        manifold=np.array("se3"),
        times=np.arange(2.0),
        points=np.ones((2, 4, 4)),
        velocities=np.zeros((2, 6)),
    )
    cases["npz off se3"] = (p, 1, r"point is not on se3")
    p = tmp_path / "shape.npz"
    np.savez(
        p,
        manifold=np.array("so3"),
        times=np.arange(2.0),
        points=np.zeros((2, 3, 2)),
        velocities=np.zeros((2, 3)),
    )
    cases["npz shape"] = (p, None, r"a point on so3 has 9 numbers")
    cases["missing file"] = (tmp_path / "nothing.csv", None, r"cannot read file")
    return cases


def _assert_error(capsys, path, row, pattern, code):
    captured = capsys.readouterr()
    assert code == 2, captured
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    match = ERROR.match(lines[0])
    assert match, lines[0]
    assert match["file"] == str(path)
    rest = match["rest"]
    if row is not None:
        assert rest.startswith(f"row {row}"), rest
    assert re.search(pattern, rest), rest


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
@pytest.mark.parametrize("command", ["sample", "tune"])
def test_bad_input_one_line_exit_2_no_output(tmp_path, capsys, case, command):
    fname, content, row, pattern = BAD_INPUTS[case]
    path = tmp_path / fname
    path.write_text(content)
    out = tmp_path / "out.csv"
    args = [command, str(path), "--out", str(out)] + (["--num", "5"] if command == "sample" else [])
    _assert_error(capsys, path, row, pattern, main(args))
    assert sorted(os.listdir(tmp_path)) == [fname]  # no output, no temporary file


def test_bad_npz_and_missing_files(tmp_path, capsys):
    for case, (path, row, pattern) in _npz_cases(tmp_path).items():
        out = tmp_path / f"{case}.npz"
        code = main(["sample", str(path), "--num", "3", "--out", str(out)])
        _assert_error(capsys, path, row, pattern, code)
        assert not out.exists(), case
    assert not [f for f in os.listdir(tmp_path) if f.endswith(".tmp")]


def test_failed_run_leaves_existing_output_untouched(tmp_path, capsys):
    src = tmp_path / "f.csv"
    src.write_text(BAD_INPUTS["point off the manifold"][1])
    out = tmp_path / "out.csv"
    out.write_text("previous result\n")
    assert main(["sample", str(src), "--num", "5", "--out", str(out)]) == 2
    assert out.read_text() == "previous result\n"
    capsys.readouterr()


@pytest.mark.parametrize(
    "args, pattern",
    [
        (["--num", "1"], r"--num must be >= 2"),
        (["--num", "5", "--m", "0"], r"--m must be an integer >= 1"),
        (["--num", "5", "--tol", "-1"], r"--tol must be > 0"),
        (["--num", "5", "--manifold", "klein"], r"unknown manifold 'klein'"),
        (["--num", "5", "--plot", "x.pdf"], r"x.pdf: --plot needs a .png"),
    ],
)
def test_bad_options(tmp_path, capsys, args, pattern):
    src = tmp_path / "f.csv"
    _, times, points, vel = _frames("sphere2")
    _write_input(src, "sphere2", times, points, vel, "csv")
    out = tmp_path / "o.csv"
    code = main(["sample", str(src), "--out", str(out), *args])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and err.startswith("jaxspline: error: ")
    assert re.search(pattern, err), err
    assert not out.exists()


def test_bad_outputs_and_tune_options(tmp_path, capsys):
    src = tmp_path / "f.csv"
    _, times, points, vel = _frames("r3")
    _write_input(src, "r3", times, points, vel, "csv")
    cases = [
        (
            ["sample", str(src), "--num", "3", "--out", str(tmp_path / "o.txt")],
            r"o.txt: TUM files hold poses",
        ),
        (
            ["sample", str(src), "--num", "3", "--out", str(tmp_path / "no" / "o.csv")],
            r"cannot write: directory .* does not exist",
        ),
        (
            ["tune", str(src), "--objective", "fun", "--out", str(tmp_path / "o.csv")],
            r"--objective must be one of",
        ),
        (
            ["tune", str(src), "--free", "points", "--out", str(tmp_path / "o.csv")],
            r"--free must list velocities and/or times",
        ),
        (
            ["tune", str(src), "--steps", "-1", "--out", str(tmp_path / "o.csv")],
            r"--steps must be >= 0",
        ),
    ]
    for args, pattern in cases:
        code = main(args)
        err = capsys.readouterr().err.strip()
        assert code == 2 and re.search(pattern, err) and len(err.splitlines()) == 1, err
    assert sorted(os.listdir(tmp_path)) == ["f.csv"]
    assert main(["sample"]) == 2  # argparse usage error
    assert main(["--help"]) == 0
    capsys.readouterr()


def test_atomic_write_removes_the_temporary_file_on_error(tmp_path):
    target = tmp_path / "x.npz"
    with pytest.raises(RuntimeError), _io.atomic_write(target, binary=True) as f:
        f.write(b"half a file")
        raise RuntimeError("interrupted")
    assert os.listdir(tmp_path) == []
    with _io.atomic_write(target, binary=True) as f:
        f.write(b"done")
    assert target.read_bytes() == b"done" and os.listdir(tmp_path) == ["x.npz"]


def test_writer_failure_leaves_no_partial_file(tmp_path, monkeypatch, capsys):
    src = tmp_path / "f.csv"
    _, times, points, vel = _frames("r3")
    _write_input(src, "r3", times, points, vel, "csv")

    def broken_savez(f, **arrays):
        f.write(b"PK\x03\x04 partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(_io.np, "savez", broken_savez)
    with pytest.raises(OSError):
        main(["sample", str(src), "--num", "3", "--out", str(tmp_path / "o.npz")])
    assert sorted(os.listdir(tmp_path)) == ["f.csv"]


def test_manifold_names_round_trip():
    for name in [
        "r1",
        "r7",
        "so3",
        "so3-quat",
        "so4",
        "se3",
        "sphere1",
        "sphere3",
        "so3xr3",
        "sphere2xr2xso3",
    ]:
        man = _io.parse_manifold(name)
        assert _io.manifold_name(man) == name
    assert _io.parse_manifold("euclidean", point_size=4) == _io.parse_manifold("R4")
    assert _io.parse_manifold("SO(3) x R^3".replace("(", "").replace(")", "")) == (
        _io.parse_manifold("so3xr3")
    )
    body = _io.parse_manifold("so3xr3", convention="body")
    assert body.factors[0].convention == "body"
    with pytest.raises(ValueError, match="unknown manifold"):
        _io.parse_manifold("so3xtorus")


def test_body_convention_is_kept(tmp_path, capsys):
    src = tmp_path / "f.json"
    _, times, points, vel = _frames("so3")
    src.write_text(
        json.dumps(
            {
                "manifold": "so3",
                "convention": "body",
                "times": times.tolist(),
                "points": points.tolist(),
                "velocities": vel.tolist(),
            }
        )
    )
    out = tmp_path / "o.csv"
    assert main(["sample", str(src), "--num", "5", "--derivatives", "1", "--out", str(out)]) == 0
    assert "# convention: body" in out.read_text()
    f = _io.read_frames(out)
    assert f.manifold.convention == "body"
    np.testing.assert_allclose(_io.flatten(f.derivatives[0])[::2], vel, atol=1e-10)
    capsys.readouterr()


def test_points_within_tolerance_are_projected(tmp_path, capsys):
    src = tmp_path / "f.csv"
    p = np.array([[1.0, 0.0, 0.0], [0.5, np.sqrt(3) / 2, 0.0]])
    v = np.array([[0.0, -0.8, 1.2], [-np.sqrt(3) / 4, 0.25, -1.0]])
    rows = np.round(np.concatenate([[[0.0], [1.0]], p, v], axis=1), 7)  # 7 digits: off by ~1e-8
    src.write_text(_SPHERE_HEADER + "\n".join(",".join(map(str, r)) for r in rows) + "\n")
    f = _io.read_frames(src)
    assert np.max(np.abs(np.linalg.norm(f.points, axis=1) - 1)) < 1e-15
    assert np.max(np.abs(np.sum(f.points * f.derivatives[0], axis=1))) < 1e-15
    with pytest.raises(_io.FrameFileError, match="row 2.*not on sphere2"):
        _io.read_frames(src, tol=1e-12)


def test_missing_matplotlib_is_a_clear_error_before_any_output(tmp_path, capsys, monkeypatch):
    import sys

    for name in ("matplotlib.figure", "matplotlib.backends.backend_agg"):
        monkeypatch.setitem(sys.modules, name, None)  # import raises ModuleNotFoundError
    src = tmp_path / "f.csv"
    _, times, points, vel = _frames("r3")
    _write_input(src, "r3", times, points, vel, "csv")
    out, png = tmp_path / "o.csv", tmp_path / "o.png"
    assert main(["sample", str(src), "--num", "3", "--out", str(out), "--plot", str(png)]) == 2
    err = capsys.readouterr().err
    assert "need matplotlib" in err and "jaxspline[plot]" in err
    assert main(["demo", "--out", str(tmp_path / "figs")]) == 2
    assert "--no-plots" in capsys.readouterr().err
    assert sorted(os.listdir(tmp_path)) == ["f.csv"]


def test_frames_without_velocities_are_estimated(tmp_path, capsys):
    """A frames file without derivatives is sampled through estimated ones (jaxspline.io:
    central differences by default), and the command says so."""
    src = tmp_path / "f.csv"
    src.write_text("# manifold: r2\nt,p0,p1\n0,0,0\n1,1,1\n2,4,2\n")
    out = tmp_path / "o.csv"
    assert main(["sample", str(src), "--num", "5", "--derivatives", "1", "--out", str(out)]) == 0
    assert (
        "velocities and accelerations estimated from the points (central differences)"
        in capsys.readouterr().err
    )
    rows = np.loadtxt(out, delimiter=",", comments="#", skiprows=3)
    np.testing.assert_allclose(rows[::2, 1:3], [[0, 0], [1, 1], [4, 2]], atol=1e-12)
    np.testing.assert_allclose(rows[2, 3:5], [2.0, 1.0], atol=1e-12)  # x = t², y = t
    assert (
        main(["sample", str(src), "--num", "3", "--derivatives-from", "file", "--out", str(out)])
        == 2
    )
    assert "has no derivatives" in capsys.readouterr().err
