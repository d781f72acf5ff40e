"""Type aliases of the public signatures: annotations for readers and type checkers, never
checked at run time (shapes are given in each docstring)."""

from __future__ import annotations

from typing import Any

import jax
import numpy.typing as npt
from jax.typing import ArrayLike

__all__ = ["Array", "Data", "Tree"]

#: what ``numpy.asarray`` takes: JAX and numpy arrays of any float or integer dtype, scalars,
#: nested lists and tuples of numbers (README, "Inputs").
Data = ArrayLike | npt.ArrayLike

#: points or derivatives of a manifold, or values of a spline: one array, or a tuple of them,
#: one per factor of a :class:`~jaxspline.Product` (then the factors are ``Data`` each).
Tree = Any

Array = jax.Array
