r"""Simulation-based calibration and frequentist coverage of posterior approximations.

:func:`sbc` is the check of Talts et al. (2018): draw :math:`\tilde\theta` from the
prior, data :math:`D` from the errors-in-variables model given :math:`\tilde\theta`,
``L`` draws from the approximate posterior given :math:`D`, and the rank of
:math:`\tilde\theta_j` among the draws of parameter ``j``. If the approximation is the
exact posterior of that prior and model, each rank is uniform on :math:`\{0, \dots, L\}`
and every central credible interval covers :math:`\tilde\theta` with its nominal
probability. :func:`coverage` is the frequentist check at a fixed :math:`\theta`
(thesis section 7.3).

The data model, :class:`EIVModel`: rows :math:`d_i = \bar d_i + \varepsilon_i`,
:math:`\varepsilon_i \sim \mathcal N(0, \sigma^2 I_{m+1})` (noise on the regressors and
the output) and :math:`\bar d_i^T t = 0`, :math:`t = [\theta; -1]`. With *isotropic*
true rows :math:`\bar d_i \sim \mathcal N(0, \tau^2 (I - v v^T))`, :math:`v = t/|t|`
(``signal_var`` = :math:`\tau^2`), the rows are
:math:`\mathcal N(0, (\sigma^2 + \tau^2) I - \tau^2 v v^T)`, whose determinant does not
depend on :math:`v` and whose precision is
:math:`(I - vv^T)/(\sigma^2+\tau^2) + vv^T/\sigma^2`, so the likelihood is

.. math:: p(D \mid v) \propto \exp\Big(-\frac{\sum_i (d_i^T v)^2}{2 s^2}\Big),
          \qquad s^2 = \frac{\sigma^2(\sigma^2 + \tau^2)}{\tau^2},

exactly the B-TLS likelihood (eq. 5.7) with noise variance :math:`s^2`
(:attr:`EIVModel.likelihood_noise_var`). The B-TLS posteriors built with :math:`s^2` are
then the *exact* posteriors of this model: a calibration check that can pass. With
regressors :math:`\bar x_i` drawn independently of :math:`\theta` (``x_cov`` or
``x_range``, the thesis's set-ups, eq. 6.11) the likelihood has an extra
:math:`\theta`-dependent factor and B-TLS is an approximation.

References
----------
S. Talts, M. Betancourt, D. Simpson, A. Vehtari, A. Gelman (2018), "Validating
Bayesian inference algorithms with simulation-based calibration", arXiv:1804.06788.
"""

from __future__ import annotations

import inspect
import pickle
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

from .. import _validate
from .. import tls as _tls
from ..distributions.bingham import Bingham
from ..distributions.btls import BTLSPosterior, NormalPriorTLSPosterior
from ..distributions.normal import Normal
from ..simulate import simulate_eiv
from .eiv import eiv_normal

__all__ = [
    "KINDS",
    "Approximation",
    "CoverageResult",
    "EIVModel",
    "SBCResult",
    "coverage",
    "plot_coverage",
    "sbc",
]

#: Approximation kinds of :class:`Approximation`.
KINDS = ("exact", "laplace", "eiv", "vb", "mcmc", "tls", "ls")


