"""Matrix Lie groups: the group operations of Section 4.1, written once for both conventions.

A subclass of :class:`MatrixLieGroup` supplies the group itself: ``hat``/``vee`` (Lie-algebra
coordinates ξ ↔ matrices), ``group_exp``/``group_log`` (the exponential at the identity and
its principal inverse), ``compose``, ``inverse``, ``identity`` and the projection of an
ambient vector at the identity onto the Lie algebra (``project_algebra``). This base class
turns them into the :class:`~jaxspline.manifolds.Manifold` interface, in one of two
conventions for tangent coordinates (DESIGN.md, "Tangent conventions"):

* spatial (default): ṡ = hat(ξ) s (eq. 15); exp(p, ξ) = E(ξ) p; log(p, q) = L(q p⁻¹);
  to_ambient(p, ξ) = hat(ξ) p; project(p, a) = P(a p⁻¹).
* body: ṡ = s hat(ξ); exp(p, ξ) = p E(ξ); log(p, q) = L(p⁻¹ q); to_ambient(p, ξ) = p hat(ξ);
  project(p, a) = P(p⁻¹ a).

with E = ``group_exp``, L = ``group_log`` and P = ``project_algebra``. So in the spatial
convention ``geodesic(p, q, w) = e^{w B} p`` with ``B = Log(q p⁻¹)``, which is eq. (16)–(17)
of the paper, and the left component of a 1-frame is ``l(t) = e^{t V} p`` (eq. 15).

**k-frames of any order** (issue 13). The data at a knot are the point p, the velocity ξ
(ṡ = hat(ξ) s, body s hat(ξ)) and the time derivatives ξ', ξ'', ..., ξ^(K−1) of the velocity
(angular acceleration, angular jerk, ... on SO3). The component is l(dt) = E(A(dt)) p (body:
p E(A(dt))) with A(t) = Σ_{n=1}^{K} a_n t^n in the Lie algebra chosen so that the velocity of l
has exactly those derivatives at dt = 0. The velocity of E(A) p is ξ = dexp_A(Ȧ) (spatial;
body: dexp_{−A}(Ȧ)), so Ȧ = dexp_A⁻¹(ξ) = Σ_j (B_j / j!) ad_A^j ξ (Bernoulli numbers B_0 = 1,
B_1 = −1/2, B_2 = 1/6, B_4 = −1/30, ...; body: ad_{−A}, so the one odd term B_1 changes sign).
Comparing powers of t with ξ(t) = Σ_q w_q t^q, w_q = ξ^(q)(0)/q!, gives the recurrence

    (n + 1) a_{n+1} = Σ_{j=0}^{n} (B_j / j!) T_j[n],   T_0[n] = w_n,
    T_j[n] = Σ_{i=1}^{n} [a_i, T_{j−1}[n − i]]         (the t^n coefficient of ad_A^j ξ),

each a_{n+1} needing only a_1..a_n (:meth:`MatrixLieGroup.magnus_coefficients`). So a_1 = ξ,
a_2 = ξ'/2, a_3 = (ξ'' − ½[ξ, ξ'])/6, ... The engine passes the frame with zeros up to order
m (``full_jet_component``), so that, as in R^d (Theorem 3.1), the velocity's derivatives of
orders k..m−1 vanish at the knot; a 1-frame is the geodesic E(dt ξ) p (eq. 15) whatever m is.

Matrix products use ``precision="highest"`` so that float32 results do not depend on the
accelerator's default (TF32 on recent GPUs).
"""

from __future__ import annotations

import abc
import dataclasses
import functools
import math
from fractions import Fraction
from typing import ClassVar

import jax
import jax.numpy as jnp

from .._numerics import safe_norm
from ._base import Array, Manifold

__all__ = ["MatrixLieGroup", "matmul", "nearest_rotation", "rotation_error"]

_CONVENTIONS = ("spatial", "body")


