r"""Closed-form Gaussian variational Bayes for the 1-D normal-prior TLS posterior.

The target (thesis eqs. 5.14, 5.19 and 6.1 for m = 1) is the density of the scalar
parameter :math:`\theta` on :math:`\mathbb{R}` (Lebesgue measure)

.. math::

    \tilde p(\theta) = \exp\Big(\frac{t^\top \Omega\, t}{t^\top t}\Big)\,
    \mathcal N(\theta \mid \mu_p, \sigma_p^2), \qquad t = [\theta, -1]^\top, \qquad
    \Omega = -\frac{S}{2 s^2} = \begin{bmatrix} a & b \\ b & c \end{bmatrix},

with :math:`S = D^\top D` (rows :math:`d_i = [x_i, y_i]`, output last) and :math:`s^2`
the variance of the noise on both columns. Since :math:`t^\top S t = \sum_i (y_i -
\theta x_i)^2`, the exponent is the familiar
:math:`-\sum_i (y_i - \theta x_i)^2 / (2 s^2 (1 + \theta^2))`. :math:`\tilde p` is
unnormalised: its integral :math:`\tilde Z` is the evidence up to the likelihood's
constant :math:`(2\pi s^2)^{-N}`. It is proper (the likelihood factor is bounded).

The variational family is :math:`q = \mathcal N(\mu, \sigma^2)` and the ELBO is

.. math::

    \mathcal L(\mu, \sigma) = E_q[\log \tilde p(\theta)] + H[q]
    = \log \tilde Z - \mathrm{KL}(q \,\|\, p).

Derivation
----------
Write the Rayleigh quotient as a rational function,

.. math::

    \frac{t^\top\Omega t}{t^\top t} = \frac{a\theta^2 - 2b\theta + c}{1 + \theta^2}
    = a + \frac{c - a}{1 + \theta^2} - \frac{2b\,\theta}{1 + \theta^2}.

For :math:`\theta = \mu + \sigma\sqrt2\,u`, :math:`u \sim e^{-u^2}/\sqrt\pi`, and the
integral representation :math:`w(z) = \frac{i}{\pi}\int e^{-u^2}/(z - u)\,du`
(:math:`\operatorname{Im} z > 0`),

.. math::

    G := E_q\Big[\frac{1}{\theta - i}\Big] = \frac{i\sqrt{\pi}}{\sigma\sqrt2}\,
    w(z_0), \qquad z_0 = \frac{i - \mu}{\sigma\sqrt2}, \qquad
    \operatorname{Im} z_0 = \frac{1}{\sigma\sqrt2} > 0,

and, since :math:`1/(\theta - i) = (\theta + i)/(1 + \theta^2)`, with
:math:`K = \sqrt{\pi/2}/\sigma`, :math:`V = \operatorname{Re} w(z_0)`,
:math:`L = \operatorname{Im} w(z_0)`:

.. math::

    E_q\Big[\frac{1}{1+\theta^2}\Big] = \operatorname{Im} G = K V, \qquad
    E_q\Big[\frac{\theta}{1+\theta^2}\Big] = \operatorname{Re} G = -K L, \qquad
    E_q\Big[\frac{\theta^2}{1+\theta^2}\Big] = 1 - K V.

Hence the closed form implemented by :func:`elbo_1d`:

.. math::

    \mathcal L = a + K\big[(c - a) V + 2 b L\big]
    - \tfrac12 \log(2\pi\sigma_p^2) - \frac{\sigma^2 + (\mu - \mu_p)^2}{2\sigma_p^2}
    + \tfrac12 \log(2\pi e \sigma^2).

Gradient (:func:`elbo_1d_grad`): with :math:`w'(z) = 2i/\sqrt\pi - 2 z w(z)` (thesis
eq. 5.36, correct as printed), :math:`\partial z_0/\partial\mu = -1/(\sigma\sqrt2)`,
:math:`\partial z_0/\partial\sigma = -z_0/\sigma`,

.. math::

    \frac{\partial G}{\partial \mu} = -\frac{iK}{\sigma\sqrt2}\, w'(z_0), \qquad
    \frac{\partial G}{\partial \sigma} = -\frac{iK}{\sigma}\big(w(z_0) + z_0 w'(z_0)\big),

and :math:`\partial_p E_q[t^\top\Omega t/t^\top t] = (c - a)\operatorname{Im}
\partial_p G - 2b \operatorname{Re}\partial_p G`; the prior and entropy terms add
:math:`-(\mu - \mu_p)/\sigma_p^2` and :math:`-\sigma/\sigma_p^2 + 1/\sigma`.

Where the thesis's eq. (5.33) differs: (i) its left-hand side names only the
likelihood term but its right-hand side is the whole ELBO (5.32) without the prior's
constant :math:`-\frac12\log(2\pi\sigma_p^2)`; (ii) it is consistent only with
:math:`[[a, b], [b, c]] = D^\top D / \sigma_n^2` (that is :math:`-2\Omega`), not with
:math:`-D^\top D / (2\sigma_n^2)` of eq. (5.34); (iii) in that convention the term in
:math:`L` must read :math:`+2bL`, not :math:`-bL`; (iv) its :math:`\sigma` is the
standard deviation of :math:`q`, not the variance. Each statement is checked
numerically in ``tests/approx/test_vb1d.py``.

References
----------
.. [1] "Bayesian identification via generalized total least squares: applied to linear
   motor drives" (doctoral thesis), sections 5.3 and 5.5,
   eqs. (5.19), (5.31)-(5.36), (6.1).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike
from scipy import optimize

from .._validate import as_finite_array, as_psd_matrix
from ..special.faddeeva import DEFAULT_N, wofz, wofz_weideman

if TYPE_CHECKING:  # torch is imported where it is used: it takes seconds to import
    import torch

__all__ = [
    "VBConvergenceWarning",
    "gaussian_rational_expectations",
    "log_posterior_1d",
    "elbo_1d",
    "elbo_1d_grad",
    "elbo_1d_torch",
    "fit_vb_1d",
]

_SQRT2 = math.sqrt(2.0)
_SQRT_PI = math.sqrt(math.pi)
_LOG_2PI_E = math.log(2.0 * math.pi) + 1.0


class VBConvergenceWarning(UserWarning):
    """The variational optimisation stopped before reaching its tolerance.

    Examples
    --------
    A script that must not go on with an unconverged fit turns the warning into an error
    (this fit converges, so nothing is raised):

    >>> import warnings
    >>> import numpy as np
    >>> from bingham_bayes import Normal, NormalPriorTLSPosterior, VBConvergenceWarning
    >>> from bingham_bayes import simulate_eiv
    >>> D = simulate_eiv([1.8], 30, Sigma=0.5, rng=1)
    >>> post = NormalPriorTLSPosterior.from_data(D, 0.5, prior=Normal([1.0], [[10.0]]))
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("error", VBConvergenceWarning)
    ...     q = post.vb()
    >>> np.round(q.mean, 3), np.round(q.std, 3)
    (array([2.013]), array([0.322]))
    """


@dataclass(frozen=True)
class _Problem:
    """Validated target: ``Omega = [[a, b], [b, c]]`` and the prior ``N(mu_p, var_p)``."""

    a: float
    b: float
    c: float
    mu_p: float
    var_p: float


def _positive_scalar(x: float, name: str) -> float:
    arr = as_finite_array(x, name)
    if arr.ndim != 0:
        raise ValueError(f"`{name}` must be a scalar; got shape {arr.shape}")
    if arr <= 0:
        raise ValueError(f"`{name}` must be positive; got {float(arr)!r}")
    return float(arr)


def _problem(S: ArrayLike, noise_var: float, prior_mean: float, prior_var: float) -> _Problem:
    s_mat = as_finite_array(S, "S")
    if s_mat.shape != (2, 2):
        raise ValueError(f"`S` must be a 2 x 2 matrix (D'D for m = 1); got shape {s_mat.shape}")
    s_mat = as_psd_matrix(s_mat, "S")
    s2 = _positive_scalar(noise_var, "noise_var")
    mu_p = as_finite_array(prior_mean, "prior_mean")
    if mu_p.ndim != 0:
        raise ValueError(f"`prior_mean` must be a scalar; got shape {mu_p.shape}")
    var_p = _positive_scalar(prior_var, "prior_var")
    omega = -s_mat / (2.0 * s2)
    return _Problem(
        a=float(omega[0, 0]),
        b=float(omega[0, 1]),
        c=float(omega[1, 1]),
        mu_p=float(mu_p),
        var_p=var_p,
    )


def _mu_sigma(mu: ArrayLike, sigma: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    mu_arr = as_finite_array(mu, "mu")
    sigma_arr = as_finite_array(sigma, "sigma")
    if np.any(sigma_arr <= 0):
        bad = float(np.min(sigma_arr))
        raise ValueError(f"`sigma` must be positive (a standard deviation); got {bad!r}")
    try:
        return np.broadcast_arrays(mu_arr, sigma_arr)
    except ValueError as exc:
        raise ValueError(
            f"`mu` and `sigma` must broadcast; got shapes {mu_arr.shape} and {sigma_arr.shape}"
        ) from exc


def _out(x: np.ndarray) -> float | np.ndarray:
    return float(x) if x.ndim == 0 else x


def _g_and_w(mu: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``G = E_q[1/(theta - i)]``, ``z0`` and ``w(z0)``."""
    z0 = (1j - mu) / (sigma * _SQRT2)
    w = wofz(z0)
    k = _SQRT_PI / (sigma * _SQRT2)
    return 1j * k * w, z0, w


