"""Test configuration: float64 is enabled for the whole suite (accuracy claims are float64);
float32 robustness tests pass explicit float32 arrays."""

import os

import jax
import pytest
from hypothesis import HealthCheck, settings

jax.config.update("jax_enable_x64", True)

# "ci": 10 derandomized draws per property test, after the deterministic CI_EXAMPLES of
# tests/test_properties.py (the edge strata, run in every profile); "thorough": 12000 draws per
# test, ~1e5 in all (README, "Property tests at scale").
settings.register_profile(
    "ci",
    max_examples=10,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "thorough",
    max_examples=12000,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop JAX's compilation caches after each test module: every compiled XLA:CPU program
    holds memory mappings, and a worker that has compiled a few thousand of them hits the
    kernel's map-count limit ("LLVM compilation error: Cannot allocate memory" or an abort
    inside the compiler). Modules share few programs, so little is recompiled."""
    yield
    jax.clear_caches()
