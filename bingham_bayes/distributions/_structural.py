r"""The structural errors-in-variables model: a full Bayesian reference for B-(G)TLS.

Model
-----
Rows :math:`d_i = [x_i; y_i]` (output last) with known noise covariance
:math:`\Sigma` (possibly singular), or :math:`\Sigma_i` per row, true regressors
:math:`\bar x_i` and :math:`y_i = \bar x_i^T\theta + e_{y,i}`. The columns of :math:`x` split into
*error-free* ones :math:`z_i` (zero row and column of :math:`\Sigma`, e.g. an intercept
column of ones: observed exactly) and *noisy* ones, whose true values
:math:`\xi_i \in \mathbb R^k` are latent with the exposure model (Gustafson 2004, ch. 4;
Dellaportas and Stephens 1995)

.. math::

    \xi_i \mid z_i \sim \mathcal N(\Gamma^T a_i, T), \qquad a_i = [1; z_i^{\ne}],

:math:`z_i^{\ne}` the non-constant error-free columns (a regression of the latent
regressors on the exact ones; for an intercept column alone, :math:`\xi_i \sim
\mathcal N(\mu, T)`). Given :math:`(\theta, \Gamma, T)` each measured row is Gaussian:
with :math:`o_i = [x_{\xi,i}; y_i]`, :math:`B = [I_k; \theta_\xi^T]` and
:math:`\tilde\Sigma` the block of :math:`\Sigma` on the noisy columns and :math:`y`,

.. math::

    o_i \mid z_i \sim \mathcal N\big(C^T h_i,\; V\big), \qquad
    V = B T B^T + \tilde\Sigma, \qquad
    C = \begin{bmatrix}\Gamma & \Gamma\theta_\xi\\ 0 & \theta_z\end{bmatrix},\;
    h_i = [a_i; z_i],

so the log likelihood is :math:`-\tfrac N2\log|2\pi V| - \tfrac12\operatorname{tr}
(V^{-1} R)` with :math:`R = \sum_i (o_i - C^T h_i)(o_i - C^T h_i)^T`, a function of the
cross-product matrices of :math:`[h_i, o_i]` only. With per-row noise
:math:`\Sigma_i` the covariance is :math:`V_i = B T B^T + \tilde\Sigma_i` and the log
likelihood the sum over rows of :math:`-\tfrac12\log|2\pi V_i| - \tfrac12 r_i^T
V_i^{-1} r_i`, :math:`r_i = o_i - C^T h_i` (:math:`O(N)` per evaluation; an
error-free column is one without noise in every row). This is the *structural* model, not
the functional one (each true row a free parameter), whose integrated likelihood under
a flat prior carries a Jacobian factor that grows with N and makes it inconsistent.

Priors: :math:`\theta` flat (default) or a ``Normal``; :math:`\Gamma` flat (default) or
independent :math:`\mathcal N(0, \gamma^2)` entries; :math:`T \sim
\mathcal{IW}(\nu, \Psi)` (density :math:`\propto |T|^{-(\nu + k + 1)/2}
\exp(-\tfrac12\operatorname{tr}\Psi T^{-1})`). The default
:math:`\nu = k + 2`, :math:`\Psi = \operatorname{diag}(S)`, :math:`S` the residual
covariance of the noisy columns regressed on :math:`a_i`, is weak (worth about one row;
its mean :math:`\Psi` over-states :math:`T` by the noise variance) and scales with the
units of the data. A proper :math:`T`-prior is needed with a flat :math:`\theta`: as
:math:`T \to 0` the likelihood stops depending on :math:`\theta_\xi`, and a prior that
does not vanish there (e.g. Jeffreys' :math:`|T|^{-(k+1)/2}`) leaves the posterior
improper.

Sampler (and why)
-----------------
The latent :math:`\xi_i` are integrated out analytically (the collapsed Gaussian
marginal above) instead of Gibbs-sampled: one evaluation costs :math:`O(k^3)` whatever
N with a common :math:`\Sigma` (sufficient statistics; :math:`O(N k^3)` with per-row
noise, vectorised), and there is no slow mixing between :math:`\theta` and
N latent rows, which in data-augmentation Gibbs samplers for measurement error worsens as
the reliability falls. The remaining :math:`m + pk + k(k+1)/2` parameters live on
:math:`\mathbb R^d` (``T = L L^T``, :math:`L` lower triangular with log-diagonal;
Lebesgue measure, Jacobian included) and are sampled by independence
Metropolis-Hastings with a multivariate Student-t proposal (5 degrees of freedom,
heavier-tailed than the near-Gaussian posterior), centred on the mode with the inverse
Hessian as scale, then refitted to a pilot importance sample. Proposals and their log
densities are computed in batches; only the accept/reject decisions run in sequence.
It is exact MCMC: any proposal leaves the posterior invariant; a poor one only costs
efficiency, visible as a low acceptance rate (warned about) or R-hat.

References
----------
P. Dellaportas, D. A. Stephens (1995), "Bayesian analysis of errors-in-variables
regression models", Biometrics 51(3), 1085-1095.
P. Gustafson (2004), *Measurement Error and Misclassification in Statistics and
Epidemiology: Impacts and Bayesian Adjustments*, Chapman & Hall/CRC.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import optimize, special

from .. import _validate
from .. import tls as _tls
from .normal import Normal

if TYPE_CHECKING:  # arviz is imported lazily
    import arviz

__all__ = [
    "StructuralHyperprior",
    "StructuralEIV",
    "StructuralSamplerWarning",
    "structural_posterior",
]

_LOG_2PI = math.log(2.0 * math.pi)
#: Degrees of freedom of the Student-t proposal.
PROPOSAL_DF = 5.0
#: Most matrix entries (parameter vectors x rows x (k + 1)^2) held at once by the
#: per-row likelihood: 2^21 doubles, 16 MiB per temporary.
_ROW_BLOCK = 2**21


class StructuralSamplerWarning(UserWarning):
    """The independence sampler mixed poorly (low acceptance or large R-hat).

    Examples
    --------
    A script that must not use a poorly mixed run turns the warning into an error (this run
    mixes well, so nothing is raised):

    >>> import warnings
    >>> import numpy as np
    >>> from bingham_bayes.approx.structural import StructuralEIV, StructuralSamplerWarning
    >>> rng = np.random.default_rng(0)
    >>> x = rng.normal(size=300)
    >>> D = np.column_stack([x, 2 * x]) + 0.5 * rng.normal(size=(300, 2))
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("error", StructuralSamplerWarning)
    ...     idata = StructuralEIV(D, np.diag([0.25, 0.25])).sample(draws=200, chains=2, rng=1)
    >>> idata.posterior["theta"].shape
    (2, 200, 1)
    """


@dataclass(frozen=True)
class StructuralHyperprior:
    r"""Priors of the exposure model :math:`\xi_i \mid z_i \sim \mathcal N(\Gamma^T a_i, T)`.

    Parameters
    ----------
    T_df : float, optional
        Inverse-Wishart degrees of freedom :math:`\nu > k - 1`; default ``k + 2``.
    T_scale : array_like, shape (k, k), optional
        Inverse-Wishart scale :math:`\Psi`, symmetric positive definite, in the units of
        the noisy regressor columns (in their order in ``D``); default the diagonal of
        their residual covariance (module docstring).
    Gamma_sd : float, optional
        Prior sd :math:`\gamma` of every entry of :math:`\Gamma` (independent
        :math:`\mathcal N(0, \gamma^2)`); default ``None``, a flat prior.

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes.approx.structural import StructuralEIV, StructuralHyperprior
    >>> rng = np.random.default_rng(0)
    >>> x = rng.normal(size=300)
    >>> noise = rng.normal(size=(300, 3)) * [0.5, 0.0, 0.5]
    >>> D = np.column_stack([x, np.ones(300), 2 * x + 1]) + noise  # [x, 1, y]
    >>> hyper = StructuralHyperprior(T_df=5.0, Gamma_sd=10.0)
    >>> model = StructuralEIV(D, np.diag([0.25, 0.0, 0.25]), hyperprior=hyper)
    >>> np.round(model.unpack(model.mode())["theta"], 3)
    array([1.983, 1.183])
    """

    T_df: float | None = None
    T_scale: Any = None
    Gamma_sd: float | None = None


class StructuralEIV:
    r"""Posterior of the structural EIV model (module docstring) given data.

    Parameters
    ----------
    D : array_like, shape (N, m + 1)
        Data, one row :math:`[x_i; y_i]` per sample, output last.
    Sigma : array_like, shape (m + 1, m + 1) or (N, m + 1, m + 1)
        Known noise covariance of a row, symmetric positive semi-definite, common to
        all rows or one per row. A zero diagonal entry (in every row) marks an
        error-free regressor column (its row and column must vanish); common: the
        block on the other columns must be positive definite; per row: every
        :math:`\Sigma_i` must have :math:`t^T\Sigma_i t > 0` for every
        :math:`t = [\theta; -1]` (a regressor may be exact in some rows). Per-row noise
        costs :math:`O(N k^3)` per evaluation instead of :math:`O(k^3)`.
    prior : Normal, optional
        Normal prior of :math:`\theta`; default flat.
    hyperprior : StructuralHyperprior, optional
        Priors of :math:`\Gamma` and :math:`T`.

    Attributes
    ----------
    space : str
        Where :meth:`logpdf` lives.
    names : tuple of str
        Names of the coordinates of a parameter vector.

    Raises
    ------
    ValueError
        For non-finite data or bad shapes, an indefinite ``Sigma``, a singular block on
        the noisy columns (a null space not along error-free columns), no noisy
        regressor (then the model is ordinary regression), an output without noise,
        too few rows, collinear error-free columns, or bad hyperprior values.
    TypeError
        If ``prior`` is not a ``Normal`` or ``hyperprior`` not a
        :class:`StructuralHyperprior`.

    Examples
    --------
    A line with an intercept (an exact column of ones) and noise of variance 0.25 on x and
    y. The posterior mode of :math:`\theta` lies close to the B-GTLS (GTLS) estimate of the
    same data:

    >>> import numpy as np
    >>> from bingham_bayes import BGTLSPosterior
    >>> from bingham_bayes.approx.structural import StructuralEIV
    >>> rng = np.random.default_rng(0)
    >>> x = rng.normal(size=300)
    >>> noise = rng.normal(size=(300, 3)) * [0.5, 0.0, 0.5]
    >>> D = np.column_stack([x, np.ones(300), 2 * x + 1]) + noise  # [x, 1, y]
    >>> model = StructuralEIV(D, np.diag([0.25, 0.0, 0.25]))
    >>> model.dim, model.noisy_columns, model.exact_columns  # (theta, Gamma, T): 2 + 1 + 1
    (4, array([0]), array([1]))
    >>> mode = model.unpack(model.mode())
    >>> np.round(mode["theta"], 3), np.round(mode["T"], 3)
    (array([1.979, 1.183]), array([[1.055]]))
    >>> gtls = BGTLSPosterior.from_data(D[:, [0, 2]], np.diag([0.25, 0.25]), intercept=True)
    >>> np.round(gtls.map(), 3)
    array([1.977, 1.183])

    Per-point noise: one covariance per row (here each row's sds on x and y scaled by
    factors in 0.5-1.5; the intercept column stays exact in every row):

    >>> f = rng.uniform(0.5, 1.5, size=(300, 3))
    >>> S_rows = np.zeros((300, 3, 3))
    >>> S_rows[:, 0, 0], S_rows[:, 2, 2] = (0.5 * f[:, 0]) ** 2, (0.5 * f[:, 2]) ** 2
    >>> D2 = np.column_stack([x, np.ones(300), 2 * x + 1])
    >>> D2[:, [0, 2]] += np.sqrt(S_rows[:, [0, 2], [0, 2]]) * rng.normal(size=(300, 2))
    >>> rows = StructuralEIV(D2, S_rows)
    >>> rows.exact_columns, np.round(rows.unpack(rows.mode())["theta"], 2)
    (array([1]), array([2.01, 1.05]))
    """

    space = (
        "R^d (theta, Gamma, lower-triangular log-Cholesky factor of T), Lebesgue measure; "
        "unnormalised"
    )

    def __init__(
        self,
        D: ArrayLike,
        Sigma: ArrayLike,
        *,
        prior: Normal | None = None,
        hyperprior: StructuralHyperprior | None = None,
    ):
        D = _tls._as_data(D)
        N, n = D.shape
        m = n - 1
        S = _validate.as_finite_array(Sigma, "Sigma")
        per_row = S.ndim == 3
        if per_row:
            if S.shape != (N, n, n):
                raise ValueError(
                    f"`Sigma` must have shape ({n}, {n}) or, one per row, ({N}, {n}, {n}) "
                    f"to match `D`; got {S.shape}"
                )
            S = _tls.as_row_sigmas(S, N, n, name="Sigma")
            diags = np.diagonal(S, axis1=1, axis2=2)
            if np.any(diags[:, -1] <= 0):
                i = int(np.flatnonzero(diags[:, -1] <= 0)[0])
                raise ValueError(
                    f"`Sigma[{i}]` must have noise on the output (Sigma[{i}, -1, -1] > 0); an "
                    "exact output makes the errors-in-variables likelihood singular"
                )
            # an error-free column is one without noise in every row
            diag = np.where(np.all(diags == 0, axis=0), 0.0, 1.0)
        elif S.shape == (n, n):
            S = _validate.as_psd_matrix(S, "Sigma")
            diag = np.diag(S)
        else:
            raise ValueError(
                f"`Sigma` must have shape ({n}, {n}) or, one per row, ({N}, {n}, {n}) to "
                f"match `D`; got {S.shape}"
            )
        if diag[-1] <= 0:
            raise ValueError(
                "`Sigma` must have noise on the output (Sigma[-1, -1] > 0); an exact output "
                "makes the errors-in-variables likelihood singular"
            )
        exact = np.flatnonzero(diag[:-1] == 0)
        noisy = np.flatnonzero(diag[:-1] > 0)
        if noisy.size == 0:
            raise ValueError(
                "no regressor column of `Sigma` has noise: this is ordinary linear regression "
                "(BGTLSPosterior's Laplace approximation is exact there)"
            )
        obs = np.append(noisy, m)
        if per_row:
            # t' Sigma_i t > 0 for every theta (as_row_sigmas): every V_i is positive definite
            St_rows = S[:, obs[:, None], obs[None, :]]
            St = St_rows.mean(axis=0)
        else:
            St_rows = None
            St = S[np.ix_(obs, obs)]
            try:
                np.linalg.cholesky(St)
            except np.linalg.LinAlgError:
                raise ValueError(
                    "`Sigma` restricted to the noisy columns and the output is singular: its "
                    "null space must be spanned by error-free columns (zero rows and "
                    "columns); transform the regressors so that it is"
                ) from None
            ev = np.linalg.eigvalsh(St / np.sqrt(np.outer(np.diag(St), np.diag(St))))
            if ev[0] <= 1e-12:
                raise ValueError(
                    "`Sigma` restricted to the noisy columns and the output is numerically "
                    f"singular (smallest eigenvalue of its correlation matrix {ev[0]:.3g})"
                )
        if prior is not None:
            if not isinstance(prior, Normal):
                raise TypeError(f"`prior` must be a Normal or None; got {type(prior).__name__}")
            if prior.dim != m:
                raise ValueError(f"`prior` must have dim {m} to match `D`; got {prior.dim}")
        hp = StructuralHyperprior() if hyperprior is None else hyperprior
        if not isinstance(hp, StructuralHyperprior):
            raise TypeError(f"`hyperprior` must be a StructuralHyperprior; got {type(hp).__name__}")
        Z = D[:, exact]
        const = np.array(
            [np.ptp(c) <= 1e-12 * max(1.0, float(np.max(np.abs(c)))) for c in Z.T], dtype=bool
        )
        A = np.column_stack([np.ones(N), Z[:, ~const]]) if exact.size else np.ones((N, 1))
        k, p = noisy.size, A.shape[1]
        H = np.column_stack([A, Z])
        Obs = D[:, obs]
        if exact.size and (
            np.linalg.matrix_rank(Z) < Z.shape[1] or np.linalg.matrix_rank(A) < A.shape[1]
        ):
            raise ValueError(
                "the error-free columns of `D` (with a constant) are linearly dependent"
            )
        if N < p + k + 2:
            raise ValueError(
                f"`D` has {N} rows; the structural model needs at least {p + k + 2} here"
            )
        self._N, self._m, self._k, self._p = N, m, k, p
        self._exact, self._noisy = exact, noisy
        self._St = St  # the common block, or the mean of the rows' blocks
        self._St_rows = St_rows  # (N, k + 1, k + 1) per-row blocks, or None
        self._H, self._Obs = H, Obs
        self._Shh = H.T @ H
        self._Sho = H.T @ Obs
        self._Soo = Obs.T @ Obs
        self._prior = prior
        # hyperprior
        Xr = Obs[:, :k] - A @ np.linalg.lstsq(A, Obs[:, :k], rcond=None)[0]
        resid_cov = Xr.T @ Xr / max(N - p, 1)
        nu = float(k + 2 if hp.T_df is None else hp.T_df)
        if not math.isfinite(nu) or nu <= k - 1:
            raise ValueError(f"`hyperprior.T_df` must exceed k - 1 = {k - 1}; got {hp.T_df!r}")
        if hp.T_scale is None:
            Psi = np.diag(np.diag(resid_cov))
        else:
            Psi = _validate.as_finite_array(hp.T_scale, "hyperprior.T_scale")
            if Psi.shape != (k, k):
                raise ValueError(
                    f"`hyperprior.T_scale` must have shape ({k}, {k}) (the noisy columns); "
                    f"got {Psi.shape}"
                )
            Psi = _validate.as_psd_matrix(Psi, "hyperprior.T_scale", strict=True)
        if hp.Gamma_sd is not None and not (
            math.isfinite(float(hp.Gamma_sd)) and float(hp.Gamma_sd) > 0
        ):
            raise ValueError(f"`hyperprior.Gamma_sd` must be positive; got {hp.Gamma_sd!r}")
        self._nu, self._Psi = nu, Psi
        self._gamma_sd = None if hp.Gamma_sd is None else float(hp.Gamma_sd)
        self._resid_cov = resid_cov
        self._A_ls = np.linalg.lstsq(A, Obs[:, :k], rcond=None)[0]
        self._D, self._Sigma = D, S
        self._tril = np.tril_indices(k)
        self._diag_pos = np.flatnonzero(self._tril[0] == self._tril[1])
        self.names = (
            tuple(f"theta[{j}]" for j in range(m))
            + tuple(f"Gamma[{i},{j}]" for i in range(p) for j in range(k))
            + tuple(f"L[{r},{c}]" for r, c in zip(*self._tril, strict=True))
        )

    # ------------------------------------------------------------------ coordinates
    @property
    def dim(self) -> int:
        """Number of unconstrained parameters ``d = m + p k + k (k + 1) / 2``."""
        return self._m + self._p * self._k + self._k * (self._k + 1) // 2

    @property
    def n_theta(self) -> int:
        """Number of regression parameters ``m``."""
        return self._m

    @property
    def noisy_columns(self) -> np.ndarray:
        """Indices of the noisy regressor columns of ``D`` (the latent ``xi``)."""
        return self._noisy.copy()

    @property
    def exact_columns(self) -> np.ndarray:
        """Indices of the error-free regressor columns of ``D``."""
        return self._exact.copy()

    def unpack(self, phi: ArrayLike) -> dict[str, np.ndarray]:
        r"""Split parameter vectors into ``theta``, ``Gamma`` and ``T``.

        Parameters
        ----------
        phi : array_like, shape (..., d)
            Unconstrained parameters.

        Returns
        -------
        dict
            ``theta`` (..., m), ``Gamma`` (..., p, k), ``L`` (..., k, k) and
            ``T = L L^T`` (..., k, k).
        """
        phi = np.asarray(phi, dtype=np.float64)
        m, p, k = self._m, self._p, self._k
        th = phi[..., :m]
        G = phi[..., m : m + p * k].reshape(phi.shape[:-1] + (p, k))
        lv = phi[..., m + p * k :]
        L = np.zeros(phi.shape[:-1] + (k, k))
        L[..., self._tril[0], self._tril[1]] = lv
        idx = np.arange(k)
        L[..., idx, idx] = np.exp(L[..., idx, idx])
        return {"theta": th, "Gamma": G, "L": L, "T": L @ np.swapaxes(L, -1, -2)}

    def pack(self, theta: ArrayLike, Gamma: ArrayLike, T: ArrayLike) -> np.ndarray:
        r"""Inverse of :meth:`unpack` for one point (``T`` positive definite).

        Parameters
        ----------
        theta : array_like, shape (m,)
            Regression parameters.
        Gamma : array_like, shape (p, k)
            Exposure-model coefficients.
        T : array_like, shape (k, k)
            Exposure-model covariance.

        Returns
        -------
        numpy.ndarray, shape (d,)
            The unconstrained parameter vector.
        """
        L = np.linalg.cholesky(np.asarray(T, dtype=np.float64))
        idx = np.arange(self._k)
        L[idx, idx] = np.log(L[idx, idx])
        return np.concatenate(
            [np.asarray(theta, float).ravel(), np.asarray(Gamma, float).ravel(), L[self._tril]]
        )

    # ------------------------------------------------------------------ density
    def loglik(self, phi: ArrayLike) -> np.ndarray:
        r"""Log likelihood of the measured rows (the collapsed Gaussian marginal).

        Parameters
        ----------
        phi : array_like, shape (..., d)
            Unconstrained parameters.

        Returns
        -------
        numpy.ndarray, shape (...)
            :math:`\log p(D \mid \theta, \Gamma, T)`, exactly normalised in the data.
        """
        u = self.unpack(phi)
        th, G, T = u["theta"], u["Gamma"], u["T"]
        k, N = self._k, self._N
        th_xi = th[..., self._noisy]
        th_z = th[..., self._exact]
        Bm = np.concatenate(
            [np.broadcast_to(np.eye(k), th.shape[:-1] + (k, k)), th_xi[..., None, :]], axis=-2
        )
        BTB = Bm @ T @ np.swapaxes(Bm, -1, -2)
        top = np.concatenate([G, (G @ th_xi[..., None])], axis=-1)
        m0 = self._exact.size
        bottom = np.concatenate([np.zeros(th.shape[:-1] + (m0, k)), th_z[..., None]], axis=-1)
        C = np.concatenate([top, bottom], axis=-2)
        if self._St_rows is not None:
            return self._loglik_rows(BTB, C)
        V = BTB + self._St
        CtS = np.swapaxes(C, -1, -2) @ self._Sho
        R = self._Soo - CtS - np.swapaxes(CtS, -1, -2) + np.swapaxes(C, -1, -2) @ self._Shh @ C
        Lv = np.linalg.cholesky(V)
        logdet = 2.0 * np.sum(np.log(np.diagonal(Lv, axis1=-2, axis2=-1)), axis=-1)
        Y = np.linalg.solve(Lv, R)
        W = np.linalg.solve(Lv, np.swapaxes(Y, -1, -2))
        tr = np.trace(W, axis1=-2, axis2=-1)
        return -0.5 * N * ((k + 1) * _LOG_2PI + logdet) - 0.5 * tr

    def _loglik_rows(self, BTB: np.ndarray, C: np.ndarray) -> np.ndarray:
        r"""Per-row noise: :math:`\sum_i \log\mathcal N(o_i; C^T h_i, B T B^T + \tilde\Sigma_i)`.

        Vectorised over the parameter vectors and the rows, in blocks of parameter
        vectors holding at most ``_ROW_BLOCK`` matrix entries (bounded memory whatever
        the batch and N).
        """
        batch = BTB.shape[:-2]
        q = self._k + 1
        BTB = BTB.reshape((-1, q, q))
        C = C.reshape((-1,) + C.shape[-2:])
        N = self._N
        out = np.empty(BTB.shape[0])
        step = max(1, _ROW_BLOCK // (N * q * q))
        for s in range(0, BTB.shape[0], step):
            e = slice(s, s + step)
            V = BTB[e, None] + self._St_rows  # (b, N, q, q)
            r = self._Obs - self._H @ C[e]  # (b, N, q)
            logdet, quad = _gauss_logdet_quad(V, r)
            out[e] = np.sum(logdet + quad, axis=-1)
        return (-0.5 * N * q * _LOG_2PI - 0.5 * out).reshape(batch)

    def logprior(self, phi: ArrayLike) -> np.ndarray:
        r"""Log prior density of the unconstrained parameters (Jacobian of ``T`` included).

        Parameters
        ----------
        phi : array_like, shape (..., d)
            Unconstrained parameters.

        Returns
        -------
        numpy.ndarray, shape (...)
            Up to a constant: ``prior.logpdf(theta)`` (if any), the Gamma prior, the
            inverse-Wishart log density of ``T`` and the log Jacobian
            :math:`\sum_j (k - j + 1)\eta_j` (0-based j) of
            :math:`\eta \mapsto T = L L^T`, :math:`L_{jj} = e^{\eta_j}`.
        """
        phi = np.asarray(phi, dtype=np.float64)
        u = self.unpack(phi)
        k = self._k
        eta = phi[..., self._m + self._p * self._k + self._diag_pos]
        logdetT = 2.0 * np.sum(eta, axis=-1)
        Linv = np.linalg.inv(u["L"])
        Tinv = np.swapaxes(Linv, -1, -2) @ Linv
        out = -0.5 * (self._nu + k + 1) * logdetT - 0.5 * np.einsum(
            "ij,...ji->...", self._Psi, Tinv
        )
        out = out + np.sum((k - np.arange(k) + 1) * eta, axis=-1)
        if self._gamma_sd is not None:
            out = out - 0.5 * np.sum(u["Gamma"] ** 2, axis=(-2, -1)) / self._gamma_sd**2
        if self._prior is not None:
            out = out + self._prior.logpdf(u["theta"])
        return out

    def logpdf(self, phi: ArrayLike) -> np.ndarray:
        """Unnormalised log posterior density on :attr:`space` (vectorised).

        Parameters
        ----------
        phi : array_like, shape (..., d)
            Unconstrained parameters.

        Returns
        -------
        numpy.ndarray, shape (...)
            :meth:`loglik` + :meth:`logprior`; ``-inf`` where it is not finite.
        """
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            try:
                val = self.loglik(phi) + self.logprior(phi)
            except np.linalg.LinAlgError:
                val = self._safe_logpdf(np.asarray(phi, dtype=np.float64))
        return np.where(np.isfinite(val), val, -np.inf)

    def _safe_logpdf(self, phi: np.ndarray) -> np.ndarray:
        flat = phi.reshape(-1, phi.shape[-1])
        out = np.empty(flat.shape[0])
        for i, x in enumerate(flat):
            try:
                out[i] = self.loglik(x) + self.logprior(x)
            except np.linalg.LinAlgError:
                out[i] = -np.inf
        return out.reshape(phi.shape[:-1])

    # ------------------------------------------------------------------ mode
    def initial_point(self) -> np.ndarray:
        """Return a data-based start: GTLS theta, least-squares Gamma, moment-corrected T.

        Returns
        -------
        numpy.ndarray, shape (d,)
            Unconstrained parameters.
        """
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", _tls.NonUniqueSolutionWarning)
                th = _tls.gtls(self._D, self._Sigma)
        except ValueError:
            th = np.linalg.lstsq(self._D[:, :-1], self._D[:, -1], rcond=None)[0]
        Suu = self._St[: self._k, : self._k]  # (the rows' mean with per-row noise)
        T = self._resid_cov - Suu
        w, U = np.linalg.eigh(0.5 * (T + T.T))
        floor = 0.05 * np.diag(self._resid_cov).min()
        T = (U * np.maximum(w, floor)) @ U.T
        if self._prior is not None:
            th = np.where(np.isfinite(th), th, self._prior.mean)
        return self.pack(th, self._A_ls, T)

    def _grad(self, x: np.ndarray, f0: float | None = None) -> np.ndarray:
        d = x.size
        h = 1e-5 * np.maximum(1.0, np.abs(x))
        pts = np.concatenate([x + np.diag(h), x - np.diag(h)])
        v = self.logpdf(pts)
        return (v[:d] - v[d:]) / (2.0 * h)

    def hessian(self, phi: ArrayLike) -> np.ndarray:
        """Hessian of :meth:`logpdf` by central differences (one batched evaluation).

        Parameters
        ----------
        phi : array_like, shape (d,)
            Point.

        Returns
        -------
        numpy.ndarray, shape (d, d)
            Symmetrised finite-difference Hessian.
        """
        x = np.asarray(phi, dtype=np.float64)
        d = x.size
        h = 1e-4 * np.maximum(1.0, np.abs(x))
        E = np.diag(h)
        pp = x + E[:, None, :] + E[None, :, :]
        pm = x + E[:, None, :] - E[None, :, :]
        mp = x - E[:, None, :] + E[None, :, :]
        mm = x - E[:, None, :] - E[None, :, :]
        v = self.logpdf(np.stack([pp, pm, mp, mm]).reshape(-1, d)).reshape(4, d, d)
        Hm = (v[0] - v[1] - v[2] + v[3]) / (4.0 * h[:, None] * h[None, :])
        return 0.5 * (Hm + Hm.T)

    def mode(self, x0: ArrayLike | None = None) -> np.ndarray:
        """Posterior mode in the unconstrained coordinates (BFGS, then Newton steps).

        Parameters
        ----------
        x0 : array_like, shape (d,), optional
            Start; default :meth:`initial_point`.

        Returns
        -------
        numpy.ndarray, shape (d,)
            The mode found.
        """
        x = self.initial_point() if x0 is None else np.asarray(x0, dtype=np.float64)
        if not np.isfinite(self.logpdf(x)):
            raise ValueError("the starting point has zero posterior density")
        res = optimize.minimize(
            lambda v: -float(self.logpdf(v)),
            x,
            jac=lambda v: -self._grad(v),
            method="BFGS",
            options={"gtol": 1e-6, "maxiter": 500},
        )
        x = res.x
        for _ in range(5):  # polish with Newton steps (BFGS stops early on FD gradients)
            Hm = self.hessian(x)
            g = self._grad(x)
            try:
                step = np.linalg.solve(-Hm, g)
            except np.linalg.LinAlgError:
                break
            if not np.all(np.isfinite(step)) or self.logpdf(x + step) < self.logpdf(x):
                break
            x = x + step
            if np.max(np.abs(step)) < 1e-9 * max(1.0, float(np.max(np.abs(x)))):
                break
        return x

    # ------------------------------------------------------------------ sampling
    def sample(
        self,
        *,
        draws: int = 1000,
        chains: int = 4,
        warmup: int = 200,
        pilot: int = 4000,
        rng: np.random.Generator | int | None = None,
    ) -> arviz.InferenceData:
        """Draw from the posterior by independence Metropolis-Hastings (module docstring).

        Parameters
        ----------
        draws : int, optional
            Draws kept per chain.
        chains : int, optional
            Independent chains (each with its own generator from ``rng.spawn``).
        warmup : int, optional
            Steps discarded per chain (the chains start at pilot importance resamples).
        pilot : int, optional
            Size of the pilot importance sample that refits the proposal.
        rng : numpy.random.Generator or int, optional
            Seed or generator.

        Returns
        -------
        arviz.InferenceData
            ``posterior``: ``theta`` (chain, draw, m) in the order of the columns of
            ``D``, ``Gamma`` (chain, draw, p, k), ``T`` (chain, draw, k, k);
            ``sample_stats``: ``lp`` and ``accepted``. Attributes: the acceptance rate,
            the pilot's effective sample size and the proposal's degrees of freedom.

        Warns
        -----
        StructuralSamplerWarning
            If the acceptance rate is below 0.1 or the R-hat of ``theta`` above 1.05.
        """
        draws = _count(draws, "draws", 1)
        chains = _count(chains, "chains", 1)
        warmup = _count(warmup, "warmup", 0)
        pilot = _count(pilot, "pilot", 100)
        rng = _validate.as_rng(rng)
        return self._idata(*self._chains(draws, chains, warmup, pilot, rng))

    def _chains(self, draws, chains, warmup, pilot, rng):
        """Run the sampler of :meth:`sample` on checked arguments, without ArviZ.

        Returns ``(xs, lps, acc, rate, ess_pilot)``, ``xs`` of shape (chains, draws, d).
        """
        d = self.dim
        x = self.mode()
        Hm = self.hessian(x)
        try:
            cov = np.linalg.inv(-Hm)
            np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            cov = np.diag(1.0 / np.maximum(np.abs(np.diag(Hm)), 1e-12))
        mean = x
        pilot_rng, *chain_rngs = rng.spawn(chains + 1)
        ess_pilot = 0.0
        for _ in range(2):  # refit mean and scale to a pilot importance sample
            prop = _StudentT(mean, cov, PROPOSAL_DF)
            y = prop.sample(pilot_rng, pilot)
            lw = self.logpdf(y) - prop.logpdf(y)
            w = np.exp(lw - np.max(lw))
            w /= w.sum()
            ess_pilot = float(1.0 / np.sum(w * w))
            if ess_pilot < 50:
                break
            mean = w @ y
            dev = y - mean
            cov = (dev * w[:, None]).T @ dev
        prop = _StudentT(mean, cov, PROPOSAL_DF)
        total = warmup + draws
        xs = np.empty((chains, draws, d))
        lps = np.empty((chains, draws))
        acc = np.empty((chains, draws), dtype=bool)
        for c, crng in enumerate(chain_rngs):
            y = prop.sample(crng, total + 1)
            lp = self.logpdf(y)
            lw = lp - prop.logpdf(y)
            u = np.log(crng.uniform(size=total))
            cur = 0
            for s in range(total):
                j = s + 1
                ok = u[s] < lw[j] - lw[cur]
                if ok:
                    cur = j
                if s >= warmup:
                    i = s - warmup
                    xs[c, i], lps[c, i], acc[c, i] = y[cur], lp[cur], ok
        rate = float(acc.mean())
        return xs, lps, acc, rate, ess_pilot

    def _idata(self, xs, lps, acc, rate, ess_pilot):
        import arviz as az

        u = self.unpack(xs)
        post = {"theta": u["theta"], "Gamma": u["Gamma"], "T": u["T"]}
        dims = {
            "theta": ["theta_dim"],
            "Gamma": ["Gamma_row", "Gamma_col"],
            "T": ["T_row", "T_col"],
        }
        stats = {"lp": lps, "accepted": acc}
        attrs = {
            "sampler": "independence Metropolis-Hastings, Student-t proposal",
            "acceptance_rate": rate,
            "pilot_ess": ess_pilot,
            "proposal_df": PROPOSAL_DF,
            "noisy_columns": self._noisy.tolist(),
            "exact_columns": self._exact.tolist(),
        }
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="More chains", category=UserWarning)
            if int(az.__version__.split(".")[0]) >= 1:
                idata = az.from_dict({"posterior": post, "sample_stats": stats}, dims=dims)
                idata.attrs.update(attrs)
            else:
                idata = az.from_dict(posterior=post, sample_stats=stats, dims=dims, attrs=attrs)
        if rate < 0.1:
            warnings.warn(
                f"independence sampler acceptance rate {rate:.3f} < 0.1: the posterior is far "
                "from the Student-t proposal; use more draws and check arviz.ess",
                StructuralSamplerWarning,
                stacklevel=3,
            )
        elif xs.shape[0] > 1 and xs.shape[1] >= 20:
            rhat = np.asarray(az.rhat(idata, var_names=["theta"])["theta"])
            if np.any(rhat > 1.05):
                warnings.warn(
                    f"R-hat of theta up to {float(np.max(rhat)):.3f} > 1.05: the chains "
                    "disagree; use more draws",
                    StructuralSamplerWarning,
                    stacklevel=3,
                )
        return idata


def _gauss_logdet_quad(V: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""``log|V|`` and ``r' V^{-1} r`` of a stack of small positive definite matrices.

    A Cholesky factorisation written out over the last two axes (``q`` is the number of
    noisy regressors plus one, a few), vectorised over all leading axes; much faster than
    one LAPACK call per 2 x 2 matrix. A matrix that is not positive definite gives NaN.
    """
    q = V.shape[-1]
    L = np.zeros_like(V)
    with np.errstate(invalid="ignore", divide="ignore"):
        for j in range(q):
            piv = V[..., j, j] - np.sum(L[..., j, :j] ** 2, axis=-1)
            d = np.sqrt(np.where(piv > 0, piv, np.nan))
            L[..., j, j] = d
            for i in range(j + 1, q):
                L[..., i, j] = (
                    V[..., i, j] - np.sum(L[..., i, :j] * L[..., j, :j], axis=-1)
                ) / d
        z = np.empty_like(r)
        for i in range(q):
            z[..., i] = (r[..., i] - np.sum(L[..., i, :i] * z[..., :i], axis=-1)) / L[..., i, i]
        logdet = 2.0 * np.sum(np.log(np.diagonal(L, axis1=-2, axis2=-1)), axis=-1)
    return logdet, np.sum(z * z, axis=-1)


