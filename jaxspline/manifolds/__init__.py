"""Manifolds for jaxspline: each a small immutable object with one interface (see _base)."""

from ._base import Manifold as Manifold
from ._euclidean import Euclidean as Euclidean
from ._lie import MatrixLieGroup as MatrixLieGroup
from ._product import Product as Product
from ._se3 import SE3 as SE3
from ._so3 import SO3 as SO3
from ._son import SO as SO
from ._sphere import Sphere as Sphere
