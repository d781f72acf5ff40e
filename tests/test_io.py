"""Trajectory files (jaxspline/io.py) and derivatives from points (jaxspline/_estimate.py).

float64. Claims and tolerances:

* ``estimate_derivatives`` is exact (1e-12 relative) on polynomials of the stencil's degree in
  R^d, unevenly spaced knots and the ends included (velocities from 3 points: quadratics; orders
  2 and 3 from 5 points: quartics); on SO3 at a knot whose neighbours lie on Exp(c(t)) p with c
  a cubic, the estimates equal ξ, ξ', ξ'' of that curve computed by nested ``jax.jvp`` of
  vee(Ṙ Rᵀ) (1e-10), in both conventions; a quaternion sign flip changes nothing (1e-15).
* TUM, EuRoC and KITTI files written by jaxspline are read back by ``evo``'s own readers with
  the same poses (1e-9), jaxspline reads evo's writes, and a sign-flipped quaternion in a file
  is the same rotation (the spline never spins: its rotation angle between knots stays below
  the data's).
* EuRoC velocity columns become the position's velocity at the knots (1e-12).
* Bad files give one ``FrameFileError`` naming file, row and line; the CLI exits 2.
"""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxspline as js
from jaxspline import cli
from jaxspline._io import FrameFileError
from jaxspline.io import read_times, read_trajectory, write_trajectory
from jaxspline.manifolds._so3 import vee3

jax.config.update("jax_enable_x64", True)

TIMES = np.array([0.0, 0.3, 1.0, 1.2, 2.0, 2.9, 3.1])


@pytest.mark.parametrize("order", [1, 2, 3])
def test_estimates_exact_on_polynomials(order):
    degree = 2 if order == 1 else 4
    rng = np.random.default_rng(order)
    coef = rng.normal(size=(degree + 1, 2))
    t = TIMES
    p = sum(coef[a] * t[:, None] ** a for a in range(degree + 1))
    want = [
        sum(
            coef[a] * np.prod(np.arange(a - j + 1, a + 1)) * t[:, None] ** (a - j)
            for a in range(j, degree + 1)
        )
        for j in range(1, order + 1)
    ]
    got = js.estimate_derivatives(jnp.asarray(t), jnp.asarray(p), order=order)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(np.asarray(g), w, rtol=0, atol=1e-12 * max(1, np.abs(w).max()))


def _lie_reference(so3, c3, base, at):
    """ξ, ξ', ξ'' at t = 0 of R(t) = Exp(c(t)) base (spatial) or base Exp(c(t)) (body), c(t) =
    c3 @ (t, t², t³), by nested jvp of the velocity's definition."""

    def rot(t):
        e = so3.group_exp(c3 @ jnp.stack([t, t**2, t**3]))
        return e @ base if so3.convention == "spatial" else base @ e

    def xi(t):
        r, rd = jax.jvp(rot, (t,), (jnp.ones_like(t),))
        return vee3(rd @ r.T) if so3.convention == "spatial" else vee3(r.T @ rd)

    d1 = lambda t: jax.jvp(xi, (t,), (jnp.ones_like(t),))[1]  # noqa: E731
    d2 = lambda t: jax.jvp(d1, (t,), (jnp.ones_like(t),))[1]  # noqa: E731
    return rot, [xi(at), d1(at), d2(at)]


@pytest.mark.parametrize("convention", ["spatial", "body"])
def test_lie_estimates_match_the_curve(convention):
    so3 = js.SO3(convention=convention)
    rng = np.random.default_rng(5)
    c3 = jnp.asarray(rng.normal(size=(3, 3)) * np.array([0.8, 0.5, 0.3]))
    base = so3.group_exp(jnp.asarray([0.3, -0.2, 0.5]))
    t = jnp.asarray(TIMES[:5] - TIMES[2])  # knot 2 at t = 0, the centre of its 5-point stencil
    rot, want = _lie_reference(so3, c3.T, base, jnp.zeros(()))
    pts = jax.vmap(rot)(t)
    got = js.estimate_derivatives(t, pts, so3, order=3)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(np.asarray(g[2]), np.asarray(w), rtol=0, atol=1e-10)
    quat = js.SO3(representation="quaternion", convention=convention)
    q = jax.vmap(lambda r: jnp.asarray(js.SO3().to_columns(r)))(pts)
    q = q * jnp.asarray([1.0, -1.0, 1.0, 1.0, -1.0])[:, None]  # sign flips
    for g, w in zip(js.estimate_derivatives(t, q, quat, order=3), got, strict=True):
        np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=0, atol=1e-12)


