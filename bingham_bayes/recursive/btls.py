r"""Recursive B-TLS approximations (thesis section 5.6, Algorithms 7, 8, 9).

Model of chapter 5: equal, independent noise of variance :math:`s^2` on every column of
a sample :math:`d = [x; y]`, so the likelihood of ``k`` samples (with forgetting) is
:math:`\exp(t^T\Omega_D t / t^T t)`, :math:`\Omega_D = -\sum_i \lambda^{k-i} d_i d_i^T /
(2 s^2)`, :math:`t = [\theta; -1]`.

- :class:`IILRTLS` (Alg. 7): Bingham prior; RTLS inverse iteration for the mode and
  the Laplace precision at the current estimate.
- :class:`LRTLS` (Alg. 8): normal prior; Levenberg-Marquardt steps on the log posterior
  per sample and the Laplace precision.
- :class:`VBRTLS` (Alg. 9): normal prior; Levenberg-Marquardt steps on the ELBO per
  sample (closed form of :mod:`bingham_bayes.approx.vb1d` for m = 1, Gauss-Hermite
  cubature with autograd derivatives for m <= 4).

Their batch counterparts are :class:`~bingham_bayes.distributions.btls.BTLSPosterior`
(``map``, ``laplace(jacobian=False)``) and
:class:`~bingham_bayes.distributions.btls.NormalPriorTLSPosterior` (``map``, ``laplace``,
``vb``) of the same forgotten :math:`\Omega`.
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np
from numpy.typing import ArrayLike
from scipy import special

from .. import _linalg, _validate
from ..distributions._vb1d import VBConvergenceWarning
from ..distributions.normal import Normal
from ._base import (
    RecursiveEstimator,
    as_bool,
    extend1,
    information_step,
    inverse_or_raise,
    normal_or_raise,
    ratio_derivatives_1,
    theta_from_direction,
)

__all__ = ["IILRTLS", "LRTLS", "VBRTLS", "elbo_derivatives", "elbo_derivatives_cubature"]


def _noise_var(noise_var: float) -> float:
    return _validate.as_real_scalar(noise_var, "noise_var", positive=True)


def _as_normal_prior(prior_mean: ArrayLike, prior_cov: ArrayLike) -> Normal:
    """``Normal(prior_mean, prior_cov)``, its messages naming these two arguments."""
    mu = _validate.as_finite_array(prior_mean, "prior_mean")
    if mu.ndim == 0:
        mu = mu.reshape(1)
    if mu.ndim != 1 or mu.shape[0] < 1:
        raise ValueError(f"`prior_mean` must have shape (m,); got shape {mu.shape}")
    m = mu.shape[0]
    C = _validate.as_finite_array(prior_cov, "prior_cov")
    if C.ndim == 0 and m == 1:
        C = C.reshape(1, 1)
    if C.shape != (m, m):
        raise ValueError(
            f"`prior_cov` must have shape ({m}, {m}) to match `prior_mean`; got shape {C.shape}"
        )
    C = _validate.as_psd_matrix(C, "prior_cov", strict=True)
    try:
        return Normal(mu, C)
    except ValueError as exc:  # a borderline definiteness test of Normal's own
        raise ValueError(str(exc).replace("`cov`", "`prior_cov`")) from None


def _damping(damping0: float, damping_bounds: tuple[float, float], iota: float, i_max: int):
    if isinstance(damping_bounds, (str, bytes)) or np.ndim(damping_bounds) != 1 or (
        len(damping_bounds) != 2
    ):
        raise TypeError(
            f"`damping_bounds` must be a pair (lower, upper) of numbers; got {damping_bounds!r}"
        )
    lo, hi = (_validate.as_real_scalar(b, "damping_bounds") for b in damping_bounds)
    if not 0.0 < lo <= hi:
        raise ValueError(
            f"`damping_bounds` must be finite with 0 < lower <= upper; got {damping_bounds!r}"
        )
    lam0 = _validate.as_real_scalar(damping0, "damping0")
    if not (lo <= lam0 <= hi):
        raise ValueError(
            f"`damping0` must lie in `damping_bounds` {damping_bounds}; got {damping0!r}"
        )
    iota = _validate.as_real_scalar(iota, "iota")
    if not iota > 1.0:
        raise ValueError(f"`iota` must be a finite number > 1; got {iota!r}")
    i_max = _validate.as_int(i_max, "i_max", minimum=1)
    return lam0, lo, hi, iota, i_max


def _damped_factor(H: np.ndarray, damp: float, iota: float, hi: float):
    """Cholesky factor of ``H + damp I`` with the damping raised until it exists.

    The damping is multiplied by ``iota`` (capped at ``hi``) until ``H + damp I`` is
    positive definite; returns ``(L, damp)``, or ``(None, hi)`` where even ``H + hi I``
    is not.
    """
    eye = np.eye(H.shape[0])
    while True:
        try:
            return np.linalg.cholesky(H + damp * eye), damp
        except np.linalg.LinAlgError:
            if damp >= hi:
                return None, hi
            damp = min(damp * iota, hi)


#: Consecutive samples without a VBRTLS step (non-convex ELBO) before it warns.
_STALL_WARN = 10


def _converged(J: float, J_new: float, step: np.ndarray, z: np.ndarray) -> bool:
    """Whether an accepted trial changed the objective or the iterate only by round-off.

    The rule of :meth:`LRTLS.update` / :meth:`VBRTLS.update` for stopping a sample's
    trials before ``i_max``: the decrease ``J - J_new`` is at most ``8 eps max(|J|, 1)``
    or every entry of the step is at most ``8 eps (1 + max |z|)`` (eps = 2^-52).
    """
    eps8 = 8.0 * np.finfo(float).eps
    if J - J_new <= eps8 * max(abs(J), 1.0):
        return True
    return float(np.max(np.abs(step))) <= eps8 * (1.0 + float(np.max(np.abs(z))))


class IILRTLS(RecursiveEstimator):
    r"""Inverse-iteration Laplace RTLS (thesis Algorithm 7): B-TLS with a Bingham prior.

    Parameters
    ----------
    m : int
        Number of parameters; a sample has length ``m + 1``.
    noise_var : float
        Noise variance :math:`s^2` of every column.
    prior : array_like, shape (m + 1, m + 1), optional
        Symmetric Bingham prior matrix :math:`\Phi_p` in the package's convention
        (density :math:`\exp(v^T\Phi_p v)` of :math:`v = t/|t|`, eq. 5.13 as
        ``Bingham(Phi_p)``); default ``None``, the uniform prior on the sphere.
    theta0 : array_like, shape (m,), optional
        Initial estimate :math:`\mu_0`; default the prior's mode (zeros for the uniform
        prior).
    shift : float, optional
        Isotropic shift :math:`\kappa_0 > 0` (default 10) making the initial
        information positive definite; it does not change the posterior (see Notes).
    forgetting : float, optional
        :math:`\lambda \in (0, 1]` (the thesis's Algorithm 7 has none; added here).
    forget_prior : bool, optional
        Forget the prior with the data (default ``False``: the prior is kept, which
        bounds :math:`P`).

    Raises
    ------
    TypeError
        For an option of the wrong type (e.g. ``forgetting='0.9x'`` or ``None``, a bool
        or float ``m``, a complex array), naming it.
    ValueError
        For bad ``m``, ``noise_var``, ``prior``, ``theta0``, ``shift`` or ``forgetting``.

    Notes
    -----
    The posterior of :math:`v` is ``Bingham(Omega)`` with
    :math:`\Omega = \Phi_p - \sum_i\lambda^{k-i} d_i d_i^T / (2s^2)` (eq. 5.18). As
    :math:`v^T v = 1`, :math:`\Omega` and :math:`\Omega - \kappa I` define the same
    distribution; the algorithm inverts :math:`P^{-1} = \kappa I - \Omega` with
    :math:`\kappa = \lambda_{max}(\Phi_p) + \kappa_0`, recursively by eq. (5.37)
    (Sherman-Morrison with weight :math:`1/(2s^2)`, plus forgetting). The thesis's
    :math:`P \leftarrow \Phi_p^{-1}` (line 3) with Tab. 6.1's :math:`\Phi_p =
    \mathrm{diag}(10, 10)` is this with the uniform prior and :math:`\kappa_0 = 10`: it
    is written in the :math:`\exp(-v^T\Phi v)` convention of eq. 2.9, i.e. the
    package's :math:`-\Phi_p`. Per sample: :math:`z = P[\hat\mu; -1]` and
    :math:`\hat\mu = -z_{1:m}/z_{m+1}` (line 7 prints :math:`V_{12}/v_{22}`: the minus
    sign is missing; the loop index ``k`` / sample ``d_i`` mismatch is also a typo).
    The Laplace covariance :math:`\hat\Sigma_B` of lines 2 and 8 (Lemma 5, eq. 5.22, which is
    garbled) is taken as the inverse of :math:`-\nabla^2_\theta\, t^T\Omega t / t^T t`
    at :math:`\hat\mu`, the Laplace approximation of the likelihood-times-prior
    kernel without the Jacobian of :math:`\theta \mapsto v` (as
    :meth:`~bingham_bayes.distributions.btls.BTLSPosterior.laplace` with
    ``jacobian=False``).

    Examples
    --------
    Uniform Bingham prior, noise variance 0.1 on both columns; the streaming estimate and
    Laplace fit follow the batch B-TLS posterior's MAP and ``laplace(jacobian=False)``:

    >>> import numpy as np
    >>> from bingham_bayes import BTLSPosterior, simulate_eiv
    >>> from bingham_bayes.recursive import IILRTLS
    >>> D = simulate_eiv([1.5], 400, Sigma=0.1, rng=0)
    >>> q = IILRTLS(1, noise_var=0.1).update_many(D).posterior
    >>> batch = BTLSPosterior.from_data(D, 0.1).laplace(jacobian=False)
    >>> np.round([q.mean[0], q.std[0]], 3), np.round([batch.mean[0], batch.std[0]], 3)
    (array([1.471, 0.028]), array([1.471, 0.028]))
    """

    algorithm = "IILRTLS"
    _fields = {
        "theta": "m",
        "precision": "mm",
        "P": "nn",
        "R": "nn",
        "Rp": "nn",
        "noise_var": "float",
        "forgetting": "float",
        "forget_prior": "bool",
        "n": "int",
        "n_resync": "int",
    }

    def __init__(
        self,
        m: int,
        *,
        noise_var: float,
        prior: ArrayLike | None = None,
        theta0: ArrayLike | None = None,
        shift: float = 10.0,
        forgetting: float = 1.0,
        forget_prior: bool = False,
    ):
        self._m = m = _validate.as_int(m, "m", minimum=1)
        n = m + 1
        self._noise_var = _noise_var(noise_var)
        kappa0 = _validate.as_real_scalar(shift, "shift", positive=True)
        if prior is None:
            Phi = np.zeros((n, n))
        else:
            Phi = _validate.as_symmetric_matrix(prior, "prior")
            if Phi.shape != (n, n):
                raise ValueError(f"`prior` must have shape ({n}, {n}); got {Phi.shape}")
        ev, U = np.linalg.eigh(Phi)
        self._Rp = (ev[-1] + kappa0) * np.eye(n) - Phi
        self._Rp = 0.5 * (self._Rp + self._Rp.T)
        if theta0 is not None:
            th0 = _validate.as_finite_array(theta0, "theta0")
            if th0.shape != (m,):
                raise ValueError(f"`theta0` must have shape ({m},); got {th0.shape}")
        elif prior is not None and abs(U[-1, -1]) > 1e-12 and ev[-1] > ev[-2]:
            th0 = -U[:-1, -1] / U[-1, -1]
        else:
            th0 = np.zeros(m)
        self._theta = np.array(th0, dtype=np.float64)
        self._R = self._Rp.copy()
        self._P = inverse_or_raise(self._Rp, "shift" if prior is None else "prior")
        self._forgetting = _validate.as_forgetting(forgetting)
        self._forget_prior = as_bool(forget_prior, "forget_prior")
        self._n = 0
        self._n_resync = 0
        self._precision = self._laplace_precision(self._R, self._theta)

    @staticmethod
    def _laplace_precision(R: np.ndarray, theta: np.ndarray) -> np.ndarray:
        return -ratio_derivatives_1(theta, -R, np.eye(R.shape[0]))[2]

    def _step(self, d: np.ndarray) -> None:
        w = 0.5 / self._noise_var
        R, P, resync = information_step(
            self._R, self._P, self._Rp, d, w, self._forgetting, self._forget_prior
        )
        th = theta_from_direction(P @ extend1(self._theta))
        prec = self._laplace_precision(R, th)
        if not np.isfinite(prec).all():
            raise FloatingPointError("the Laplace precision is not finite; state unchanged")
        self._R, self._P, self._theta, self._precision = R, P, th, prec
        self._n += 1
        self._n_resync += int(resync)

    @property
    def Omega(self) -> np.ndarray:  # noqa: N802
        r"""Posterior matrix :math:`-P^{-1} = \Omega - \kappa I` (the Bingham of :math:`\Omega`)."""
        return -self._R.copy()

    @property
    def precision(self) -> np.ndarray:
        """Laplace precision at :attr:`estimate`, shape ``(m, m)`` (a copy)."""
        return self._precision.copy()

    @property
    def posterior(self) -> Normal:
        r"""Laplace approximation :math:`q_L(\theta|\hat\mu)` on R^m (Lebesgue).

        Raises
        ------
        ValueError
            If the precision at the estimate is not positive definite.
        """
        return normal_or_raise(self._theta, self._precision, "Laplace")


class LRTLS(RecursiveEstimator):
    r"""Recursive Laplace TLS (thesis Algorithm 8): normal prior, LM steps per sample.

    Parameters
    ----------
    prior_mean : array_like, shape (m,)
        Prior mean :math:`\mu_p` (also the initial estimate).
    prior_cov : array_like, shape (m, m)
        Prior covariance :math:`\Sigma_p`, symmetric positive definite (a scalar for
        m = 1).
    noise_var : float
        Noise variance :math:`s^2` of every column.
    forgetting : float, optional
        :math:`\lambda \in (0, 1]` applied to the data term only (the prior is kept, as
        :meth:`~bingham_bayes.distributions.btls.NormalPriorTLSPosterior.update`).
    i_max : int, optional
        Most Levenberg-Marquardt trials per sample (thesis: 1 suffices); a sample's
        trials stop earlier once converged (see Notes), so a large ``i_max`` iterates
        each sample to the mode.
    damping0 : float, optional
        Initial damping :math:`\lambda_0` (Tab. 6.1: ``1e-10``).
    damping_bounds : tuple of float, optional
        :math:`[\lambda_{min}, \lambda_{max}]` (Tab. 6.1: ``(1e-10, 1e10)``).
    iota : float, optional
        Damping factor :math:`\iota > 1` (Tab. 6.1: 2).

    Raises
    ------
    TypeError
        For an option of the wrong type (e.g. ``forgetting='0.9x'`` or ``None``, a bool
        or float ``m``, a complex array), naming it.
    ValueError
        For a bad prior, ``noise_var``, ``forgetting`` or damping settings.

    Notes
    -----
    With :math:`J(\theta) = -t^T\Omega t / t^T t + \tfrac12 (\theta - \mu_p)^T
    \Sigma_p^{-1} (\theta - \mu_p)` (the negative log posterior up to a constant), per
    sample: :math:`\Omega \leftarrow \lambda\Omega - d d^T / (2s^2)`, then ``i_max``
    trials :math:`\hat\mu = \mu - (H + \lambda_d I)^{-1} g` (:math:`g, H` the gradient
    and Hessian of :math:`J` at :math:`\mu`), accepted (damping / :math:`\iota`) when
    :math:`J(\hat\mu) \le J(\mu)`, else rejected (damping :math:`\times\,\iota`).
    Where :math:`H + \lambda_d I` is not positive definite (:math:`J` is not convex at
    :math:`\mu`, as at a prior mean of 0 far from the data's line) the damping is first
    raised by factors :math:`\iota` until it is (at most to :math:`\lambda_{max}`), and
    the trial is made with that damping; the printed algorithm leaves this case open, and
    counting it as a rejected trial (damping :math:`\times\,\iota` once per sample
    with ``i_max = 1``) kept the estimate exactly at the prior for about
    :math:`\log_\iota(\lambda_{needed}/\lambda_0)` samples (48 in a 2-parameter
    example with Tab. 6.1's settings). A sample's trials stop before ``i_max``
    (*convergence*) when an accepted trial decreases :math:`J` by at most
    :math:`8\epsilon\max(|J|, 1)` or moves no entry by more than
    :math:`8\epsilon(1 + \max_j|\mu_j|)` (:math:`\epsilon = 2^{-52}`), when a trial
    is rejected at :math:`\lambda_{max}` (every further trial would repeat it), or when
    even :math:`H + \lambda_{max} I` is not positive definite.
    Corrections of the printed algorithm: lines 8 and 10 and eqs. (5.38)-(5.39) use
    the density :math:`p(X|\theta)\mathcal G(\mu)` where the negative *log* posterior is
    meant; its :math:`\Phi` accumulates :math:`+d d^T/(2s^2)`, i.e. :math:`\Phi =
    -\Omega`. Line 15 refreshes the Laplace covariance only after an accepted step;
    here the precision :math:`H` is refreshed after every sample (at the current
    :math:`\mu` and the new data), keeping the previous one if :math:`H` is not
    positive definite.

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes import Normal, NormalPriorTLSPosterior, simulate_eiv
    >>> from bingham_bayes.recursive import LRTLS
    >>> D = simulate_eiv([1.5], 400, Sigma=0.1, rng=0)
    >>> q = LRTLS([1.0], [[10.0]], noise_var=0.1).update_many(D).posterior
    >>> batch = NormalPriorTLSPosterior.from_data(D, 0.1, prior=Normal([1.0], [[10.0]]))
    >>> np.round([q.mean[0], q.std[0]], 3), np.round(batch.laplace().mean, 3)
    (array([1.471, 0.028]), array([1.471]))
    """

    algorithm = "LRTLS"
    _fields = {
        "theta": "m",
        "precision": "mm",
        "Omega": "nn",
        "prior_mean": "m",
        "prior_precision": "mm",
        "noise_var": "float",
        "forgetting": "float",
        "damping": "float",
        "damping_min": "float",
        "damping_max": "float",
        "iota": "float",
        "i_max": "int",
        "n": "int",
        "n_accepted": "int",
    }

    def __init__(
        self,
        prior_mean: ArrayLike,
        prior_cov: ArrayLike,
        *,
        noise_var: float,
        forgetting: float = 1.0,
        i_max: int = 1,
        damping0: float = 1e-10,
        damping_bounds: tuple[float, float] = (1e-10, 1e10),
        iota: float = 2.0,
    ):
        prior = _as_normal_prior(prior_mean, prior_cov)
        self._m = m = prior.dim
        self._prior_mean = prior.mean
        self._prior_precision = prior.precision
        self._noise_var = _noise_var(noise_var)
        self._forgetting = _validate.as_forgetting(forgetting)
        lam0, lo, hi, iota, i_max = _damping(damping0, damping_bounds, iota, i_max)
        self._damping, self._damping_min, self._damping_max = lam0, lo, hi
        self._iota, self._i_max = iota, i_max
        self._Omega = np.zeros((m + 1, m + 1))
        self._theta = self._prior_mean.copy()
        self._precision = self._prior_precision.copy()
        self._n = 0
        self._n_accepted = 0

    def _objective(self, theta: np.ndarray, Omega: np.ndarray):
        f, g, h = ratio_derivatives_1(theta, Omega, np.eye(self._m + 1))
        r = theta - self._prior_mean
        Pr = self._prior_precision @ r
        return float(-f + 0.5 * r @ Pr), Pr - g, self._prior_precision - h

    def _step(self, d: np.ndarray) -> None:
        Omega = self._forgetting * self._Omega - (0.5 / self._noise_var) * (d[:, None] * d[None, :])
        mu = self._theta
        J, g, H = self._objective(mu, Omega)
        damp, accepted = self._damping, 0
        hi = self._damping_max
        for _ in range(self._i_max):
            Lc, damp = _damped_factor(H, damp, self._iota, hi)
            if Lc is None:
                break  # H + damping_max I is not positive definite: no step exists
            step = np.linalg.solve(Lc.T, np.linalg.solve(Lc, g))
            mu_hat = mu - step
            J2, g2, H2 = self._objective(mu_hat, Omega)
            if np.isfinite(J2) and J2 <= J:
                damp = max(damp / self._iota, self._damping_min)
                done = _converged(J, J2, step, mu)
                mu, J, g, H = mu_hat, J2, g2, H2
                accepted += 1
                if done:
                    break
            elif damp >= hi:
                break  # every further trial would be this one again
            else:
                damp = min(damp * self._iota, hi)
        prec = self._precision
        if np.isfinite(H).all():
            try:
                np.linalg.cholesky(H)
                prec = H
            except np.linalg.LinAlgError:
                pass
        if not (np.isfinite(Omega).all() and np.isfinite(mu).all()):
            raise FloatingPointError("the update is not finite; the state is unchanged")
        self._Omega, self._theta, self._precision, self._damping = Omega, mu, prec, damp
        self._n += 1
        self._n_accepted += accepted

    @property
    def Omega(self) -> np.ndarray:  # noqa: N802
        r"""Forgotten data matrix :math:`\Omega = -\sum_i\lambda^{k-i} d_i d_i^T/(2s^2)`."""
        return self._Omega.copy()

    @property
    def precision(self) -> np.ndarray:
        """Laplace precision (negative Hessian of the log posterior), ``(m, m)``."""
        return self._precision.copy()

    @property
    def posterior(self) -> Normal:
        r"""Laplace approximation :math:`q_L(\theta|\mu)` on R^m (Lebesgue)."""
        return normal_or_raise(self._theta, self._precision, "Laplace")


# ---------------------------------------------------------------------- VB (m = 1)
_SQRT_PI = math.sqrt(math.pi)
_HALF_LOG_2PI_E = 0.5 * (math.log(2.0 * math.pi) + 1.0)
#: Beyond this |z| the Faddeeva derivatives come from the asymptotic series.
_ASYMPTOTIC_Z = 8.0
_N_TERMS = 40
_J = np.arange(_N_TERMS)
# a_j = (2j - 1)!! / 2^j, the coefficients of w(z) ~ i/sqrt(pi) sum_j a_j z^-(2j+1)
_A = np.concatenate([[1.0], np.cumprod((2.0 * _J[1:] - 1.0) / 2.0)])
# (-1)^k (2j+1)(2j+2)...(2j+k) for k = 0..4: the k-th derivative of z^-(2j+1) is this
# times z^-(2j+1+k)
_RISE = np.stack(
    [np.prod([-(2.0 * _J + 1.0 + i) for i in range(k)], axis=0) * np.ones(_N_TERMS)
     for k in range(5)]
)  # fmt: skip


def _faddeeva_derivatives(z: complex) -> np.ndarray:
    r"""Return ``[w, w', w'', w''', w'''']`` at ``z`` (Im z > 0), without cancellation.

    For :math:`|z| < 8` from ``scipy.special.wofz`` and the recursion
    :math:`w' = 2i/\sqrt\pi - 2 z w`, :math:`w^{(k+1)} = -2k\, w^{(k-1)} - 2 z w^{(k)}`;
    beyond, where that recursion cancels (:math:`|w^{(k)}| \sim |z|^{-k-1}` from terms of
    order :math:`|z|^{-k+1}`), from the asymptotic series
    :math:`w(z) = \frac{i}{\sqrt\pi}\sum_j \frac{(2j-1)!!}{2^j} z^{-(2j+1)}` differentiated
    term by term (40 terms: truncation error far below round-off for :math:`|z| \ge 8`).
    """
    if abs(z) < _ASYMPTOTIC_Z:
        w = complex(special.wofz(z))
        out = [w, 2j / _SQRT_PI - 2.0 * z * w]
        for k in range(1, 4):
            out.append(-2.0 * k * out[k - 1] - 2.0 * z * out[k])
        return np.array(out)
    zinv = 1.0 / z
    powers = zinv ** (2 * _J + 1)  # z^-(2j+1)
    out = np.empty(5, dtype=complex)
    zk = 1.0 + 0j
    for k in range(5):
        out[k] = (1j / _SQRT_PI) * np.sum(_A * _RISE[k] * powers) * zk
        zk *= zinv
    return out


def elbo_derivatives(
    mu: float, var: float, Omega: np.ndarray, prior_mean: float, prior_var: float
) -> tuple[float, np.ndarray, np.ndarray]:
    r"""Closed-form ELBO of :math:`q = \mathcal N(\mu, v)` with its derivatives in ``(mu, v)``.

    Parameters
    ----------
    mu : float
        Variational mean.
    var : float
        Variational variance :math:`v > 0` (the thesis's :math:`\mathrm{vec}\,\Sigma`).
    Omega : numpy.ndarray, shape (2, 2)
        :math:`[[a, b], [b, c]] = -D^T D / (2 s^2)` (forgotten).
    prior_mean, prior_var : float
        The normal prior :math:`\mathcal N(\mu_p, \sigma_p^2)`.

    Returns
    -------
    value : float
        :math:`\mathcal L` of :func:`bingham_bayes.approx.vb1d.elbo_1d` (thesis eq. 5.33,
        corrected there).
    grad : numpy.ndarray, shape (2,)
        :math:`(\partial_\mu, \partial_v)\mathcal L`.
    hess : numpy.ndarray, shape (2, 2)
        Its Hessian.

    Notes
    -----
    The data term is :math:`a + (c - a)\,\mathrm{Im}\,G - 2b\,\mathrm{Re}\,G` with
    :math:`G(\mu, v) = E_q[1/(\theta - i)] = i\sqrt\pi\,\kappa\, w(z)`,
    :math:`\kappa = 1/\sqrt{2v}`, :math:`z = (i - \mu)\kappa`
    (:mod:`bingham_bayes.approx.vb1d`). As a Gaussian smoothing, :math:`G` solves the heat
    equation :math:`\partial_v G = \tfrac12\partial_\mu^2 G`, so every derivative is a
    :math:`\mu`-derivative, :math:`\partial_\mu^k G = i\sqrt\pi\,\kappa(-\kappa)^k
    w^{(k)}(z)`: :math:`G_v = \tfrac12 G_{\mu\mu}`,
    :math:`G_{\mu v} = \tfrac12 G_{\mu\mu\mu}`,
    :math:`G_{vv} = \tfrac14 G_{\mu\mu\mu\mu}`. The Faddeeva derivatives come from
    :func:`_faddeeva_derivatives` (asymptotic series for :math:`|z| \ge 8`, i.e. for a
    concentrated :math:`q`, where the recursion through eq. 5.36 cancels). The thesis
    gives no formula ("needlessly long", after eq. 5.41); this one is checked against
    mpmath, torch autograd and finite differences in ``tests/recursive``.
    """
    a, b, cc = float(Omega[0, 0]), float(Omega[0, 1]), float(Omega[1, 1])
    kappa = 1.0 / math.sqrt(2.0 * var)
    z = (1j - mu) * kappa
    wk = _faddeeva_derivatives(z)
    Gk = (1j * _SQRT_PI * kappa) * (-kappa) ** np.arange(5) * wk  # d^k G / d mu^k

    def ell(x: complex) -> float:
        return (cc - a) * x.imag - 2.0 * b * x.real

    r = mu - prior_mean
    val = (
        a
        + ell(Gk[0])
        - 0.5 * math.log(2.0 * math.pi * prior_var)
        - (var + r * r) / (2.0 * prior_var)
        + _HALF_LOG_2PI_E
        + 0.5 * math.log(var)
    )
    L_mu = ell(Gk[1]) - r / prior_var
    L_v = 0.5 * ell(Gk[2]) - 0.5 / prior_var + 0.5 / var
    L_mumu = ell(Gk[2]) - 1.0 / prior_var
    L_muv = 0.5 * ell(Gk[3])
    L_vv = 0.25 * ell(Gk[4]) - 0.5 / var**2
    return val, np.array([L_mu, L_v]), np.array([[L_mumu, L_muv], [L_muv, L_vv]])


@functools.lru_cache(maxsize=8)
def _cubature(m: int):
    """Gauss-Hermite tensor rule for ``E[g(u)]``, ``u ~ N(0, I_m)``."""
    import torch

    k = {2: 24, 3: 14, 4: 10}[m]
    x1, w1 = np.polynomial.hermite_e.hermegauss(k)  # weight exp(-u^2/2)
    w1 = w1 / w1.sum()
    grids = np.meshgrid(*([x1] * m), indexing="ij")
    u = np.stack([g.ravel() for g in grids], axis=1)
    w = np.prod(np.meshgrid(*([w1] * m), indexing="ij"), axis=0).ravel()
    return torch.as_tensor(u, dtype=torch.float64), torch.as_tensor(w, dtype=torch.float64)


def elbo_derivatives_cubature(
    mu: np.ndarray, cov: np.ndarray, Omega: np.ndarray, prior_mean: np.ndarray,
    prior_precision: np.ndarray,
) -> tuple[float, np.ndarray, np.ndarray]:  # fmt: skip
    r"""ELBO of :math:`q = \mathcal N(\mu, \Sigma)` (2 <= m <= 4) with gradient and Hessian.

    Parameters
    ----------
    mu : numpy.ndarray, shape (m,)
        Variational mean.
    cov : numpy.ndarray, shape (m, m)
        Variational covariance, positive definite.
    Omega : numpy.ndarray, shape (m + 1, m + 1)
        Forgotten data matrix :math:`-\sum_i \lambda^{k-i} d_i d_i^T / (2 s^2)`.
    prior_mean : numpy.ndarray, shape (m,)
        Prior mean.
    prior_precision : numpy.ndarray, shape (m, m)
        Prior precision.

    Returns
    -------
    value : float
        :math:`E_q[t^T\Omega t / t^T t] - \tfrac12(\mathrm{tr}(\Sigma_p^{-1}\Sigma) +
        r^T\Sigma_p^{-1} r) + \tfrac12\log\det\Sigma` (:math:`r = \mu - \mu_p`; the
        ELBO up to a constant), the expectation by the Gauss-Hermite tensor rule of
        :meth:`~bingham_bayes.distributions.btls.NormalPriorTLSPosterior.vb`
        (``method="cubature"``), so both have the same optimum.
    grad, hess : numpy.ndarray
        Gradient ``(p,)`` and Hessian ``(p, p)`` with respect to
        :math:`z = [\mu; \mathrm{vech}\,\Sigma]` (lower triangle, row-major as
        ``numpy.tril_indices``), ``p = m + m (m + 1) / 2``, by torch autograd through the
        Cholesky factor.
    """
    import torch

    m = mu.shape[0]
    U, W = _cubature(m)
    rows, cols = np.tril_indices(m)
    r_t, c_t = torch.as_tensor(rows), torch.as_tensor(cols)
    Om = torch.as_tensor(Omega, dtype=torch.float64)
    mp = torch.as_tensor(prior_mean, dtype=torch.float64)
    Pp = torch.as_tensor(prior_precision, dtype=torch.float64)
    minus = -torch.ones((U.shape[0], 1), dtype=torch.float64)

    def elbo(z):
        S = torch.zeros((m, m), dtype=torch.float64).index_put((r_t, c_t), z[m:])
        S = S + torch.tril(S, -1).T
        L = torch.linalg.cholesky(S)
        t = torch.cat([z[:m] + U @ L.T, minus], dim=1)
        f = torch.einsum("ni,ij,nj->n", t, Om, t) / torch.einsum("ni,ni->n", t, t)
        r = z[:m] - mp
        return W @ f - 0.5 * (torch.sum(Pp * S) + r @ Pp @ r) + torch.log(torch.diagonal(L)).sum()

    z0 = torch.as_tensor(np.concatenate([mu, cov[rows, cols]]), dtype=torch.float64)
    z0.requires_grad_(True)
    threads = torch.get_num_threads()
    # these tensors are small: intra-op threads only contend (30x slower on a busy machine)
    torch.set_num_threads(1)
    try:
        val = elbo(z0)
        (g,) = torch.autograd.grad(val, z0, create_graph=True)
        H = torch.stack([torch.autograd.grad(gi, z0, retain_graph=True)[0] for gi in g])
    finally:
        torch.set_num_threads(threads)
    H = H.detach().numpy()
    return float(val.detach()), g.detach().numpy(), 0.5 * (H + H.T)


class VBRTLS(RecursiveEstimator):
    r"""Recursive variational-Bayes TLS (thesis Algorithm 9), m <= 4.

    Parameters
    ----------
    prior_mean : float or array_like, shape (m,)
        Prior mean :math:`\mu_p` (also the initial variational mean).
    prior_cov : float or array_like, shape (m, m)
        Prior covariance :math:`\Sigma_p` (a variance for m = 1), symmetric positive
        definite; also the initial variational covariance (Tab. 6.1:
        :math:`z_0 = [\mu_p, \Sigma_p]`).
    noise_var : float
        Noise variance :math:`s^2` of every column.
    forgetting : float, optional
        :math:`\lambda \in (0, 1]` on the data term (prior kept).
    i_max : int, optional
        Most Levenberg-Marquardt trials per sample (Fig. 6.4 uses 1 and 10); they stop
        earlier once converged, by the rule of :class:`LRTLS` (Notes).
    damping0, damping_bounds, iota : optional
        Damping settings of Tab. 6.1 (``1e-10``, ``(1e-10, 1e10)``, 2).

    Raises
    ------
    TypeError
        For an option of the wrong type (e.g. ``forgetting='0.9x'`` or ``None``, a bool
        or float ``m``, a complex array), naming it.
    ValueError
        For bad prior, noise, forgetting or damping settings, or m > 4.

    Notes
    -----
    Per sample: :math:`\Omega \leftarrow \lambda\Omega - d d^T/(2s^2)`, then ``i_max``
    trials :math:`\hat z = z - (H + \lambda_d I)^{-1} g` on :math:`-\mathcal L` over
    :math:`z = [\mu; \mathrm{vech}\,\Sigma]` (the variance :math:`v` for m = 1),
    rejected when :math:`-\mathcal L` increases or :math:`\hat\Sigma \not\succ 0` (line 9);
    where :math:`H + \lambda_d I` is not positive definite the damping is raised first
    and the trials stop early, both as in :class:`LRTLS` (Notes). For m = 1 the ELBO and its
    derivatives are closed forms (:func:`elbo_derivatives`; the ELBO of
    :mod:`bingham_bayes.approx.vb1d`, thesis eq. 5.33 with its typos corrected there), and
    the fixed point is :meth:`~bingham_bayes.distributions.btls.NormalPriorTLSPosterior.vb`;
    for 2 <= m <= 4 the thesis gives no ELBO: the expectation is the Gauss-Hermite cubature
    of ``NormalPriorTLSPosterior.vb(method="cubature")`` with torch autograd derivatives
    (:func:`elbo_derivatives_cubature`; about 10 ms per trial for m = 2), with the same
    fixed point. Typos of the printed algorithm: line 1 sets ``d`` where ``z`` is meant
    (``d`` is also the data), line 2's :math:`\lambda_p` is :math:`\lambda_0`, and line 8
    steps from ``d`` instead of ``z``.

    Examples
    --------
    The streaming variational fit approaches the batch one, ``NormalPriorTLSPosterior.vb()``:

    >>> import numpy as np
    >>> from bingham_bayes import Normal, NormalPriorTLSPosterior, simulate_eiv
    >>> from bingham_bayes.recursive import VBRTLS
    >>> D = simulate_eiv([1.5], 400, Sigma=0.1, rng=0)
    >>> q = VBRTLS([1.0], [[10.0]], noise_var=0.1).update_many(D).posterior
    >>> vb = NormalPriorTLSPosterior.from_data(D, 0.1, prior=Normal([1.0], [[10.0]])).vb()
    >>> np.round([q.mean[0], q.std[0]], 3), np.round([vb.mean[0], vb.std[0]], 3)
    (array([1.472, 0.028]), array([1.472, 0.028]))
    """

    algorithm = "VBRTLS"
    _fields = {
        "theta": "m",
        "cov": "mm",
        "Omega": "nn",
        "prior_mean": "m",
        "prior_cov": "mm",
        "noise_var": "float",
        "forgetting": "float",
        "damping": "float",
        "damping_min": "float",
        "damping_max": "float",
        "iota": "float",
        "i_max": "int",
        "n": "int",
        "n_accepted": "int",
    }

    def __init__(
        self,
        prior_mean: ArrayLike,
        prior_cov: ArrayLike,
        *,
        noise_var: float,
        forgetting: float = 1.0,
        i_max: int = 1,
        damping0: float = 1e-10,
        damping_bounds: tuple[float, float] = (1e-10, 1e10),
        iota: float = 2.0,
    ):
        prior = _as_normal_prior(prior_mean, prior_cov)
        if prior.dim > 4:
            raise ValueError(
                f"`prior_mean` has m = {prior.dim} entries; VBRTLS supports m <= 4 (closed "
                "form for m = 1, cubature up to 4): use LRTLS for larger m"
            )
        self._m = m = prior.dim
        self._prior_mean, self._prior_cov = prior.mean, prior.cov
        self._noise_var = _noise_var(noise_var)
        self._forgetting = _validate.as_forgetting(forgetting)
        lam0, lo, hi, iota, i_max = _damping(damping0, damping_bounds, iota, i_max)
        self._damping, self._damping_min, self._damping_max = lam0, lo, hi
        self._iota, self._i_max = iota, i_max
        self._Omega = np.zeros((m + 1, m + 1))
        self._theta = prior.mean
        self._cov = prior.cov
        self._n = 0
        self._n_accepted = 0
        self._stalled = 0  # consecutive samples without a step (a warning only, not state)

    def _negative_elbo(self, z: np.ndarray, Omega: np.ndarray):
        """``(J, g, H)`` of ``-ELBO`` at ``z = [mu; vech cov]``, or ``None`` if cov is not PD."""
        m = self._m
        if m == 1:
            if not z[1] > 0:
                return None
            val, g, H = elbo_derivatives(
                z[0], z[1], Omega, self._prior_mean[0], self._prior_cov[0, 0]
            )
            return -val, -g, -H
        rows, cols = np.tril_indices(m)
        cov = np.zeros((m, m))
        cov[rows, cols] = z[m:]
        cov = cov + np.tril(cov, -1).T
        try:
            np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            return None
        Pp = _linalg.cholesky_inverse(self._prior_cov)
        val, g, H = elbo_derivatives_cubature(z[:m], cov, Omega, self._prior_mean, Pp)
        return -val, -g, -H

    def _step(self, d: np.ndarray) -> None:
        m = self._m
        Omega = self._forgetting * self._Omega - (0.5 / self._noise_var) * (d[:, None] * d[None, :])
        rows, cols = np.tril_indices(m)
        z = np.concatenate([self._theta, self._cov[rows, cols]])
        J, g, H = self._negative_elbo(z, Omega)
        damp, accepted = self._damping, 0
        hi = self._damping_max
        eye = np.eye(z.shape[0])
        indefinite = False
        for _ in range(self._i_max):
            # Unlike LRTLS, a trial where H + damping I is not positive definite makes no
            # step (the damping is raised for the next): a damped step into a non-convex
            # region of the negative ELBO of a broad prior can settle far from the batch
            # fixed point (measured: -39.3 against 1.47 for the example below).
            try:
                Lc = np.linalg.cholesky(H + damp * eye)
            except np.linalg.LinAlgError:
                indefinite = True
                if damp >= hi:
                    break
                damp = min(damp * self._iota, hi)
                continue
            step = np.linalg.solve(Lc.T, np.linalg.solve(Lc, g))
            z_hat = z - step
            trial = self._negative_elbo(z_hat, Omega) if np.isfinite(z_hat).all() else None
            if trial is not None and np.isfinite(trial[0]) and trial[0] <= J:
                damp = max(damp / self._iota, self._damping_min)
                done = _converged(J, trial[0], step, z)
                z, (J, g, H) = z_hat, trial
                accepted += 1
                if done:
                    break
            elif damp >= hi:
                break  # every further trial would be this one again
            else:
                damp = min(damp * self._iota, hi)
        if not np.isfinite(Omega).all():
            raise FloatingPointError("the update is not finite; the state is unchanged")
        cov = np.zeros((m, m))
        cov[rows, cols] = z[m:]
        cov = cov + np.tril(cov, -1).T
        self._Omega, self._theta, self._cov, self._damping = Omega, z[:m].copy(), cov, damp
        self._n += 1
        self._n_accepted += accepted
        # a run of samples with no step because the ELBO is not convex at the mean: say so
        stalled = getattr(self, "_stalled", 0)  # (a restored state starts at 0)
        self._stalled = stalled + 1 if (accepted == 0 and indefinite) else 0
        if self._stalled == _STALL_WARN:
            warnings.warn(
                f"VBRTLS has made no step for {_STALL_WARN} samples: the negative ELBO is not "
                f"convex at the current mean {np.array2string(self._theta, precision=4)} "
                "(a prior mean far from the data), so the estimate stays there until the "
                "damping has grown (about log2(needed / damping0) samples). Give a prior "
                "mean nearer the data (e.g. a TLS estimate), a larger `damping0`, or use LRTLS",
                VBConvergenceWarning,
                stacklevel=4,
            )

    @property
    def Omega(self) -> np.ndarray:  # noqa: N802
        r"""Forgotten data matrix :math:`\Omega = -\sum_i\lambda^{k-i} d_i d_i^T/(2s^2)`."""
        return self._Omega.copy()

    @property
    def posterior(self) -> Normal:
        r"""The variational approximation :math:`q_{VB}(\theta|z) = \mathcal N(\mu, \Sigma)`."""
        return Normal(self._theta, self._cov)