# ---------------------------------------------------------------------- model
class EIVModel:
    r"""Prior and data model of an errors-in-variables regression (module docstring).

    Parameters
    ----------
    prior : Normal or array_like, shape (m + 1, m + 1), optional
        Prior of :math:`\theta`: a ``Normal`` on :math:`\mathbb R^m`, or a symmetric
        Bingham prior matrix :math:`\Phi_p` of the direction :math:`v`
        (``Bingham(Phi_p)``, density :math:`\exp(v^T\Phi_p v)` on :math:`S^m`;
        zero is the uniform prior, a Cauchy prior on :math:`\theta` for m = 1).
        Needed by :meth:`sample_prior` (:func:`sbc`), not by :func:`coverage`.
    n_rows : int
        Number of rows :math:`N` per data set.
    noise_var : float
        Noise variance :math:`\sigma^2` of every column.
    signal_var : float, optional
        :math:`\tau^2` of isotropic true rows :math:`\bar d_i \sim \mathcal N(0, \tau^2
        (I - vv^T))`; the B-TLS posterior with :attr:`likelihood_noise_var` is then exact.
    x_cov : array_like, shape (m, m), optional
        Covariance of normal true regressors :math:`\bar x_i \sim \mathcal N(x_0, X)`.
    x_mean : array_like, shape (m,), optional
        Their mean :math:`x_0` (default 0; only with ``x_cov``).
    x_range : (float, float), optional
        True regressors uniform on ``[low, high]`` in every coordinate.
    virtual_rows : array_like, shape (k, m + 1), optional
        Rows appended unchanged to every simulated data set (the thesis's
        initialisation with virtual correct measurements, section 7.3).

    Raises
    ------
    ValueError
        Unless exactly one of ``signal_var``, ``x_cov``, ``x_range`` is given, or for
        non-positive variances, a bad prior, shapes or range.
    TypeError
        If ``prior`` is neither a ``Normal`` nor an array, or ``n_rows`` not an int.

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes import EIVModel, Normal
    >>> model = EIVModel(Normal([1.0], [[4.0]]), n_rows=50, noise_var=0.25, x_cov=[[1.0]])
    >>> model
    EIVModel(m=1, prior=Normal, n_rows=50, noise_var=0.25, regressors='x_cov')
    >>> model.simulate([1.8], rng=0).shape
    (50, 2)

    With isotropic true rows the B-TLS likelihood is exact for an inflated noise variance:

    >>> EIVModel(n_rows=20, noise_var=0.5, signal_var=4.0).likelihood_noise_var
    0.5625
    """

    def __init__(
        self,
        prior: Normal | ArrayLike | None = None,
        *,
        n_rows: int,
        noise_var: float,
        signal_var: float | None = None,
        x_cov: ArrayLike | None = None,
        x_mean: ArrayLike | None = None,
        x_range: tuple[float, float] | None = None,
        virtual_rows: ArrayLike | None = None,
    ):
        self.n_rows = _as_int(n_rows, "n_rows", 1)
        self.noise_var = _positive(noise_var, "noise_var")
        given = [
            k
            for k, v in (("signal_var", signal_var), ("x_cov", x_cov), ("x_range", x_range))
            if v is not None
        ]
        if len(given) != 1:
            raise ValueError(
                "give exactly one of `signal_var`, `x_cov`, `x_range` for the true rows; "
                f"got {given or 'none'}"
            )
        self.regressors = given[0]
        self._m: int | None = None
        self._prior_bingham: Bingham | None = None
        if prior is None:
            self.prior = None
        elif isinstance(prior, Normal):
            self.prior = prior
            self._m = prior.dim
        else:
            try:
                phi = _validate.as_symmetric_matrix(prior, "prior", min_dim=2)
            except ValueError as exc:
                raise ValueError(
                    f"`prior` must be a Normal or a symmetric (m+1, m+1) Bingham matrix: {exc}"
                ) from None
            self.prior = phi
            self._m = phi.shape[0] - 1
        self.signal_var = None if signal_var is None else _positive(signal_var, "signal_var")
        self.x_cov = self.x_mean = self.x_range = None
        if x_cov is not None:
            xc = _validate.as_finite_array(x_cov, "x_cov")
            xc = xc.reshape(1, 1) if xc.ndim == 0 else xc
            if xc.ndim != 2 or xc.shape[0] != xc.shape[1]:
                raise ValueError(f"`x_cov` must be a square (m, m) matrix; got shape {xc.shape}")
            self.x_cov = _validate.as_psd_matrix(xc, "x_cov")
            self._check_m(xc.shape[0], "x_cov")
            x0 = (
                np.zeros(xc.shape[0])
                if x_mean is None
                else np.atleast_1d(_validate.as_finite_array(x_mean, "x_mean"))
            )
            if x0.shape != (xc.shape[0],):
                raise ValueError(f"`x_mean` must have shape ({xc.shape[0]},); got {x0.shape}")
            self.x_mean = x0
        elif x_mean is not None:
            raise ValueError("`x_mean` needs `x_cov`")
        if x_range is not None:
            lo, hi = (float(v) for v in _validate.as_finite_array(x_range, "x_range", ndim=1))
            if not lo < hi:
                raise ValueError(f"`x_range` must be (low, high) with low < high; got {x_range}")
            self.x_range = (lo, hi)
        self.virtual_rows = None
        if virtual_rows is not None:
            vr = np.atleast_2d(_validate.as_finite_array(virtual_rows, "virtual_rows"))
            if vr.ndim != 2:
                raise ValueError(f"`virtual_rows` must have shape (k, m + 1); got {vr.shape}")
            self._check_m(vr.shape[1] - 1, "virtual_rows")
            self.virtual_rows = vr

    def _check_m(self, m: int, name: str) -> None:
        if self._m is not None and m != self._m:
            raise ValueError(f"`{name}` implies m = {m}, but the prior has m = {self._m}")
        self._m = m

    @property
    def dim(self) -> int | None:
        """Number of parameters ``m`` (``None`` if nothing fixes it yet)."""
        return self._m

    @property
    def likelihood_noise_var(self) -> float:
        r"""Noise variance of the B-TLS likelihood that is exact for isotropic rows.

        :math:`s^2 = \sigma^2(\sigma^2 + \tau^2)/\tau^2` with ``signal_var``, else
        :math:`\sigma^2` (B-TLS is then an approximation).
        """
        if self.signal_var is not None:
            s2, t2 = self.noise_var, self.signal_var
            return s2 * (s2 + t2) / t2
        return self.noise_var

    def __repr__(self) -> str:
        prior = (
            type(self.prior).__name__
            if isinstance(self.prior, Normal)
            else ("Bingham" if self.prior is not None else None)
        )
        return (
            f"EIVModel(m={self._m}, prior={prior}, n_rows={self.n_rows}, "
            f"noise_var={self.noise_var:g}, regressors={self.regressors!r})"
        )

    def sample_prior(self, rng: np.random.Generator | int | None = None) -> np.ndarray:
        r"""Draw :math:`\theta` from the prior.

        Parameters
        ----------
        rng : numpy.random.Generator or int, optional
            Random generator or seed.

        Returns
        -------
        numpy.ndarray, shape (m,)
            A prior draw (for a Bingham prior: :math:`-v_{1:m}/v_{m+1}`, eq. 5.16).

        Raises
        ------
        ValueError
            If the model has no prior.
        """
        rng = _validate.as_rng(rng)
        if self.prior is None:
            raise ValueError("this EIVModel has no `prior`; give one to draw theta")
        if isinstance(self.prior, Normal):
            return self.prior.sample(rng=rng)
        if self._prior_bingham is None:
            self._prior_bingham = Bingham(self.prior)
        v = self._prior_bingham.sample(rng=rng)
        return -v[:-1] / v[-1]

    def simulate(
        self, theta: ArrayLike, rng: np.random.Generator | int | None = None
    ) -> np.ndarray:
        """Simulate one data set (:func:`bingham_bayes.simulate.simulate_eiv`).

        Parameters
        ----------
        theta : array_like, shape (m,)
            True parameters.
        rng : numpy.random.Generator or int, optional
            Random generator or seed.

        Returns
        -------
        numpy.ndarray, shape (n_rows + k, m + 1)
            Noisy rows ``[x_i; y_i]`` (then the ``k`` virtual rows).

        Raises
        ------
        ValueError
            If ``theta`` is not a finite vector of the model's dimension.
        """
        th = np.atleast_1d(_validate.as_finite_array(theta, "theta"))
        if th.ndim != 1 or (self._m is not None and th.shape[0] != self._m):
            raise ValueError(f"`theta` must have shape ({self._m or 'm'},); got {th.shape}")
        if self.signal_var is not None:
            rows = {"signal_var": self.signal_var}
        elif self.x_cov is not None:
            rows = {"x_cov": self.x_cov, "x_mean": self.x_mean}
        else:
            rows = {"x_range": self.x_range}
        D = simulate_eiv(th, self.n_rows, Sigma=self.noise_var, rng=rng, **rows)
        if self.virtual_rows is not None:
            D = np.vstack([D, self.virtual_rows])
        return D


