"""jaxspline's benchmark suite: every comparison side by side in one process.

Run ``python -m benchmarks`` from the repository root (``--smoke`` for tiny sizes, as CI does;
``--out DIR`` for the JSON; ``--only TOPIC,...`` for a subset). Each topic module has a
``run(config) -> list[Row]``; :mod:`benchmarks.__main__` prints one Markdown table and writes
``DIR/benchmarks.json`` with the machine description. Results of a full run and the targets
are in benchmarks/README.md.

Topics (modules): ``decasteljau`` (two-step vs generalized de Casteljau, m = 1..6),
``euclidean`` (R^3 vs scipy CubicHermiteSpline / BPoly.from_derivatives), ``rotations`` (SO3 vs
scipy RotationSpline / Slerp and the ``splines`` package), ``manifolds`` (every manifold:
column layout vs row layout vs RotationSpline), ``grid`` (uniform-grid sampling vs a
memory-bandwidth roofline), ``batched`` (10^4 SE3 trajectories x 10^3 samples, sharded
evaluation), ``memory`` (10^7 points in bounded memory), ``compile`` (jit compile times),
``derivatives`` (first call of ``tune`` and of energy gradients, time jets vs nested forward
mode, a fresh process per cell), ``build`` (``interpolate`` plus the first evaluation against
the knot count, 10^3..10^7, vs scipy's builds), ``ragged`` (10^4 trajectories of 5–50 waypoints
padded into one batch, generated and tuned in one call each).
"""

TOPICS = (
    "decasteljau",
    "euclidean",
    "rotations",
    "manifolds",
    "grid",
    "batched",
    "memory",
    "compile",
    "derivatives",
    "build",
    "ragged",
)