class _StudentT:
    """Multivariate Student-t with location, scale matrix and degrees of freedom."""

    def __init__(self, mean: np.ndarray, scale: np.ndarray, df: float):
        self.mean = mean
        self.L = np.linalg.cholesky(0.5 * (scale + scale.T))
        self.df = df
        d = mean.size
        self._c = (
            special.gammaln(0.5 * (df + d))
            - special.gammaln(0.5 * df)
            - 0.5 * d * math.log(df * math.pi)
            - float(np.sum(np.log(np.diag(self.L))))
        )

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        z = rng.standard_normal((n, self.mean.size))
        w = rng.chisquare(self.df, n) / self.df
        return self.mean + (z @ self.L.T) / np.sqrt(w)[:, None]

    def logpdf(self, x: np.ndarray) -> np.ndarray:
        z = np.linalg.solve(self.L, (x - self.mean).T).T
        q = np.sum(z * z, axis=-1)
        return self._c - 0.5 * (self.df + self.mean.size) * np.log1p(q / self.df)


def _count(x: Any, name: str, minimum: int) -> int:
    if isinstance(x, bool) or not isinstance(x, int | np.integer):
        raise TypeError(f"`{name}` must be an int; got {type(x).__name__}")
    if int(x) < minimum:
        raise ValueError(f"`{name}` must be at least {minimum}; got {x}")
    return int(x)


