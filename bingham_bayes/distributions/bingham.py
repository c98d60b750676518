r"""The Bingham distribution on the unit sphere.

Density, with respect to the surface measure of :math:`S^{d-1} \subset \mathbb R^d`,

.. math:: p(x) = \exp(x^T A x) / c(A), \qquad x^T x = 1,

with ``A`` symmetric. Adding :math:`cI` to ``A`` leaves the distribution unchanged and
multiplies :math:`c` by :math:`e^c`. The thesis's eq. (2.9), :math:`\exp(-x^T A x)`, is
``Bingham(-A)`` here; its posteriors :math:`\exp(v^T\Omega v)` (eq. 5.15) are
``Bingham(Omega)``.
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np
from numpy.typing import ArrayLike

from .. import _validate
from ..special import normalizer as _nz

__all__ = ["Bingham", "BinghamFitWarning"]


class BinghamFitWarning(UserWarning):
    """The maximum-likelihood fit is ill-determined (nearly degenerate scatter).

    Examples
    --------
    A script that must not use an ill-determined fit turns the warning into an error
    (this fit is well determined, so nothing is raised):

    >>> import warnings
    >>> import numpy as np
    >>> from bingham_bayes import Bingham, BinghamFitWarning
    >>> x = Bingham(np.diag([-5.0, -1.0, 0.0])).sample((500,), rng=0)
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("error", BinghamFitWarning)
    ...     fit = Bingham.fit(x)
    >>> np.round(fit.concentrations, 2)
    array([-5.21, -1.12,  0.  ])
    """


class Bingham:
    r"""Bingham distribution :math:`p(x) \propto \exp(x^T A x)` on the sphere :math:`S^{d-1}`.

    Parameters
    ----------
    A : array_like, shape (d, d)
        Symmetric parameter matrix, ``d >= 2``. Symmetry is checked with relative
        tolerance ``1e-10`` and the matrix is then symmetrised.

    Attributes
    ----------
    dim : int
        Ambient dimension ``d`` (the sphere is :math:`S^{d-1}`).
    A : numpy.ndarray, shape (d, d)
        The parameter matrix.
    concentrations : numpy.ndarray, shape (d,)
        Eigenvalues of ``A`` in ascending order, shifted so that the largest is 0
        (all entries are <= 0; more negative means more concentrated).
    axes : numpy.ndarray, shape (d, d)
        Orthonormal eigenvectors of ``A`` as **columns**, in the order of
        ``concentrations``.
    space : str
        ``"sphere S^(d-1), surface measure"``.

    Notes
    -----
    Space and measure: every density value is with respect to the surface measure of
    the unit sphere, so ``Bingham(0)`` has density :math:`1/|S^{d-1}|` (``1/(2 pi)`` for
    d = 2, ``1/(4 pi)`` for d = 3).

    Relation to the thesis: eq. (2.9) writes :math:`\exp(-x^T A x)`, i.e.
    ``Bingham(-A)``; eqs. (2.10)-(2.12) use :math:`\Lambda` of either sign. Here a
    single convention is used: ``concentrations`` are the eigenvalues of ``A`` shifted
    to be <= 0, so the thesis's :math:`\Lambda = \mathrm{diag}(-60, -10, 0)` (Fig. 2.1)
    is ``Bingham(np.diag([-60, -10, 0]))``.

    Guaranteed numerical range: any finite ``A`` whose eigenvalue spread
    (largest minus smallest) is at most 1e10. The normaliser is accurate to
    ``1e-12 + 1e-15 |log c|`` in :math:`\log c` for every accepted d (verified for
    d <= 1000 and spreads from 0 to 1e8; nearly uniform spectra beyond d = 1570 are
    refused with a ``ValueError``; see :mod:`bingham_bayes.special.normalizer`). The
    sampler's moments are checked against the exact ones up to spread 1e6 for d = 3, 4
    (see the module tests).

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes import Bingham
    >>> b = Bingham(np.diag([-60.0, -10.0, 0.0]))
    >>> x = b.sample((1000,), rng=0)
    >>> x.shape
    (1000, 3)
    """

    space = "sphere S^(d-1), surface measure"

    def __init__(self, A: ArrayLike):
        A = _validate.as_symmetric_matrix(A, "A")
        if A.shape[0] < 2:
            raise ValueError(f"`A` must be at least 2 x 2 (d >= 2); got shape {A.shape}")
        self._A = A
        eig, vec = np.linalg.eigh(A)
        with np.errstate(over="ignore", invalid="ignore"):
            spread = float(eig[-1] - eig[0])
        if not (np.isfinite(eig).all() and np.isfinite(vec).all() and math.isfinite(spread)):
            raise ValueError(
                f"`A` has an eigenvalue spread (largest - smallest) of {spread!r}, beyond "
                "float64: the concentrations are not representable; scale `A` down"
            )
        self._eig = eig
        self._axes = vec
        if spread > _nz.MAX_SPREAD and A.shape[0] > 2:
            raise ValueError(
                f"`A` has eigenvalue spread {spread:.3g}; the normaliser of a Bingham on "
                f"S^{A.shape[0] - 1} is computed up to a spread of {_nz.MAX_SPREAD:g}"
            )
        if spread > 1e10:
            warnings.warn(
                f"eigenvalue spread of `A` is {spread:.3g}, beyond the verified range 1e10",
                RuntimeWarning,
                stacklevel=2,
            )

    # ------------------------------------------------------------------ parameters
    @property
    def dim(self) -> int:
        """Ambient dimension ``d``."""
        return self._A.shape[0]

    @property
    def A(self) -> np.ndarray:  # noqa: N802 (the matrix is called A in the literature)
        """Parameter matrix ``A``, shape ``(d, d)``."""
        return self._A.copy()

    @property
    def concentrations(self) -> np.ndarray:
        """Eigenvalues of ``A``, ascending, shifted so the largest is 0; shape ``(d,)``."""
        return self._eig - self._eig[-1]

    @property
    def axes(self) -> np.ndarray:
        """Eigenvectors of ``A`` as columns, in the order of ``concentrations``."""
        return self._axes.copy()

    @property
    def mode(self) -> np.ndarray:
        """A mode on the sphere: the axis of the largest eigenvalue, shape ``(d,)``.

        ``-mode`` is an equally likely mode (antipodal symmetry); when the largest
        eigenvalue is repeated every unit vector of its eigenspace is a mode.
        """
        return self._axes[:, -1].copy()

    def __repr__(self) -> str:
        return f"Bingham(dim={self.dim}, concentrations={np.array2string(self.concentrations)})"

    # ------------------------------------------------------------------ normaliser
    @functools.cached_property
    def _log_c(self) -> float:
        return self.log_normalizer()

    def log_normalizer(self, *, method: str = "auto", rng=None, size: int = 100_000) -> float:
        r"""Return :math:`\log c(A)` with respect to the surface measure.

        Parameters
        ----------
        method : str, optional
            ``"auto"`` (exact: ``"bessel"`` for d = 2, ``"contour"`` otherwise),
            ``"bessel"`` (d = 2, closed form), ``"contour"`` (exact, any d, about
            1e-13), ``"saddlepoint1"``/``"saddlepoint2"``/``"saddlepoint3"``
            (Kume-Wood approximations; errors up to 0.154 / 0.085 / 0.083 in log c
            for d <= 10, see
            :func:`~bingham_bayes.special.normalizer.log_normalizer_saddlepoint`),
            ``"mc"`` (Monte Carlo check with ``size`` uniform points; for its standard error use
            :func:`bingham_bayes.special.normalizer.log_normalizer_mc`).
        rng : numpy.random.Generator or int, optional
            Only for ``"mc"``.
        size : int, optional
            Number of Monte Carlo points for ``"mc"``.

        Returns
        -------
        float
            The log normalising constant.
        """
        if method == "mc":
            return _nz.log_normalizer_mc(self._eig, size, rng=rng)[0]
        top = float(self._eig[-1])
        return top + float(_nz.log_normalizer(self.concentrations, method=method))

    def grad_log_normalizer(self) -> np.ndarray:
        r"""Return the derivative of :math:`\log c` w.r.t. each concentration, shape ``(d,)``.

        Returns
        -------
        numpy.ndarray
            :math:`E[(a_i^T x)^2]` for each axis :math:`a_i`, in the order of
            ``concentrations``; sums to one.
        """
        return _nz.grad_log_normalizer(self.concentrations)

    def second_moment(self) -> np.ndarray:
        r"""Return :math:`E[x x^T]`, shape ``(d, d)`` (the mean :math:`E[x]` is zero).

        Returns
        -------
        numpy.ndarray
            ``axes @ diag(grad_log_normalizer()) @ axes.T``.
        """
        m = self.grad_log_normalizer()
        return (self._axes * m) @ self._axes.T

    # ------------------------------------------------------------------ density
    def logpdf(self, x: ArrayLike) -> np.ndarray | float:
        """Log density w.r.t. the surface measure.

        Parameters
        ----------
        x : array_like, shape (..., d)
            Unit vectors (``| |x| - 1 | <= 1e-6``).

        Returns
        -------
        float or numpy.ndarray, shape (...)
            ``x' A x - log c(A)``.

        Raises
        ------
        ValueError
            If ``x`` has the wrong last dimension or is not of unit norm.
        """
        x = _validate.as_unit_vectors(x, "x", self.dim)
        q = np.einsum("...i,ij,...j->...", x, self._A, x)
        out = q - self._log_c
        return out[()] if np.ndim(out) == 0 else out

    def log_kernel(self, x: ArrayLike) -> np.ndarray | float:
        """Unnormalised log density ``x' A x`` w.r.t. the surface measure.

        Parameters
        ----------
        x : array_like, shape (..., d)
            Unit vectors (``| |x| - 1 | <= 1e-6``).

        Returns
        -------
        float or numpy.ndarray, shape (...)
            ``logpdf(x) + log_normalizer()``.

        Raises
        ------
        ValueError
            If ``x`` has the wrong last dimension or is not of unit norm.
        """
        x = _validate.as_unit_vectors(x, "x", self.dim)
        out = np.einsum("...i,ij,...j->...", x, self._A, x)
        return out[()] if np.ndim(out) == 0 else out

    def pdf(self, x: ArrayLike) -> np.ndarray | float:
        """Density w.r.t. the surface measure; see :meth:`logpdf`.

        Parameters
        ----------
        x : array_like, shape (..., d)
            Unit vectors.

        Returns
        -------
        float or numpy.ndarray, shape (...)
            ``exp(logpdf(x))``.
        """
        return np.exp(self.logpdf(x))

    def entropy(self) -> float:
        r"""Differential entropy w.r.t. the surface measure.

        Returns
        -------
        float
            :math:`\log c - \sum_i \lambda_i E[(a_i^T x)^2]`.
        """
        m = self.grad_log_normalizer()
        return self._log_c - float(np.dot(self.concentrations, m)) - float(self._eig[-1])

    def kl(self, other: Bingham) -> float:
        r"""Kullback-Leibler divergence :math:`KL(self \| other)`.

        Parameters
        ----------
        other : Bingham
            A Bingham distribution of the same dimension.

        Returns
        -------
        float
            :math:`\log c_q - \log c_p + \mathrm{tr}((A_p - A_q) E_p[x x^T])`, clipped
            at 0 from below (round-off).

        Raises
        ------
        TypeError
            If ``other`` is not a Bingham.
        ValueError
            If the dimensions differ.
        """
        if not isinstance(other, Bingham):
            raise TypeError(f"`other` must be a Bingham; got {type(other).__name__}")
        if other.dim != self.dim:
            raise ValueError(f"`other` must have dim {self.dim}; got {other.dim}")
        m = self.grad_log_normalizer()
        # Work in the eigenbasis of self so that tr(A_p S_p) is exact.
        aq = np.einsum("ji,jk,ki->i", self._axes, other._A, self._axes)
        cross = float(np.dot(self._eig - aq, m))
        return max(0.0, other._log_c - self._log_c + cross)

    # ------------------------------------------------------------------ sampling
    @functools.cached_property
    def _acg(self) -> tuple[np.ndarray, float, float]:
        a = -self.concentrations  # >= 0, exp(-x' diag(a) x)
        d = self.dim
        # the KGM bound solves sum 1/(b + 2a_i) = 1: twice the normaliser's saddle shift
        b = 2.0 * float(_nz.saddle_shift(self.concentrations))
        omega = 1.0 + 2.0 * a / b
        log_m = -0.5 * (d - b) + 0.5 * d * math.log(d / b)
        return omega, b, log_m

    @property
    def acceptance_rate(self) -> float:
        r"""Exact acceptance probability of the rejection sampler.

        Returns
        -------
        float
            :math:`c(A) \sqrt{\det\Omega} / (|S^{d-1}| M)` for the angular central
            Gaussian envelope :math:`\Omega = I + 2\,\mathrm{diag}(a)/b` and bound
            :math:`M = e^{-(d-b)/2} (d/b)^{d/2}` (Kent, Ganeiber & Mardia 2018).
        """
        omega, _, log_m = self._acg
        log_c = self._log_c - float(self._eig[-1])
        val = log_c + 0.5 * float(np.log(omega).sum()) - _nz.log_sphere_area(self.dim) - log_m
        return math.exp(val)

    def _log_ratio(self, y: np.ndarray, b: float, log_m: float) -> np.ndarray:
        d = self.dim
        return -y + 0.5 * d * np.log1p(2.0 * y / b) - log_m

    def _acg_draw(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``n`` ACG proposals in the eigenbasis and ``y = x' diag(a) x``."""
        omega, _, _ = self._acg
        z = rng.standard_normal((n, self.dim)) / np.sqrt(omega)
        z /= np.sqrt(np.einsum("ij,ij->i", z, z))[:, None]
        y = (z * z) @ (-self.concentrations)
        return z, y

    def sample(
        self,
        shape: int | tuple[int, ...] = (),
        *,
        rng: np.random.Generator | int | None = None,
        method: str = "rejection",
        burn: int = 1000,
    ) -> np.ndarray:
        """Draw samples on the sphere.

        Parameters
        ----------
        shape : int or tuple of int, optional
            Sample shape; the result has shape ``shape + (d,)``.
        rng : numpy.random.Generator or int, optional
            Random generator or seed.
        method : {"rejection", "mh"}, optional
            ``"rejection"``: exact i.i.d. draws by rejection from an angular central
            Gaussian envelope (Kent, Ganeiber & Mardia 2018); its acceptance rate is
            :attr:`acceptance_rate` (at least about 0.5 for d = 3 at any
            concentration). ``"mh"``: an independence Metropolis-Hastings chain with the
            same proposal (correlated draws, for comparison).
        burn : int, optional
            Discarded initial steps of the ``"mh"`` chain.

        Returns
        -------
        numpy.ndarray, shape ``shape + (d,)``
            Unit vectors.

        Raises
        ------
        ValueError
            For a negative size or ``burn``, or an unknown method.
        TypeError
            For an ``rng`` that cannot seed a generator (e.g. a string), or a ``burn``
            that is not an integer (``2.5`` is refused, never truncated).

        References
        ----------
        .. [1] J. T. Kent, A. M. Ganeiber and K. V. Mardia, "A new unified approach for
           the simulation of a wide class of directional distributions", J. Comput.
           Graph. Stat. 27(2), 291-301, 2018.
        """
        shape = _validate.as_shape(shape)
        rng = _validate.as_rng(rng)
        n = math.prod(shape)
        if method == "rejection":
            x = self._sample_rejection(rng, n)
        elif method == "mh":
            x = self._sample_mh(rng, n, _validate.as_int(burn, "burn", minimum=0))
        else:
            raise ValueError(f"`method` must be 'rejection' or 'mh'; got {method!r}")
        return (x @ self._axes.T).reshape(shape + (self.dim,))

    def _sample_rejection(self, rng: np.random.Generator, n: int) -> np.ndarray:
        _, b, log_m = self._acg
        acc = max(self.acceptance_rate, 1e-3)
        out = np.empty((n, self.dim))
        filled = 0
        while filled < n:
            need = n - filled
            m = int(need / acc * 1.05) + 16
            z, y = self._acg_draw(rng, m)
            keep = -rng.standard_exponential(m) < self._log_ratio(y, b, log_m)
            z = z[keep][:need]
            out[filled : filled + z.shape[0]] = z
            filled += z.shape[0]
        return out

    def _sample_mh(self, rng: np.random.Generator, n: int, burn: int) -> np.ndarray:
        if burn < 0:
            raise ValueError(f"`burn` must be non-negative; got {burn}")
        _, b, log_m = self._acg
        total = n + burn + 1
        z, y = self._acg_draw(rng, total)
        # Independence MH: the target/proposal ratio is exp(_log_ratio) up to a constant.
        lw = self._log_ratio(y, b, log_m).tolist()
        log_u = (-rng.standard_exponential(total)).tolist()
        idx = np.empty(total, dtype=np.int64)
        cur = 0
        for i in range(1, total):
            if log_u[i] < lw[i] - lw[cur]:
                cur = i
            idx[i] = cur
        idx[0] = 0
        return z[idx[burn + 1 :]]

    # ------------------------------------------------------------------ fitting
    @classmethod
    def fit(cls, X: ArrayLike, *, weights: ArrayLike | None = None, tol: float = 1e-12) -> Bingham:
        r"""Maximum-likelihood Bingham distribution from unit vectors.

        Parameters
        ----------
        X : array_like, shape (n, d)
            Unit vectors (rows).
        weights : array_like, shape (n,), optional
            Non-negative weights; default equal.
        tol : float, optional
            Convergence tolerance on the moment equations.

        Returns
        -------
        Bingham
            The fit; its largest eigenvalue is 0.

        Raises
        ------
        ValueError
            If the inputs are malformed or the scatter matrix is (numerically) singular,
            in which case the maximum-likelihood concentration is infinite.

        Notes
        -----
        The axes are the eigenvectors of the scatter matrix
        :math:`T = \sum w_i x_i x_i^T / \sum w_i` with eigenvalues :math:`\tau`; the
        concentrations solve :math:`\nabla \log c(\lambda) = \tau` (thesis eqs.
        2.13-2.14), found by a damped Newton method on the convex function
        :math:`\log c(\lambda) - \lambda^T\tau` with the exact Hessian.
        """
        X = _validate.as_finite_array(X, "X", ndim=2)
        if X.shape[1] < 2:
            raise ValueError(f"`X` must have shape (n, d) with d >= 2; got {X.shape}")
        d = X.shape[1]
        X = _validate.as_unit_vectors(X, "X", d)
        n = X.shape[0]
        if weights is None:
            w = np.full(n, 1.0 / max(n, 1))
        else:
            w = _validate.as_finite_array(weights, "weights", ndim=1)
            if w.shape[0] != n:
                raise ValueError(f"`weights` must have shape ({n},); got {w.shape}")
            if np.any(w < 0) or w.sum() <= 0:
                raise ValueError("`weights` must be non-negative with a positive sum")
            w = w / w.sum()
        if n < d:
            raise ValueError(
                f"`X` has {n} unit vectors in R^{d}: at least {d} are needed to determine "
                "a Bingham distribution (otherwise the concentration is infinite)"
            )
        T = (X * w[:, None]).T @ X
        tau, vec = np.linalg.eigh(0.5 * (T + T.T))
        if tau[0] <= 1e-12:
            raise ValueError(
                "the data cannot determine a Bingham distribution: the scatter matrix of "
                f"`X` is singular (smallest eigenvalue {tau[0]:.3g}); the maximum-likelihood "
                "concentration is infinite"
            )
        lam = cls._solve_moments(tau, tol)
        A = (vec * lam) @ vec.T
        return cls(A)

    @staticmethod
    def _solve_moments(tau: np.ndarray, tol: float) -> np.ndarray:
        d = tau.shape[0]
        lam = np.minimum(0.0, -0.5 / tau + 0.5 / tau[-1])
        lam[-1] = 0.0

        def objective(lam_):
            return float(_nz.log_normalizer(lam_)) - float(np.dot(lam_, tau))

        f = objective(lam)
        for _ in range(200):
            g = _nz.grad_log_normalizer(lam) - tau
            if np.max(np.abs(g[:-1])) <= tol:
                break
            H = _nz.hess_log_normalizer(lam)[: d - 1, : d - 1]
            try:
                step = -np.linalg.solve(H, g[:-1])
            except np.linalg.LinAlgError:
                step = -g[:-1] / np.maximum(np.diag(H), 1e-300)
            t = 1.0
            while True:
                cand = lam.copy()
                cand[:-1] += t * step
                fc = objective(cand)
                # Armijo condition, with slack for the round-off of log c near the optimum
                slack = 1e-13 * (1.0 + abs(f))
                if fc <= f + 1e-4 * t * float(np.dot(g[:-1], step)) + slack or t < 1e-12:
                    break
                t *= 0.5
            lam, f = cand, fc
            if np.max(np.abs(t * step)) <= 1e-15 * (1.0 + np.max(np.abs(lam))):
                break
        else:
            warnings.warn(
                "Bingham.fit did not converge; result may be inaccurate",
                BinghamFitWarning,
                stacklevel=3,
            )
        return lam

    # ------------------------------------------------------------------ plotting
    def plot_sphere(self, ax=None, **kwargs):
        """Orthographic contour plot of the density on S^2 (d = 3); see plotting module.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw into; a new figure is created if omitted.
        **kwargs
            Passed to :func:`bingham_bayes.plotting.plot_bingham_sphere` (``samples``,
            ``view``, ``levels``, ``cmap``).

        Returns
        -------
        matplotlib.axes.Axes
            The axes drawn into.
        """
        from ..plotting import plot_bingham_sphere

        return plot_bingham_sphere(self, ax=ax, **kwargs)
