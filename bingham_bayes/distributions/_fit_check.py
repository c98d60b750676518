r"""The fit check of the B-(G)TLS posteriors (is the noise model consistent with the data).

The statistic
-------------
With rows :math:`d_i = \bar d_i + e_i`, :math:`e_i \sim \mathcal N(0, \Sigma_i)`,
:math:`\bar d_i^T t = 0`, :math:`t = [\theta; -1]`, the residual
:math:`r_i = d_i^T t = e_i^T t` is :math:`\mathcal N(0, s_i)`, :math:`s_i = t^T\Sigma_i t`,
at the true :math:`\theta`. The standardised residual statistic

.. math:: Q(\theta) = \sum_i \frac{r_i^2}{t^T\Sigma_i t}
          = -2 \times \text{(log likelihood kernel)}

is :math:`\chi^2_N` at the true :math:`\theta`; at its minimiser :math:`\hat\theta` (the
GTLS / TLS estimate, the flat-prior MAP) it is asymptotically :math:`\chi^2_{N-m}`
(Fuller 1987, Thm 2.3.2: :math:`Q_{\min}/N` is the smallest root, whose
:math:`(N-m)`-scaled version estimates the noise scale). ``res_var`` =
:math:`Q_{\min}/(N-m)` is scipy.odr's reduced chi-square: about 1 when ``Sigma`` is right,
the factor by which ``Sigma`` is too small when it is not.

For noise-free regressors :math:`Q_{\min}` is the weighted least-squares residual sum
and exactly :math:`\chi^2_{N-m}`. With noisy regressors it is the *minimum* of a ratio,
and at small N the law depends on the reliability of the regressors (it is below
:math:`\chi^2_{N-m}` in the mean at low reliability). There the p-value uses a
parametric bootstrap from the fitted model:

* the true rows are estimated by their projections on the fitted hyperplane,
  :math:`\hat d_i = d_i - \Sigma_i \hat t\, r_i / s_i` (the ML estimates of the
  functional model), and replicate data :math:`D^* = \hat D + E^*`,
  :math:`e_i^* \sim \mathcal N(0, \Sigma_i)`, are refitted;
* with a common :math:`\Sigma` only :math:`D^{*T}D^*` matters. The projections carry
  the noise :math:`P e_i` (:math:`P = I - \Sigma\hat t\hat t^T/\hat s`), so their Gram
  matrix less its expected noise moment :math:`(N - m) P\Sigma P^T` is the replicates'
  true-row Gram matrix (their reliability that of the data, not inflated); it is
  drawn exactly without the rows: with :math:`\hat D = U R` (:math:`U` orthonormal, N x (m+1)),
  :math:`\hat D^T Z = R^T A` and :math:`Z^T Z = A^T A + W`, :math:`A` an
  (m+1) x (m+1) standard normal matrix and :math:`W \sim \text{Wishart}(N-m-1, I)`
  independent, so one replicate costs O((m+1)^3) whatever N;
* with per-row covariances the draw is that of the homoscedastic equivalent at the
  MAP's weights :math:`w_i = 1/s_i`: rows scaled by :math:`\sqrt{w_i/\bar w}`, common
  covariance :math:`\bar\Sigma = \sum_i w_i\Sigma_i / \sum_i w_i`. Its statistic
  :math:`t^T \tilde D^T\tilde D t / t^T\bar\Sigma t` equals :math:`Q(\hat\theta)` at
  the MAP, and for covariances proportional to one matrix (:math:`\Sigma_i = c_i\Sigma`)
  it equals :math:`Q(\theta)` everywhere, so there the reduction is exact; otherwise
  it is first order in how far the weights vary with :math:`\theta`. It replaced a
  bootstrap of the rows themselves, which kept the projections' inflated spread (its
  replicates have a higher reliability than the data) and was not calibrated at low
  reliability and small N;
* the p-value comes from the scaled chi-square :math:`a\chi^2_\nu` whose mean and
  variance match the replicates' (two-moment matching; smooth in the tails, where a
  plain bootstrap count cannot reach 1e-3 with a few hundred replicates).

Limits (measured, ``python benchmarks/bench_noise_model.py``, 1000 data sets per cell,
and the ``BGTLSPosterior.fit_check`` docstring): at reliability 0.3 the bootstrap null is
uniform at N = 20 and 50 for a common ``Sigma`` (KS p 0.15, 0.32) and at N = 20 for
per-point variances (0.19); at N = 50 with per-point variances KS p 0.002, the tails
right (1.8 % / 2.2 % beyond 0.025 / 0.975), where the chi-square law gives 0.06. The
per-point null is only as good as the homoscedastic equivalent: for per-point
variances that differ in shape from row to row by much more than the benchmark's
independent factors 0.5-1.5 on x and y, its calibration is not measured.

Both tails are reported (``pvalue`` is two-sided, :math:`2\min(P_{lo}, P_{hi})`): a
small statistic means ``Sigma`` is too large (e.g. standard deviations given where
variances were expected, when they are below 1), a large one that it is too small or
that there is scatter the model does not have.

The warning
-----------
The first ``map()`` or ``interval()`` of a posterior computes the check with the
chi-square law and, where that is below 0.02 in either tail and the regressors are
noisy at small N, confirms it with the calibrated null; a p-value below
:data:`WARN_PVALUE` warns with :class:`NoiseModelWarning`.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Any

import numpy as np
from scipy import stats

from .. import _linalg, _validate

__all__ = [
    "FitCheck",
    "NoiseModelWarning",
    "WARN_PVALUE",
    "BOOTSTRAP_BELOW",
    "fit_check",
    "residual_statistic",
    "warn_once",
]

#: Two-sided p-value below which the first ``map()`` / ``interval()`` warns.
WARN_PVALUE = 1e-3

#: ``null="auto"`` uses the bootstrap when the regressors are noisy and ``N - m`` is below this.
BOOTSTRAP_BELOW = 100

#: Default seed of the bootstrap (``rng=None`` of :meth:`fit_check` means this seed).
DEFAULT_SEED = 20_260_101

_SCREEN = 0.02


class NoiseModelWarning(UserWarning):
    """The data contradict the stated noise covariance (fit check p-value below 1e-3).

    The message gives the statistic, its degrees of freedom, ``res_var`` and the
    p-value, the likely causes (standard deviations given as variances, wrong units,
    scatter the model does not have) and what to use instead: the unknown-scale option
    (``from_data(..., noise_scale="unknown")``) or an intrinsic-scatter model.

    Examples
    --------
    Make it an error where a contradiction must stop the analysis (here the variances
    given are a quarter of the true ones):

    >>> import warnings
    >>> import numpy as np
    >>> from bingham_bayes import BGTLSPosterior, NoiseModelWarning, simulate_eiv
    >>> D = simulate_eiv([1.5], 200, Sigma=0.2 * np.eye(2), rng=0)
    >>> post = BGTLSPosterior.from_data(D, 0.05 * np.eye(2))
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("error", NoiseModelWarning)
    ...     try:
    ...         post.map()
    ...     except NoiseModelWarning as w:
    ...         print(str(w)[:58])
    BGTLSPosterior: fit check: standardised residual statistic
    """


@dataclasses.dataclass(frozen=True, repr=False)
class FitCheck:
    r"""Result of ``fit_check()``: whether the noise model is consistent with the data.

    Attributes
    ----------
    statistic : float
        :math:`Q = \sum_i r_i^2 / (t^T\Sigma_i t)` at :math:`\hat\theta`, the minimiser
        (the flat-prior MAP: the GTLS / TLS estimate).
    dof : int
        Degrees of freedom, ``N - m`` (rows minus parameters, the intercept included).
    res_var : float
        ``statistic / dof``, scipy.odr's reduced chi-square: the factor by which the
        given noise covariance is too small (1 when it is right).
    pvalue : float
        Two-sided p-value, :math:`\min(1, 2\min(P_{lo}, P_{hi}))`.
    pvalue_lower, pvalue_upper : float
        :math:`P(Q^* \le Q)` and :math:`P(Q^* \ge Q)` under the null.
    null : str
        ``"chi2"`` (:math:`\chi^2_{dof}`) or ``"bootstrap"`` (scaled chi-square matched
        to a parametric bootstrap of the fitted model).
    size : int
        Bootstrap replicates (0 for ``"chi2"``).
    null_mean, null_dof : float
        Mean of the null law and its (effective) degrees of freedom :math:`\nu`
        (``dof`` for ``"chi2"``).
    theta : numpy.ndarray, shape (m,)
        Where the statistic was evaluated.

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes import BGTLSPosterior, simulate_eiv
    >>> D = simulate_eiv([1.5, 0.3], 500, Sigma=0.1 * np.eye(2), intercept=True, rng=0)
    >>> fc = BGTLSPosterior.from_data(D, 0.1 * np.eye(2), intercept=True).fit_check()
    >>> fc.dof, fc.null, bool(0.8 < fc.res_var < 1.2), bool(fc.pvalue > 1e-3)
    (498, 'chi2', True, True)
    """

    statistic: float
    dof: int
    res_var: float
    pvalue: float
    pvalue_lower: float
    pvalue_upper: float
    null: str
    size: int
    null_mean: float
    null_dof: float
    theta: np.ndarray = dataclasses.field(compare=False)

    @property
    def tail(self) -> str:
        """``"lower"`` (noise overstated) or ``"upper"`` (understated / extra scatter)."""
        return "lower" if self.pvalue_lower < self.pvalue_upper else "upper"

    def __repr__(self) -> str:
        return (
            f"FitCheck(statistic={self.statistic:.6g}, dof={self.dof}, "
            f"res_var={self.res_var:.4g}, pvalue={self.pvalue:.3g}, null={self.null!r}"
            + (f", size={self.size}" if self.size else "")
            + ")"
        )

    def message(self) -> str:
        """Return a plain-words note: the check, the value, the expected range, the cause."""
        lo, hi = _expected_range(self)
        side = (
            "the noise covariance given is too LARGE for these data (the residuals are "
            "smaller than it predicts)"
            if self.tail == "lower"
            else "the noise covariance given is too SMALL for these data, or there is "
            "scatter it does not describe"
        )
        return (
            f"fit check: standardised residual statistic {self.statistic:.4g} on "
            f"{self.dof} degrees of freedom, res_var = {self.res_var:.3g} (expected about "
            f"1, central 99.9 % range {lo:.3g}-{hi:.3g}), two-sided p = {self.pvalue:.2g} "
            f"({self.null} null): {side}. Usual causes: standard deviations given where "
            "variances were expected (or the reverse), the noise in other units than the "
            "data, or unmodelled scatter about the line. If the noise is known only up to "
            "a factor use from_data(..., noise_scale='unknown'); for scatter beyond the "
            "measurement errors use an intrinsic-scatter model."
        )


def _expected_range(fc: FitCheck) -> tuple[float, float]:
    q = WARN_PVALUE / 2
    if fc.null == "chi2":
        a, nu = 1.0, float(fc.dof)
    else:
        nu = fc.null_dof
        a = fc.null_mean / nu
    return (
        a * stats.chi2.ppf(q, nu) / fc.dof,
        a * stats.chi2.isf(q, nu) / fc.dof,
    )


# ---------------------------------------------------------------------- ingredients
@dataclasses.dataclass
class _Data:
    """What the check needs of a posterior: its data part, flat-prior estimate, rows."""

    kind: str  # "gram" or "rows"
    m: int
    n: int
    M: np.ndarray | None = None  # D'D of the data rows (gram)
    Sigma: np.ndarray | None = None  # common covariance (gram)
    D: np.ndarray | None = None  # rows (rows)
    S: np.ndarray | None = None  # (N, n, n) (rows)
    family: Any = None  # the posterior's class (rows: its damped Newton refits)
    lazy: Any = None  # per-row noise in a Dask array (kind "dask"): the posterior's rows
    flat: Any = None  # rows: the posterior itself where its MAP is the flat-prior one


def _family(post: Any) -> str | None:
    """``"bgtls"``, ``"btls"``, ``"normal_prior_tls"`` (the class's ``_FAMILY``) or None.

    Dispatch by a class attribute, not ``isinstance``: this module sits below the
    posterior classes, which call it (no import cycle).
    """
    return getattr(type(post), "_FAMILY", None)


def _ingredients(post: Any) -> _Data | str:
    """Return the data part of a posterior, or why the check does not apply (a str)."""
    m = post.dim
    fam = _family(post)
    if fam == "bgtls":
        N = post.n_samples
        if post.effective_samples != N or post.forgetting != 1.0:
            return "the rows carry forgetting weights (the law of Q is then not chi-square)"
        if post.heteroscedastic:
            if not isinstance(post._rows, tuple):  # Dask rows: one pass per evaluation
                if post._rows.lam != 1.0:
                    return "the rows carry weights"
                return _Data("dask", m, post.n_samples, family=type(post), lazy=post._rows)
            D, S, w = post._rows
            if not np.all(w == 1.0):
                return "the rows carry weights"
            # no prior (and unit weights): the posterior's own MAP is the minimiser of Q,
            # found by the same solver on the same rows; no second solve is needed
            flat = post if post._prior is None and getattr(post, "_phi", None) is None else None
            return _Data("rows", m, D.shape[0], D=D, S=S, family=type(post), flat=flat)
        phi = getattr(post, "_phi", None)
        Om = post._Omega if phi is None else post._Omega - phi
        return _Data("gram", m, N, M=-2.0 * Om, Sigma=post._Sigma)
    if fam == "btls":
        Om = post._Omega if post._prior is None else post._Omega - post._prior
        s2 = post.noise_var
        return _Data("gram", m, post.n_samples, M=-2.0 * s2 * Om, Sigma=s2 * np.eye(m + 1))
    if fam == "normal_prior_tls":
        s2 = post.noise_var
        return _Data("gram", m, post._n, M=-2.0 * s2 * post._Omega, Sigma=s2 * np.eye(m + 1))
    raise TypeError(
        "the fit check applies to BGTLSPosterior, BTLSPosterior and NormalPriorTLSPosterior; "
        f"got {type(post).__name__}"
    )


def _noisy_regressors(d: _Data) -> bool:
    if d.kind == "dask":
        return bool(d.lazy.noisy)
    S = d.Sigma if d.kind == "gram" else d.S
    return bool(np.any(S[..., :-1, :-1]))


# ---------------------------------------------------------------------- the minimum of Q
def _qmin_gram(M: np.ndarray, S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""Batched :math:`\min_t t^T M t / t^T S t` and the minimisers ``t`` (last entry -1).

    ``M`` (..., n, n), ``S`` (n, n) PSD: in the eigenbasis of ``S`` the null-space
    coordinates are eliminated exactly (Schur complement, as
    :func:`bingham_bayes._linalg.min_generalized_eig`), leaving an ordinary symmetric
    eigenproblem.
    """
    sc = _linalg.equilibrate(S)
    Ss = S * sc[:, None] * sc[None, :]
    Ms = M * sc[:, None] * sc[None, :]
    lam, U = np.linalg.eigh(Ss)
    null = lam <= _linalg.NULL_RTOL * lam[-1]
    Ur, U0 = U[:, ~null], U[:, null]
    Crr = np.swapaxes(Ur, 0, 1) @ Ms @ Ur
    if U0.shape[1]:
        C0r = np.swapaxes(U0, 0, 1) @ Ms @ Ur
        C00 = np.swapaxes(U0, 0, 1) @ Ms @ U0
        X = np.linalg.solve(C00, C0r)  # b = -X a
        K = Crr - np.swapaxes(C0r, -1, -2) @ X
    else:
        X = None
        K = Crr
    h = 1.0 / np.sqrt(lam[~null])
    K = K * h[:, None] * h[None, :]
    K = 0.5 * (K + np.swapaxes(K, -1, -2))
    val, vec = np.linalg.eigh(K)
    a = vec[..., :, 0] * h  # (..., r)
    t = a @ Ur.T
    if X is not None:
        b = -np.einsum("...ij,...j->...i", X, a)
        t = t + b @ U0.T
    t = t * sc  # back to the original coordinates
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -t / t[..., -1:]  # inf / nan where no solution exists (t_last = 0)
    return val[..., 0], t


def _qmin_rows(family, D: np.ndarray, S: np.ndarray):
    """Minimum of sum r_i^2 / s_i over theta for per-row covariances.

    ``family`` is the posterior class (``BGTLSPosterior``) whose flat-prior MAP solver is
    used (it raises where there is no finite mode).
    """
    N = D.shape[0]
    twin = family._from_rows(D, S, np.ones(N), prior=None, n=N, neff=float(N), forgetting=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        th = twin._map
    q = -2.0 * float(twin._derivs(th, 0)[0])
    return q, th


def _qmin_dask(d: _Data) -> tuple[float, np.ndarray]:
    """Minimum of Q for per-row noise in a Dask array: a flat-prior twin on the same rows."""
    rows = d.lazy
    k = rows.n
    twin = d.family._from_rows(np.empty((0, k)), np.empty((0, k, k)), np.empty(0), prior=None,
                               n=rows.N, neff=rows.neff, forgetting=1.0)  # fmt: skip
    twin._rows = rows
    twin._noise_checked = True  # (the twin's own map() must not check again)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        th = twin.map()
    return -2.0 * float(rows.kernel(th, 0)[0]), th


def residual_statistic(post: Any, theta: np.ndarray | None = None) -> np.ndarray | float:
    r"""Return the standardised residual sum :math:`Q(\theta) = \sum_i r_i^2/(t^T\Sigma_i t)`.

    Parameters
    ----------
    post : BGTLSPosterior, BTLSPosterior or NormalPriorTLSPosterior
        Without forgetting weights.
    theta : array_like, shape (..., m), optional
        Where to evaluate; default the minimiser (the flat-prior MAP).

    Returns
    -------
    float or numpy.ndarray, shape (...)
        :math:`Q`, the data part only (a conjugate / Bingham prior matrix and a Normal
        prior are left out).
    """
    d = _ingredients(post)
    if isinstance(d, str):
        raise ValueError(f"the residual statistic is not defined here: {d}")
    if theta is None:
        return _minimum(d)[0]
    th = np.asarray(theta, dtype=float)
    if d.kind == "gram":
        t = _linalg.extend(th)
        num = np.einsum("...i,ij,...j->...", t, d.M, t)
        den = np.einsum("...i,ij,...j->...", t, d.Sigma, t)
        q = num / den
    elif d.kind == "dask":
        q = -2.0 * np.asarray(d.lazy.kernel(th, 0)[0])
    else:
        q = -2.0 * np.asarray(_linalg_rows_value(th, d.D, d.S))
    return q[()] if np.ndim(q) == 0 else q


def _linalg_rows_value(th: np.ndarray, D: np.ndarray, S: np.ndarray):
    from ._rows_kernel import rows_kernel

    return rows_kernel(th, D, S, np.ones(D.shape[0]), 0)[0]


def _minimum(d: _Data) -> tuple[float, np.ndarray]:
    if d.kind == "gram":
        q, t = _qmin_gram(d.M, d.Sigma)
        q, th = float(q), t[:-1]
    elif d.kind == "dask":  # the flat-prior MAP over the chunks (each Newton step a pass)
        q, th = _qmin_dask(d)
    elif d.flat is not None:  # the posterior's own (flat-prior) MAP, computed once
        try:
            th = np.asarray(d.flat._map, dtype=float)
        except ValueError:  # no finite mode: as the twin's solver would find
            q, th = _qmin_rows(d.family, d.D, d.S)
        else:
            q = -2.0 * float(_linalg_rows_value(th, d.D, d.S))
    else:
        q, th = _qmin_rows(d.family, d.D, d.S)
    if not (math.isfinite(q) and np.all(np.isfinite(th))):
        raise ValueError(
            "the residual statistic has no minimiser here (no GTLS / TLS solution: the "
            "fitted direction has a zero last entry)"
        )
    return q, th


# ---------------------------------------------------------------------- bootstrap
def _psd_sqrt(S: np.ndarray) -> np.ndarray:
    w, U = np.linalg.eigh(S)
    return U * np.sqrt(np.maximum(w, 0.0))


def _wishart_identity(nu: int, n: int, size: int, rng: np.random.Generator) -> np.ndarray:
    """``size`` draws of Wishart(nu, I_n) (Bartlett for nu >= n, else Z'Z)."""
    if nu <= 0:
        return np.zeros((size, n, n))
    if nu < n or nu <= 4 * n:
        Z = rng.standard_normal((size, nu, n))
        return np.swapaxes(Z, 1, 2) @ Z
    T = np.zeros((size, n, n))
    for i in range(n):
        T[:, i, i] = np.sqrt(rng.chisquare(nu - i, size))
        T[:, i, :i] = rng.standard_normal((size, i))
    return T @ np.swapaxes(T, 1, 2)


def _bootstrap_gram(d: _Data, t: np.ndarray, size: int, rng: np.random.Generator) -> np.ndarray:
    n, N, S = d.m + 1, d.n, d.Sigma
    St = S @ t
    P = np.eye(n) - np.outer(St, t) / float(t @ St)  # d_hat = P d
    G = P @ d.M @ P.T
    # the projected rows carry the noise P e_i: remove its expected moment so that the
    # replicates' true rows have the estimated (not the inflated) spread
    G = G - (N - d.m) * (P @ S @ P.T)
    lam, V = np.linalg.eigh(0.5 * (G + G.T))
    R = np.sqrt(np.maximum(lam, 0.0))[:, None] * V.T  # R'R = G
    Sh = _psd_sqrt(S)
    A = rng.standard_normal((size, n, n))
    W = _wishart_identity(N - n, n, size, rng)
    RA = R.T @ A @ Sh.T  # D_hat' E
    EE = Sh @ (np.swapaxes(A, 1, 2) @ A + W) @ Sh.T
    Mstar = G + RA + np.swapaxes(RA, 1, 2) + EE
    return _qmin_gram(0.5 * (Mstar + np.swapaxes(Mstar, 1, 2)), S)[0]


def _bootstrap_rows(d: _Data, theta: np.ndarray, size: int, rng: np.random.Generator):
    r"""Per-row noise: the common-``Sigma`` draw of the homoscedastic equivalent.

    At the MAP's weights :math:`w_i = 1 / t^T\Sigma_i t` (module docstring).
    """
    t = _linalg.extend(theta)
    s = np.einsum("i,nij,j->n", t, d.S, t)
    if not np.all(np.isfinite(s) & (s > 0)):
        raise ValueError(
            "the bootstrap null needs every row to be noisy in the fitted direction "
            "(t' Sigma_i t > 0); use null='chi2'"
        )
    w = 1.0 / s
    Sb = np.einsum("n,nij->ij", w, d.S) / float(w.sum())
    M = (d.D * (w / w.mean())[:, None]).T @ d.D
    eq = _Data(kind="gram", m=d.m, n=d.n, M=0.5 * (M + M.T), Sigma=0.5 * (Sb + Sb.T))
    return _bootstrap_gram(eq, t, size, rng)


def _scaled_chi2_p(q: float, sims: np.ndarray) -> tuple[float, float, float, float]:
    mu = float(np.mean(sims))
    var = float(np.var(sims, ddof=1))
    a = var / (2.0 * mu)
    nu = 2.0 * mu * mu / var
    lo = float(stats.chi2.cdf(q / a, nu))
    hi = float(stats.chi2.sf(q / a, nu))
    return lo, hi, mu, nu


# ---------------------------------------------------------------------- public entry
def fit_check(
    post: Any,
    *,
    null: str = "auto",
    size: int | None = None,
    rng: np.random.Generator | int | None = None,
) -> FitCheck:
    """Run the fit check of a B-(G)TLS posterior (the method ``fit_check`` of the three).

    Parameters
    ----------
    post : BGTLSPosterior, BTLSPosterior or NormalPriorTLSPosterior
        The posterior.
    null : {"auto", "chi2", "bootstrap"}
        See the method's docstring.
    size : int, optional
        Bootstrap replicates (default 400).
    rng : numpy.random.Generator or int, optional
        For the bootstrap; ``None`` is the fixed seed :data:`DEFAULT_SEED`.

    Returns
    -------
    FitCheck
        The result.
    """
    if null not in ("auto", "chi2", "bootstrap"):
        raise ValueError(f"`null` must be 'auto', 'chi2' or 'bootstrap'; got {null!r}")
    if size is not None:
        size = _validate.as_int(size, "size", minimum=20)
    d = _ingredients(post)
    if isinstance(d, str):
        raise ValueError(f"the fit check does not apply to this {type(post).__name__}: {d}")
    dof = d.n - d.m
    if dof < 1:
        raise ValueError(
            f"the fit check needs more rows than parameters: {d.n} row(s), {d.m} parameter(s)"
        )
    q, theta = _minimum(d)
    if null == "auto":
        null = "bootstrap" if (_noisy_regressors(d) and dof < BOOTSTRAP_BELOW) else "chi2"
    if null == "bootstrap" and d.kind == "dask":
        raise ValueError(
            "the bootstrap null needs the rows in memory; with per-row noise in a Dask array "
            "use null='chi2' (right where N - m >= 100 or the regressors are noise-free)"
        )
    if null == "chi2":
        lo, hi = float(stats.chi2.cdf(q, dof)), float(stats.chi2.sf(q, dof))
        mu, nu, B = float(dof), float(dof), 0
    else:
        gen = _validate.as_rng(DEFAULT_SEED if rng is None else rng)
        if d.kind == "gram":
            B = 400 if size is None else size
            sims = _bootstrap_gram(d, _linalg.extend(theta), B, gen)
        else:
            B = 400 if size is None else size
            sims = _bootstrap_rows(d, theta, B, gen)
        lo, hi, mu, nu = _scaled_chi2_p(q, sims)
    p = min(1.0, 2.0 * min(lo, hi))
    return FitCheck(
        statistic=float(q),
        dof=int(dof),
        res_var=float(q / dof),
        pvalue=p,
        pvalue_lower=lo,
        pvalue_upper=hi,
        null=null,
        size=B,
        null_mean=mu,
        null_dof=nu,
        theta=np.asarray(theta, dtype=float),
    )


def warn_once(post: Any, stacklevel: int = 3) -> None:
    """Warn with :class:`NoiseModelWarning` once per object when the fit check fails.

    Cheap: the chi-square p-value first; the calibrated null only where that is below
    0.02 and ``null="auto"`` would use it. Posteriors the check does not apply to
    (forgetting weights, no more rows than parameters) are skipped silently.
    """
    if getattr(post, "_noise_checked", False):
        return
    post._noise_checked = True
    # the check must never change what map() / interval() do: it runs silently and
    # any failure of its own (no solution, a singular block) just skips the note
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            d = _ingredients(post)
            if isinstance(d, str) or d.n - d.m < 1:
                return
            fc = fit_check(post, null="chi2")
            if fc.pvalue >= _SCREEN:
                return
            if _noisy_regressors(d) and fc.dof < BOOTSTRAP_BELOW:
                fc = fit_check(post, null="bootstrap")
        except (ValueError, TypeError, np.linalg.LinAlgError, ArithmeticError):
            return
    if fc.pvalue < WARN_PVALUE and math.isfinite(fc.statistic):
        warnings.warn(
            f"{type(post).__name__}: " + fc.message(), NoiseModelWarning, stacklevel=stacklevel
        )