def structural_posterior(
    D: ArrayLike,
    Sigma: ArrayLike,
    *,
    prior: Normal | None = None,
    hyperprior: StructuralHyperprior | None = None,
    draws: int = 1000,
    chains: int = 4,
    warmup: int = 200,
    rng: np.random.Generator | int | None = None,
) -> arviz.InferenceData:
    r"""Sample the structural EIV posterior of ``theta`` (and the exposure model).

    Parameters
    ----------
    D : array_like, shape (N, m + 1)
        Data rows :math:`[x_i; y_i]`, output last.
    Sigma : array_like, shape (m + 1, m + 1) or (N, m + 1, m + 1)
        Known noise covariance, common or one per row (zero rows and columns for
        error-free regressors); see :class:`StructuralEIV`.
    prior : Normal, optional
        Prior of ``theta``; default flat.
    hyperprior : StructuralHyperprior, optional
        Priors of the exposure model.
    draws, chains, warmup : int, optional
        See :meth:`StructuralEIV.sample`.
    rng : numpy.random.Generator or int, optional
        Seed or generator.

    Returns
    -------
    arviz.InferenceData
        See :meth:`StructuralEIV.sample`; ``theta`` draws are
        ``idata.posterior["theta"].values.reshape(-1, m)``.

    Raises
    ------
    ValueError, TypeError
        See :class:`StructuralEIV`.

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes.approx.structural import structural_posterior
    >>> rng = np.random.default_rng(0)
    >>> x = rng.normal(size=300)
    >>> noise = rng.normal(size=(300, 3)) * [0.5, 0.0, 0.5]
    >>> D = np.column_stack([x, np.ones(300), 2 * x + 1]) + noise
    >>> idata = structural_posterior(D, np.diag([0.25, 0.0, 0.25]), draws=500, rng=1)
    >>> idata.posterior["theta"].shape
    (4, 500, 2)
    """
    model = StructuralEIV(D, Sigma, prior=prior, hyperprior=hyperprior)
    return model.sample(draws=draws, chains=chains, warmup=warmup, rng=rng)