def matmul(a: Array, b: Array) -> Array:
    """``a @ b`` at full float32 precision on every backend (no TF32)."""
    return jnp.matmul(a, b, precision="highest")


def nearest_rotation(r: Array) -> Array:
    """The rotation matrix nearest to a square r in the Frobenius norm (the orthogonal polar
    factor, by SVD, with the sign of the last singular direction fixed so that det = +1)."""
    u, _, vt = jnp.linalg.svd(r)
    flip = jnp.where(jnp.linalg.det(matmul(u, vt)) < 0, -1.0, 1.0).astype(r.dtype)
    u = u.at[..., :, -1].multiply(flip[..., None])
    return matmul(u, vt)


def rotation_error(r: Array) -> Array:
    """‖rᵀ r − I‖_F + |det r − 1| for a square matrix r (0 exactly on SO(d))."""
    eye = jnp.eye(r.shape[-1], dtype=r.dtype)
    gram = matmul(r.T, r) - eye
    return safe_norm(gram.ravel()) + jnp.abs(jnp.linalg.det(r) - 1.0)


@dataclasses.dataclass(frozen=True)
class MatrixLieGroup(Manifold):
    """Abstract matrix Lie group G with Lie-algebra coordinates ξ as tangent coordinates.

    Attributes:
      convention: ``"spatial"`` (default; ṡ = hat(ξ) s, as in the paper, eq. 15) or
        ``"body"`` (ṡ = s hat(ξ)). Keyword-only.

    Subclasses implement the group operations below on single points in their point
    representation (a matrix, or a unit quaternion for ``SO3(representation="quaternion")``).
    """

    convention: str = dataclasses.field(default="spatial", kw_only=True)

    #: Frames of any order k (<= m) are accepted; see :meth:`component`.
    max_order: ClassVar[int] = 10**9
    #: The component of a k-frame (k >= 2) is chosen with the velocity's derivatives of orders
    #: k..m−1 zero at the knot, so the engine passes the frame extended with zeros to order m.
    full_jet_component: ClassVar[bool] = True

    def __post_init__(self):
        if self.convention not in _CONVENTIONS:
            raise ValueError(
                f"{type(self).__name__}: `convention` must be 'spatial' or 'body'; "
                f"got {self.convention!r}"
            )

    # --- the group (supplied by subclasses) ------------------------------------------------
    @abc.abstractmethod
    def hat(self, xi: Array) -> Array:
        """Lie-algebra matrix of coordinates ξ, shape ``tangent_shape -> (n, n)``."""

    @abc.abstractmethod
    def vee(self, x: Array) -> Array:
        """Coordinates of a Lie-algebra matrix (inverse of :meth:`hat`), ``(n, n) -> (dim,)``."""

    @abc.abstractmethod
    def group_exp(self, xi: Array) -> Array:
        """exp(hat(ξ)) as a point (the group exponential at the identity)."""

    @abc.abstractmethod
    def group_log(self, g: Array) -> Array:
        """Principal logarithm of a point g, as coordinates ξ with ``group_exp(ξ) = g``."""

    @abc.abstractmethod
    def compose(self, a: Array, b: Array) -> Array:
        """The product a·b (bilinear, so it also multiplies ambient tangent vectors)."""

    @abc.abstractmethod
    def inverse(self, g: Array) -> Array:
        """g⁻¹."""

    @abc.abstractmethod
    def identity(self, dtype=None) -> Array:
        """The identity element as a point."""

    @abc.abstractmethod
    def project_algebra(self, a: Array) -> Array:
        """Coordinates ξ of the orthogonal projection of an ambient vector a at the identity
        onto the Lie algebra (``project_algebra(algebra_to_ambient(ξ)) = ξ``)."""

    def algebra_to_ambient(self, xi: Array) -> Array:
        """The ambient vector of ξ at the identity (``hat(ξ)`` for matrix points)."""
        return self.hat(xi)

    # --- the Manifold interface, in the chosen convention ------------------------------------
    @property
    def _spatial(self) -> bool:
        return self.convention == "spatial"

    def _act(self, g: Array, p: Array) -> Array:
        """g·p (spatial) or p·g (body): the translation by a group or algebra element."""
        return self.compose(g, p) if self._spatial else self.compose(p, g)

    def _relative(self, p: Array, q: Array) -> Array:
        """q p⁻¹ (spatial) or p⁻¹ q (body)."""
        if self._spatial:
            return self.compose(q, self.inverse(p))
        return self.compose(self.inverse(p), q)

    def exp(self, p, v):
        """exp(p, ξ) = E(ξ) p (spatial) or p E(ξ) (body): the geodesic of the bi-invariant
        metric (a one-parameter subgroup translate) through p with velocity ξ, at time 1."""
        return self._act(self.group_exp(v), p)

    def log(self, p, q):
        """log(p, q) = L(q p⁻¹) (spatial, the B of eq. 17) or L(p⁻¹ q) (body), principal."""
        return self.group_log(self._relative(p, q))

    def to_ambient(self, p, v):
        """ṡ = hat(ξ) p (spatial) or p hat(ξ) (body), in the point representation."""
        return self._act(self.algebra_to_ambient(v), p)

    def project(self, p, a):
        """Coordinates ξ of the tangent-space projection of an ambient a at p: P(a p⁻¹)
        (spatial) or P(p⁻¹ a) (body). ``project(p, to_ambient(p, ξ)) = ξ``."""
        if self._spatial:
            return self.project_algebra(self.compose(a, self.inverse(p)))
        return self.project_algebra(self.compose(self.inverse(p), a))

    def component(self, p, derivatives, dt):
        """Left/right component of a K-frame (eq. 15 for K = 1; the module docstring).

        ``E(A(dt)) p`` (body: ``p E(A(dt))``) with A of degree K whose velocity ξ (= ṡ s⁻¹,
        body s⁻¹ ṡ) has ξ^(q)(0) = ``derivatives[q]`` for q < K. K = 1: ``exp(p, dt ξ)``;
        K = 2: A = dt ξ + dt² ξ' / 2.

        Args:
          p: the knot point, ``point_shape``.
          derivatives: ``(ξ, ξ', ..., ξ^(K−1))``, each of ``tangent_shape``.
          dt: real time since the knot (scalar; negative for the right component).
        """
        return self.exp(p, self.algebra_argument(derivatives, dt))

    def component_jet(self, p, derivatives, dt, order):
        """For a 1-frame, the one-parameter subgroup translate l(dt) = E(dt ξ) p (body:
        p E(dt ξ)) and its derivatives d^n l/dt^n = Ξ^n l (body: l Ξ^n), with
        Ξ = ``algebra_to_ambient(ξ)`` (hat(ξ) for matrix points, (0, ξ/2) for quaternions) and
        the products by ``compose``: E(dt ξ) commutes with Ξ, so each derivative is
        :meth:`to_ambient` with ξ of the one before (``compose`` is bilinear). ``None`` for
        k >= 2 (A(dt) is not a line in the algebra)."""
        if len(derivatives) != 1:
            return None
        out = [self.component(p, derivatives, dt)]
        for _ in range(order):
            out.append(self.to_ambient(out[-1], derivatives[0]))
        return out

    def from_normal_coordinates(self, a):
        """Frame data (ξ, ξ', ξ'') from the derivatives (ċ, c̈, c⃛) at the knot of the log
        coordinates c(t) of s(t) = E(c(t)) p (body: p E(c(t))). The velocity is
        ξ = dexp_c(ċ) = ċ + ½[c, ċ] + ⅙[c, [c, ċ]] + ... (body: dexp_{−c}, the odd terms change
        sign); at c = 0 this gives ξ = ċ, ξ' = c̈ ([ċ, ċ] = 0) and ξ'' = c⃛ + ½[ċ, c̈]
        (body: − ½). One point."""
        if len(a) > 3:
            raise ValueError(f"{type(self).__name__}.from_normal_coordinates: orders up to 3")
        if len(a) < 3:
            return tuple(a)
        sign = 0.5 if self._spatial else -0.5
        return (a[0], a[1], a[2] + sign * self.bracket(a[0], a[1]))

    def bracket(self, x: Array, y: Array) -> Array:
        """The Lie bracket [x, y] = vee(hat(x) hat(y) − hat(y) hat(x)) of one pair of algebra
        coordinates."""
        a, b = self.hat(x), self.hat(y)
        return self.vee(matmul(a, b) - matmul(b, a))

    def magnus_coefficients(self, derivatives):
        """[a_1, ..., a_K] with A(t) = Σ_n a_n t^n the algebra curve of :meth:`component`.

        ``derivatives`` = (ξ, ξ', ..., ξ^(K−1)) as arrays (one point) or tuples of columns
        (groups with column-native components: SO3, SE3 define ``bracket_columns``); the
        recurrence of the module docstring, with static loops (O(K³) brackets)."""
        columns = isinstance(derivatives[0], tuple)
        br = self.bracket_columns if columns else self.bracket
        tmap = jax.tree.map
        K = len(derivatives)
        w = [tmap(lambda x, q=q: x / math.factorial(q), d) for q, d in enumerate(derivatives)]
        sign = 1.0 if self._spatial else -1.0  # B_1 = −1/2; body: ad_{−A} flips it
        a = []  # a[i] = a_{i+1}
        # T[j][n]: the t^n coefficient of ad_A^j ξ; None where it is zero by construction:
        # [a_1, T_0[0]] = [ξ, ξ] = 0, and every term built on a zero.
        T = [[w[n] for n in range(K)]]
        for n in range(K):
            for j in range(1, n + 1):
                if len(T) == j:
                    T.append([None] * K)
                terms = [
                    br(a[i - 1], T[j - 1][n - i])
                    for i in range(1, n + 1)
                    if T[j - 1][n - i] is not None and not (j == 1 and i == 1 and n == 1)
                ]
                if terms:
                    T[j][n] = functools.reduce(lambda x, y: tmap(jnp.add, x, y), terms)
            total = w[n]
            for j in range(1, n + 1):
                c = _BERNOULLI[j] / math.factorial(j) * (sign if j == 1 else 1.0)
                if c and T[j][n] is not None:
                    total = tmap(lambda x, y, c=c: x + c * y, total, T[j][n])
            a.append(tmap(lambda x, n=n: x / (n + 1), total))
        return a

    def algebra_argument(self, derivatives, dt):
        """A(dt) = Σ_n a_n dt^n (:meth:`magnus_coefficients`); dt ξ for a 1-frame.

        ``derivatives`` holds arrays (one point) or tuples of columns (the batched layout);
        ``dt`` broadcasts against them."""
        if len(derivatives) == 1:
            return jax.tree.map(lambda v: dt * v, derivatives[0])
        a = self.magnus_coefficients(derivatives)
        out = a[-1]
        for an in reversed(a[:-1]):  # Horner: ((a_K dt + a_{K−1}) dt + ...) dt
            out = jax.tree.map(lambda x, y: x * dt + y, out, an)
        return jax.tree.map(lambda x: x * dt, out)


def _bernoulli(n: int) -> list[float]:
    """B_0..B_n with B_1 = −1/2 (Σ_{k<=j} C(j+1, k) B_k = 0), exactly, then rounded."""
    b = [Fraction(1)]
    for j in range(1, n + 1):
        b.append(-sum(math.comb(j + 1, k) * b[k] for k in range(j)) / (j + 1))
    return [float(x) for x in b]


_BERNOULLI = _bernoulli(40)
