"""Test configuration: float64 is enabled for the whole suite (accuracy claims are float64);
float32 robustness tests pass explicit float32 arrays.

Compile time is most of the suite's time (the suite checks numerics; the speed of the
generated code is measured in benchmarks/), so the session compiles cheaply and once:

* ``XLA_FLAGS`` gains ``--xla_cpu_use_fusion_emitters=false`` (the option of
  ``js.COMPILER_OPTIONS``, which jaxspline's own top-level programs use already) and
  ``--xla_backend_optimization_level=0`` (no LLVM optimisation passes: IEEE arithmetic
  either way, results differ from the optimised code at rounding level only, which the
  stated tolerances cover). Measured on the 2-core CPU, idle, three tests of
  test_kframes/test_jets: 39 / 37 / 19 s with XLA's defaults, 34 / 33 / 13 s with the emitters
  option, 19 / 18 / 9 s with both. An option already in ``XLA_FLAGS`` is left as it is, so
  ``XLA_FLAGS=--xla_backend_optimization_level=2 pytest ...`` runs the suite optimised.
* One persistent XLA compilation cache per test session (:func:`pytest_configure`).
* A worker keeps what it compiled from one test module to the next, until it holds many
  memory mappings (:func:`_release_compiled_programs`).
"""

import os
import shutil
import tempfile

_FLAGS = {"--xla_cpu_use_fusion_emitters": "false", "--xla_backend_optimization_level": "0"}
_flags = os.environ.get("XLA_FLAGS", "")
for _name, _value in _FLAGS.items():  # before JAX starts its backend
    if _name not in _flags:
        _flags = f"{_flags} {_name}={_value}".strip()
os.environ["XLA_FLAGS"] = _flags

import jax  # noqa: E402
import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

jax.config.update("jax_enable_x64", True)

#: XLA programs that compile for longer than this (seconds) go into the session's cache: all
#: of them. Most of the suite's ~15000 compilations are small (11000 of them 10–50 ms: eager
#: operations and the library's small programs), and the two workers, the notebook kernels
#: and the command-line subprocesses compile many of the same ones. Measured on the 2-core
#: CPU, idle, the full suite (-n 2), 2026-12-23: 1087 and 1127 s with 0.2 s here, 1023 s
#: with 0.
_CACHE_MIN_COMPILE_S = "0"


def pytest_configure(config):
    """One persistent XLA compilation cache per test session, empty at its start.

    A worker drops JAX's in-memory caches between modules when it holds many compiled
    programs (below); the two xdist workers, the notebook kernels and the subprocesses of the
    CLI, sharding and benchmark tests each compile for themselves, and many of their programs
    are the same (a manifold's evaluation, a tune's loop). The session's controller makes a
    fresh directory and passes it on through the environment (``JAX_COMPILATION_CACHE_DIR``),
    so that a program compiled once is loaded from disk everywhere else in the session. It
    starts empty, so every program is still compiled at least once per run (nothing carries
    over between runs), and the directory is removed when the session ends. A cache directory
    the caller set already is used as it is."""
    if "JAX_COMPILATION_CACHE_DIR" not in os.environ and not hasattr(config, "workerinput"):
        os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="jaxspline-xla-")
        os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", _CACHE_MIN_COMPILE_S)
        config._jaxspline_cache_dir = os.environ["JAX_COMPILATION_CACHE_DIR"]
    jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
    jax.config.update(
        "jax_persistent_cache_min_compile_time_secs",
        float(os.environ.get("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", _CACHE_MIN_COMPILE_S)),
    )


def pytest_unconfigure(config):
    path = getattr(config, "_jaxspline_cache_dir", None)
    if path is not None:
        shutil.rmtree(path, ignore_errors=True)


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


#: A worker drops JAX's compilation caches after a test module once its process holds more
#: memory mappings than this: a quarter of Linux's default ``vm.max_map_count`` (65530).
MAX_MAPPINGS = 16384


def _mappings() -> int | None:
    """The number of memory mappings of this process (Linux), None where it cannot be read."""
    try:
        with open("/proc/self/maps", "rb") as maps:
            return sum(1 for _ in maps)
    except OSError:
        return None


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop JAX's compilation caches after a test module when the process holds more than
    :data:`MAX_MAPPINGS` memory mappings (always where they cannot be counted). Every
    compiled XLA:CPU program holds mappings (about three for an eager operation, more for a
    large program), and a worker that has compiled a few thousand of them hits the kernel's
    map-count limit ("LLVM compilation error: Cannot allocate memory" or an abort inside the
    compiler). Until then the modules share what they compiled: the eager operations
    (``multiply``, ``add``, ... on the same shapes) and the evaluations of the same
    manifolds, which a worker compiled again in every module when the caches were dropped
    after each one."""
    yield
    count = _mappings()
    if count is None or count > MAX_MAPPINGS:
        jax.clear_caches()
    log = os.environ.get("JAXSPLINE_MAPPINGS_LOG")
    if log:  # a measurement aid: the count after each module, and whether it dropped
        with open(log, "a") as out:
            out.write(f"{os.getpid()} {count} {_mappings()}\n")