def gaussian_rational_expectations(
    mu: ArrayLike, sigma: ArrayLike
) -> tuple[float | np.ndarray, float | np.ndarray, float | np.ndarray]:
    r"""Gaussian expectations of the rational functions in the TLS Rayleigh quotient.

    Parameters
    ----------
    mu : array_like
        Mean of :math:`\theta \sim \mathcal N(\mu, \sigma^2)`; broadcast with ``sigma``.
    sigma : array_like
        Standard deviation, positive.

    Returns
    -------
    e1 : float or numpy.ndarray
        :math:`E[1/(1+\theta^2)] = K \operatorname{Re} w(z_0)`.
    e_theta : float or numpy.ndarray
        :math:`E[\theta/(1+\theta^2)] = -K \operatorname{Im} w(z_0)`.
    e_theta2 : float or numpy.ndarray
        :math:`E[\theta^2/(1+\theta^2)] = 1 - K \operatorname{Re} w(z_0)`; accurate in
        absolute terms (about ``1e-16``), not relative ones, where it is tiny
        (:math:`\mu \approx 0`, small :math:`\sigma`).

    Raises
    ------
    ValueError
        If ``mu`` or ``sigma`` is non-finite, ``sigma <= 0`` or the shapes do not
        broadcast.

    Notes
    -----
    :math:`K = \sqrt{\pi/2}/\sigma`, :math:`z_0 = (i - \mu)/(\sigma\sqrt2)`; derivation
    in the module docstring.

    Examples
    --------
    >>> from bingham_bayes.approx.vb1d import gaussian_rational_expectations
    >>> e1, _, _ = gaussian_rational_expectations(0.0, 1e-9)   # q ~ point mass at 0
    >>> round(e1, 12)
    1.0
    """
    mu_arr, sigma_arr = _mu_sigma(mu, sigma)
    g, _, _ = _g_and_w(mu_arr, sigma_arr)
    e1 = g.imag
    return _out(e1), _out(g.real), _out(1.0 - e1)