# ---------------------------------------------------------------------- factories
@dataclass(frozen=True)
class Approximation:
    r"""A picklable approximation factory: ``Approximation(...)(D)`` -> approximate posterior.

    Parameters
    ----------
    kind : {"exact", "laplace", "eiv", "vb", "mcmc", "tls", "ls"}
        ``"exact"``: :class:`BTLSPosterior` with a Bingham (or uniform) prior (exact
        i.i.d. draws). ``"laplace"``: its Laplace fit (with the Jacobian), or the normal-
        prior posterior's. ``"eiv"``: the errors-in-variables-corrected normal
        (:func:`bingham_bayes.approx.eiv.eiv_normal`, the posteriors' default
        ``interval``) of the same posterior (an ``EIVUnavailableError`` where it does
        not exist). ``"vb"``: the Gaussian VB fit of the normal-prior posterior.
        ``"mcmc"``: independence Metropolis draws (Student-t proposal on the Laplace
        fit) of the normal-prior posterior, as ``arviz.InferenceData``, all chains
        advancing together (``samplers.run(..., vectorized=True)`` on the batched
        ``log_kernel``). ``"tls"``: the TLS point estimate with the curvature of the
        profile likelihood (``BTLSPosterior.laplace(jacobian=False)`` with a flat
        prior; the thesis's "TLS with Fisher information"). ``"ls"``: least squares of
        the output on the noisy regressors, ignoring their noise: :math:`\mathcal N(\hat\theta_{LS},
        \sigma^2 (X^TX)^{-1})`, or the conjugate normal posterior with a Normal prior.
    noise_var : float
        Noise variance :math:`s^2` the approximation assumes.
    prior : Normal or array_like, optional
        A ``Normal`` prior on :math:`\theta` or a Bingham matrix :math:`\Phi_p`.
    chains, draws, warmup : int, optional
        MCMC settings (``"mcmc"`` only); ``chains * draws`` must be at least the
        ``draws`` of :func:`sbc`.

    Raises
    ------
    ValueError
        For an unknown kind, or a prior the kind cannot use (``"vb"`` / ``"mcmc"``
        need a Normal prior, ``"exact"`` a Bingham one).

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes import Approximation, EIVModel, Normal
    >>> model = EIVModel(Normal([1.0], [[4.0]]), n_rows=1000, noise_var=0.25, x_cov=[[1.0]])
    >>> D = model.simulate([1.8], rng=0)
    >>> laplace = Approximation.for_model("laplace", model)
    >>> least_squares = Approximation.for_model("ls", model)
    >>> q, q_ls = laplace(D), least_squares(D)
    >>> np.round([q.mean[0], q.std[0]], 3)
    array([1.786, 0.033])

    Least squares is attenuated towards :math:`1.8 / (1 + 0.25) = 1.44`:

    >>> np.round([q_ls.mean[0], q_ls.std[0]], 3)
    array([1.404, 0.014])
    """

    kind: str
    noise_var: float
    prior: Any = None
    chains: int = 2
    draws: int = 1000
    warmup: int = 300

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"`kind` must be one of {KINDS}; got {self.kind!r}")
        object.__setattr__(self, "noise_var", _positive(self.noise_var, "noise_var"))
        normal = isinstance(self.prior, Normal)
        if self.kind in ("vb", "mcmc") and not normal:
            raise ValueError(f"kind {self.kind!r} needs a Normal `prior` (normal-prior B-TLS)")
        if self.kind == "exact" and normal:
            raise ValueError(
                "kind 'exact' needs a Bingham `prior` (or None): the normal-prior posterior "
                "has no exact sampler; use kind 'mcmc'"
            )
        if self.prior is not None and not normal:
            object.__setattr__(
                self, "prior", _validate.as_symmetric_matrix(self.prior, "prior", min_dim=2)
            )

    @classmethod
    def for_model(cls, kind: str, model: EIVModel, **kwargs: Any) -> Approximation:
        """Build the approximation of ``kind`` with the prior and likelihood of ``model``.

        Parameters
        ----------
        kind : str
            See :class:`Approximation`.
        model : EIVModel
            Supplies ``prior`` and :attr:`EIVModel.likelihood_noise_var` (``"ls"``
            uses the noise variance of the output, ``model.noise_var``).
        **kwargs
            MCMC settings.

        Returns
        -------
        Approximation
            The factory.
        """
        if not isinstance(model, EIVModel):
            raise TypeError(f"`model` must be an EIVModel; got {type(model).__name__}")
        s2 = model.noise_var if kind == "ls" else model.likelihood_noise_var
        return cls(kind, s2, model.prior, **kwargs)

    def __call__(self, D: ArrayLike, *, rng: np.random.Generator | int | None = None) -> Any:
        """Fit the approximation to data ``D`` (shape (N, m + 1), output last).

        Parameters
        ----------
        D : array_like, shape (N, m + 1)
            Data rows.
        rng : numpy.random.Generator or int, optional
            For ``"mcmc"``.

        Returns
        -------
        object
            A ``BTLSPosterior`` (``"exact"``), a ``Normal`` or an ``InferenceData``
            (``"mcmc"``).
        """
        k, s2, prior = self.kind, self.noise_var, self.prior
        normal = isinstance(prior, Normal)
        if k == "ls":
            D = _tls._as_data(D)
            X, y = D[:, :-1], D[:, -1]
            P = X.T @ X / s2
            b = X.T @ y / s2
            if normal:
                P = P + prior.precision
                b = b + prior.precision @ prior.mean
            return Normal.from_precision(np.linalg.solve(P, b), P)
        if k == "tls":
            return BTLSPosterior.from_data(D, s2).laplace(jacobian=False)
        if normal:
            post = NormalPriorTLSPosterior.from_data(D, s2, prior.mean, prior.cov)
        else:
            post = BTLSPosterior.from_data(D, s2, prior=prior)
        if k == "exact":
            return post
        if k == "laplace":
            return post.laplace()
        if k == "eiv":
            return eiv_normal(post)
        if k == "vb":
            return post.vb()
        import samplers

        lap = post.laplace()
        kern = samplers.independence.kernel(lap.mean, 1.5 * lap.cov, df=4.0)
        return samplers.run(
            post.log_kernel,  # (chains, m) -> (chains,): all chains advance together
            lap.mean,
            kernel=kern,
            chains=self.chains,
            draws=self.draws,
            warmup=self.warmup,
            rng=rng,
            progress=False,
            vectorized=True,
        )


