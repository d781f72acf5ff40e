"""The public surface is pinned (issue 15, item 3): a change to the names jaxspline exports is a
visible decision, made here and in CHANGELOG.md. The names of the design's public contract
(shared/DESIGN.md, outside this repository; copied into CONTRACT below) are among them."""

import numpy as np

import jaxspline as js
import jaxspline.io

PUBLIC = {
    "COMPILER_OPTIONS",
    "Euclidean",
    "FitInfo",
    "LBFGS",
    "Manifold",
    "OBJECTIVES",
    "Product",
    "RetimeInfo",
    "SE3",
    "SO",
    "SO3",
    "Smoothing",
    "Sphere",
    "Spline",
    "TuneHistory",
    "TuneStatus",
    "acceleration_limit_penalty",
    "arc_length",
    "batch_mesh",
    "energy",
    "estimate_derivatives",
    "evaluate_chunked",
    "fit",
    "get_objective",
    "interpolate",
    "learnable_smoothing",
    "peak_acceleration",
    "peak_speed",
    "retime",
    "sample_uniform",
    "shard_batch",
    "shard_evaluate",
    "smoothing",
    "speed_limit_penalty",
    "stack",
    "total_time",
    "tune",
    "uniform_times",
    "validate",
}
IO = {
    "TRAJECTORY_FORMATS",
    "POSE_TOL",
    "DERIVATIVE_SOURCES",
    "detect_format",
    "read_trajectory",
    "write_trajectory",
    "read_times",
    "pose_manifold",
    "complete_derivatives",
}
#: shared/DESIGN.md, "Public contract" (copied by hand: update both together).
CONTRACT = {
    "smoothing",
    "Euclidean",
    "SO3",
    "SO",
    "SE3",
    "Sphere",
    "Product",
    "interpolate",
    "energy",
    "tune",
    "retime",
    "stack",
}
SPLINE_METHODS = {
    "derivative",
    "velocity",
    "covariant_acceleration",
    "times",
    "points",
    "velocities",
}


def test_exported_names_are_pinned():
    assert set(js.__all__) == PUBLIC
    assert len(js.__all__) == len(PUBLIC)
    assert set(jaxspline.io.__all__) == IO
    for name in PUBLIC:
        assert getattr(js, name) is not None, name
    for name in IO:
        assert hasattr(jaxspline.io, name), name


def test_public_functions_carry_type_hints():
    """Every public function of ``jaxspline`` and ``jaxspline.io`` annotates each parameter and
    its return, and the annotations resolve (``typing.get_type_hints``; the names a module
    imports only for type checkers, such as ``Spline``, come from ``jaxspline``'s namespace).
    The package ships ``py.typed``."""
    import inspect
    import pathlib
    import typing

    import jaxspline._typing as jt

    names = {**vars(js), **vars(jt)}
    checked = 0
    for mod in (js, jaxspline.io):
        for name in mod.__all__:
            fn = getattr(mod, name)
            if not inspect.isfunction(fn):
                continue
            sig = inspect.signature(fn)
            bare = [p for p, v in sig.parameters.items() if v.annotation is inspect.Parameter.empty]
            assert not bare, f"{mod.__name__}.{name}: parameters without a type hint: {bare}"
            assert sig.return_annotation is not inspect.Signature.empty, f"{name}: no return hint"
            hints = typing.get_type_hints(fn, localns=names)
            assert "return" in hints and len(hints) == len(sig.parameters) + 1, name
            checked += 1
    assert checked >= 29  # every public function today
    assert (pathlib.Path(js.__file__).parent / "py.typed").is_file()


def test_design_contract_names_exist():
    import jax.numpy as jnp

    assert CONTRACT <= PUBLIC
    s = js.interpolate(jnp.array([0.0, 1.0]), jnp.zeros((2, 2)), jnp.zeros((2, 2)), m=2)
    for name in SPLINE_METHODS:
        assert hasattr(s, name), name
    phi = js.smoothing(3)
    assert phi.coefficients.shape == (8,) and float(phi(1.0)) == 1.0


