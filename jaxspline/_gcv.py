"""Generalised cross-validation (GCV) of a smoothing weight, on block tridiagonal normal
equations (the automatic λ of :func:`~jaxspline.fit`; Craven & Wahba 1979).

A penalised least-squares problem F(x) = D(x) + λ P(x), with D a mean of squared residuals and
P a penalty, is modelled around a point x₀ by its second-order expansion

    D(x₀ + δ) ≈ D₀ + g_Dᵀ δ + ½ δᵀ A δ,    P(x₀ + δ) ≈ P₀ + g_Pᵀ δ + ½ δᵀ B δ.

For each λ the model's minimiser is δ(λ) = −(A + λB)⁻¹ (g_D + λ g_P), its residual mean square
RSS(λ) = D₀ + g_Dᵀ δ + ½ δᵀ A δ, and its degrees of freedom dof(λ) = tr((A + λB)⁻¹ A), the trace
of the influence matrix J (JᵀWJ + λB/2)⁻¹ JᵀW of the Gauss–Newton problem (A = 2JᵀWJ/Σw). GCV
chooses the λ minimising

    GCV(λ) = RSS(λ) / (1 − dof(λ)/N)²,

N the number of scalar residuals. When D is a sum of squares of residuals affine in x and P is
quadratic (a Euclidean spline: linear in its frames, with an energy quadratic in them) the model
is exact; on manifolds it is the expansion at x₀.

Structure. The unknowns are grouped per knot (b of them each) and each spline segment depends
on the frames at its two ends, so A and B are block tridiagonal: ``diag`` (n, b, b) holds the
blocks (i, i) and ``lower`` (n − 1, b, b) the blocks (i + 1, i). The block Cholesky
factorisation, the solves and the blocks of the inverse on the tridiagonal (the recursion of
Takahashi, Fagan & Chin 1973, which is all the trace needs) cost O(n b³) per λ, so the choice
is linear in the number of knots. Everything here is numpy, vectorised over a grid of λ.
"""

from __future__ import annotations

import numpy as np

#: Grid of the first search, in decades around the scale λ₀ = tr A / tr B (where the two
#: curvatures balance), 4 points per decade; the second search refines around the best point.
COARSE_DECADES = (-14.0, 6.0)
POINTS_PER_DECADE = 4
REFINE_POINTS = 17
#: Ridge added to A + λB, relative to the mean diagonal of A: keeps the factorisation defined
#: where a direction moves nothing (a tangent's normal component on a sphere, a segment without
#: samples); such a direction contributes nothing to RSS or dof.
RIDGE = 1e-12


def _cholesky(diag, lower):
    """M = L Lᵀ with L block lower bidiagonal: blocks C_i (i, i) and E_i (i + 1, i).

    ``diag`` (L, n, b, b), ``lower`` (L, n − 1, b, b), L independent problems (a λ each).
    Returns (C, E, G, ok) with G_i = C_i⁻¹ and ok (L,) False where M is not positive definite
    (its factors are then meaningless)."""
    n = diag.shape[1]
    chol, ginv, low = [], [], []
    ok = np.ones(diag.shape[0], bool)
    eye = np.eye(diag.shape[-1])
    schur = diag[:, 0]
    for i in range(n):
        definite = np.linalg.eigvalsh(schur)[:, 0] > 0
        ok &= definite
        schur = np.where(definite[:, None, None], schur, eye)
        c = np.linalg.cholesky(schur)
        g = np.linalg.inv(c)
        chol.append(c)
        ginv.append(g)
        if i + 1 < n:
            e = lower[:, i] @ np.swapaxes(g, -1, -2)  # E_i = M_{i+1,i} C_i⁻ᵀ
            low.append(e)
            schur = diag[:, i + 1] - e @ np.swapaxes(e, -1, -2)
    stack = lambda xs: np.stack(xs, axis=1)  # noqa: E731
    return stack(chol), (stack(low) if low else diag[:, :0]), stack(ginv), ok


def _solve(factor, rhs):
    """M⁻¹ rhs for M = L Lᵀ (:func:`_cholesky`); ``rhs`` (L, n, b)."""
    _, low, ginv, _ = factor
    n = rhs.shape[1]
    y = [ginv[:, 0] @ rhs[:, 0, :, None]]
    for i in range(1, n):
        y.append(ginv[:, i] @ (rhs[:, i, :, None] - low[:, i - 1] @ y[-1]))
    x = [None] * n
    x[n - 1] = np.swapaxes(ginv[:, n - 1], -1, -2) @ y[n - 1]
    for i in range(n - 2, -1, -1):
        x[i] = np.swapaxes(ginv[:, i], -1, -2) @ (y[i] - np.swapaxes(low[:, i], -1, -2) @ x[i + 1])
    return np.stack(x, axis=1)[..., 0]


