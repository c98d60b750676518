r"""The multivariate normal distribution on :math:`\mathbb R^m` and the fusion of normals.

Density with respect to Lebesgue measure on :math:`\mathbb R^m`,

.. math:: p(x) = (2\pi)^{-m/2} \det(\Sigma)^{-1/2}
          \exp\big(-\tfrac12 (x - \mu)^T \Sigma^{-1} (x - \mu)\big).

:func:`fuse` multiplies normal densities (surrogate likelihoods and a prior) into one
normal, including factors that inform only some of the parameters (thesis eqs.
4.72-4.77, in information form).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from statistics import NormalDist

import numpy as np
from numpy.typing import ArrayLike

from .. import _linalg, _validate
from . import _interface

__all__ = ["Normal", "fuse"]

_LOG_2PI = math.log(2.0 * math.pi)


class Normal:
    r"""Multivariate normal :math:`\mathcal N(\mu, \Sigma)` on :math:`\mathbb R^m`.

    Parameters
    ----------
    mean : array_like, shape (m,)
        Mean :math:`\mu` (a scalar means m = 1).
    cov : array_like, shape (m, m)
        Symmetric positive-definite covariance :math:`\Sigma` (a scalar for m = 1).

    Attributes
    ----------
    space : str
        ``"R^m, Lebesgue measure"``.

    Raises
    ------
    ValueError
        If the shapes disagree, an entry is non-finite or ``cov`` is not symmetric
        positive definite.

    Notes
    -----
    The mode, median and mean coincide (:attr:`mean`, :attr:`mode`).

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes.distributions.normal import Normal
    >>> q = Normal([0.0, 1.0], np.diag([1.0, 4.0]))
    >>> lo, hi = q.interval(0.95)
    >>> bool(np.allclose(hi, [1.959964, 4.919928], atol=1e-6))
    True
    """

    space = "R^m, Lebesgue measure"

    def __init__(self, mean: ArrayLike, cov: ArrayLike):
        mu = _validate.as_finite_array(mean, "mean")
        if mu.ndim == 0:
            mu = mu.reshape(1)
        if mu.ndim != 1:
            raise ValueError(f"`mean` must have shape (m,); got {mu.shape}")
        m = mu.shape[0]
        C = _validate.as_finite_array(cov, "cov")
        if C.ndim == 0 and m == 1:
            C = C.reshape(1, 1)
        if C.shape != (m, m):
            raise ValueError(f"`cov` must have shape ({m}, {m}) to match `mean`; got {C.shape}")
        C = _as_pd(C, "cov")
        L = np.linalg.cholesky(C)
        self._mean = mu
        self._cov = C
        self._L = L

    @classmethod
    def from_precision(cls, mean: ArrayLike, precision: ArrayLike) -> Normal:
        r"""Build a Normal from its mean and precision matrix :math:`\Sigma^{-1}`.

        Parameters
        ----------
        mean : array_like, shape (m,)
            Mean.
        precision : array_like, shape (m, m)
            Symmetric positive-definite precision matrix.

        Returns
        -------
        Normal
            ``Normal(mean, inv(precision))``.

        Raises
        ------
        ValueError
            If ``precision`` is not symmetric positive definite.
        """
        P = _validate.as_finite_array(precision, "precision")
        if P.ndim == 0:
            P = P.reshape(1, 1)
        P = _as_pd(P, "precision")
        return cls(mean, _linalg.cholesky_inverse(P))

    # ------------------------------------------------------------------ parameters
    @property
    def dim(self) -> int:
        """Dimension ``m``."""
        return self._mean.shape[0]

    @property
    def mean(self) -> np.ndarray:
        r"""Mean :math:`\mu`, shape ``(m,)`` (also the mode and the median)."""
        return self._mean.copy()

    @property
    def mode(self) -> np.ndarray:
        """Mode of the density w.r.t. Lebesgue measure, equal to :attr:`mean`."""
        return self._mean.copy()

    @property
    def cov(self) -> np.ndarray:
        r"""Covariance :math:`\Sigma`, shape ``(m, m)``."""
        return self._cov.copy()

    @functools.cached_property
    def _precision(self) -> np.ndarray:
        return _linalg.cholesky_inverse(self._cov)

    @property
    def precision(self) -> np.ndarray:
        r"""Precision :math:`\Sigma^{-1}`, shape ``(m, m)``."""
        return self._precision.copy()

    @property
    def std(self) -> np.ndarray:
        """Marginal standard deviations, shape ``(m,)``."""
        return np.sqrt(np.diag(self._cov))

    def __repr__(self) -> str:
        return f"Normal(mean={np.array2string(self._mean)}, std={np.array2string(self.std)})"

    def marginal(self, index: ArrayLike) -> Normal:
        """Marginal distribution of the entries ``index``.

        Parameters
        ----------
        index : array_like of int, shape (k,)
            Entries to keep.

        Returns
        -------
        Normal
            ``Normal(mean[index], cov[index][:, index])``.

        Raises
        ------
        ValueError
            If an index is out of range or repeated.
        """
        idx = _as_index(index, self.dim, "index")
        return Normal(self._mean[idx], self._cov[np.ix_(idx, idx)])

    # ------------------------------------------------------------------ density
    @functools.cached_property
    def _log_det(self) -> float:
        return 2.0 * float(np.sum(np.log(np.diag(self._L))))

    def log_normalizer(self) -> float:
        r"""Log normalising constant of the kernel.

        The kernel is :math:`\exp(-\tfrac12 (x-\mu)^T\Sigma^{-1}(x-\mu))`.

        Returns
        -------
        float
            :math:`\tfrac12 (m \log 2\pi + \log\det\Sigma)` (Lebesgue measure).
        """
        return 0.5 * (self.dim * _LOG_2PI + self._log_det)

    def laplace(self) -> Normal:
        """Laplace approximation, exact for a normal: the distribution itself.

        Returns
        -------
        Normal
            ``self`` (immutable).
        """
        return self

    def logpdf(self, x: ArrayLike) -> np.ndarray | float:
        """Log density w.r.t. Lebesgue measure.

        Parameters
        ----------
        x : array_like, shape (..., m)
            Points.

        Returns
        -------
        float or numpy.ndarray, shape (...)
            Log density values.

        Raises
        ------
        ValueError
            If the last axis is not of length ``m`` or ``x`` is non-finite.
        """
        out = self._quad(self._as_points(x)) - 0.5 * (self.dim * _LOG_2PI + self._log_det)
        return out[()] if np.ndim(out) == 0 else out

    def log_kernel(self, x: ArrayLike) -> np.ndarray | float:
        r"""Unnormalised log density :math:`-\tfrac12 (x-\mu)^T\Sigma^{-1}(x-\mu)`.

        Parameters
        ----------
        x : array_like, shape (..., m)
            Points.

        Returns
        -------
        float or numpy.ndarray, shape (...)
            ``logpdf(x) + log_normalizer()`` (Lebesgue measure).
        """
        out = self._quad(self._as_points(x))
        return out[()] if np.ndim(out) == 0 else out

    @functools.cached_property
    def _L_inv(self) -> np.ndarray:
        from scipy import linalg  # on first use: keeps the package import light

        return linalg.solve_triangular(self._L, np.eye(self.dim), lower=True)

    def _quad(self, x: np.ndarray) -> np.ndarray:
        """``-1/2 (x - mu)' Sigma^-1 (x - mu)`` for points ``(..., m)``.

        ``z = L^-1 (x - mu)`` by one product with the cached triangular inverse
        (LAPACK's triangular solve with many right-hand sides is far slower for small m).
        """
        r = (x - self._mean).reshape(-1, self.dim)
        z = r @ self._L_inv.T
        return -0.5 * np.einsum("ij,ij->i", z, z).reshape(x.shape[:-1])

    def pdf(self, x: ArrayLike) -> np.ndarray | float:
        """Density w.r.t. Lebesgue measure; see :meth:`logpdf`.

        Parameters
        ----------
        x : array_like, shape (..., m)
            Points.

        Returns
        -------
        float or numpy.ndarray, shape (...)
            ``exp(logpdf(x))``.
        """
        return np.exp(self.logpdf(x))

    def grad_logpdf(self, x: ArrayLike) -> np.ndarray:
        r"""Gradient of :meth:`logpdf`, :math:`-\Sigma^{-1}(x - \mu)`, shape ``(..., m)``.

        Parameters
        ----------
        x : array_like, shape (..., m)
            Points.

        Returns
        -------
        numpy.ndarray, shape (..., m)
            The gradient (the Hessian is ``-precision`` everywhere).
        """
        x = self._as_points(x)
        return -(x - self._mean) @ self._precision

    def _as_points(self, x: ArrayLike) -> np.ndarray:
        x = _validate.as_finite_array(x, "x")
        if self.dim == 1 and (x.ndim == 0 or x.shape[-1] != 1):
            x = x[..., None]  # scalars / (n,) arrays of a one-dimensional normal
        if x.ndim == 0 or x.shape[-1] != self.dim:
            raise ValueError(f"`x` must have shape (..., {self.dim}); got {x.shape}")
        return x

    def entropy(self) -> float:
        r"""Differential entropy w.r.t. Lebesgue measure.

        Returns
        -------
        float
            :math:`\tfrac12 (m (1 + \log 2\pi) + \log\det\Sigma)`.
        """
        return 0.5 * (self.dim * (1.0 + _LOG_2PI) + self._log_det)

    def kl(self, other: Normal) -> float:
        r"""Kullback-Leibler divergence :math:`KL(\mathrm{self} \,\|\, \mathrm{other})`.

        Parameters
        ----------
        other : Normal
            A normal distribution of the same dimension.

        Returns
        -------
        float
            :math:`\tfrac12\big(\mathrm{tr}(\Sigma_q^{-1}\Sigma_p) + \delta^T\Sigma_q^{-1}
            \delta - m + \log\det\Sigma_q - \log\det\Sigma_p\big)`,
            :math:`\delta = \mu_q - \mu_p`, clipped at 0 from below (round-off).

        Raises
        ------
        TypeError
            If ``other`` is not a Normal.
        ValueError
            If the dimensions differ.
        """
        if not isinstance(other, Normal):
            raise TypeError(f"`other` must be a Normal; got {type(other).__name__}")
        if other.dim != self.dim:
            raise ValueError(f"`other` must have dim {self.dim}; got {other.dim}")
        M = np.linalg.solve(other._L, self._L)  # L_q^-1 L_p: tr(S_q^-1 S_p) = |M|_F^2
        delta = np.linalg.solve(other._L, other._mean - self._mean)
        val = 0.5 * (
            float(np.sum(M * M)) + float(delta @ delta) - self.dim + other._log_det - self._log_det
        )
        return max(0.0, val)

    # ------------------------------------------------------------------ intervals
    def _interval_exact(self, confidence: float, *, kind: str, size, rng):
        # the standard normal quantile (Wichura's AS 241, relative error ~1e-16; the
        # standard library's, so that a summary loads no scipy.special)
        z = NormalDist().inv_cdf(0.5 * (1.0 + confidence))
        half = z * self.std
        return self._mean - half, self._mean + half

    #: interval methods: name -> implementation (see ``_interface``)
    _INTERVALS = {"exact": _interval_exact}

    def _default_interval_method(self) -> str:
        return "exact"

    def _interval_reason(self, method: str) -> str:
        return ""

    @property
    def interval_methods(self) -> tuple[str, ...]:
        """Names accepted by :meth:`interval`'s ``method`` (``("exact",)``)."""
        return _interface.available_interval_methods(self)

    def interval(
        self,
        confidence: float = 0.95,
        *,
        method: str | None = None,
        kind: str = "equal-tailed",
        prob: float = _interface.NOT_GIVEN,
    ) -> tuple[np.ndarray, np.ndarray]:
        r"""Marginal credible interval of each entry.

        Parameters
        ----------
        confidence : float, optional
            Probability content in (0, 1) of each marginal interval (not a joint
            region); default 0.95.
        method : {None, "exact"}, optional
            ``"exact"`` (the default): the normal quantiles.
        kind : {"equal-tailed", "hdi"}, optional
            Both coincide for a normal.
        prob : float, optional
            Deprecated name of ``confidence``.

        Returns
        -------
        lower, upper : numpy.ndarray, shape (m,)
            :math:`\mu_j \mp z\,\sigma_j` with :math:`z = \Phi^{-1}((1 + c)/2)`.

        Raises
        ------
        ValueError
            If ``confidence`` is not in (0, 1) or ``method`` / ``kind`` is unknown.

        Notes
        -----
        Exact for this normal; as an interval for a parameter it is as good as the
        normal is as a posterior (a Laplace or VB fit says where it can be trusted).
        """
        return _interface.dispatch_interval(
            self, confidence, method, prob=prob, kind=kind, size=None, rng=None
        )

    # ------------------------------------------------------------------ sampling
    def sample(
        self, shape: int | tuple[int, ...] = (), *, rng: np.random.Generator | int | None = None
    ) -> np.ndarray:
        """Draw i.i.d. samples.

        Parameters
        ----------
        shape : int or tuple of int, optional
            Sample shape; the result has shape ``shape + (m,)``.
        rng : numpy.random.Generator or int, optional
            Random generator or seed.

        Returns
        -------
        numpy.ndarray, shape ``shape + (m,)``
            ``mean + L z`` with ``cov = L L'`` and standard normal ``z``.
        """
        shape = _validate.as_shape(shape)
        rng = _validate.as_rng(rng)
        z = rng.standard_normal(shape + (self.dim,))
        return self._mean + z @ self._L.T


#: Smallest eigenvalue allowed for the correlation matrix of a covariance/precision.
PD_CORR_TOL = 1e-13


def _as_pd(a: np.ndarray, name: str) -> np.ndarray:
    """Symmetric positive-definite check that does not depend on the units of the axes.

    The test is on the correlation matrix ``a_ij / sqrt(a_ii a_jj)``, so a covariance
    such as ``diag(1e-14, 1e2)`` (inductance and resistance in SI units) is accepted.
    """
    a = _validate.as_symmetric_matrix(a, name)
    d = np.diag(a)
    if np.any(d <= 0):
        j = int(np.flatnonzero(d <= 0)[0])
        raise ValueError(f"`{name}` must be positive definite; diagonal entry {j} is {d[j]:.3g}")
    sc = 1.0 / np.sqrt(d)
    w = np.linalg.eigvalsh(a * sc[:, None] * sc[None, :])
    if w[0] <= PD_CORR_TOL:
        raise ValueError(
            f"`{name}` must be positive definite; the smallest eigenvalue of its "
            f"correlation matrix is {w[0]:.3g}"
        )
    return a


def _as_index(index: ArrayLike, dim: int, name: str) -> np.ndarray:
    idx = np.asarray(index)
    if idx.ndim == 0:
        idx = idx.reshape(1)
    if idx.ndim != 1 or idx.size == 0 or not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(f"`{name}` must be a non-empty 1-D array of ints; got {index!r}")
    if np.any(idx < 0) or np.any(idx >= dim):
        raise ValueError(f"`{name}` entries must lie in [0, {dim}); got {idx.tolist()}")
    if np.unique(idx).size != idx.size:
        raise ValueError(f"`{name}` must not repeat entries; got {idx.tolist()}")
    return idx


def fuse(
    *terms: Normal | tuple[Normal, ArrayLike],
    dim: int | None = None,
) -> Normal:
    r"""Product of normal densities (renormalised): fusion of independent information.

    Parameters
    ----------
    *terms : Normal or (Normal, index)
        Each factor is a normal density over all ``dim`` parameters, or a pair
        ``(q, index)``: ``q`` is a normal over the parameters ``theta[index]`` and
        says nothing about the others (flat in them).
    dim : int, optional
        Number of parameters; default the dimension of the first full ``Normal`` term,
        else one plus the largest index used.

    Returns
    -------
    Normal
        :math:`\mathcal N(\mu, \Lambda^{-1})` with :math:`\Lambda = \sum_k P_k^T
        \Lambda_k P_k` and :math:`\mu = \Lambda^{-1} \sum_k P_k^T \Lambda_k \mu_k`,
        where :math:`P_k` selects ``index`` of term k (eqs. 4.76, 4.77).

    Raises
    ------
    ValueError
        If no term is given, a term does not fit ``dim``, or the fused precision is
        not positive definite (some parameter is informed by no term).
    TypeError
        If a term is not a Normal or a (Normal, index) pair.

    Notes
    -----
    The thesis pads the surrogate likelihood of the first motor equation with a zero
    *covariance* for the parameter it does not involve (eq. 4.73) and then inverts
    it in eq. (4.76); a zero covariance would mean that parameter is known exactly,
    and the matrix is singular. The padding that says "nothing about" the parameter is
    a zero **precision** row and column, which is what the ``(q, index)`` form does;
    the padded mean entry then carries no weight.

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes.distributions.normal import Normal, fuse
    >>> q1 = Normal([1.0], [[1.0]])               # about theta[0] only
    >>> q2 = Normal([0.0, 2.0], np.eye(2))        # about both
    >>> fuse((q1, [0]), q2).mean.round(6).tolist()
    [0.5, 2.0]
    """
    if not terms:
        raise ValueError("`terms` must contain at least one Normal")
    parsed: list[tuple[Normal, np.ndarray | None]] = []
    for k, term in enumerate(terms):
        if isinstance(term, Normal):
            parsed.append((term, None))
        elif isinstance(term, Sequence) and len(term) == 2 and isinstance(term[0], Normal):
            parsed.append((term[0], np.asarray(term[1])))
        else:
            raise TypeError(
                f"term {k} must be a Normal or a (Normal, index) pair; got {type(term).__name__}"
            )
    if dim is None:
        full = [q.dim for q, idx in parsed if idx is None]
        if full:
            dim = full[0]
        else:
            dim = 1 + max(int(np.max(idx)) for _, idx in parsed)
    dim = int(dim)
    Lam = np.zeros((dim, dim))
    eta = np.zeros(dim)
    for k, (q, idx) in enumerate(parsed):
        if idx is None:
            if q.dim != dim:
                raise ValueError(f"term {k} has dim {q.dim}; expected {dim} (or give an index)")
            idx = np.arange(dim)
        else:
            idx = _as_index(idx, dim, f"index of term {k}")
            if idx.size != q.dim:
                raise ValueError(
                    f"term {k}: index has {idx.size} entries but the Normal has dim {q.dim}"
                )
        P = q._precision
        Lam[np.ix_(idx, idx)] += P
        eta[idx] += P @ q._mean
    Lam = 0.5 * (Lam + Lam.T)
    try:
        L = np.linalg.cholesky(Lam)
    except np.linalg.LinAlgError:
        blind = np.flatnonzero(np.diag(Lam) <= 0).tolist()
        why = f"parameters {blind} are informed by no term" if blind else "it is singular"
        raise ValueError(f"the fused precision is not positive definite: {why}") from None
    mean = np.linalg.solve(L.T, np.linalg.solve(L, eta))
    Li = np.linalg.solve(L, np.eye(dim))
    return Normal(mean, Li.T @ Li)
