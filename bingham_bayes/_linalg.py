r"""Private linear-algebra helpers shared by the solvers and the posteriors.

Nothing here validates user input: callers pass finite, symmetric arrays of matching
shapes (checked once at the public boundary with :mod:`bingham_bayes._validate`).

Contents
--------
- :func:`min_generalized_eig`: the smallest generalized eigenpair of a symmetric pair
  ``(C, S)`` with ``S`` positive **semi**-definite, by exact elimination of the null
  space of ``S`` (the mixed LS-TLS reduction);
- :func:`min_generalized_eig_data`: the same for ``C = X'X`` from the data ``X`` by a
  QR factorisation (no Gram matrix: twice the digits when the problem is ill-scaled);
- :func:`pow2_exponent`: the power of two that brings an array's largest entry near 1;
- :func:`gleser_factor`: the upper-triangular ``E`` with ``E^-T E^-1 = S`` (Theorem 4);
- :func:`nearest_pd`: the nearest symmetric matrix (Frobenius norm) with eigenvalues at
  least a floor;
- :func:`ratio_derivatives`: value, gradient and Hessian of
  ``f(theta) = t' A t / t' S t`` with ``t = [theta; -1]`` (the B-GTLS log kernel);
- :func:`rows_ratio_derivatives`: the same for the heteroscedastic kernel
  ``-1/2 sum_i w_i (d_i't)^2 / t'S_i t``;
- :func:`damped_newton`: a Levenberg-Marquardt damped Newton maximiser.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = [
    "GenEig",
    "min_generalized_eig",
    "min_generalized_eig_data",
    "pow2_exponent",
    "gleser_factor",
    "nearest_pd",
    "extend",
    "ratio_derivatives",
    "rows_ratio_derivatives",
    "damped_newton",
    "NewtonResult",
    "cholesky_inverse",
    "weighted_gram",
    "equilibrate",
]

#: Eigenvalues of ``S`` at or below this fraction of the largest count as zero.
NULL_RTOL = 1e-10


def extend(theta: np.ndarray) -> np.ndarray:
    """Return ``t = [theta; -1]`` along the last axis, shape ``(..., m + 1)``."""
    theta = np.asarray(theta, dtype=np.float64)
    minus = -np.ones(theta.shape[:-1] + (1,))
    return np.concatenate([theta, minus], axis=-1)


@dataclass(frozen=True)
class GenEig:
    """Smallest generalized eigenpair of ``(C, S)``.

    Attributes
    ----------
    value : float
        Smallest finite generalized eigenvalue, ``min t'Ct / t'St``.
    vector : numpy.ndarray, shape (n,)
        A minimiser of unit Euclidean norm.
    next_value : float
        Second smallest finite generalized eigenvalue (``inf`` when there is none).
    rank : int
        Numerical rank of ``S``.
    last_scaled : float
        ``|t_last| / |t|`` of the minimiser in the equilibrated coordinates (a
        units-independent measure of how far the solution is from "no solution").
    """

    value: float
    vector: np.ndarray
    next_value: float
    rank: int
    last_scaled: float


def min_generalized_eig(C: np.ndarray, S: np.ndarray, *, null_rtol: float = NULL_RTOL) -> GenEig:
    r"""Minimise the generalized Rayleigh quotient :math:`t^T C t / t^T S t`.

    Parameters
    ----------
    C : numpy.ndarray, shape (n, n)
        Symmetric matrix (typically ``D'D``).
    S : numpy.ndarray, shape (n, n)
        Symmetric positive semi-definite matrix, not zero.
    null_rtol : float, optional
        Eigenvalues of ``S`` at or below ``null_rtol * max eig(S)`` count as zero.

    Returns
    -------
    GenEig
        The smallest finite eigenvalue, its eigenvector, the next eigenvalue and the
        rank of ``S``.

    Raises
    ------
    numpy.linalg.LinAlgError
        If the block of ``C`` on the null space of ``S`` is singular (the zero-variance
        columns are collinear, so the quotient is 0/0 on a subspace).

    Notes
    -----
    ``C`` and ``S`` are first equilibrated (:func:`equilibrate`), so "null" means an
    eigenvalue below ``null_rtol`` on the scale of unit noise variances, whatever the
    units of the columns. Write :math:`S = U_r \Lambda_r U_r^T` with :math:`U_0`
    spanning its null space and :math:`t = U_r a + U_0 b`. The denominator does not
    depend on :math:`b`, so the numerator is minimised over :math:`b` exactly,
    :math:`b = -C_{00}^{-1} C_{0r} a` (the least-squares part of a mixed LS-TLS
    problem), leaving the positive-definite pencil :math:`(K, \Lambda_r)` with the
    Schur complement :math:`K = C_{rr} - C_{r0} C_{00}^{-1} C_{0r}`, solved as an
    ordinary symmetric eigenproblem of :math:`\Lambda_r^{-1/2} K \Lambda_r^{-1/2}`.
    Directions in the null space of ``S`` have infinite eigenvalues and are never
    returned.
    """
    # Equilibrate first (a congruence by a diagonal matrix leaves the generalized
    # eigenvalues unchanged and maps eigenvectors by the same scaling), so that the null
    # threshold does not depend on the units of the columns: noisy columns to unit
    # variance, error-free ones (zero variance) to unit mean square of the data.
    sc = _pencil_scaling(S, np.diagonal(C))
    S = S * sc[:, None] * sc[None, :]
    C = C * sc[:, None] * sc[None, :]
    s, U = np.linalg.eigh(S)
    top = float(s[-1])
    keep = s > null_rtol * top
    r = int(keep.sum())
    Ur, U0 = U[:, keep], U[:, ~keep]
    sr = s[keep]
    Crr = Ur.T @ C @ Ur
    if r < S.shape[0]:
        C00 = U0.T @ C @ U0
        C0r = U0.T @ C @ Ur
        C00 = 0.5 * (C00 + C00.T)
        c_eig = np.linalg.eigvalsh(C00)
        if c_eig[0] <= null_rtol * max(float(np.max(np.abs(np.diag(C00)))), np.finfo(float).tiny):
            raise np.linalg.LinAlgError("C is singular on the null space of S")
        L = np.linalg.cholesky(C00)
        W = np.linalg.solve(L, C0r)  # L^-1 C0r
        K = Crr - W.T @ W
    else:
        K = Crr
    scale = 1.0 / np.sqrt(sr)
    Kt = K * scale[:, None] * scale[None, :]
    lam, Z = np.linalg.eigh(0.5 * (Kt + Kt.T))
    a = Z[:, 0] * scale
    t = Ur @ a
    if r < S.shape[0]:
        b = -np.linalg.solve(L.T, np.linalg.solve(L, C0r @ a))
        t = t + U0 @ b
    last_scaled = abs(float(t[-1])) / float(np.linalg.norm(t))
    t = sc * t
    t = t / np.linalg.norm(t)
    nxt = float(lam[1]) if lam.shape[0] > 1 else float("inf")
    return GenEig(float(lam[0]), t, nxt, r, last_scaled)


def _pencil_scaling(S: np.ndarray, ms: np.ndarray) -> np.ndarray:
    """Column scaling: ``S_jj^-1/2`` for noisy columns, ``ms_j^-1/2`` for error-free ones.

    ``ms`` is the mean square (or the diagonal of the Gram matrix) of each data column;
    columns with neither a variance nor data keep the overall scale of ``S``.
    """
    d = np.diagonal(S)
    top = float(np.max(d)) if d.size else 0.0
    top = top if top > 0 else 1.0
    noisy = d > 1e-300
    data = ~noisy & (ms > 1e-300)
    sc = np.full(d.shape, 1.0 / np.sqrt(top))
    sc[noisy] = 1.0 / np.sqrt(d[noisy])
    sc[data] = 1.0 / np.sqrt(ms[data])
    return sc


def min_generalized_eig_data(
    X: np.ndarray,
    S: np.ndarray,
    *,
    null_rtol: float = NULL_RTOL,
    dep_rtol: float = 1e-10,
    col_sq: np.ndarray | None = None,
) -> GenEig:
    r"""Smallest generalized eigenpair of :math:`(X^T X, S)` from the data ``X``.

    Parameters
    ----------
    X : numpy.ndarray, shape (N, n)
        Data (rows already multiplied by the square roots of their weights), finite and
        of moderate scale (no overflow in squares of its entries' sums).
    S : numpy.ndarray, shape (n, n)
        Symmetric positive semi-definite matrix, not zero.
    null_rtol : float, optional
        Eigenvalues of the equilibrated ``S`` at or below ``null_rtol`` times its largest
        count as zero (error-free directions).
    dep_rtol : float, optional
        The error-free block of the equilibrated data counts as rank deficient when its
        smallest singular value is at or below ``dep_rtol`` times its largest.
    col_sq : numpy.ndarray, shape (n,), optional
        Column sums of squares of ``X`` if already computed.

    Returns
    -------
    GenEig
        As :func:`min_generalized_eig`: ``value`` and ``next_value`` are the two smallest
        generalized eigenvalues of :math:`(X^T X, S)`.

    Raises
    ------
    numpy.linalg.LinAlgError
        If the data are rank deficient on the null space of ``S`` (the error-free
        columns are linearly dependent, or one of them is zero).

    Notes
    -----
    The same reduction as :func:`min_generalized_eig`, carried out on the data: the
    columns are equilibrated (noisy ones to unit noise variance, error-free ones to
    unit norm), ``S = U_r \Lambda_r U_r^T + U_0 0 U_0^T``, and one Householder QR of
    :math:`X [U_0, U_r] = Q R` gives :math:`R_{00}` (the error-free block, whose
    conditioning decides whether those columns are independent), :math:`R_{0r}` and
    :math:`R_{rr}`, the Cholesky factor of the Schur complement
    :math:`K = C_{rr} - C_{r0} C_{00}^{-1} C_{0r}` without forming it. The smallest
    right singular vector :math:`y` of :math:`R_{rr}\Lambda_r^{-1/2}` gives
    :math:`a = \Lambda_r^{-1/2} y`, :math:`b = -R_{00}^{-1} R_{0r} a` and
    :math:`t = U_r a + U_0 b`. Householder QR is column-wise backward stable, so the
    result does not depend on the units or offsets of the columns, and no square of a
    condition number enters.
    """
    N, n = X.shape
    ms = np.einsum("ij,ij->j", X, X) if col_sq is None else col_sq
    if np.any(ms[np.diagonal(S) <= 1e-300] == 0.0):
        raise np.linalg.LinAlgError("an error-free column of the data is zero")
    sc = _pencil_scaling(S, ms)
    S = S * sc[:, None] * sc[None, :]
    s, U = np.linalg.eigh(0.5 * (S + S.T))
    keep = s > null_rtol * float(s[-1])
    Ur, U0, sr = U[:, keep], U[:, ~keep], s[keep]
    n0, r = U0.shape[1], Ur.shape[1]
    # equilibrated and rotated data X diag(sc) [U0, Ur], built in Fortran order (the
    # transpose of a C-ordered product) so that LAPACK's QR needs no copy
    M = sc[:, None] * np.hstack([U0, Ur])
    Y = np.dot(M.T, X.T).T
    from scipy import linalg  # on first use: keeps the package import light

    R = np.triu(linalg.qr(Y, mode="r", overwrite_a=True, check_finite=False)[0][:n])
    if R.shape[0] < n:  # fewer rows than columns: the missing rows of R are zero
        R = np.vstack([R, np.zeros((n - R.shape[0], n))])
    R00, R0r, Rrr = R[:n0, :n0], R[:n0, n0:], R[n0:, n0:]
    if n0:
        s0 = np.linalg.svd(R00, compute_uv=False)
        if s0[-1] <= dep_rtol * s0[0]:
            raise np.linalg.LinAlgError("the data are rank deficient on the null space of S")
    Z = Rrr / np.sqrt(sr)[None, :]
    _, sv, Vt = np.linalg.svd(Z)
    a = Vt[-1] / np.sqrt(sr)
    t = Ur @ a
    if n0:
        b = -np.linalg.solve(R00, R0r @ a)  # R00 is upper triangular and well conditioned
        t = t + U0 @ b
    last_scaled = abs(float(t[-1])) / float(np.linalg.norm(t))
    t = sc * t
    t = t / np.linalg.norm(t)
    nxt = float(sv[-2]) ** 2 if r > 1 else float("inf")
    return GenEig(float(sv[-1]) ** 2, t, nxt, r, last_scaled)


def pow2_exponent(x: np.ndarray) -> int:
    """Return ``k`` with ``max |ldexp(x, k)|`` in ``[0.5, 1)`` (0 for a zero ``x``).

    ``numpy.ldexp(x, k)`` rescales exactly (no rounding, no intermediate overflow)
    unless a result under- or overflows, also for subnormal ``x``.
    """
    top = float(np.max(np.abs(x))) if np.size(x) else 0.0
    if top == 0.0 or not np.isfinite(top):
        return 0
    return -int(np.frexp(top)[1])


def weighted_gram(D: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """Return ``sum_i w_i d_i d_i'`` (``D' diag(w) D``), without a copy when ``w`` is all ones.

    Parameters
    ----------
    D : numpy.ndarray, shape (N, n)
        Rows ``d_i``.
    w : numpy.ndarray, shape (N,), optional
        Row weights; ``None`` means 1.

    Returns
    -------
    numpy.ndarray, shape (n, n)
        The symmetric weighted Gram matrix.
    """
    if w is None or np.all(w == 1.0):
        G = D.T @ D
    else:
        G = (D * w[:, None]).T @ D
    return 0.5 * (G + G.T)


def equilibrate(S: np.ndarray) -> np.ndarray:
    r"""Diagonal scaling ``c`` that gives ``diag(c) S diag(c)`` a unit diagonal.

    Parameters
    ----------
    S : numpy.ndarray, shape (..., n, n)
        Symmetric positive semi-definite matrices.

    Returns
    -------
    numpy.ndarray, shape (..., n)
        :math:`c_j = S_{jj}^{-1/2}` where :math:`S_{jj} > 10^{-300}`, else
        :math:`(\max_k S_{kk})^{-1/2}` (a zero variance keeps the overall scale).
        Null-space tests on the scaled matrix are independent of the units of the
        columns.
    """
    d = np.diagonal(S, axis1=-2, axis2=-1)
    top = np.max(d, axis=-1, keepdims=True)
    top = np.where(top > 0, top, 1.0)
    ok = d > 1e-300  # below that, 1/sqrt(d) would overflow the scaled products
    return np.where(ok, 1.0 / np.sqrt(np.where(ok, d, 1.0)), 1.0 / np.sqrt(top))


def gleser_factor(S: np.ndarray) -> np.ndarray:
    r"""Return the upper-triangular ``E`` with :math:`E^{-T} E^{-1} = S` (Theorem 4).

    Parameters
    ----------
    S : numpy.ndarray, shape (n, n)
        Symmetric positive-definite matrix.

    Returns
    -------
    numpy.ndarray, shape (n, n)
        ``E = L^{-T}`` for the Cholesky factor ``S = L L^T``; upper triangular with a
        positive diagonal.

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``S`` is not positive definite.
    """
    L = np.linalg.cholesky(S)
    n = S.shape[0]
    # E^-1 = L^T (upper); E = (L^T)^-1, computed by a triangular solve.
    return np.linalg.solve(L.T, np.eye(n))


def nearest_pd(A: np.ndarray, floor: float) -> np.ndarray:
    """Nearest symmetric matrix to ``A`` in Frobenius norm with eigenvalues >= ``floor``.

    Parameters
    ----------
    A : numpy.ndarray, shape (n, n)
        Symmetric matrix.
    floor : float
        Smallest allowed eigenvalue (``> 0`` for a positive-definite result).

    Returns
    -------
    numpy.ndarray, shape (n, n)
        ``U max(Lambda, floor) U'`` for the eigendecomposition of ``A``: the Frobenius
        projection onto ``{X = X' : X >= floor I}`` (Higham 1988, shifted).
    """
    w, U = np.linalg.eigh(0.5 * (A + A.T))
    w = np.maximum(w, floor)
    out = (U * w) @ U.T
    return 0.5 * (out + out.T)


def cholesky_inverse(P: np.ndarray) -> np.ndarray:
    """Inverse of a symmetric positive-definite matrix via Cholesky (symmetrised).

    Parameters
    ----------
    P : numpy.ndarray, shape (n, n)
        Symmetric positive-definite matrix.

    Returns
    -------
    numpy.ndarray, shape (n, n)
        ``P^-1``.

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``P`` is not positive definite.
    """
    d = np.diagonal(P)
    if not np.all(d > 0):
        raise np.linalg.LinAlgError("matrix is not positive definite (a diagonal entry <= 0)")
    # factor the equilibrated matrix (unit diagonal): the inverse does not depend on the
    # units of the coordinates, P^-1 = c (c P c)^-1 c with c = diag(P)^-1/2
    c = 1.0 / np.sqrt(d)
    L = np.linalg.cholesky(P * c[:, None] * c[None, :])
    Li = np.linalg.solve(L, np.eye(P.shape[0])) * c[None, :]
    out = Li.T @ Li
    return 0.5 * (out + out.T)


def relative_min_eig(P: np.ndarray) -> float:
    """Smallest eigenvalue of ``P`` equilibrated to a unit diagonal.

    ``-inf`` if a diagonal entry is not positive. A scale-free positive-definiteness
    measure: it does not change when a coordinate is multiplied by a constant (a change
    of units), unlike the ratio of raw eigenvalues.

    Parameters
    ----------
    P : numpy.ndarray, shape (n, n)
        Symmetric matrix.

    Returns
    -------
    float
        The smallest eigenvalue of ``c P c``, ``c = diag(P)^-1/2``; in ``(0, 1]`` for a
        positive-definite ``P``.
    """
    d = np.diagonal(P)
    if not np.all(d > 0):
        return float("-inf")
    c = 1.0 / np.sqrt(d)
    Q = P * c[:, None] * c[None, :]
    return float(np.linalg.eigvalsh(0.5 * (Q + Q.T))[0])


def ratio_derivatives(
    theta: np.ndarray, A: np.ndarray, S: np.ndarray, *, order: int = 2
) -> tuple[np.ndarray, ...]:
    r"""Value, gradient and Hessian of :math:`f(\theta) = t^T A t / t^T S t`.

    Parameters
    ----------
    theta : numpy.ndarray, shape (..., m)
        Parameter vectors; ``t = [theta; -1]``.
    A : numpy.ndarray, shape (m + 1, m + 1) or (..., m + 1, m + 1)
        Symmetric numerator matrix (``Omega``); broadcasts against ``theta``.
    S : numpy.ndarray, shape (m + 1, m + 1) or (..., m + 1, m + 1)
        Symmetric denominator matrix (``Sigma``); ``t'St > 0`` is assumed.
    order : {0, 1, 2}, optional
        Highest derivative returned.

    Returns
    -------
    tuple of numpy.ndarray
        ``f`` of shape ``(...)``, then (``order >= 1``) the gradient ``(..., m)``,
        then (``order == 2``) the Hessian ``(..., m, m)``.

    Notes
    -----
    With :math:`a = t^T A t`, :math:`b = t^T S t`, :math:`g_A = A_{11}\theta - a_{12}`,
    :math:`g_S = S_{11}\theta - s_{12}` (so that :math:`\nabla a = 2 g_A`):

    .. math::

        \nabla f = \frac{2 g_A}{b} - \frac{2 a g_S}{b^2}, \qquad
        \nabla^2 f = \frac{2 A_{11}}{b}
          - \frac{4 (g_A g_S^T + g_S g_A^T)}{b^2}
          + \frac{8 a\, g_S g_S^T}{b^3} - \frac{2 a S_{11}}{b^2}.

    This is eq. (4.40c) of the thesis with its :math:`\gamma^T - \gamma` read as
    :math:`\gamma + \gamma^T` (:math:`\gamma(A, S, \theta) = g_A g_S^T`,
    :math:`\alpha(A, \theta) = a`); it is the Hessian of :math:`f`, so the Laplace
    precision is :math:`-\nabla^2 f`.
    """
    t = extend(theta)
    # f is homogeneous of degree -1 in S: rescale S by a power of two (exact) so that b,
    # b^2 and b^3 neither under- nor overflow whatever the units of the variances
    k = pow2_exponent(S)
    S = np.ldexp(S, k)
    # and of degree 0 in t: each t is divided by a power of two near its largest entry,
    # so that a and b do not overflow at huge theta (the gradient then carries 1/kappa,
    # the Hessian 1/kappa^2)
    kt = -np.frexp(np.max(np.abs(t), axis=-1))[1]
    t = np.ldexp(t, kt[..., None])
    At = np.einsum("...ij,...j->...i", A, t)
    St = np.einsum("...ij,...j->...i", S, t)
    a = np.einsum("...i,...i->...", t, At)
    b = np.einsum("...i,...i->...", t, St)
    f = np.ldexp(a / b, k)
    if order == 0:
        return (f,)
    gA = At[..., :-1]
    gS = St[..., :-1]
    grad = np.ldexp(2.0 * gA / b[..., None] - 2.0 * (a / b**2)[..., None] * gS, k)
    grad = np.ldexp(grad, kt[..., None])
    if order == 1:
        return f, grad
    A11 = A[..., :-1, :-1]
    S11 = S[..., :-1, :-1]
    b_ = b[..., None, None]
    a_ = a[..., None, None]
    cross = gA[..., :, None] * gS[..., None, :]
    hess = (
        2.0 * A11 / b_
        - 4.0 * (cross + np.swapaxes(cross, -1, -2)) / b_**2
        + 8.0 * a_ * gS[..., :, None] * gS[..., None, :] / b_**3
        - 2.0 * a_ * S11 / b_**2
    )
    return f, grad, np.ldexp(np.ldexp(hess, k), 2 * kt[..., None, None])


def rows_ratio_derivatives(
    theta: np.ndarray, D: np.ndarray, S: np.ndarray, w: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray]:
    r"""Value, gradient, Hessian of :math:`F = -\tfrac12 \sum_i w_i r_i^2 / s_i`.

    Parameters
    ----------
    theta : numpy.ndarray, shape (m,)
        Parameters; :math:`t = [\theta; -1]`, :math:`r_i = d_i^T t`,
        :math:`s_i = t^T S_i t`.
    D : numpy.ndarray, shape (N, m + 1)
        Data.
    S : numpy.ndarray, shape (N, m + 1, m + 1)
        Per-row covariances.
    w : numpy.ndarray, shape (N,)
        Row weights.

    Returns
    -------
    tuple
        ``(F, grad, hess)`` with shapes ``()``, ``(m,)``, ``(m, m)``.

    Notes
    -----
    Each term is :func:`ratio_derivatives` with the rank-one
    numerator :math:`A_i = -\tfrac12 d_i d_i^T`; with :math:`x_i = d_{i,1:m}` and
    :math:`g_i = (S_i t)_{1:m}`:

    .. math::

        \nabla F = \sum_i w_i\Big(-\frac{r_i x_i}{s_i} + \frac{r_i^2 g_i}{s_i^2}\Big),
        \quad
        \nabla^2 F = \sum_i w_i\Big(-\frac{x_i x_i^T}{s_i}
          + \frac{2 r_i (x_i g_i^T + g_i x_i^T)}{s_i^2}
          - \frac{4 r_i^2 g_i g_i^T}{s_i^3} + \frac{r_i^2 S_{i,11}}{s_i^2}\Big).
    """
    t = extend(theta)
    r = D @ t
    St = np.einsum("nij,j->ni", S, t)
    s = St @ t
    X = D[:, :-1]
    g = St[:, :-1]
    F = -0.5 * float(np.sum(w * r * r / s))
    grad = -(w * r / s) @ X + (w * r * r / s**2) @ g
    c2 = w * 2.0 * r / s**2
    cross = (X * c2[:, None]).T @ g
    hess = (
        -(X * (w / s)[:, None]).T @ X
        + cross
        + cross.T
        - 4.0 * (g * (w * r * r / s**3)[:, None]).T @ g
        + np.einsum("n,nij->ij", w * r * r / s**2, S[:, :-1, :-1])
    )
    return F, grad, 0.5 * (hess + hess.T)


@dataclass(frozen=True)
class NewtonResult:
    """Outcome of :func:`damped_newton`.

    Attributes
    ----------
    x : numpy.ndarray, shape (m,)
        The maximiser found.
    value : float
        Objective at ``x``.
    grad : numpy.ndarray, shape (m,)
        Gradient at ``x``.
    hess : numpy.ndarray, shape (m, m)
        Hessian at ``x``.
    iterations : int
        Newton iterations taken.
    converged : bool
        Whether the stopping rule was met before ``maxiter``.
    """

    x: np.ndarray
    value: float
    grad: np.ndarray
    hess: np.ndarray
    iterations: int
    converged: bool


def damped_newton(
    fun: Callable[[np.ndarray], tuple[float, np.ndarray, np.ndarray]],
    x0: np.ndarray,
    *,
    damping0: float = 1e-10,
    damping_bounds: tuple[float, float] = (1e-10, 1e10),
    iota: float = 2.0,
    xtol: float = 1e-12,
    gtol: float = 1e-24,
    maxiter: int = 500,
) -> NewtonResult:
    r"""Maximise a smooth function by Levenberg-Marquardt damped Newton steps.

    Parameters
    ----------
    fun : callable
        ``fun(x) -> (value, grad, hess)`` with ``x`` of shape ``(m,)``.
    x0 : numpy.ndarray, shape (m,)
        Starting point.
    damping0 : float, optional
        Initial damping :math:`\lambda_0` (thesis Sec. 6.2: ``1e-10``).
    damping_bounds : tuple of float, optional
        Range of the damping (thesis Sec. 6.2: ``[1e-10, 1e10]``).
    iota : float, optional
        Factor by which the damping grows after a rejected step and shrinks after an
        accepted one (thesis Sec. 6.2: 2).
    xtol : float, optional
        Stop when every ``|step_j| <= xtol * (|x_j| + |H_jj|^(-1/2))`` at a point where
        ``-H`` is positive definite (a saddle point stops too, as not converged).
    gtol : float, optional
        Stop when the Newton decrement ``g' (-H)^-1 g`` is below ``gtol`` times
        ``1 + |value|`` at a point where ``-H`` is positive definite, or when it has
        been at round-off level (``100 eps (1 + |value|)``) three times in a row.
    maxiter : int, optional
        Largest number of accepted or rejected trial steps.

    Returns
    -------
    NewtonResult
        The maximiser, its value, gradient and Hessian and convergence information.

    Notes
    -----
    A trial step solves :math:`(-H + \lambda\,\mathrm{diag}|H_{jj}|)\,\delta = g`
    (Marquardt's scaling, so the iteration does not depend on the units of ``x``); it is
    accepted when the objective does not decrease. A non-positive-definite damped matrix counts as a
    rejection, so far from the optimum the method falls back to short gradient steps.
    Steps that lower the objective by no more than its round-off are accepted, so the
    iteration ends on the step-size or decrement tests rather than stalling.
    """
    lo, hi = damping_bounds
    lam = float(np.clip(damping0, lo, hi))
    x = np.array(x0, dtype=np.float64)
    val, g, H = fun(x)
    eps = np.finfo(float).eps
    converged = False
    flat = 0  # consecutive concave iterations whose decrement is at round-off level
    it = 0
    for it in range(1, maxiter + 1):  # noqa: B007 (it is reported)
        negH = -0.5 * (H + H.T)
        # Marquardt scaling: damping proportional to |diag H| (invariant to units of x)
        dm = np.abs(np.diag(negH))
        top = float(dm.max()) if dm.size else 0.0
        dm = np.maximum(dm, 1e-12 * top) if top > 0 else np.ones_like(dm)
        concave = True
        try:
            Lc = np.linalg.cholesky(negH)
            dec = float(g @ np.linalg.solve(Lc.T, np.linalg.solve(Lc, g)))
            if dec <= gtol * (1.0 + abs(val)):
                converged = True
                break
            flat = flat + 1 if dec <= 100 * eps * (1.0 + abs(val)) else 0
            if flat >= 3:
                converged = True
                break
        except np.linalg.LinAlgError:
            concave = False
            flat = 0
        try:
            Lc = np.linalg.cholesky(negH + lam * np.diag(dm))
        except np.linalg.LinAlgError:
            if lam >= hi:
                break
            lam = min(lam * iota, hi)
            continue
        step = np.linalg.solve(Lc.T, np.linalg.solve(Lc, g))
        # negligible against both |x_j| and the curvature scale 1/sqrt(|H_jj|)
        if np.all(np.abs(step) <= xtol * (np.abs(x) + 1.0 / np.sqrt(dm))):
            converged = concave  # the optimum if concave, else a stationary saddle
            break
        x_new = x + step
        val_new, g_new, H_new = fun(x_new)
        # accept non-decreasing steps, allowing for round-off in the objective
        if np.isfinite(val_new) and val_new >= val - 8 * eps * abs(val):
            x, val, g, H = x_new, val_new, g_new, H_new
            lam = max(lam / iota, lo)
        else:
            if lam >= hi:
                break
            lam = min(lam * iota, hi)
    return NewtonResult(x, float(val), g, H, it, converged)


def rows_least_squares(
    x0: np.ndarray,
    D: np.ndarray,
    S: np.ndarray,
    w: np.ndarray,
    *,
    prior_root: np.ndarray | None = None,
    prior_mean: np.ndarray | None = None,
) -> tuple[np.ndarray, bool]:
    r"""Minimise :math:`\tfrac12\sum_i w_i (d_i^T t)^2 / t^T S_i t` by MINPACK's LM.

    The objective (plus a Normal prior) is a sum of squares; MINPACK's Levenberg-Marquardt
    works on its residuals.

    Parameters
    ----------
    x0 : numpy.ndarray, shape (m,)
        Starting point.
    D, S, w : numpy.ndarray
        Rows (N, n), their covariances (N, n, n) and weights (N,).
    prior_root, prior_mean : numpy.ndarray, optional
        ``L'`` with ``L L' = P`` the prior precision, and the prior mean: extra residuals
        :math:`L^T(\theta - \mu)`.

    Returns
    -------
    x : numpy.ndarray, shape (m,)
        The minimiser found.
    converged : bool
        Whether MINPACK met one of its tolerances.

    Notes
    -----
    The residuals :math:`\rho_i = \sqrt{w_i}\, d_i^T t / \sqrt{t^T S_i t}` of rows with a
    near-zero covariance are huge away from their hyperplane: the Hessian of the sum then
    has a condition number near the ratio of the variances (1e30 for one near-exact row),
    and a Newton step formed from it cannot see the valley along the exact row's
    constraint. MINPACK works on the Jacobian of the residuals by QR with column pivoting,
    so the heavy rows act as constraints and the rest are fitted along them.
    """
    from scipy import optimize  # only here: the Newton path needs no scipy.optimize

    sw = np.sqrt(w)
    X = D[:, :-1]

    def res(th):
        t = extend(th)
        St = np.einsum("nij,j->ni", S, t)
        out = sw * (D @ t) / np.sqrt(St @ t)
        if prior_root is not None:
            out = np.concatenate([out, prior_root @ (th - prior_mean)])
        return out

    def jac(th):
        t = extend(th)
        r = D @ t
        St = np.einsum("nij,j->ni", S, t)
        s = St @ t
        J = sw[:, None] * (X / np.sqrt(s)[:, None] - (r / s**1.5)[:, None] * St[:, :-1])
        if prior_root is not None:
            J = np.vstack([J, prior_root])
        return J

    if D.shape[0] + (0 if prior_root is None else prior_root.shape[0]) < x0.shape[0]:
        return x0, False  # MINPACK needs at least as many residuals as unknowns
    out = optimize.least_squares(
        res, x0, jac=jac, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000
    )
    return out.x, bool(out.status > 0)


#: A flat-prior heteroscedastic MAP whose value is within this (relative) of the
#: kernel's limit at infinity has no finite mode that double precision can tell apart.
INFINITE_MODE_RTOL = 1e-8


def rows_limit_at_infinity(
    u: np.ndarray, D: np.ndarray, S: np.ndarray, w: np.ndarray
) -> float:
    r"""Limit of the heteroscedastic GTLS log kernel at infinity along ``u``.

    The kernel :math:`-\tfrac12\sum_i w_i (d_i^T t)^2 / t^T S_i t` at
    :math:`\theta = s u`, :math:`s \to \infty`.

    Parameters
    ----------
    u : numpy.ndarray, shape (m,)
        Direction (any non-zero scale).
    D, S, w : numpy.ndarray
        Rows (N, n), covariances (N, n, n), weights (N,).

    Returns
    -------
    float
        :math:`-\tfrac12\sum_i w_i (x_i^T u)^2 / u^T S_{i,xx} u` (the fit of the
        hyperplane that contains the output axis); ``-inf`` where a row has
        :math:`u^T S_{i,xx} u = 0` but :math:`x_i^T u \ne 0`.
    """
    u = np.asarray(u, dtype=np.float64)
    u = u / np.max(np.abs(u))
    r = D[:, :-1] @ u
    s = np.einsum("i,nij,j->n", u, S[:, :-1, :-1], u)
    live = w > 0
    r, s, ww = r[live], s[live], w[live]
    if np.any((s <= 0) & (r != 0)):
        return float("-inf")
    ok = s > 0
    return float(-0.5 * np.sum(ww[ok] * r[ok] ** 2 / s[ok]))


def rows_infinite_mode(
    theta: np.ndarray, value: float, D: np.ndarray, S: np.ndarray, w: np.ndarray
) -> np.ndarray | None:
    """Direction in which the flat-prior kernel is as high at infinity as at ``theta``.

    Tried: the direction of ``theta`` itself and the best vertical hyperplane of the
    average covariance (smallest generalized eigenvector of the regressors' block).
    Returns that direction, or ``None`` when ``value`` beats both limits by more than
    :data:`INFINITE_MODE_RTOL` relative.
    """
    cands = []
    if np.any(theta):
        cands.append(np.asarray(theta, dtype=np.float64))
    m = D.shape[1] - 1
    X = D[:, :-1] * np.sqrt(w)[:, None]
    Sb = np.einsum("n,nij->ij", w, S[:, :-1, :-1]) / max(float(w.sum()), 1e-300)
    if np.any(Sb):
        try:
            res = min_generalized_eig(X.T @ X, Sb)
            cands.append(res.vector)
        except np.linalg.LinAlgError:
            pass
    if m == 1:
        cands = [np.ones(1)]
    for u in cands:
        lim = rows_limit_at_infinity(u, D, S, w)
        if lim >= value - INFINITE_MODE_RTOL * (1.0 + abs(value)):
            return u / np.linalg.norm(u)
    return None