# ---------------------------------------------------------------------- draws
def _draws(
    approx: Any, L: int, rng: np.random.Generator, m: int, name: str = "approximation"
) -> np.ndarray:
    """``L`` finite draws of shape (L, m) from an approximation's output (thinned if more).

    Raises ``ValueError`` naming the argument ``name`` for a non-finite draw (a NaN
    compares false with every theta, so it would give a silently wrong rank).
    """
    x = _raw_draws(approx, L, rng, m)
    bad = ~np.isfinite(x)
    if bad.any():
        i, j = (int(v) for v in np.argwhere(bad)[0])
        raise ValueError(
            f"`{name}` must give finite draws; draw {i} of parameter {j} is "
            f"{float(x[i, j])!r} ({int(bad.sum())} non-finite of {x.size})"
        )
    return x


def _raw_draws(approx: Any, L: int, rng: np.random.Generator, m: int) -> np.ndarray:
    if hasattr(approx, "posterior") and not hasattr(approx, "sample"):
        post = approx.posterior  # InferenceData / DataTree
        parts = []
        for name in post.data_vars:
            a = np.asarray(post[name])
            parts.append(a.reshape(a.shape[0] * a.shape[1], -1))
        x = np.concatenate(parts, axis=1)
    elif hasattr(approx, "sample"):
        return np.asarray(approx.sample((L,), rng=rng), dtype=float).reshape(L, m)
    else:
        x = np.asarray(approx, dtype=float)
        if x.ndim == 1 and m == 1:
            x = x[:, None]
    if x.ndim != 2 or x.shape[1] != m:
        raise ValueError(f"the approximation's draws must have shape (n, {m}); got {np.shape(x)}")
    if x.shape[0] < L:
        raise ValueError(f"the approximation gave {x.shape[0]} draws, fewer than `draws` = {L}")
    # equally spaced thinning (of the concatenated chains) to L draws
    idx = np.round(np.linspace(0, x.shape[0] - 1, L)).astype(int)
    return x[idx]


def _intervals(approx: Any, draws: np.ndarray, probs: np.ndarray):
    """Central intervals, shape (P, 2, m): exact for a Normal, else from the draws.

    From ``L`` draws the Weibull plotting-position quantile (``alpha (L + 1)``-th order
    statistic) is used: for a calibrated approximation and integer ``alpha (L + 1)`` the
    interval's coverage is exactly nominal.
    """
    if isinstance(approx, Normal):
        return np.array([np.stack(approx.interval(p)) for p in probs])
    lo = np.quantile(draws, 0.5 * (1.0 - probs), axis=0, method="weibull")
    hi = np.quantile(draws, 0.5 * (1.0 + probs), axis=0, method="weibull")
    return np.stack([lo, hi], axis=1)


def _call(factory: Callable, D: np.ndarray, rng: np.random.Generator) -> Any:
    if _accepts_rng(factory):
        return factory(D, rng=rng)
    return factory(D)


def _accepts_rng(factory: Callable) -> bool:
    try:
        params = inspect.signature(factory).parameters
    except (TypeError, ValueError):
        return False
    return "rng" in params