def log_posterior_1d(
    theta: ArrayLike, *, S: ArrayLike, noise_var: float, prior_mean: float, prior_var: float
) -> float | np.ndarray:
    r"""Unnormalised log posterior :math:`\log\tilde p(\theta)` (thesis eq. 5.19, m = 1).

    Parameters
    ----------
    theta : array_like
        Parameter values, any shape.
    S : array_like
        ``D'D``, shape ``(2, 2)``, symmetric positive semi-definite (output last).
    noise_var : float
        Variance :math:`s^2 > 0` of the noise on each column of ``D``.
    prior_mean : float
        Prior mean :math:`\mu_p`.
    prior_var : float
        Prior variance :math:`\sigma_p^2 > 0`.

    Returns
    -------
    float or numpy.ndarray
        :math:`t^\top\Omega t / t^\top t + \log\mathcal N(\theta\mid\mu_p,\sigma_p^2)`,
        shape of ``theta``; a density on :math:`\mathbb R` (Lebesgue measure), not
        normalised.

    Raises
    ------
    ValueError
        On invalid ``theta``, ``S``, ``noise_var``, ``prior_mean`` or ``prior_var``.
    """
    p = _problem(S, noise_var, prior_mean, prior_var)
    th = as_finite_array(theta, "theta")
    quad = (p.a * th**2 - 2.0 * p.b * th + p.c) / (1.0 + th**2)
    log_prior = -0.5 * math.log(2.0 * math.pi * p.var_p) - (th - p.mu_p) ** 2 / (2.0 * p.var_p)
    return _out(quad + log_prior)


