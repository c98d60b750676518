r"""Recursive (generalized) total least squares and B-RGTLS (thesis Algorithms 3, 4, 5).

All three run one step of (generalized) inverse iteration (Algorithm 2) per sample on
the recursively inverted data matrix:

.. math::

    P_k = \Big(c_k P_0^{-1} + \sum_{i \le k} \lambda^{k-i} d_i d_i^T\Big)^{-1}, \qquad
    z = P_k \Sigma t_{k-1}, \qquad \hat\theta_k = -z_{1:m} / z_{m+1},

with :math:`t = [\hat\theta; -1]`, :math:`\Sigma = I` for RTLS. Since inverse iteration
converges to the eigenvector of the smallest generalized eigenvalue of
:math:`(P_k^{-1}, \Sigma)`, the estimate tracks the GTLS solution of the forgotten data,
i.e. the MAP of the B-GTLS posterior with
:math:`\Omega(k) = -\tfrac12 P_k^{-1}` (prior :math:`\Phi_p = -\tfrac12 P_0^{-1}`):
the one-step recursion lags the exact MAP (:func:`~bingham_bayes.recursive.trajectory`)
by a contraction factor of about the ratio of the two smallest generalized eigenvalues
per sample. The information recursion and its safeguards are described in
:mod:`bingham_bayes.recursive._base`.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from numpy.typing import ArrayLike

from .. import _linalg, _validate
from .. import tls as _tls
from ..distributions.normal import Normal
from ._base import (
    RecursiveEstimator,
    as_bool,
    as_prior_information,
    extend1,
    information_step,
    inverse_or_raise,
    normal_or_raise,
    ratio_derivatives_1,
    theta_from_direction,
)

__all__ = ["RTLS", "RGTLS", "BRGTLS"]


def _as_m(m: object) -> int:
    return _validate.as_int(m, "m", minimum=1)


def _as_theta0(theta0: ArrayLike | None, m: int) -> np.ndarray:
    th = np.zeros(m) if theta0 is None else _validate.as_finite_array(theta0, "theta0")
    if th.shape != (m,):
        raise ValueError(f"`theta0` must have shape ({m},); got {th.shape}")
    return th.copy()


def _as_noise_cov(Sigma: ArrayLike) -> np.ndarray:
    S = _validate.as_finite_array(Sigma, "Sigma", ndim=2)
    if S.shape[0] < 2:
        raise ValueError(f"`Sigma` must be at least 2 x 2 (m >= 1); got shape {S.shape}")
    S = _tls._as_sigma(S, S.shape[0])
    _validate.check_t_sigma(S)
    return S


class _InverseIteration(RecursiveEstimator):
    """Shared state and step of RTLS / RGTLS / B-RGTLS."""

    _fields = {
        "theta": "m",
        "Sigma": "nn",
        "P": "nn",
        "R": "nn",
        "Rp": "nn",
        "forgetting": "float",
        "forget_prior": "bool",
        "n": "int",
        "n_resync": "int",
    }

    def _setup(self, Sigma, Rp, theta0, forgetting, forget_prior) -> None:
        self._m = Sigma.shape[0] - 1
        self._Sigma = Sigma
        self._Rp = Rp
        self._R = Rp.copy()
        self._P = _linalg.cholesky_inverse(Rp)
        self._theta = theta0
        self._forgetting = _validate.as_forgetting(forgetting)
        self._forget_prior = as_bool(forget_prior, "forget_prior")
        self._n = 0
        self._n_resync = 0

    def _check_state(self, values) -> None:
        super()._check_state(values)
        key = "state['Sigma']"
        S = _tls._as_sigma(values["Sigma"], self._m + 1, name=key)
        _validate.check_t_sigma(S, name=key)

    def _advance(self, d: np.ndarray):
        """Return the new ``(R, P, theta, resynced)`` without committing."""
        R, P, resync = information_step(
            self._R, self._P, self._Rp, d, 1.0, self._forgetting, self._forget_prior
        )
        t = extend1(self._theta)
        # theta = -z[:m] / z[m] does not depend on the scale of z: Sigma is scaled by a
        # power of two (exactly, so the result is unchanged) to keep P Sigma t finite
        # whatever the units of Sigma
        S = self._Sigma
        z = P @ (np.ldexp(S, -math.frexp(float(np.max(np.abs(S))))[1]) @ t)
        return R, P, theta_from_direction(z), resync

    def _step(self, d: np.ndarray) -> None:
        R, P, th, resync = self._advance(d)
        self._R, self._P, self._theta = R, P, th
        self._n += 1
        self._n_resync += int(resync)

    @property
    def P(self) -> np.ndarray:  # noqa: N802 (the thesis's name)
        """Inverse information :math:`P = R^{-1}`, shape ``(m + 1, m + 1)`` (a copy)."""
        return self._P.copy()

    @property
    def Omega(self) -> np.ndarray:  # noqa: N802
        r"""Data matrix :math:`\Omega(k) = -\tfrac12 P^{-1}` of the B-GTLS posterior (a copy)."""
        return -0.5 * self._R

    @property
    def Sigma(self) -> np.ndarray:  # noqa: N802
        """Noise covariance of a sample (identity for RTLS)."""
        return self._Sigma.copy()


class RTLS(_InverseIteration):
    r"""Recursive total least squares (thesis Algorithm 3).

    Parameters
    ----------
    m : int
        Number of parameters; a sample is ``d = [x; y]`` of length ``m + 1``.
    theta0 : array_like, shape (m,), optional
        Initial guess :math:`\hat\theta_{TLS,0}`, default zeros.
    P0 : float or array_like, shape (m + 1, m + 1), optional
        Initial :math:`P_0` (``c I`` for a scalar, default ``c = 1e6``).
    forgetting : float, optional
        :math:`\lambda \in (0, 1]`.
    forget_prior : bool, optional
        Forget :math:`P_0^{-1}` with the data (thesis) instead of keeping it as a floor of
        the information (default ``False``: bounded :math:`P` when excitation stops).

    Raises
    ------
    TypeError
        For an option of the wrong type (e.g. ``forgetting='0.9x'`` or ``None``, a bool
        or float ``m``, a complex array), naming it.
    ValueError
        For a bad ``m``, ``theta0`` or ``P0``, or ``forgetting`` outside (0, 1].

    Notes
    -----
    Per sample: :math:`L = P d / (\lambda + d^T P d)`, :math:`P \leftarrow (I - L d^T)
    P / \lambda`, :math:`z = P [\hat\theta; -1]`, :math:`\hat\theta = -z_{1:m}/z_{m+1}`
    (Alg. 3 as printed; the thesis's "precision matrix" :math:`P` is the inverse of the
    information :math:`D^T D`). The target is the TLS solution of the data (with the
    regularisation :math:`P_0^{-1}`). :attr:`posterior` is ``None``: the algorithm is a
    point estimator (:class:`BRGTLS` adds the Laplace covariance).

    Examples
    --------
    One inverse-iteration step per row tracks the batch TLS solution:

    >>> import numpy as np
    >>> from bingham_bayes import simulate_eiv, tls
    >>> from bingham_bayes.recursive import RTLS
    >>> D = simulate_eiv([1.5], 400, Sigma=0.1, rng=0)
    >>> est = RTLS(1).update_many(D)
    >>> np.round(est.estimate, 3), np.round(tls(D), 3)
    (array([1.471]), array([1.471]))
    """

    algorithm = "RTLS"

    def _check_state(self, values) -> None:
        super()._check_state(values)
        S = values["Sigma"]
        if not np.array_equal(S, np.eye(S.shape[0])):
            raise ValueError(
                "`state['Sigma']` must be the identity for RTLS (equal noise on every "
                "column); a state with another noise covariance is one of RGTLS"
            )

    def __init__(
        self,
        m: int,
        *,
        theta0: ArrayLike | None = None,
        P0: ArrayLike | float = 1e6,
        forgetting: float = 1.0,
        forget_prior: bool = False,
    ):
        m = _as_m(m)
        self._setup(
            np.eye(m + 1), as_prior_information(P0, m + 1), _as_theta0(theta0, m),
            forgetting, forget_prior,
        )  # fmt: skip


class RGTLS(_InverseIteration):
    r"""Recursive generalized total least squares (thesis Algorithm 4).

    Parameters
    ----------
    Sigma : array_like, shape (m + 1, m + 1)
        Noise covariance of a sample, positive semi-definite with
        :math:`t^T\Sigma t > 0` for every :math:`t = [\theta; -1]` (zero-variance
        regressors allowed).
    theta0 : array_like, shape (m,), optional
        Initial guess, default zeros.
    P0 : float or array_like, shape (m + 1, m + 1), optional
        Initial :math:`P_0` (``c I`` for a scalar, default ``c = 1e6``).
    forgetting : float, optional
        :math:`\lambda \in (0, 1]`.
    forget_prior : bool, optional
        As for :class:`RTLS`.

    Raises
    ------
    TypeError
        For an option of the wrong type (e.g. ``forgetting='0.9x'`` or ``None``, a bool
        or float ``m``, a complex array), naming it.
    ValueError
        For an invalid ``Sigma``, ``theta0`` or ``P0``, or ``forgetting`` outside (0, 1].

    Notes
    -----
    As :class:`RTLS` with :math:`z = P\Sigma[\hat\theta; -1]` (Alg. 4, line 6): one
    step of generalized inverse iteration for the pencil :math:`(D^T D, \Sigma)`, whose
    smallest eigenvector is the GTLS solution (eq. 2.38). :attr:`posterior` is ``None``.

    Examples
    --------
    Correlated noise on x and y; the estimate tracks the batch GTLS solution:

    >>> import numpy as np
    >>> from bingham_bayes import gtls, simulate_eiv
    >>> from bingham_bayes.recursive import RGTLS
    >>> Sigma = np.array([[0.2, 0.05], [0.05, 0.1]])
    >>> D = simulate_eiv([1.5], 400, Sigma=Sigma, rng=0)
    >>> est = RGTLS(Sigma).update_many(D)
    >>> np.round(est.estimate, 3), np.round(gtls(D, Sigma), 3)
    (array([1.478]), array([1.478]))
    """

    algorithm = "RGTLS"

    def __init__(
        self,
        Sigma: ArrayLike,
        *,
        theta0: ArrayLike | None = None,
        P0: ArrayLike | float = 1e6,
        forgetting: float = 1.0,
        forget_prior: bool = False,
    ):
        S = _as_noise_cov(Sigma)
        m = S.shape[0] - 1
        self._setup(
            S, as_prior_information(P0, m + 1), _as_theta0(theta0, m), forgetting, forget_prior
        )


class BRGTLS(_InverseIteration):
    r"""Bayesian recursive GTLS with the Laplace precision at every step (thesis Algorithm 5).

    Parameters
    ----------
    Sigma : array_like, shape (m + 1, m + 1)
        Noise covariance of a sample (as :class:`RGTLS`).
    prior : array_like, shape (m + 1, m + 1), optional
        Conjugate prior matrix :math:`\Phi_p`, negative **definite** (eq. 4.27; e.g.
        :func:`bingham_bayes.distributions.bgtls.conjugate_prior` of at least ``m + 1``
        samples). ``None``: the flat prior regularised by ``P0``,
        :math:`\Phi_p = -\tfrac12 P_0^{-1}`.
    theta0 : array_like, shape (m,), optional
        Initial estimate; default the mode of the prior (the GTLS solution of
        :math:`(-\Phi_p, \Sigma)`), or zeros for ``prior=None``.
    P0 : float or array_like, optional
        Initial :math:`P_0` when ``prior`` is None (``c I``, default ``c = 1e6``).
    forgetting : float, optional
        :math:`\lambda \in (0, 1]`.
    forget_prior : bool, optional
        ``False`` (default): :math:`\Omega(k) = \Phi_p - \tfrac12\sum_i
        \lambda^{k-i} d_i d_i^T` (the prior is not forgotten; :math:`P` stays bounded).
        ``True``: :math:`\Omega(k) = \lambda^k\Phi_p - \tfrac12\sum_i \lambda^{k-i}
        d_i d_i^T`, as the thesis (and
        :meth:`~bingham_bayes.distributions.bgtls.BGTLSPosterior.from_data` with
        ``forgetting``).

    Raises
    ------
    TypeError
        For an option of the wrong type (e.g. ``forgetting='0.9x'`` or ``None``, a bool
        or float ``m``, a complex array), naming it.
    ValueError
        For an invalid ``Sigma``, a ``prior`` that is not symmetric negative definite or
        of the wrong shape, a bad ``theta0`` or ``P0``, or ``forgetting`` outside (0, 1].

    Notes
    -----
    Per sample: the RGTLS step, then the Laplace precision (corrected Lemma 4, eq.
    4.40c with :math:`\gamma + \gamma^T`) at the new estimate,

    .. math::

        \hat\Sigma^{-1} = -\nabla^2_\theta \frac{t^T\Omega t}{t^T\Sigma t}, \qquad
        \Omega = -\tfrac12 P^{-1},

    with :math:`P^{-1}` carried recursively (Alg. 5 line 9). Typos of Algorithm 5
    corrected here: line 2 :math:`P \leftarrow \Phi_p^{-1}` must be
    :math:`P \leftarrow (-2\Phi_p)^{-1}` and line 3 :math:`P^{-1} \leftarrow \Phi_p`
    must be :math:`P^{-1} \leftarrow -2\Phi_p` (with :math:`\Phi_p \preceq 0` the
    printed ones make :math:`P^{-1}` indefinite once data arrive); line 9
    :math:`P^{-1} \leftarrow \frac1\lambda P^{-1} + d d^T` must be
    :math:`P^{-1} \leftarrow \lambda P^{-1} + d d^T` (the inverse of line 6); and the
    text's :math:`\Omega = \frac12 P^{-1}` must be :math:`\Omega = -\frac12 P^{-1}`
    (:math:`\Omega = -\frac12 D^T D + \Phi_p \preceq 0`). :attr:`posterior` is
    :math:`\mathcal N(\hat\theta, \hat\Sigma)`; it raises while the estimate is not yet
    in the concave region of the log posterior (possible in the first samples after a
    poor start).

    Examples
    --------
    The streaming Laplace posterior agrees with the batch B-GTLS posterior's:

    >>> import numpy as np
    >>> from bingham_bayes import BGTLSPosterior, simulate_eiv
    >>> from bingham_bayes.recursive import BRGTLS
    >>> Sigma = np.array([[0.2, 0.05], [0.05, 0.1]])
    >>> D = simulate_eiv([1.5], 400, Sigma=Sigma, rng=0)
    >>> q = BRGTLS(Sigma).update_many(D).posterior
    >>> batch = BGTLSPosterior.from_data(D, Sigma).laplace()
    >>> np.round([q.mean[0], q.std[0]], 3), np.round([batch.mean[0], batch.std[0]], 3)
    (array([1.478, 0.031]), array([1.478, 0.031]))
    """

    algorithm = "BRGTLS"
    _fields = {**_InverseIteration._fields, "precision": "mm"}

    def __init__(
        self,
        Sigma: ArrayLike,
        *,
        prior: ArrayLike | None = None,
        theta0: ArrayLike | None = None,
        P0: ArrayLike | float = 1e6,
        forgetting: float = 1.0,
        forget_prior: bool = False,
    ):
        S = _as_noise_cov(Sigma)
        n = S.shape[0]
        m = n - 1
        if prior is None:
            Rp = as_prior_information(P0, n)
            th0 = _as_theta0(theta0, m)
        else:
            Phi = _validate.as_finite_array(prior, "prior")
            if Phi.shape != (n, n):
                raise ValueError(
                    f"`prior` (Phi_p) must have shape ({n}, {n}) to match `Sigma`; got {Phi.shape}"
                )
            Phi = _validate.as_symmetric_matrix(Phi, "prior")
            top = float(np.linalg.eigvalsh(Phi)[-1])
            try:
                Rp = _validate.as_psd_matrix(-2.0 * Phi, "prior", strict=True)
            except ValueError:
                raise ValueError(
                    f"`prior` (Phi_p) must be negative definite; its largest eigenvalue is "
                    f"{top:.3g}"
                ) from None
            inverse_or_raise(Rp, "prior")
            if theta0 is None:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", _tls.NonUniqueSolutionWarning)
                    th0 = _tls._gtls_eig(Rp, S, rtol=1e-10)
            else:
                th0 = _as_theta0(theta0, m)
        self._setup(S, Rp, th0, forgetting, forget_prior)
        self._precision = self._laplace_precision(self._R, self._theta)

    def _laplace_precision(self, R: np.ndarray, theta: np.ndarray) -> np.ndarray:
        return -ratio_derivatives_1(theta, -0.5 * R, self._Sigma)[2]

    def _step(self, d: np.ndarray) -> None:
        R, P, th, resync = self._advance(d)
        prec = self._laplace_precision(R, th)
        if not np.isfinite(prec).all():
            raise FloatingPointError("the Laplace precision is not finite; state unchanged")
        self._R, self._P, self._theta, self._precision = R, P, th, prec
        self._n += 1
        self._n_resync += int(resync)

    @property
    def precision(self) -> np.ndarray:
        r"""Laplace precision :math:`\hat\Sigma^{-1}` at :attr:`estimate`, ``(m, m)`` (a copy)."""
        return self._precision.copy()

    @property
    def posterior(self) -> Normal:
        r"""Laplace approximation :math:`\mathcal N(\hat\theta, \hat\Sigma)` (Lebesgue, R^m).

        Raises
        ------
        ValueError
            If the precision at the estimate is not positive definite.
        """
        return normal_or_raise(self._theta, self._precision, "Laplace")