# --- files ---------------------------------------------------------------------------------------


def _poses(n=12, flip=True):
    t = 1305031102.175304 + 0.2 * np.arange(n)
    tau = t - t[0]
    so3 = js.SO3()
    rv = np.stack([0.6 * tau, 0.3 * np.sin(tau), 0.2 * tau], -1)
    r = np.asarray(jax.vmap(so3.group_exp)(jnp.asarray(rv)))
    q = np.array(jax.vmap(lambda m: jnp.stack(so3.to_columns(m)))(jnp.asarray(r)))
    if flip:
        q[5] *= -1
    x = np.stack([np.sin(tau), np.cos(0.5 * tau), 0.1 * tau**2], -1)
    return t, r, q, x


def _write_tum(path, t, q, x):
    with open(path, "w") as f:
        f.write("# timestamp tx ty tz qx qy qz qw\n")
        for i in range(len(t)):
            f.write(
                f"{t[i]:.6f} {x[i, 0]:.6f} {x[i, 1]:.6f} {x[i, 2]:.6f} "
                f"{q[i, 1]:.6f} {q[i, 2]:.6f} {q[i, 3]:.6f} {q[i, 0]:.6f}\n"
            )


def test_tum_sign_flip_is_no_spin(tmp_path):
    t, r, q, x = _poses()
    _write_tum(tmp_path / "a.txt", t, q, x)
    frames = read_trajectory(tmp_path / "a.txt")
    assert frames.manifold == js.Product(js.SO3(), js.Euclidean(3))
    np.testing.assert_allclose(frames.points[0], r, atol=2e-6)  # 6 decimals in the file
    frames_q = read_trajectory(tmp_path / "a.txt", manifold="so3-quatxr3")
    tq = np.linspace(t[0], t[-1], 200)
    angles = []
    for fr in (frames, frames_q):
        fr, _ = js.io.complete_derivatives(fr)
        s = js.interpolate(
            jnp.asarray(fr.times),
            jax.tree.map(jnp.asarray, fr.points),
            *[jax.tree.map(jnp.asarray, d) for d in fr.derivatives],
            m=2,
            manifold=fr.manifold,
        )
        rot = s(jnp.asarray(tq))[0]
        rot = rot if rot.shape[-1] == 3 else js.SO3(representation="quaternion").to_matrix(rot)
        angles.append(np.asarray(rot))
    np.testing.assert_allclose(angles[0], angles[1], atol=1e-12)
    step = np.arccos(
        np.clip(
            (
                np.trace(np.einsum("nij,nkj->nik", angles[0][1:], angles[0][:-1]), axis1=1, axis2=2)
                - 1
            )
            / 2,
            -1,
            1,
        )
    )
    assert step.max() < 0.05  # 200 samples over 2.2 s at < 1 rad/s: no spin at the flip


