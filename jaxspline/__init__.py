"""jaxspline: smooth, differentiable two-step splines on R^d, Lie groups and spheres.

Implements Jakubiak, Silva Leite & Rodrigues, "A two-step algorithm of smooth spline
generation on Riemannian manifolds", J. Comput. Appl. Math. 194 (2006) 177–191.
"""

from ._smoothing import Smoothing as Smoothing
from ._smoothing import learnable_smoothing as learnable_smoothing
from ._smoothing import smoothing as smoothing
from ._spline import Spline as Spline
from ._spline import interpolate as interpolate
from ._spline import validate as validate
from .manifolds import SE3 as SE3
from .manifolds import SO as SO
from .manifolds import SO3 as SO3
from .manifolds import Euclidean as Euclidean
from .manifolds import Manifold as Manifold
from .manifolds import Product as Product
from .manifolds import Sphere as Sphere

__version__ = "0.1.0"

__all__ = [
    "SE3",
    "SO",
    "SO3",
    "Euclidean",
    "Manifold",
    "Product",
    "Smoothing",
    "Sphere",
    "Spline",
    "interpolate",
    "learnable_smoothing",
    "smoothing",
    "validate",
]