def _elbo(p: _Problem, mu: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    g, _, _ = _g_and_w(mu, sigma)
    e_quad = p.a + (p.c - p.a) * g.imag - 2.0 * p.b * g.real
    e_prior = -0.5 * math.log(2.0 * math.pi * p.var_p) - (sigma**2 + (mu - p.mu_p) ** 2) / (
        2.0 * p.var_p
    )
    entropy = 0.5 * _LOG_2PI_E + np.log(sigma)
    return e_quad + e_prior + entropy


def _elbo_grad(p: _Problem, mu: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    g, z0, w = _g_and_w(mu, sigma)
    wp = 2j / _SQRT_PI - 2.0 * z0 * w
    ik = 1j * _SQRT_PI / (sigma * _SQRT2)
    dg_dmu = -ik * wp / (sigma * _SQRT2)
    dg_dsigma = -ik * (w + z0 * wp) / sigma
    d_mu = (p.c - p.a) * dg_dmu.imag - 2.0 * p.b * dg_dmu.real - (mu - p.mu_p) / p.var_p
    d_sigma = (
        (p.c - p.a) * dg_dsigma.imag - 2.0 * p.b * dg_dsigma.real - sigma / p.var_p + 1.0 / sigma
    )
    return d_mu, d_sigma


def elbo_1d(
    mu: ArrayLike,
    sigma: ArrayLike,
    *,
    S: ArrayLike,
    noise_var: float,
    prior_mean: float,
    prior_var: float,
) -> float | np.ndarray:
    r"""Closed-form ELBO of :math:`q = \mathcal N(\mu, \sigma^2)` for the 1-D posterior.

    Parameters
    ----------
    mu : array_like
        Variational mean; broadcast with ``sigma``.
    sigma : array_like
        Variational standard deviation, positive.
    S : array_like
        ``D'D``, shape ``(2, 2)``, symmetric positive semi-definite (output last).
    noise_var : float
        Variance :math:`s^2 > 0` of the noise on each column of ``D``.
    prior_mean : float
        Prior mean :math:`\mu_p`.
    prior_var : float
        Prior variance :math:`\sigma_p^2 > 0`.

    Returns
    -------
    float or numpy.ndarray
        :math:`E_q[\log\tilde p] + H[q] = \log\tilde Z - \mathrm{KL}(q\|p)`, with
        :math:`\tilde p` of :func:`log_posterior_1d`; shape of the broadcast of ``mu``
        and ``sigma``.

    Raises
    ------
    ValueError
        If an argument is non-finite, ``sigma <= 0``, ``S`` is not a 2 x 2 symmetric
        positive semi-definite matrix, or ``noise_var`` / ``prior_var`` is not positive.

    Notes
    -----
    .. math::

        \mathcal L = a + K\big[(c - a) V + 2 b L\big]
        - \tfrac12 \log(2\pi\sigma_p^2) - \frac{\sigma^2 + (\mu - \mu_p)^2}{2\sigma_p^2}
        + \tfrac12 \log(2\pi e \sigma^2),

    :math:`[[a, b], [b, c]] = -S/(2 s^2)`, :math:`K = \sqrt{\pi/2}/\sigma`,
    :math:`V + iL = w((i - \mu)/(\sigma\sqrt2))` (``scipy.special.wofz``). Thesis eq.
    (5.33), corrected (see the module docstring).

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes.approx.vb1d import elbo_1d
    >>> S = np.array([[50.0, 90.0], [90.0, 170.0]])
    >>> val = elbo_1d(1.8, 0.1, S=S, noise_var=0.5, prior_mean=0.0, prior_var=10.0)
    >>> bool(np.isfinite(val))
    True
    """
    p = _problem(S, noise_var, prior_mean, prior_var)
    mu_arr, sigma_arr = _mu_sigma(mu, sigma)
    return _out(_elbo(p, mu_arr, sigma_arr))


def elbo_1d_grad(
    mu: ArrayLike,
    sigma: ArrayLike,
    *,
    S: ArrayLike,
    noise_var: float,
    prior_mean: float,
    prior_var: float,
) -> tuple[float | np.ndarray, float | np.ndarray]:
    r"""Analytic gradient of :func:`elbo_1d` with respect to ``(mu, sigma)``.

    Parameters
    ----------
    mu : array_like
        Variational mean; broadcast with ``sigma``.
    sigma : array_like
        Variational standard deviation, positive.
    S : array_like
        ``D'D``, shape ``(2, 2)``, symmetric positive semi-definite (output last).
    noise_var : float
        Variance :math:`s^2 > 0` of the noise on each column of ``D``.
    prior_mean : float
        Prior mean :math:`\mu_p`.
    prior_var : float
        Prior variance :math:`\sigma_p^2 > 0`.

    Returns
    -------
    d_mu : float or numpy.ndarray
        :math:`\partial\mathcal L/\partial\mu`.
    d_sigma : float or numpy.ndarray
        :math:`\partial\mathcal L/\partial\sigma`.

    Raises
    ------
    ValueError
        On invalid arguments, as :func:`elbo_1d`.

    Notes
    -----
    Uses :math:`w'(z) = 2i/\sqrt\pi - 2 z w(z)` (thesis eq. 5.36) and the chain rule
    through :math:`z_0 = (i - \mu)/(\sigma\sqrt2)`; formulas in the module docstring.

    Accuracy: for large :math:`|z_0|` (small :math:`\sigma` or large :math:`|\mu|/\sigma`)
    the two terms of :math:`w'` cancel (:math:`|w'| \sim |z_0|^{-2}`), so the gradient
    carries an absolute round-off of about :math:`10^{-16}\,|\Omega|\,|z_0|/\sigma^2`
    (e.g. ``1e-3`` at ``N = 1e5``, ``sigma = 5e-3``, where the terms are ``O(1e7)``).
    :func:`elbo_1d_torch` with autograd differentiates Weideman's rational form and does
    not cancel; :func:`fit_vb_1d` accounts for the round-off in its stopping rule.
    """
    p = _problem(S, noise_var, prior_mean, prior_var)
    mu_arr, sigma_arr = _mu_sigma(mu, sigma)
    d_mu, d_sigma = _elbo_grad(p, mu_arr, sigma_arr)
    return _out(d_mu), _out(d_sigma)


def elbo_1d_torch(
    mu: torch.Tensor,
    sigma: torch.Tensor,
    *,
    S: ArrayLike,
    noise_var: float,
    prior_mean: float,
    prior_var: float,
    n: int = DEFAULT_N,
) -> torch.Tensor:
    r"""ELBO of :func:`elbo_1d` in torch, through :func:`wofz_weideman` (autograd works).

    Parameters
    ----------
    mu : torch.Tensor
        Variational mean (real, float64 recommended); broadcast with ``sigma``.
    sigma : torch.Tensor
        Variational standard deviation, positive.
    S : array_like
        ``D'D``, shape ``(2, 2)``, symmetric positive semi-definite (output last).
    noise_var : float
        Variance :math:`s^2 > 0` of the noise on each column of ``D``.
    prior_mean : float
        Prior mean :math:`\mu_p`.
    prior_var : float
        Prior variance :math:`\sigma_p^2 > 0`.
    n : int, optional
        Number of terms of Weideman's approximation.

    Returns
    -------
    torch.Tensor
        Float64 tensor of the broadcast shape of ``mu`` and ``sigma``.

    Raises
    ------
    ValueError
        On invalid arguments, as :func:`elbo_1d`.

    Notes
    -----
    Agrees with :func:`elbo_1d` to the accuracy of Weideman's approximation times the
    scale :math:`\max(|a|, |c|, |b|)` of :math:`\Omega`.
    """
    import torch

    p = _problem(S, noise_var, prior_mean, prior_var)
    mu_t = torch.as_tensor(mu, dtype=torch.float64)
    sigma_t = torch.as_tensor(sigma, dtype=torch.float64)
    _mu_sigma(mu_t.detach().numpy(), sigma_t.detach().numpy())  # validation only
    z0 = torch.complex(-mu_t, torch.ones_like(mu_t)) / (sigma_t * _SQRT2)
    g = 1j * (_SQRT_PI / (sigma_t * _SQRT2)) * wofz_weideman(z0, n=n)
    e_quad = p.a + (p.c - p.a) * g.imag - 2.0 * p.b * g.real
    e_prior = -0.5 * math.log(2.0 * math.pi * p.var_p) - (sigma_t**2 + (mu_t - p.mu_p) ** 2) / (
        2.0 * p.var_p
    )
    entropy = 0.5 * _LOG_2PI_E + torch.log(sigma_t)
    return e_quad + e_prior + entropy


def _log_post_derivs(p: _Problem, th: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Value, first and second derivative of ``log p~`` (without the prior's constant)."""
    u = 1.0 + th**2
    g1, g1p, g1pp = 1.0 / u, -2.0 * th / u**2, (6.0 * th**2 - 2.0) / u**3
    g2, g2p, g2pp = th / u, (1.0 - th**2) / u**2, (2.0 * th**3 - 6.0 * th) / u**3
    k, m = p.c - p.a, -2.0 * p.b
    val = p.a + k * g1 + m * g2 - (th - p.mu_p) ** 2 / (2.0 * p.var_p)
    return val, k * g1p + m * g2p - (th - p.mu_p) / p.var_p, k * g1pp + m * g2pp - 1.0 / p.var_p


def _laplace_start(p: _Problem, s_mat: np.ndarray) -> tuple[float, float]:
    """Global MAP (grid then bounded refinement) and Laplace standard deviation."""
    # The TLS direction: eigenvector of S for its smallest eigenvalue, theta = -v1 / v2.
    _, vecs = np.linalg.eigh(s_mat)
    v = vecs[:, 0]
    sd_p = math.sqrt(p.var_p)
    centres = [p.mu_p]
    if abs(v[1]) > 1e-12 * abs(v[0]):
        centres.append(float(-v[0] / v[1]))
    lo = min(min(centres), p.mu_p - 10.0 * sd_p) - 1.0
    hi = max(max(centres), p.mu_p + 10.0 * sd_p) + 1.0
    grid = np.unique(np.concatenate([np.linspace(lo, hi, 4001), centres]))
    vals = _log_post_derivs(p, grid)[0]
    i = int(np.argmax(vals))
    a_, b_ = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    res = optimize.minimize_scalar(
        lambda x: -float(_log_post_derivs(p, np.asarray(x))[0]),
        bounds=(a_, b_),
        method="bounded",
        options={"xatol": 1e-12 * max(1.0, abs(grid[i]))},
    )
    th0 = float(res.x)
    curv = float(_log_post_derivs(p, np.asarray(th0))[2])
    sd0 = 1.0 / math.sqrt(-curv) if curv < 0 else (b_ - a_)
    return th0, sd0


def fit_vb_1d(
    *,
    S: ArrayLike,
    noise_var: float,
    prior_mean: float,
    prior_var: float,
    gtol: float = 1e-10,
    maxiter: int = 500,
) -> tuple[float, float]:
    r"""Fixed-form Gaussian VB: maximise the closed-form ELBO over ``(mu, sigma > 0)``.

    Parameters
    ----------
    S : array_like
        ``D'D``, shape ``(2, 2)``, symmetric positive semi-definite (output last).
    noise_var : float
        Variance :math:`s^2 > 0` of the noise on each column of ``D``.
    prior_mean : float
        Prior mean :math:`\mu_p`.
    prior_var : float
        Prior variance :math:`\sigma_p^2 > 0`.
    gtol : float, optional
        Tolerance on the gradient in the standardised coordinates
        :math:`((\mu - \mu_0)/\sigma_0, \log(\sigma/\sigma_0))`.
    maxiter : int, optional
        Maximum number of BFGS iterations.

    Returns
    -------
    mu : float
        Mean of the optimal :math:`q = \mathcal N(\mu, \sigma^2)` (the minimiser of
        :math:`\mathrm{KL}(q\|p)`, thesis eq. 5.35).
    sigma : float
        Its standard deviation.

    Raises
    ------
    ValueError
        On invalid arguments, as :func:`elbo_1d`.

    Warns
    -----
    VBConvergenceWarning
        If BFGS stops before the gradient norm falls below ``gtol`` (the message gives
        the reached norm).

    Notes
    -----
    Starts from the Laplace approximation at the global MAP :math:`(\mu_0, \sigma_0)`
    (a grid over the prior's :math:`\pm 10\sigma_p` and the TLS solution, then a bounded
    scalar refinement), and runs BFGS with the analytic gradient
    (:func:`elbo_1d_grad`) over the standardised, unconstrained coordinates above, so
    that :math:`\sigma > 0` holds by construction.
    """
    p = _problem(S, noise_var, prior_mean, prior_var)
    s_mat = as_psd_matrix(as_finite_array(S, "S"), "S")
    mu0, sd0 = _laplace_start(p, s_mat)

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(mu0 + sd0 * x[0]), np.asarray(sd0 * math.exp(x[1]))

    def grad(x: np.ndarray) -> np.ndarray:
        mu, sigma = unpack(x)
        d_mu, d_sigma = _elbo_grad(p, mu, sigma)
        return -np.array([float(d_mu) * sd0, float(d_sigma) * float(sigma)])

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        mu, sigma = unpack(x)
        return -float(_elbo(p, mu, sigma)), grad(x)

    res = optimize.minimize(
        fun, np.zeros(2), jac=True, method="BFGS", options={"gtol": gtol, "maxiter": maxiter}
    )
    # The ELBO's value carries round-off of about eps * |a|, which stops BFGS's line search
    # early when the posterior is concentrated; a few Newton steps on the (analytic, much
    # less noisy) gradient, with a central-difference Hessian, polish the optimum.
    x, g = res.x, grad(res.x)
    tol = max(gtol, _grad_roundoff(p, *unpack(x), sd0))
    for _ in range(20):
        if np.max(np.abs(g)) <= tol:
            break
        h = 1e-4
        hess = np.column_stack([(grad(x + h * e) - grad(x - h * e)) / (2.0 * h) for e in np.eye(2)])
        try:
            step = np.linalg.solve(0.5 * (hess + hess.T), g)
        except np.linalg.LinAlgError:
            break
        x_new = x - step
        g_new = grad(x_new)
        if not np.max(np.abs(g_new)) < np.max(np.abs(g)):
            break
        x, g = x_new, g_new
        tol = max(gtol, _grad_roundoff(p, *unpack(x), sd0))
    gnorm = float(np.max(np.abs(g)))
    if gnorm > tol:
        warnings.warn(
            f"VB optimisation did not converge: gradient norm {gnorm:.3g} (standardised "
            f"coordinates) > tolerance {tol:.3g} after {res.nit} BFGS iterations "
            f"({res.message})",
            VBConvergenceWarning,
            stacklevel=2,
        )
    mu, sigma = unpack(x)
    return float(mu), float(sigma)


def _grad_roundoff(p: _Problem, mu: np.ndarray, sigma: np.ndarray, sd0: float) -> float:
    """Estimated round-off of the standardised gradient.

    ``w'(z) = 2i/sqrt(pi) - 2 z w(z)`` cancels for large ``|z|`` (``|w'| ~ |z|^-2``
    while each term is ``O(1)``), so the bound uses the size of the terms, not of the
    result: 64 eps times the largest term of each component.
    """
    _, z0, w = _g_and_w(mu, sigma)
    s, az, aw = float(sigma), abs(complex(z0)), abs(complex(w))
    wp_terms = 2.0 / _SQRT_PI + 2.0 * az * aw
    k = _SQRT_PI / (s * _SQRT2)
    scale_omega = abs(p.c - p.a) + 2.0 * abs(p.b)
    t_mu = scale_omega * k * wp_terms / (s * _SQRT2) + abs(float(mu) - p.mu_p) / p.var_p
    t_sigma = scale_omega * k * (aw + az * wp_terms) / s + s / p.var_p + 1.0 / s
    return float(64.0 * np.finfo(float).eps * max(sd0 * t_mu, s * t_sigma))