def test_evo_reads_what_jaxspline_writes_and_back(tmp_path):
    file_interface = pytest.importorskip("evo.tools.file_interface")
    t, r, q, x = _poses(flip=False)
    man = js.Product(js.SO3(), js.Euclidean(3))
    write_trajectory(tmp_path / "o.txt", t, (r, x), man)
    write_trajectory(tmp_path / "o_kitti.txt", t, (r, x), man, format="kitti")
    write_trajectory(tmp_path / "o.csv", t, (r, x), man, format="euroc")
    tum = file_interface.read_tum_trajectory_file(str(tmp_path / "o.txt"))
    np.testing.assert_allclose(tum.timestamps, t, rtol=0, atol=1e-9 * t[0])
    np.testing.assert_allclose(tum.positions_xyz, x, atol=1e-9)
    np.testing.assert_allclose(np.abs(np.sum(tum.orientations_quat_wxyz * q, -1)), 1, atol=1e-9)
    kitti = file_interface.read_kitti_poses_file(str(tmp_path / "o_kitti.txt"))
    np.testing.assert_allclose(np.stack(kitti.poses_se3)[:, :3, :3], r, atol=1e-9)
    euroc = file_interface.read_euroc_csv_trajectory(str(tmp_path / "o.csv"))
    np.testing.assert_allclose(euroc.positions_xyz, x, atol=1e-9)
    np.testing.assert_allclose(euroc.timestamps, t, rtol=0, atol=1e-6)
    # and back: evo's writers, jaxspline's readers
    file_interface.write_tum_trajectory_file(str(tmp_path / "evo.txt"), tum)
    file_interface.write_kitti_poses_file(str(tmp_path / "evo_kitti.txt"), kitti)
    back = read_trajectory(tmp_path / "evo.txt")
    np.testing.assert_allclose(back.points[0], r, atol=1e-9)
    np.testing.assert_allclose(back.times, t, rtol=0, atol=1e-9 * t[0])
    back = read_trajectory(tmp_path / "evo_kitti.txt", times=t, manifold="se3")
    np.testing.assert_allclose(back.points[:, :3, :3], r, atol=1e-9)
    np.testing.assert_allclose(back.points[:, :3, 3], x, atol=1e-9)


def test_euroc_velocities_become_the_position_velocity(tmp_path):
    t, _, q, x = _poses(flip=False)
    v = np.cos(t - t[0])[:, None] * np.array([1.0, -0.5, 0.25])
    ns = [int(round(a * 1e9)) for a in t]
    with open(tmp_path / "gt.csv", "w") as f:
        f.write(
            "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], "
            "q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], "
            "b_w_RS_S_x [rad s^-1]\n"
        )
        for i in range(len(t)):
            f.write(
                ",".join([str(ns[i])] + [repr(float(a)) for a in (*x[i], *q[i], *v[i])]) + ",0.0\n"
            )
    for manifold in ("so3xr3", "se3"):
        frames = read_trajectory(tmp_path / "gt.csv", manifold=manifold)
        np.testing.assert_array_equal(frames.linear_velocities, v)
        frames, text = js.io.complete_derivatives(frames)
        assert "from the file" in text and frames.k == 2
        lin = js.io._linear_velocities_of(frames.manifold, frames.points, frames.derivatives[0])
        np.testing.assert_allclose(lin, v, rtol=0, atol=1e-12)


