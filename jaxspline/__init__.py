"""jaxspline: smooth, differentiable two-step splines on R^d, Lie groups and spheres.

Implements Jakubiak, Silva Leite & Rodrigues, "A two-step algorithm of smooth spline
generation on Riemannian manifolds", J. Comput. Appl. Math. 194 (2006) 177–191.
"""

from importlib.metadata import PackageNotFoundError as _PackageNotFoundError
from importlib.metadata import version as _version

from ._compile import COMPILER_OPTIONS as COMPILER_OPTIONS
from ._estimate import estimate_derivatives as estimate_derivatives
from ._fast import evaluate_chunked as evaluate_chunked
from ._fast import sample_uniform as sample_uniform
from ._fast import uniform_times as uniform_times
from ._fit import FitInfo as FitInfo
from ._fit import fit as fit
from ._minimize import LBFGS as LBFGS
from ._minimize import TuneStatus as TuneStatus
from ._objectives import OBJECTIVES as OBJECTIVES
from ._objectives import acceleration_limit_penalty as acceleration_limit_penalty
from ._objectives import arc_length as arc_length
from ._objectives import energy as energy
from ._objectives import get_objective as get_objective
from ._objectives import peak_acceleration as peak_acceleration
from ._objectives import peak_speed as peak_speed
from ._objectives import speed_limit_penalty as speed_limit_penalty
from ._objectives import total_time as total_time
from ._retime import RetimeInfo as RetimeInfo
from ._retime import retime as retime
from ._sharding import batch_mesh as batch_mesh
from ._sharding import shard_batch as shard_batch
from ._sharding import shard_evaluate as shard_evaluate
from ._sharding import stack as stack
from ._smoothing import Smoothing as Smoothing
from ._smoothing import learnable_smoothing as learnable_smoothing
from ._smoothing import smoothing as smoothing
from ._spline import Spline as Spline
from ._spline import interpolate as interpolate
from ._spline import validate as validate
from ._tune import TuneHistory as TuneHistory
from ._tune import tune as tune
from .manifolds import SE3 as SE3
from .manifolds import SO as SO
from .manifolds import SO3 as SO3
from .manifolds import Euclidean as Euclidean
from .manifolds import Manifold as Manifold
from .manifolds import Product as Product
from .manifolds import Sphere as Sphere

try:  # the version lives in pyproject.toml only ([project] version)
    __version__ = _version("jaxspline")
except _PackageNotFoundError:  # not installed (e.g. imported from a source checkout)
    __version__ = "0+unknown"
del _PackageNotFoundError, _version

__all__ = [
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
]
