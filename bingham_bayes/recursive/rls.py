r"""Recursive least squares with forgetting (thesis Algorithm 1).

Model: :math:`y_i = x_i^T\theta + \varepsilon_i`, :math:`\varepsilon_i \sim
\mathcal N(0, s^2)`, the regressors exact (the thesis's eq. 2.15). With the prior
:math:`\theta \sim \mathcal N(\theta_0, s^2 P_0)` and no forgetting the recursion is
exact Bayesian updating: after ``k`` rows the posterior is
:math:`\mathcal N(\hat\theta_k, s^2 P_k)` with
:math:`P_k^{-1} = P_0^{-1} + \sum_i x_i x_i^T` and
:math:`\hat\theta_k = P_k (P_0^{-1}\theta_0 + \sum_i x_i y_i)` (ridge regression).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .. import _linalg, _validate
from ..distributions.normal import Normal
from ._base import RecursiveEstimator, as_bool, as_prior_information, information_step

__all__ = ["RLS"]


class RLS(RecursiveEstimator):
    r"""Recursive least squares (thesis Algorithm 1) with bounded forgetting.

    Parameters
    ----------
    m : int
        Number of parameters (regressors); a sample is ``d = [x; y]`` of length ``m + 1``.
    theta0 : array_like, shape (m,), optional
        Initial estimate (prior mean), default zeros.
    P0 : float or array_like, shape (m, m), optional
        Initial :math:`P_0` (``c I`` for a scalar ``c``; default ``1e6``), symmetric
        positive definite. :math:`s^2 P_0` is the prior covariance.
    forgetting : float, optional
        :math:`\lambda \in (0, 1]`.
    forget_prior : bool, optional
        ``False`` (default): only the data are forgotten, the prior information
        :math:`P_0^{-1}` is kept, so :math:`P_k \preceq P_0` stays bounded when the
        excitation stops. ``True``: the thesis's recursion, which forgets the prior
        too (see :mod:`bingham_bayes.recursive._base`).
    noise_var : float, optional
        Output noise variance :math:`s^2`; if given, :attr:`posterior` is
        :math:`\mathcal N(\hat\theta, s^2 P)`. Not given, it is ``None`` in
        :meth:`state_dict` too (an ``.npz`` file stores ``None`` as a pickled object:
        load it with ``np.load(..., allow_pickle=True)``, or keep that entry out of it).

    Raises
    ------
    TypeError
        For an ``m`` that is not an int (a bool included), or a ``forgetting`` or
        ``noise_var`` that is not a real number (a string, ``None``, an array).
    ValueError
        For ``m < 1``, bad shapes, a non-positive-definite ``P0``, ``forgetting`` outside
        (0, 1] or a non-positive ``noise_var``.

    Notes
    -----
    Per sample (thesis Alg. 1, lines 4-6; the thesis calls :math:`P` a "precision
    matrix", it is the inverse information):

    .. math::

        L = \frac{P x}{\lambda + x^T P x}, \quad
        \hat\theta \leftarrow \hat\theta + L (y - x^T\hat\theta), \quad
        P \leftarrow \frac{(I - L x^T) P}{\lambda}.

    With the prior kept and :math:`\lambda < 1` the information is
    :math:`R_k = \lambda R_{k-1} + x x^T + (1-\lambda) P_0^{-1}` and the estimate
    :math:`\hat\theta_k = \hat\theta_{k-1} + P_k [x (y - x^T\hat\theta_{k-1})
    + (1-\lambda) P_0^{-1} (\theta_0 - \hat\theta_{k-1})]` (the minimiser of
    :math:`\sum_i \lambda^{k-i}(y_i - x_i^T\theta)^2 + (\theta-\theta_0)^T P_0^{-1}
    (\theta-\theta_0)`).

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes.recursive import RLS
    >>> rng = np.random.default_rng(0)
    >>> X = rng.normal(size=(500, 2)); y = X @ [1.0, -2.0] + 0.01 * rng.normal(size=500)
    >>> est = RLS(2).update_many(np.column_stack([X, y]))
    >>> bool(np.allclose(est.estimate, [1.0, -2.0], atol=1e-2))
    True
    """

    algorithm = "RLS"
    _noise_var_optional = True  # None in the state: no noise variance given, no posterior
    _fields = {
        "theta": "m",
        "theta0": "m",
        "P": "pp",
        "R": "pp",
        "Rp": "pp",
        "forgetting": "float",
        "forget_prior": "bool",
        "noise_var": "float?",
        "n": "int",
        "n_resync": "int",
    }

    def __init__(
        self,
        m: int,
        *,
        theta0: ArrayLike | None = None,
        P0: ArrayLike | float = 1e6,
        forgetting: float = 1.0,
        forget_prior: bool = False,
        noise_var: float | None = None,
    ):
        m = self._m = _validate.as_int(m, "m", minimum=1)
        th0 = np.zeros(m) if theta0 is None else _validate.as_finite_array(theta0, "theta0")
        if th0.shape != (m,):
            raise ValueError(f"`theta0` must have shape ({m},); got {th0.shape}")
        self._Rp = as_prior_information(P0, m)
        self._R = self._Rp.copy()
        self._P = _linalg.cholesky_inverse(self._Rp)
        self._theta = th0.copy()
        self._theta0 = th0.copy()
        self._forgetting = _validate.as_forgetting(forgetting)
        self._forget_prior = as_bool(forget_prior, "forget_prior")
        if noise_var is None:
            self._noise_var = float("nan")
        else:
            self._noise_var = _validate.as_real_scalar(noise_var, "noise_var", positive=True)
        self._n = 0
        self._n_resync = 0

    def _p(self) -> int:
        return self._m

    def _step(self, d: np.ndarray) -> None:
        x, y = d[:-1], float(d[-1])
        lam = self._forgetting
        th = self._theta
        R, P, resync = information_step(self._R, self._P, self._Rp, x, 1.0, lam, self._forget_prior)
        err = y - float(x @ th)
        if lam == 1.0 or self._forget_prior:
            if resync:
                th_new = th + (P @ x) * err
            else:
                Px = self._P @ x
                L = Px / (lam + float(x @ Px))
                th_new = th + L * err
        else:
            th_new = th + P @ (x * err + (1.0 - lam) * (self._Rp @ (self._theta0 - th)))
        if not np.isfinite(th_new).all():
            raise FloatingPointError("the new estimate is not finite; the state is unchanged")
        self._R, self._P, self._theta = R, P, th_new
        self._n += 1
        self._n_resync += int(resync)

    @property
    def P(self) -> np.ndarray:  # noqa: N802 (the thesis's name)
        """Inverse information :math:`P`, shape ``(m, m)`` (a copy)."""
        return self._P.copy()

    @property
    def posterior(self) -> Normal | None:
        r""":math:`\mathcal N(\hat\theta, s^2 P)` if ``noise_var`` was given, else ``None``.

        Exact (the Gaussian posterior under the prior :math:`\mathcal N(\theta_0, s^2
        P_0)`) without forgetting; with forgetting, the posterior of the down-weighted
        likelihood.
        """
        if not np.isfinite(self._noise_var):
            return None
        return Normal(self._theta, self._noise_var * self._P)