BAD = {
    "columns": ("1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 1\n", "expected 8 numbers", 2),
    "number": ("1.0 0 0 0 0 0 0 1\n2.0 0 x 0 0 0 0 1\n", "not a number", 2),
    "monotone": ("1.0 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0 1\n", "not after", 2),
    "unit": ("1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 0 1.01\n", "unit quaternion", 2),
    "empty": ("# nothing\n", "empty file", None),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_tum_files(tmp_path, case):
    text, message, row = BAD[case]
    path = tmp_path / "bad.tum"
    path.write_text(text)
    with pytest.raises(FrameFileError, match=message) as info:
        read_trajectory(path)
    assert info.value.row == row
    if row is not None:
        assert info.value.line == row
    assert cli.main(["sample", str(path), "--num", "3", "--out", str(tmp_path / "o.txt")]) == 2
    assert not (tmp_path / "o.txt").exists()


def test_bad_kitti_rotation(tmp_path):
    path = tmp_path / "k.txt"
    path.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1.01 0 0 0 0 1 0\n")
    with pytest.raises(FrameFileError, match="not orthogonal") as info:
        read_trajectory(path, rate=10.0)
    assert (info.value.row, info.value.line) == (2, 2)
    with pytest.raises(FrameFileError, match="no timestamps"):
        read_trajectory(path)


def test_cli_sample_at_other_timestamps(tmp_path, capsys):
    t, _, q, x = _poses()
    _write_tum(tmp_path / "a.txt", t, q, x)
    at = t[0] + np.array([0.05, 0.5, 1.0, 2.1])
    np.savetxt(tmp_path / "at.txt", at, fmt="%.6f")
    out = tmp_path / "o.txt"
    assert (
        cli.main(
            ["sample", str(tmp_path / "a.txt"), "--at", str(tmp_path / "at.txt"), "--out", str(out)]
        )
        == 0
    )
    assert "central differences" in capsys.readouterr().err
    back = read_trajectory(out)
    np.testing.assert_allclose(back.times, read_times(tmp_path / "at.txt"), rtol=0, atol=0)
    assert (
        cli.main(
            [
                "sample",
                str(tmp_path / "a.txt"),
                "--at",
                f"{t[0] - 1:.6f}",
                "--out",
                str(tmp_path / "x.txt"),
            ]
        )
        == 2
    )
    assert "outside the knots" in capsys.readouterr().err
    assert (
        cli.main(
            [
                "sample",
                str(tmp_path / "a.txt"),
                "--num",
                "3",
                "--derivatives",
                "1",
                "--out",
                str(tmp_path / "x.txt"),
            ]
        )
        == 2
    )
    assert "poses only" in capsys.readouterr().err


# --- rounded points in the Python API --------------------------------------------------------


@pytest.mark.parametrize("name", ["SO3", "SO3_quat", "SO4", "SE3", "S2", "SO3xR3"])
def test_rounded_points_are_projected(name):
    from helpers import MANIFOLDS, random_frames

    man = MANIFOLDS[name]
    times, points, derivs = random_frames(man, 2, 4, 1)
    rounded = jax.tree.map(lambda x: jnp.round(x, 6), points)  # as files store them
    s = js.interpolate(times, rounded, *derivs, m=2, manifold=man)
    err = jax.vmap(man.point_error)(s.points)
    assert float(jnp.max(err)) <= 1e-13
    # within 1e-5 of the rounded data, and exact points are kept bit for bit
    assert (
        max(
            float(jnp.max(jnp.abs(a - b)))
            for a, b in zip(jax.tree.leaves(s.points), jax.tree.leaves(rounded), strict=True)
        )
        <= 1e-5
    )
    exact = js.interpolate(times, points, *derivs, m=2, manifold=man)
    for a, b in zip(jax.tree.leaves(exact.points), jax.tree.leaves(points), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    far = jax.tree.map(lambda x: x * 1.01, points)
    if name == "SO3xR3":
        far = (far[0], points[1])
    with pytest.raises(ValueError, match="project_point"):
        js.interpolate(times, far, *derivs, m=2, manifold=man)


def test_files_are_read_in_float64_without_x64(tmp_path):
    """The file layer computes in float64 whatever the session's ``jax_enable_x64`` (its
    checks and projections are the manifolds' own, run by ``_io.per_point``): in a fresh
    process with x64 off, a TUM file with 6-decimal quaternions gives rotation matrices
    orthogonal to 1e-14 (float32 would leave ~1e-7), and EuRoC-style estimated derivatives
    come back float64."""
    import subprocess
    import sys

    path = tmp_path / "q.tum"
    rng = np.random.default_rng(3)
    q = rng.normal(size=(6, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    rows = [
        f"{0.1 * i:.6f} 1 2 {i} {b:.6f} {c:.6f} {d:.6f} {a:.6f}" for i, (a, b, c, d) in enumerate(q)
    ]
    path.write_text("\n".join(rows) + "\n")
    code = f"""
import jax, numpy as np
import jaxspline.io as jio
assert not jax.config.jax_enable_x64
frames = jio.read_trajectory({str(path)!r})
r = frames.points[0]
err = np.abs(np.einsum("nji,njk->nik", r, r) - np.eye(3)).max()
done, _ = jio.complete_derivatives(frames)
dtypes = {{np.asarray(leaf).dtype.name for d in done.derivatives for leaf in jax.tree.leaves(d)}}
print(r.dtype.name, err < 1e-14, sorted(dtypes))
"""
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split("\n")[-2] == "float64 True ['float64']", out.stdout