def test_every_program_jaxspline_jits_takes_its_compiler_options():
    """jaxspline jits its own programs only through ``jaxspline._compile.jit`` (so every one
    takes :data:`jaxspline.COMPILER_OPTIONS`): no ``jax.jit`` in the code of any other module
    (docstrings may name it), and the helper passes the options."""
    import ast
    import pathlib

    import jax

    root = pathlib.Path(js.__file__).parent
    found = []
    for path in sorted(root.rglob("*.py")):
        if path.name == "_compile.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.Attribute)
                and node.attr == "jit"
                and isinstance(node.value, ast.Name)
                and node.value.id == "jax"
            ):
                found.append(f"{path.relative_to(root)}:{node.lineno}")
    assert not found, found
    assert js.COMPILER_OPTIONS == {"xla_cpu_use_fusion_emitters": False}
    from jaxspline import _fit, _spline, _tune
    from jaxspline._compile import LOOP_COMPILER_OPTIONS, jit

    calls = []
    original = jax.jit
    try:
        jax.jit = lambda fun, **kw: calls.append(kw) or original(fun, **kw)
        f = jit(lambda x: 2.0 * x)
        g = jit(static_argnums=1)(lambda x, n: n * x)
        jit(lambda x: x, compiler_options=LOOP_COMPILER_OPTIONS)
    finally:
        jax.jit = original
    top = {"compiler_options": js.COMPILER_OPTIONS}
    assert calls == [
        top,
        {},
        dict(top, static_argnums=1),
        {"static_argnums": 1},
        {"compiler_options": LOOP_COMPILER_OPTIONS},
        {},
    ]
    assert LOOP_COMPILER_OPTIONS == dict(
        js.COMPILER_OPTIONS,
        xla_disable_hlo_passes=("while-loop-invariant-code-motion,simplify-while-loops"),
    )
    assert _tune._run.compiler_options is _fit._run.compiler_options is LOOP_COMPILER_OPTIONS
    assert _spline._jit_evaluate.compiler_options is js.COMPILER_OPTIONS
    # called eagerly it compiles with the options; under a transformation (where JAX refuses
    # compiler options on a nested jit) as a plain jit, also when every argument is a concrete
    # array closed over by the enclosing function
    assert float(f(1.0)) == 2.0 and float(jax.jit(f)(1.0)) == 2.0
    assert float(jax.grad(lambda x: g(x, 3))(1.0)) == 3.0
    c = jax.numpy.ones(2)
    assert list(jax.jit(lambda: f(c))()) == [2.0, 2.0]
    assert list(jax.vmap(lambda x: f(c)[0] * x)(c)) == [2.0, 2.0]
    assert float(jax.grad(lambda x: f(c)[0] * x)(1.0)) == 2.0
    s = js.interpolate([0.0, 1.0, 2.0], [[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]], m=2)
    t = jax.numpy.asarray([0.5, 1.5], s.dtype)
    np.testing.assert_array_equal(jax.jit(lambda: s(t))(), s(t))
    np.testing.assert_array_equal(
        jax.jit(lambda: js.sample_uniform(s, 5))(), js.sample_uniform(s, 5)
    )
    assert f.top._cache_size() == 1  # the eager call; the nested one is traced inline


def test_imports_run_one_way():
    """The layers of the command line import downwards only (issue 14, item 5): the frames
    layer (``_io``) imports neither the formats (``io``) nor anything above it; the formats
    import neither the plots, the demo nor the CLI; the plots import neither the demo nor
    the CLI; the demo imports not the CLI; nothing imports the CLI. Read from the sources
    (``ast``: every ``from . import`` and ``from .x import``, at any depth)."""
    import ast
    import pathlib

    root = pathlib.Path(js.__file__).parent

    def imported(name):
        tree = ast.parse((root / f"{name}.py").read_text())
        found = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                if node.module:
                    found.add(node.module.split(".")[0])
                else:
                    found.update(a.name for a in node.names)
        return found

    above = {
        "_io": {"io", "_plots", "_demo", "cli"},
        "io": {"_plots", "_demo", "cli"},
        "_plots": {"_demo", "cli"},
        "_demo": {"cli"},
    }
    for name, forbidden in above.items():
        assert not imported(name) & forbidden, (name, imported(name) & forbidden)
    for path in root.glob("*.py"):
        if path.stem != "cli":
            assert "cli" not in imported(path.stem), path.stem
