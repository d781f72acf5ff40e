"""The public surface is pinned (issue 15, item 3): a change to the names jaxspline exports is a
visible decision, made here and in CHANGELOG.md. The names of the design's public contract
(shared/DESIGN.md, outside this repository; copied into CONTRACT below) are among them."""

import jaxspline as js
import jaxspline.io

PUBLIC = {
    "Euclidean", "FitInfo", "Manifold", "OBJECTIVES", "Product", "RetimeInfo", "SE3", "SO",
    "SO3", "Smoothing", "Sphere", "Spline", "TuneHistory", "acceleration_limit_penalty",
    "arc_length", "batch_mesh", "energy", "estimate_derivatives", "evaluate_chunked", "fit",
    "get_objective", "interpolate", "learnable_smoothing", "peak_acceleration", "peak_speed",
    "retime", "sample_uniform", "shard_batch", "shard_evaluate", "smoothing",
    "speed_limit_penalty", "stack", "total_time", "tune", "uniform_times", "validate",
}
IO = {"TRAJECTORY_FORMATS", "POSE_TOL", "DERIVATIVE_SOURCES", "detect_format",
      "read_trajectory", "write_trajectory", "read_times", "pose_manifold",
      "complete_derivatives"}
#: shared/DESIGN.md, "Public contract" (copied by hand: update both together).
CONTRACT = {"smoothing", "Euclidean", "SO3", "SO", "SE3", "Sphere", "Product", "interpolate",
            "energy", "tune", "retime", "stack"}
SPLINE_METHODS = {"derivative", "velocity", "covariant_acceleration", "times", "points",
                  "velocities"}


def test_exported_names_are_pinned():
    assert set(js.__all__) == PUBLIC
    assert len(js.__all__) == len(PUBLIC)
    assert set(jaxspline.io.__all__) == IO
    for name in PUBLIC:
        assert getattr(js, name) is not None, name
    for name in IO:
        assert hasattr(jaxspline.io, name), name


def test_design_contract_names_exist():
    import jax.numpy as jnp

    assert CONTRACT <= PUBLIC
    s = js.interpolate(jnp.array([0.0, 1.0]), jnp.zeros((2, 2)), jnp.zeros((2, 2)), m=2)
    for name in SPLINE_METHODS:
        assert hasattr(s, name), name
    phi = js.smoothing(3)
    assert phi.coefficients.shape == (8,) and float(phi(1.0)) == 1.0
