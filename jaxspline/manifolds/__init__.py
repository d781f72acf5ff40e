"""Manifolds for jaxspline: each a small immutable object with one interface (see _base)."""

from ._base import Manifold as Manifold
from ._euclidean import Euclidean as Euclidean
from ._product import Product as Product
from ._sphere import Sphere as Sphere