def _inverse_tridiagonal(factor):
    """The blocks of M⁻¹ on the tridiagonal: (Z_ii (L, n, b, b), Z_{i,i+1} (L, n − 1, b, b)).

    With Lᵀ Z = L⁻¹ (lower triangular, diagonal blocks G_i): Z_{n−1,n−1} = G_{n−1}ᵀ G_{n−1},
    Z_{i,i+1} = −G_iᵀ E_iᵀ Z_{i+1,i+1} and Z_ii = G_iᵀ (G_i − E_iᵀ Z_{i+1,i})."""
    _, low, ginv, _ = factor
    n = ginv.shape[1]
    t = lambda x: np.swapaxes(x, -1, -2)  # noqa: E731
    zd = [None] * n
    zu = [None] * (n - 1)
    zd[n - 1] = t(ginv[:, n - 1]) @ ginv[:, n - 1]
    for i in range(n - 2, -1, -1):
        zu[i] = -t(ginv[:, i]) @ t(low[:, i]) @ zd[i + 1]
        zd[i] = t(ginv[:, i]) @ (ginv[:, i] - t(low[:, i]) @ t(zu[i]))
    return np.stack(zd, axis=1), (np.stack(zu, axis=1) if zu else ginv[:, :0])


def gcv_scores(lams, d0, g_d, a_diag, a_lower, g_p, b_diag, b_lower, num_residuals):
    """GCV(λ), RSS(λ) and dof(λ) of the module docstring for each λ in ``lams`` (L,).

    ``g_d``, ``g_p`` (n, b); ``a_*``, ``b_*`` the blocks of A and B; ``d0`` = D(x₀). GCV is
    +inf where A + λB is not positive definite (the model has no minimiser there)."""
    lams = np.asarray(lams, np.float64)
    ridge = RIDGE * max(float(np.mean(np.trace(a_diag, axis1=-2, axis2=-1))), 1e-300)
    eye = np.eye(a_diag.shape[-1])
    lam = lams[:, None, None, None]
    diag = a_diag[None] + lam * b_diag[None] + ridge * eye
    lower = a_lower[None] + lam * b_lower[None]
    factor = _cholesky(diag, lower)
    rhs = -(g_d[None] + lams[:, None, None] * g_p[None])
    delta = _solve(factor, rhs)
    a_delta = np.einsum("nij,lnj->lni", a_diag, delta)
    a_delta[:, 1:] += np.einsum("nij,lnj->lni", a_lower, delta[:, :-1])
    a_delta[:, :-1] += np.einsum("nji,lnj->lni", a_lower, delta[:, 1:])
    rss = d0 + np.einsum("ni,lni->l", g_d, delta) + 0.5 * np.einsum("lni,lni->l", delta, a_delta)
    zd, zu = _inverse_tridiagonal(factor)
    # tr(Z A) over the tridiagonal: Σ_i tr(Z_ii A_ii) + 2 Σ_i tr(Z_{i,i+1} A_{i+1,i}).
    dof = np.einsum("lnij,nji->l", zd, a_diag) + 2.0 * np.einsum("lnij,nji->l", zu, a_lower)
    rss = np.maximum(rss, 0.0)
    score = rss / np.maximum(1.0 - dof / num_residuals, 1e-12) ** 2
    return np.where(factor[3], score, np.inf), rss, dof


def gcv_weight(d0, g_d, a_diag, a_lower, g_p, b_diag, b_lower, num_residuals) -> float:
    """The λ >= 0 minimising GCV: a grid of :data:`POINTS_PER_DECADE` points per decade over
    :data:`COARSE_DECADES` around λ₀ = tr A / tr B, then :data:`REFINE_POINTS` points between the
    best point's neighbours. A minimum at the grid's edge returns that edge; λ₀ where A + λB is
    positive definite for no λ of the grid (and 0 where A or B vanishes)."""
    args = (d0, g_d, a_diag, a_lower, g_p, b_diag, b_lower, num_residuals)
    tr_a = float(np.trace(a_diag, axis1=-2, axis2=-1).sum())
    tr_b = float(np.trace(b_diag, axis1=-2, axis2=-1).sum())
    if not tr_b > 0 or not tr_a > 0:
        return 0.0
    scale = tr_a / tr_b
    lo, hi = COARSE_DECADES
    decades = np.linspace(lo, hi, int(round((hi - lo) * POINTS_PER_DECADE)) + 1)
    score, _, _ = gcv_scores(scale * 10.0**decades, *args)
    if not np.any(np.isfinite(score)):
        return scale
    best = int(np.nanargmin(score))
    step = decades[1] - decades[0]
    fine = np.linspace(decades[best] - step, decades[best] + step, REFINE_POINTS)
    fine = fine[(fine >= lo) & (fine <= hi)]
    score, _, _ = gcv_scores(scale * 10.0**fine, *args)
    return float(scale * 10.0 ** fine[int(np.nanargmin(score))])