# ---------------------------------------------------------------------- SBC
@dataclass(frozen=True)
class SBCResult:
    """Ranks, uniformity test and coverage from :func:`sbc`.

    Attributes
    ----------
    ranks : numpy.ndarray of int, shape (n_sims, m)
        Number of the ``draws`` posterior draws below the true parameter, 0..L.
    theta : numpy.ndarray, shape (n_sims, m)
        The prior draws.
    draws : int
        ``L``, draws per simulation.
    bins : int
        Bins of the rank histogram (``L + 1`` is a multiple of it).
    probs : numpy.ndarray, shape (P,)
        Probability contents of the central intervals.
    covered : numpy.ndarray of bool, shape (P, n_sims, m)
        Whether each interval contained the true parameter.
    names : tuple of str
        Parameter names.

    Examples
    --------
    The exact B-TLS posterior is calibrated: its ranks are uniform and its intervals cover
    at the nominal rate (up to the binomial error of 100 simulations).

    >>> import numpy as np
    >>> from bingham_bayes import Approximation, EIVModel, sbc
    >>> model = EIVModel(np.diag([-2.0, 0.0]), n_rows=20, noise_var=0.5, signal_var=4.0)
    >>> res = sbc(Approximation.for_model("exact", model), model, n_sims=100, bins=10, rng=0)
    >>> res.n_sims, res.counts.shape, res.probs
    (100, (10, 1), array([0.5 , 0.9 , 0.95]))
    >>> np.round(res.coverage[:, 0], 2), np.round(res.coverage_se[:, 0], 3)
    (array([0.53, 0.9 , 0.94]), array([0.05 , 0.03 , 0.022]))
    """

    ranks: np.ndarray
    theta: np.ndarray
    draws: int
    bins: int
    probs: np.ndarray
    covered: np.ndarray
    names: tuple[str, ...]

    @property
    def n_sims(self) -> int:
        """Number of simulations."""
        return int(self.ranks.shape[0])

    @property
    def counts(self) -> np.ndarray:
        """Rank histogram, shape (bins, m) (bin ``b`` holds ranks ``b (L+1)/bins ...``)."""
        per = (self.draws + 1) // self.bins
        b = self.ranks // per
        return np.stack(
            [np.bincount(b[:, j], minlength=self.bins) for j in range(self.ranks.shape[1])], axis=1
        )

    @property
    def chi2(self) -> np.ndarray:
        """Pearson chi-square statistic of the binned ranks vs uniform, shape (m,)."""
        c = self.counts
        e = self.n_sims / self.bins
        return np.sum((c - e) ** 2 / e, axis=0)

    @property
    def pvalues(self) -> np.ndarray:
        """Chi-square p-values (``bins - 1`` degrees of freedom) per parameter, shape (m,)."""
        return stats.chi2.sf(self.chi2, self.bins - 1)

    @property
    def pvalue(self) -> float:
        """Bonferroni-combined p-value over the parameters: ``min(1, m * min(pvalues))``."""
        return float(min(1.0, self.pvalues.size * np.min(self.pvalues)))

    @property
    def coverage(self) -> np.ndarray:
        """Fraction of intervals containing the truth, shape (P, m)."""
        return self.covered.mean(axis=1)

    @property
    def coverage_se(self) -> np.ndarray:
        """Binomial standard error of :attr:`coverage` at the nominal level, shape (P, m)."""
        p = self.probs[:, None]
        return np.broadcast_to(np.sqrt(p * (1 - p) / self.n_sims), self.coverage.shape)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly summary.

        Returns
        -------
        dict
            ``n_sims``, ``draws``, ``bins``, ``names``, ``counts``, ``pvalues``,
            ``probs``, ``coverage``, ``coverage_se``.
        """
        return {
            "n_sims": self.n_sims,
            "draws": self.draws,
            "bins": self.bins,
            "names": list(self.names),
            "counts": self.counts.T.tolist(),
            "pvalues": self.pvalues.tolist(),
            "probs": self.probs.tolist(),
            "coverage": self.coverage.tolist(),
            "coverage_se": self.coverage_se.tolist(),
        }

    def __str__(self) -> str:
        lines = [
            f"SBC: {self.n_sims} simulations, L = {self.draws} draws, {self.bins} rank bins",
            "param     chi2      p-value    "
            + "  ".join(f"cover {100 * p:g}% (se)" for p in self.probs),
        ]
        cov, se = self.coverage, self.coverage_se
        for j, name in enumerate(self.names):
            cells = "  ".join(
                f"{cov[k, j]:.3f} ({se[k, j]:.3f})".ljust(len(f"cover {100 * p:g}% (se)"))
                for k, p in enumerate(self.probs)
            )
            lines.append(f"{name:<9} {self.chi2[j]:<9.4g} {self.pvalues[j]:<10.3g} {cells}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return self.__str__()

    def plot(self, *, axes: Any = None, band: float = 0.99) -> Any:
        """Rank histograms with the ``band`` binomial range of a uniform histogram.

        Parameters
        ----------
        axes : sequence of matplotlib.axes.Axes, optional
            One per parameter (new figure if omitted).
        band : float, optional
            Probability of the grey band of each bin count under uniformity.

        Returns
        -------
        numpy.ndarray of matplotlib.axes.Axes
            The axes.
        """
        import matplotlib.pyplot as plt

        m = len(self.names)
        if axes is None:
            _, axes = plt.subplots(1, m, figsize=(4.0 * m, 3.0), squeeze=False)
            axes = axes[0]
        axes = np.atleast_1d(axes)
        lo, hi = stats.binom.ppf([0.5 * (1 - band), 0.5 * (1 + band)], self.n_sims, 1.0 / self.bins)
        edges = np.linspace(0, self.draws + 1, self.bins + 1)
        for j, ax in enumerate(axes[:m]):
            ax.axhspan(lo, hi, color="0.85", zorder=0, label=f"{100 * band:g}% band")
            ax.axhline(self.n_sims / self.bins, color="0.5", lw=1)
            ax.stairs(self.counts[:, j], edges, fill=True, alpha=0.7)
            ax.set_xlabel(f"rank of {self.names[j]} among {self.draws} draws")
            ax.set_title(f"chi2 p = {self.pvalues[j]:.3g}")
        axes[0].set_ylabel("count")
        return axes


def _sbc_one(factory, model, L, probs, rng):
    theta = model.sample_prior(rng)
    D = model.simulate(theta, rng)
    approx = _call(factory, D, rng)
    x = _draws(approx, L, rng, theta.shape[0])
    rank = np.sum(x < theta, axis=0)
    iv = _intervals(approx, x, probs)
    cov = (iv[:, 0] <= theta) & (theta <= iv[:, 1])
    return theta, rank, cov


def _sbc_chunk(factory, model, L, probs, rngs):
    return [_sbc_one(factory, model, L, probs, r) for r in rngs]


def _run(fn, args, rngs, n_jobs):
    """Apply ``fn(*args, rng)`` to each generator, serially or in a process pool."""
    if n_jobs == 1:
        return [fn(*args, r) for r in rngs]
    chunks = [list(c) for c in np.array_split(np.array(rngs, dtype=object), 4 * n_jobs)]
    chunks = [c for c in chunks if c]
    chunk_fn = {_sbc_one: _sbc_chunk, _coverage_one: _coverage_chunk}[fn]
    with ProcessPoolExecutor(max_workers=n_jobs) as pool:
        parts = pool.map(chunk_fn, *[[a] * len(chunks) for a in args], chunks)
        return [r for part in parts for r in part]


def _check_picklable(obj: Any, name: str) -> None:
    try:
        pickle.dumps(obj)
    except Exception as exc:  # noqa: BLE001 - any pickling failure means the same
        raise TypeError(
            f"`{name}` must be picklable for n_jobs > 1 (a module-level function or an "
            f"Approximation; lambdas and closures are not): {exc}"
        ) from None


def sbc(
    approximation: Callable[..., Any],
    model: EIVModel,
    *,
    n_sims: int = 1000,
    draws: int = 199,
    bins: int = 20,
    probs: Sequence[float] = (0.5, 0.9, 0.95),
    rng: np.random.Generator | int | None = None,
    n_jobs: int = 1,
    names: Sequence[str] | None = None,
) -> SBCResult:
    r"""Simulation-based calibration (Talts et al. 2018) of an approximation.

    For each of ``n_sims`` simulations: :math:`\tilde\theta \sim` ``model.prior``,
    :math:`D \sim` ``model.simulate(theta)``, ``approximation(D)``, ``draws`` draws from
    it (thinned evenly if it returns more, e.g. MCMC chains), and the rank of each
    :math:`\tilde\theta_j` among them; also whether each central interval covers
    :math:`\tilde\theta_j`.

    Parameters
    ----------
    approximation : callable
        ``approximation(D)`` (or ``approximation(D, rng=...)`` if it takes ``rng``)
        returning an object with ``sample(shape, rng=...)`` (a ``Normal``, a
        ``BTLSPosterior``), an ``arviz.InferenceData`` or an array of draws of shape
        ``(n, m)``. :class:`Approximation` builds the usual ones (exact, Laplace, VB,
        MCMC, TLS, least squares).
    model : EIVModel
        Prior and data model.
    n_sims : int, optional
        Simulations; at least ``5 * bins`` (expected count 5 per bin).
    draws : int, optional
        ``L``, posterior draws per simulation; ``L + 1`` must be a multiple of ``bins``.
    bins : int, optional
        Rank-histogram bins for the chi-square test (``bins - 1`` degrees of freedom).
    probs : sequence of float, optional
        Probability contents of the central intervals whose coverage is reported.
    rng : numpy.random.Generator or int, optional
        Seed or generator; simulation ``i`` uses ``rng.spawn(n_sims)[i]``, so the
        result does not depend on ``n_jobs``.
    n_jobs : int, optional
        Worker processes (default 1: serial). ``approximation`` and ``model`` must then
        be picklable.
    names : sequence of str, optional
        Parameter names (default ``theta0, ...``).

    Returns
    -------
    SBCResult
        Ranks, chi-square p-values, coverage with binomial SE; ``plot()`` draws the rank
        histograms.

    Raises
    ------
    TypeError
        If ``approximation`` is not callable, ``model`` is not an :class:`EIVModel`, a
        count is not an integer, or (``n_jobs > 1``) something is not picklable.
    ValueError
        If ``model`` has no prior, ``draws + 1`` is not a multiple of ``bins``,
        ``n_sims < 5 * bins``, or a probability is outside (0, 1).

    Notes
    -----
    Under calibration the ranks are uniform on :math:`\{0, \dots, L\}`; a central
    interval from the draws (Weibull quantiles) then covers with exactly the nominal
    probability when :math:`(1 \pm p)(L+1)/2` are integers (e.g. ``L = 199`` and
    ``p = 0.5, 0.9, 0.95``), and a ``Normal``'s exact interval with the nominal one.
    Least squares, which ignores the noise on the regressors, is biased toward zero
    (attenuation) and fails both checks.

    Examples
    --------
    >>> import numpy as np
    >>> model = EIVModel(np.diag([-2.0, 0.0]), n_rows=20, noise_var=0.5, signal_var=4.0)
    >>> res = sbc(Approximation.for_model("exact", model), model, n_sims=100, bins=10, rng=0)
    >>> res.ranks.shape
    (100, 1)
    """
    if not callable(approximation):
        raise TypeError(
            f"`approximation` must be callable (D -> posterior); got {type(approximation).__name__}"
        )
    if not isinstance(model, EIVModel):
        raise TypeError(f"`model` must be an EIVModel; got {type(model).__name__}")
    if model.prior is None:
        raise ValueError("`model` needs a `prior` for SBC (theta is drawn from it)")
    n_sims = _as_int(n_sims, "n_sims", 1)
    L = _as_int(draws, "draws", 1)
    bins = _as_int(bins, "bins", 2)
    n_jobs = _as_int(n_jobs, "n_jobs", 1)
    if (L + 1) % bins:
        raise ValueError(
            f"`draws` + 1 must be a multiple of `bins` for equal rank bins; got draws = {L}, "
            f"bins = {bins}"
        )
    if n_sims < 5 * bins:
        raise ValueError(
            f"`n_sims` must be at least 5 * bins = {5 * bins} for the chi-square test; got {n_sims}"
        )
    p = _as_probs(probs)
    m = model.dim
    names = _as_names(names, m)
    if n_jobs > 1:
        _check_picklable(approximation, "approximation")
        _check_picklable(model, "model")
    rngs = _validate.as_rng(rng).spawn(n_sims)
    out = _run(_sbc_one, (approximation, model, L, p), rngs, n_jobs)
    theta = np.array([o[0] for o in out])
    ranks = np.array([o[1] for o in out], dtype=int)
    covered = np.stack([o[2] for o in out], axis=1)
    return SBCResult(ranks, theta, L, bins, p, covered, names)


# ---------------------------------------------------------------------- coverage
@dataclass(frozen=True)
class CoverageResult:
    """Frequentist coverage at a fixed parameter, from :func:`coverage`.

    Attributes
    ----------
    theta : numpy.ndarray, shape (m,)
        The true parameter.
    probs : numpy.ndarray, shape (P,)
        Nominal probabilities.
    covered : dict of str to numpy.ndarray of bool, shape (P, reps, m)
        Per method, whether each interval contained ``theta``.
    estimates : dict of str to numpy.ndarray, shape (reps, m)
        Per method, the point estimate (mean of a ``Normal``, median of draws).
    widths : dict of str to numpy.ndarray, shape (P, reps, m)
        Interval widths.
    n_rows : int
        Rows per data set.
    names : tuple of str
        Parameter names.

    Examples
    --------
    Least squares ignores the noise on the regressor, so its intervals miss the true slope:

    >>> import numpy as np
    >>> from bingham_bayes import Approximation, EIVModel, coverage
    >>> model = EIVModel(n_rows=50, noise_var=0.25, x_cov=[[1.0]])
    >>> fits = {"tls": Approximation("tls", 0.25), "ls": Approximation("ls", 0.25)}
    >>> res = coverage(fits, model, theta=[1.8], reps=100, probs=(0.95,), rng=0)
    >>> res.methods, res.reps
    (('tls', 'ls'), 100)
    >>> np.round(res.coverage("tls"), 2), np.round(res.coverage("ls"), 2)
    (array([[0.97]]), array([[0.02]]))
    """

    theta: np.ndarray
    probs: np.ndarray
    covered: dict[str, np.ndarray]
    estimates: dict[str, np.ndarray]
    widths: dict[str, np.ndarray]
    n_rows: int
    names: tuple[str, ...]

    @property
    def methods(self) -> tuple[str, ...]:
        """Method names."""
        return tuple(self.covered)

    @property
    def reps(self) -> int:
        """Number of repetitions."""
        return int(next(iter(self.covered.values())).shape[1])

    def coverage(self, method: str) -> np.ndarray:
        """Coverage of ``method``'s intervals, shape (P, m).

        Parameters
        ----------
        method : str
            Method name.

        Returns
        -------
        numpy.ndarray, shape (P, m)
            Fraction of repetitions whose interval contained ``theta``.
        """
        return self.covered[method].mean(axis=1)

    def coverage_se(self, method: str) -> np.ndarray:
        r"""Binomial standard error of the observed coverage, shape (P, m).

        Parameters
        ----------
        method : str
            Method name.

        Returns
        -------
        numpy.ndarray, shape (P, m)
            :math:`\sqrt{c(1-c)/n}` with the observed coverage ``c`` (floored at
            :math:`1/n` so that 0 or 1 do not give a zero error).
        """
        c = self.coverage(method)
        n = self.reps
        c = np.clip(c, 1.0 / n, 1.0 - 1.0 / n)
        return np.sqrt(c * (1 - c) / n)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly summary (per method: coverage, SE, bias, rms error, width).

        Returns
        -------
        dict
            ``theta``, ``n_rows``, ``reps``, ``probs``, ``names`` and ``methods``.
        """
        methods = {}
        for k in self.methods:
            est = self.estimates[k]
            methods[k] = {
                "coverage": self.coverage(k).tolist(),
                "coverage_se": self.coverage_se(k).tolist(),
                "bias": (est.mean(axis=0) - self.theta).tolist(),
                "rmse": np.sqrt(np.mean((est - self.theta) ** 2, axis=0)).tolist(),
                "mean_width": self.widths[k].mean(axis=1).tolist(),
            }
        return {
            "theta": self.theta.tolist(),
            "n_rows": self.n_rows,
            "reps": self.reps,
            "probs": self.probs.tolist(),
            "names": list(self.names),
            "methods": methods,
        }

    def __str__(self) -> str:
        head = f"coverage at theta = {self.theta.tolist()}, N = {self.n_rows}, {self.reps} reps"
        lines = [
            head,
            "method    param     bias        "
            + "  ".join(f"{100 * p:g}%: cover (se) width" for p in self.probs),
        ]
        for k in self.methods:
            cov, se = self.coverage(k), self.coverage_se(k)
            bias = self.estimates[k].mean(axis=0) - self.theta
            width = self.widths[k].mean(axis=1)
            for j, name in enumerate(self.names):
                cells = "  ".join(
                    f"{cov[i, j]:.3f} ({se[i, j]:.3f}) {width[i, j]:.3g}"
                    for i in range(self.probs.size)
                )
                lines.append(f"{k if j == 0 else '':<9} {name:<9} {bias[j]:<11.4g} {cells}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return self.__str__()


def _coverage_one(approximations, model, theta, L, probs, rng):
    D = model.simulate(theta, rng)
    out = {}
    for name, f in approximations.items():
        approx = _call(f, D, rng)
        x = (
            None
            if isinstance(approx, Normal)
            else _draws(approx, L, rng, theta.shape[0], f"approximations[{name!r}]")
        )
        iv = _intervals(approx, x, probs)
        est = approx.mean if isinstance(approx, Normal) else np.median(x, axis=0)
        cov = (iv[:, 0] <= theta) & (theta <= iv[:, 1])
        out[name] = (cov, est, iv[:, 1] - iv[:, 0])
    return out


def _coverage_chunk(approximations, model, theta, L, probs, rngs):
    return [_coverage_one(approximations, model, theta, L, probs, r) for r in rngs]


def coverage(
    approximations: Mapping[str, Callable[..., Any]],
    model: EIVModel,
    *,
    theta: ArrayLike,
    reps: int = 1000,
    probs: Sequence[float] = (0.5, 0.9, 0.95),
    draws: int = 199,
    rng: np.random.Generator | int | None = None,
    n_jobs: int = 1,
    names: Sequence[str] | None = None,
) -> CoverageResult:
    """Frequentist coverage of central intervals at a fixed ``theta`` over repetitions.

    Parameters
    ----------
    approximations : mapping of str to callable
        Named approximation factories, as for :func:`sbc`; all see the same data set in
        each repetition.
    model : EIVModel
        Data model (its prior is not used).
    theta : array_like, shape (m,)
        True parameter.
    reps : int, optional
        Repetitions (independent data sets).
    probs : sequence of float, optional
        Nominal probabilities of the central intervals.
    draws : int, optional
        Draws per fit for approximations that are not ``Normal`` (intervals from Weibull
        quantiles; see :func:`sbc`).
    rng : numpy.random.Generator or int, optional
        Seed or generator; repetition ``i`` uses ``rng.spawn(reps)[i]``.
    n_jobs : int, optional
        Worker processes (default 1).
    names : sequence of str, optional
        Parameter names.

    Returns
    -------
    CoverageResult
        Coverage with binomial SE, bias, RMSE and widths per method.

    Raises
    ------
    TypeError
        If ``approximations`` is not a non-empty mapping of callables, ``model`` not an
        :class:`EIVModel`, or (``n_jobs > 1``) something is not picklable.
    ValueError
        For a bad ``theta``, count or probability.

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes import Approximation, EIVModel, coverage
    >>> model = EIVModel(n_rows=50, noise_var=0.25, x_cov=[[1.0]])
    >>> res = coverage({"tls": Approximation("tls", 0.25)}, model, theta=[1.8], reps=100,
    ...                probs=(0.95,), rng=0)
    >>> res.covered["tls"].shape  # (probs, reps, m)
    (1, 100, 1)
    >>> np.round(res.coverage("tls"), 2), np.round(res.coverage_se("tls"), 3)
    (array([[0.97]]), array([[0.017]]))
    """
    if not isinstance(approximations, Mapping) or not approximations:
        raise TypeError(
            "`approximations` must be a non-empty mapping of names to factories; got "
            f"{type(approximations).__name__}"
        )
    for k, f in approximations.items():
        if not isinstance(k, str) or not callable(f):
            raise TypeError(f"`approximations` must map strings to callables; got {k!r}: {f!r}")
    if not isinstance(model, EIVModel):
        raise TypeError(f"`model` must be an EIVModel; got {type(model).__name__}")
    th = np.atleast_1d(_validate.as_finite_array(theta, "theta"))
    if th.ndim != 1 or (model.dim is not None and th.shape[0] != model.dim):
        raise ValueError(f"`theta` must have shape ({model.dim or 'm'},); got {th.shape}")
    reps = _as_int(reps, "reps", 2)
    L = _as_int(draws, "draws", 1)
    n_jobs = _as_int(n_jobs, "n_jobs", 1)
    p = _as_probs(probs)
    names = _as_names(names, th.shape[0])
    approximations = dict(approximations)
    if n_jobs > 1:
        _check_picklable(approximations, "approximations")
        _check_picklable(model, "model")
    rngs = _validate.as_rng(rng).spawn(reps)
    out = _run(_coverage_one, (approximations, model, th, L, p), rngs, n_jobs)
    covered = {k: np.stack([o[k][0] for o in out], axis=1) for k in approximations}
    est = {k: np.array([o[k][1] for o in out]) for k in approximations}
    widths = {k: np.stack([o[k][2] for o in out], axis=1) for k in approximations}
    return CoverageResult(th, p, covered, est, widths, model.n_rows, names)


def plot_coverage(
    results: Sequence[CoverageResult],
    *,
    prob: float = 0.95,
    param: int = 0,
    ax: Any = None,
) -> Any:
    """Coverage against the number of rows ``N`` per method, with 2-SE error bars.

    Parameters
    ----------
    results : sequence of CoverageResult
        One per ``N`` (same methods and probabilities).
    prob : float, optional
        Which nominal probability to plot (one of the results' ``probs``).
    param : int, optional
        Which parameter.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into.

    Returns
    -------
    matplotlib.axes.Axes
        The axes.

    Raises
    ------
    ValueError
        If ``results`` is empty or ``prob`` is not among their probabilities.
    """
    results = list(results)
    if not results:
        raise ValueError("`results` must contain at least one CoverageResult")
    k = np.flatnonzero(np.isclose(results[0].probs, prob))
    if k.size == 0:
        raise ValueError(f"`prob` must be one of {results[0].probs.tolist()}; got {prob!r}")
    k = int(k[0])
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4))
    ns = np.array([r.n_rows for r in results])
    for name in results[0].methods:
        c = np.array([r.coverage(name)[k, param] for r in results])
        se = np.array([r.coverage_se(name)[k, param] for r in results])
        ax.errorbar(ns, c, yerr=2 * se, marker="o", capsize=3, label=name)
    ax.axhline(prob, color="k", ls="--", lw=1, label=f"nominal {prob:g}")
    ax.set_xscale("log")
    ax.set_xlabel("N (rows per data set)")
    ax.set_ylabel(f"coverage of central {100 * prob:g}% intervals")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(frameon=False)
    return ax


# ---------------------------------------------------------------------- checks
def _as_int(x: Any, name: str, minimum: int) -> int:
    if isinstance(x, bool) or not isinstance(x, int | np.integer):
        raise TypeError(f"`{name}` must be an integer; got {type(x).__name__}")
    if x < minimum:
        raise ValueError(f"`{name}` must be >= {minimum}; got {x}")
    return int(x)


def _positive(x: Any, name: str) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise TypeError(f"`{name}` must be a real number; got {type(x).__name__}") from None
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"`{name}` must be a positive finite number; got {x!r}")
    return v


def _as_probs(probs: Any) -> np.ndarray:
    p = np.atleast_1d(_validate.as_finite_array(probs, "probs"))
    if p.ndim != 1 or p.size == 0 or np.any((p <= 0) | (p >= 1)):
        raise ValueError(f"`probs` must be probabilities in (0, 1); got {probs!r}")
    return p


def _as_names(names: Any, m: int) -> tuple[str, ...]:
    if names is None:
        return tuple(f"theta{j}" for j in range(m))
    out = (names,) if isinstance(names, str) else tuple(names)
    if len(out) != m or not all(isinstance(n, str) and n for n in out):
        raise ValueError(f"`names` must be {m} non-empty strings; got {out!r}")
    return out
