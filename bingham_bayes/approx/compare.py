r"""Compare Laplace, variational, MCMC and exact answers for one posterior.

:func:`compare` runs each requested method on a posterior in :math:`\theta` (Lebesgue
measure on :math:`\mathbb R^m`) and collects, per method, the marginal mean, standard
deviation, median and central credible interval of every parameter, the KL divergence to
the ground truth in both directions (:func:`bingham_bayes.approx.ground_truth.kl`, with
its error estimate) and the wall time. The result, :class:`Comparison`, prints as a
table, converts to a pandas ``DataFrame`` and plots the densities (thesis Figs. 6.1,
6.2).

Methods
-------
``"laplace"``
    ``posterior.laplace()``, a :class:`~bingham_bayes.distributions.normal.Normal`.
``"eiv"``
    :func:`bingham_bayes.approx.eiv.eiv_normal`: the errors-in-variables-corrected
    normal, the posteriors' default ``interval`` (a Gaussian, like Laplace and VB);
    unavailable, with the reason, where the sandwich does not exist.
``"vb"``
    ``posterior.vb()`` (Gaussian variational Bayes; normal-prior TLS posterior only).
``"mcmc"``
    :func:`samplers.run` with an independence Metropolis kernel whose Student-t
    proposal is centred on the Laplace fit (or an adaptive random walk), on
    ``posterior.log_kernel``; R-hat and bulk / tail ESS from ArviZ. The run's
    ``InferenceData`` (chains and draws as ArviZ expects) is kept on the result
    (``table["mcmc"].idata``), so ``arviz.summary(table["mcmc"].idata)`` works.
``"exact"``
    Not MCMC, and reported as such (``table["exact"].exact`` is True and the table
    says which exact method ran): exact i.i.d. draws where the posterior has an exact
    sampler (``BTLSPosterior``: the Bingham rejection sampler; the normal-prior TLS
    posterior and a proper ``BGTLSPosterior`` with m = 1: inverse CDF on the exact
    quadrature; a ``BGTLSPosterior`` with noise-free regressors: its Gaussian kernel),
    kept as ``InferenceData`` too; the summary is the quadrature-normalised density
    itself for m <= 2 (moments, median and quantiles by a fine tensor grid), else the
    draws.

A method that does not apply to the posterior is reported as unavailable, with the
reason, never silently dropped.

Ground truth (``reference``)
----------------------------
``"posterior"`` (default): the posterior itself, exactly normalised
(:func:`~bingham_bayes.approx.ground_truth.ground_truth`); KL of each Gaussian row to
it by quadrature (m <= 2) or Monte Carlo. This measures how well a method approximates
the thesis's posterior, not whether that posterior is right.

``"structural"``: the full Bayesian answer of the structural errors-in-variables model
(:class:`~bingham_bayes.approx.structural.StructuralEIV`: the true regressors latent,
``x ~ N(mu, T)`` with a weak inverse-Wishart prior on ``T``; the posterior's Normal
prior on theta, else flat), sampled by MCMC from the rows ``data`` (``chains`` chains of
``draws / chains`` draws after ``warmup``). It is shown as the row ``"structural"``
(its draws as ``idata``). KL, both ways, between the Gaussian fit (mean and covariance)
of each row (its normal, or its draws) and the Gaussian fit to the reference's draws, in
closed form, with a batch-means error from the reference's chains; and
``reference_coverage``: the fraction of the reference's draws inside each row's
interval (nominal: ``confidence``). Homoscedastic posteriors built by ``from_data``
without forgetting or a conjugate / Bingham prior matrix (their ``Omega`` must be that of
``data``); m small (it samples ``m + k + k(k + 1) / 2`` parameters, ``k`` noisy
regressors). An improper (flat) ``BGTLSPosterior`` can be compared this way.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy import integrate, interpolate

from .. import _validate
from .. import tls as _tls
from ..distributions import _bgtls_input, _interface
from ..distributions._interface import EIVUnavailableError
from ..distributions.bgtls import BGTLSPosterior
from ..distributions.btls import BTLSPosterior, NormalPriorTLSPosterior
from ..distributions.normal import Normal
from .eiv import eiv_normal
from .ground_truth import GroundTruth, KLResult, ground_truth, kl
from .structural import StructuralEIV

__all__ = ["METHODS", "REFERENCES", "Comparison", "MethodResult", "compare"]

#: The methods :func:`compare` knows, in their default order.
METHODS = ("laplace", "eiv", "vb", "mcmc", "exact")

#: The ground truths :func:`compare` can use (module docstring).
REFERENCES = ("posterior", "structural")

#: Half-width (in Laplace standard deviations) and points per axis of the grids on which
#: the quadrature-normalised truth is summarised (m = 1, m = 2). The trapezoid rule on a
#: smooth, fast-decaying integrand with 0.01 (m = 1) or 0.05 (m = 2) standard deviations
#: per step is accurate far beyond Monte Carlo precision; the half-widths cover the long
#: skewed tail of the small-N normal-prior posterior (tests/approx/test_ground_truth.py
#: needs 30 sd at N = 50).
_GRID = {1: (40.0, 8001), 2: (30.0, 1201)}

_HEAVY_NOTE = "no finite mean or sd: the exact theta density has Cauchy-type tails"


@dataclass(frozen=True)
class MethodResult:
    r"""What one method of :func:`compare` gave.

    Attributes
    ----------
    method : str
        Method name.
    available : bool
        Whether the method applies to the posterior.
    reason : str
        Why it is unavailable (empty when available).
    mean, sd, median, lower, upper : numpy.ndarray or None, shape (m,)
        Marginal mean, standard deviation, median and central interval endpoints
        (``nan`` mean / sd where they do not exist).
    kl_q_truth, kl_truth_q : KLResult or None
        :math:`KL(q \| p)` and :math:`KL(p \| q)` of the method's density ``q`` to the
        ground truth ``p``; ``None`` where not estimated (sample-based methods, no
        ground truth).
    wall_time : float
        Seconds the method itself took (fit or sampling; not the KL computation).
    diagnostics : dict
        MCMC: ``rhat`` (largest), ``ess_bulk`` and ``ess_tail`` (smallest over
        parameters), ``acceptance`` (mean acceptance probability).
    approximation : Normal or None
        The fitted density for ``laplace`` / ``vb``.
    draws : numpy.ndarray or None, shape (n, m)
        Draws for ``mcmc`` and for exact sampling, chains concatenated (for plots).
    note : str
        Remarks (e.g. why the mean is missing, which exact method ran).
    idata : arviz.InferenceData or None
        The draws with dims ``(chain, draw)`` (``mcmc``: the sampler's output; exact
        sampling: i.i.d. draws split into ``chains`` chains, attribute
        ``sampler = "exact i.i.d."``), for ``arviz.summary`` and ArviZ plots.
    exact : bool
        Whether the row is exact (the posterior's own density, not an approximation or
        MCMC).
    reference_coverage : numpy.ndarray or None, shape (m,)
        With ``reference="structural"``: the fraction of the reference's draws inside
        the row's interval, per parameter (nominal: the comparison's ``confidence``).

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes import Normal, NormalPriorTLSPosterior, compare, simulate_eiv
    >>> D = simulate_eiv([1.8], 30, Sigma=0.5, rng=1)
    >>> post = NormalPriorTLSPosterior.from_data(D, 0.5, prior=Normal([1.0], [[10.0]]))
    >>> r = compare(post, methods=("laplace",), rng=0)["laplace"]
    >>> r.available, np.round(r.mean, 3), np.round(r.sd, 3)
    (True, array([1.887]), array([0.317]))
    >>> r.kl_q_truth.method, round(r.kl_q_truth.value, 3)
    ('quadrature', 0.134)
    """

    method: str
    available: bool
    reason: str = ""
    mean: np.ndarray | None = None
    sd: np.ndarray | None = None
    median: np.ndarray | None = None
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    kl_q_truth: KLResult | None = None
    kl_truth_q: KLResult | None = None
    wall_time: float = 0.0
    diagnostics: dict[str, float] = field(default_factory=dict)
    approximation: Normal | None = None
    draws: np.ndarray | None = None
    note: str = ""
    idata: Any = None
    exact: bool = False
    reference_coverage: np.ndarray | None = None


class Comparison:
    """Table of :class:`MethodResult` for one posterior; returned by :func:`compare`.

    Parameters
    ----------
    posterior : object
        The compared posterior.
    results : sequence of MethodResult
        One per requested method, in the requested order.
    truth : GroundTruth or None
        The ground truth used for the KL divergences.
    truth_reason : str
        Why there is no ground truth (empty if there is one).
    confidence : float
        Probability content of the central intervals.
    names : sequence of str
        Parameter names.
    truth_grid : tuple or None
        ``(axes, density)`` of the normalised truth on a grid (m <= 2), for plots.
    reference : str
        The ground truth of the KL divergences: ``"posterior"`` or ``"structural"``.
    reference_info : dict, optional
        With ``"structural"``: ``idata`` (the reference's InferenceData), ``gaussian``
        (the Normal fitted to its draws of theta), ``draws``, ``chains``,
        ``acceptance``, ``rhat`` and ``ess_bulk`` (of theta), ``prior``.

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes.distributions.btls import BTLSPosterior
    >>> rng = np.random.default_rng(0)
    >>> x = rng.standard_normal(200)
    >>> D = np.column_stack([x, 1.8 * x]) + 0.3 * rng.standard_normal((200, 2))
    >>> table = compare(BTLSPosterior.from_data(D, 0.09), methods=("laplace", "vb"), rng=0)
    >>> table["vb"].available
    False
    """

    def __init__(
        self,
        posterior: Any,
        results: Sequence[MethodResult],
        *,
        truth: GroundTruth | None,
        truth_reason: str,
        confidence: float,
        names: Sequence[str],
        truth_grid: tuple[list[np.ndarray], np.ndarray] | None = None,
        reference: str = "posterior",
        reference_info: dict | None = None,
    ):
        self.reference = reference
        self.reference_info = reference_info
        self.posterior = posterior
        self.results = tuple(results)
        self.truth = truth
        self.truth_reason = truth_reason
        self.confidence = confidence
        self.names = tuple(names)
        self.truth_grid = truth_grid

    @property
    def prob(self) -> float:
        """Deprecated name of :attr:`confidence`."""
        _interface.deprecated(
            "Comparison.prob is deprecated and will be removed in the next release; use "
            "Comparison.confidence"
        )
        return self.confidence

    # ------------------------------------------------------------------ access
    @property
    def methods(self) -> tuple[str, ...]:
        """Method names in table order."""
        return tuple(r.method for r in self.results)

    @property
    def idata(self) -> dict[str, Any]:
        """ArviZ ``InferenceData`` of every row that sampled, by method (chains x draws).

        MCMC, the exact i.i.d. draws (split into chains) and a structural reference; the
        same objects as ``table[method].idata``.
        """
        return {r.method: r.idata for r in self.results if r.idata is not None}

    def __getitem__(self, method: str) -> MethodResult:
        for r in self.results:
            if r.method == method:
                return r
        raise KeyError(f"no method {method!r} in this comparison; have {self.methods}")

    def __iter__(self) -> Iterator[MethodResult]:
        return iter(self.results)

    def __len__(self) -> int:
        return len(self.results)

    # ------------------------------------------------------------------ printing
    def __str__(self) -> str:
        pct = 100.0 * self.confidence
        lo_name = f"{50 - pct / 2:.4g}%"
        hi_name = f"{50 + pct / 2:.4g}%"
        head = [
            "method",
            "param",
            "mean",
            "sd",
            "median",
            lo_name,
            hi_name,
            "KL(q||p)",
            "KL(p||q)",
            "time [s]",
        ]
        ref_cov = any(r.reference_coverage is not None for r in self.results)
        if ref_cov:
            head.append("ref. cover")
        rows: list[list[str]] = []
        notes: list[str] = []
        for r in self.results:
            if not r.available:
                rows.append([r.method, "-", "n/a"] + [""] * (len(head) - 3))
                notes.append(f"{r.method}: not available: {r.reason}")
                continue
            for j, name in enumerate(self.names):
                first = j == 0
                rows.append(
                    [
                        r.method if first else "",
                        name,
                        _num(r.mean[j]),
                        _num(r.sd[j]),
                        _num(r.median[j]),
                        _num(r.lower[j]),
                        _num(r.upper[j]),
                        _kl_str(r.kl_q_truth) if first else "",
                        _kl_str(r.kl_truth_q) if first else "",
                        f"{r.wall_time:.3g}" if first else "",
                    ]
                    + (
                        [
                            "-"
                            if r.reference_coverage is None
                            else f"{r.reference_coverage[j]:.3f}"
                        ]
                        if ref_cov
                        else []
                    )
                )
            extra = []
            if r.diagnostics:
                d = r.diagnostics
                extra.append(
                    f"R-hat {d['rhat']:.4f}, ESS bulk {d['ess_bulk']:.0f}, "
                    f"tail {d['ess_tail']:.0f}, acceptance {d['acceptance']:.2f}"
                )
            if r.note:
                extra.append(r.note)
            if extra:
                notes.append(f"{r.method}: " + "; ".join(extra))
        widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(head)]
        lines = [f"{type(self.posterior).__name__}: m = {len(self.names)}; " + self._truth_line()]
        lines.append("  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True)).rstrip())
        lines.append("  ".join("-" * w for w in widths))
        for row in rows:
            lines.append("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip())
        if notes:
            lines.append("")
            lines.extend(notes)
        return "\n".join(lines)

    def __repr__(self) -> str:
        return self.__str__()

    def _repr_pretty_(self, p: Any, cycle: bool) -> None:
        """IPython pretty printer: the table."""
        p.text(self.__str__())

    def _truth_line(self) -> str:
        if self.reference == "structural":
            info = self.reference_info
            return (
                "ground truth p: the structural EIV reference (latent true regressors, "
                f"{info['prior']}; MCMC, {info['draws']} draws in {info['chains']} chains, "
                f"acceptance {info['acceptance']:.2f}, R-hat {info['rhat']:.3f}, ESS bulk "
                f"{info['ess_bulk']:.0f}); KL between Gaussian fits; 'ref. cover' is the "
                f"reference's mass in each interval (nominal {self.confidence:g})"
            )
        if self.truth is None:
            return f"no ground truth ({self.truth_reason}); KL not estimated"
        kind = {
            "exact": "exact normaliser",
            "quadrature": "quadrature normaliser",
            "importance": "importance-sampling normaliser",
        }[self.truth.normalizer_method]
        tails = "; Cauchy-type tails, KL(p||normal) = inf" if self.truth.heavy_tailed else ""
        return (
            f"ground truth p: {kind} (log Z = {self.truth.log_z:.10g} +- "
            f"{self.truth.log_z_se:.2g}){tails}; q is the method's density"
        )

    # ------------------------------------------------------------------ export
    def to_dict(self) -> list[dict[str, Any]]:
        """One flat record per (method, parameter), JSON-friendly.

        Returns
        -------
        list of dict
            Keys ``method``, ``available``, ``reason``, ``param``, ``mean``, ``sd``,
            ``median``, ``lower``, ``upper``, ``reference_coverage``, ``kl_q_truth``,
            ``kl_q_truth_se``, ``kl_truth_q``, ``kl_truth_q_se``, ``wall_time`` and the
            diagnostics.
        """
        out = []
        for r in self.results:
            base: dict[str, Any] = {
                "method": r.method,
                "available": r.available,
                "reason": r.reason,
                "wall_time": r.wall_time,
                "kl_q_truth": None if r.kl_q_truth is None else r.kl_q_truth.value,
                "kl_q_truth_se": None if r.kl_q_truth is None else r.kl_q_truth.se,
                "kl_truth_q": None if r.kl_truth_q is None else r.kl_truth_q.value,
                "kl_truth_q_se": None if r.kl_truth_q is None else r.kl_truth_q.se,
                **r.diagnostics,
            }
            if not r.available:
                out.append({**base, "param": None})
                continue
            for j, name in enumerate(self.names):
                out.append(
                    {
                        **base,
                        "param": name,
                        "mean": float(r.mean[j]),
                        "sd": float(r.sd[j]),
                        "median": float(r.median[j]),
                        "lower": float(r.lower[j]),
                        "upper": float(r.upper[j]),
                        "reference_coverage": None
                        if r.reference_coverage is None
                        else float(r.reference_coverage[j]),
                    }
                )
        return out

    def to_dataframe(self):
        """Return the table as a ``pandas.DataFrame`` (one row per method and parameter).

        Returns
        -------
        pandas.DataFrame
            The records of :meth:`to_dict`.

        Raises
        ------
        ImportError
            If pandas is not installed.
        """
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - pandas comes with arviz
            raise ImportError("to_dataframe() needs pandas; print the table instead") from exc
        return pd.DataFrame.from_records(self.to_dict())

    # ------------------------------------------------------------------ plotting
    def plot(
        self,
        *,
        ax: Any = None,
        scale: str = "max",
        bins: int = 60,
        max_points: int = 2000,
    ) -> Any:
        """Overlay the densities (thesis Figs. 6.1, 6.2).

        m = 1: one panel with the ground truth, the normal approximations and
        histograms of the draws. m >= 2: a corner plot of pairwise marginals (lower
        triangle: contours of the truth (m = 2) and of the normal fits at 1, 2, 3
        standard deviations, draws as points; diagonal: 1-D marginals).

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes for m = 1 (a new figure if omitted). Ignored for m >= 2.
        scale : {"max", "density"}, optional
            ``"max"``: every curve scaled to maximum one (as in the thesis);
            ``"density"``: probability densities.
        bins : int, optional
            Histogram bins of the draws.
        max_points : int, optional
            Most draws drawn as points per method in the 2-D panels.

        Returns
        -------
        matplotlib.figure.Figure
            The figure, for every m (for m = 1 the one holding ``ax``).

        Raises
        ------
        ValueError
            For an unknown ``scale`` or a non-positive ``bins``.
        """
        if scale not in ("max", "density"):
            raise ValueError(f"`scale` must be 'max' or 'density'; got {scale!r}")
        bins = _as_int(bins, "bins", 1)
        max_points = _as_int(max_points, "max_points", 1)
        import matplotlib.pyplot as plt

        m = len(self.names)
        colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        avail = [r for r in self.results if r.available]
        color = {r.method: colors[(i + 1) % len(colors)] for i, r in enumerate(avail)}
        if m == 1:
            if ax is None:
                _, ax = plt.subplots(figsize=(6, 4))
            self._plot_marginal(ax, 0, avail, color, scale, bins)
            ax.set_xlabel(self.names[0])
            ax.set_ylabel("density / max" if scale == "max" else "density")
            ax.legend(frameon=False)
            return ax.figure
        fig, axes = plt.subplots(m, m, figsize=(3.0 * m, 3.0 * m), squeeze=False)
        for i in range(m):
            for j in range(m):
                a = axes[i, j]
                if j > i:
                    a.set_axis_off()
                elif i == j:
                    self._plot_marginal(a, i, avail, color, scale, bins)
                else:
                    self._plot_pair(a, j, i, avail, color, max_points)
                if i == m - 1:
                    a.set_xlabel(self.names[j])
                if j == 0 and i > 0:
                    a.set_ylabel(self.names[i])
        handles, labels = axes[0, 0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="upper right", frameon=False)
        fig.tight_layout()
        return fig

    def _range(self, j: int) -> tuple[float, float]:
        lows, highs = [], []
        for r in self.results:
            if r.available:
                half = r.upper[j] - r.lower[j]
                lows.append(r.lower[j] - 0.6 * half)
                highs.append(r.upper[j] + 0.6 * half)
        return min(lows), max(highs)

    def _plot_marginal(self, ax, j, avail, color, scale, bins) -> None:
        lo, hi = self._range(j)
        x = np.linspace(lo, hi, 600)

        def show(y):
            return y / np.max(y) if scale == "max" and np.max(y) > 0 else y

        if self.truth_grid is not None:
            axes_, dens = self.truth_grid
            marg = dens if dens.ndim == 1 else _grid_marginal(axes_, dens, j)
            keep = (axes_[j] >= lo) & (axes_[j] <= hi)
            ax.plot(axes_[j][keep], show(marg[keep]), color="k", lw=2, label="truth")
        for r in avail:
            if r.approximation is not None:
                q = r.approximation.marginal([j])
                y = q.pdf(x[:, None])
                ax.plot(x, show(y), color=color[r.method], label=r.method)
            elif r.draws is not None:
                h, edges = np.histogram(r.draws[:, j], bins=bins, range=(lo, hi), density=True)
                h = h * np.mean((r.draws[:, j] >= lo) & (r.draws[:, j] <= hi))
                ax.stairs(show(h), edges, color=color[r.method], label=f"{r.method} (draws)")

    def _plot_pair(self, ax, jx, jy, avail, color, max_points) -> None:
        if self.truth_grid is not None and len(self.names) == 2:
            axes_, dens = self.truth_grid
            levels = _hdr_levels(dens)
            ax.contour(axes_[0], axes_[1], dens.T, levels=levels, colors="k")
        t = np.linspace(0.0, 2.0 * math.pi, 200)
        circle = np.stack([np.cos(t), np.sin(t)], axis=1)
        for r in avail:
            if r.approximation is not None:
                q = r.approximation.marginal([jx, jy])
                L = np.linalg.cholesky(q.cov)
                for k in (1.0, 2.0, 3.0):
                    e = q.mean + k * circle @ L.T
                    ax.plot(e[:, 0], e[:, 1], color=color[r.method], lw=1)
            elif r.draws is not None:
                step = max(1, r.draws.shape[0] // max_points)
                pts = r.draws[::step]
                ax.plot(pts[:, jx], pts[:, jy], ".", ms=1.5, alpha=0.4, color=color[r.method])
        ax.set_xlim(*self._range(jx))
        ax.set_ylim(*self._range(jy))


# ---------------------------------------------------------------------- formatting
def _num(x: float) -> str:
    if x is None or not np.isfinite(x):
        return "-" if x is None or np.isnan(x) else ("inf" if x > 0 else "-inf")
    return f"{x:.5g}"


def _kl_str(r: KLResult | None) -> str:
    if r is None:
        return "-"
    if math.isinf(r.value):
        return "inf"
    if r.method not in ("monte carlo", "gaussian fit") or not math.isfinite(r.se):
        return f"{r.value:.3g}"  # exact, or quadrature with a negligible error
    return f"{r.value:.3g}+-{r.se:.1g}"


def _grid_marginal(axes_: list[np.ndarray], dens: np.ndarray, j: int) -> np.ndarray:
    other = 1 - j
    return np.trapezoid(dens, axes_[other], axis=other)


def _hdr_levels(dens: np.ndarray) -> list[float]:
    """Density levels enclosing 39%, 86%, 99% of the grid mass (1, 2, 3 sd in 2-D)."""
    flat = np.sort(dens.ravel())[::-1]
    cum = np.cumsum(flat) / flat.sum()
    levels = [float(flat[np.searchsorted(cum, p)]) for p in (0.989, 0.865, 0.393)]
    return sorted(set(levels))


def _as_int(x: Any, name: str, minimum: int) -> int:
    if isinstance(x, bool) or not isinstance(x, int | np.integer):
        raise TypeError(f"`{name}` must be an integer; got {type(x).__name__}")
    if x < minimum:
        raise ValueError(f"`{name}` must be >= {minimum}; got {x}")
    return int(x)


# ---------------------------------------------------------------------- ground truth
def _make_truth(posterior: Any, rng: np.random.Generator, size: int):
    """Ground truth (or None) and the reason when there is none."""
    try:
        return ground_truth(posterior, rng=rng, size=size), ""
    except (ValueError, NotImplementedError) as exc:  # pragma: no cover - proper checked
        return None, str(exc)


def _grid_summary(truth: GroundTruth, lap: Normal, confidence: float):
    """Mean, sd, median, interval and the grid of a quadrature-normalised truth (m <= 2)."""
    m = truth.dim
    width, n = _GRID[m]
    axes_ = [
        np.linspace(c - width * s, c + width * s, n) for c, s in zip(lap.mean, lap.std, strict=True)
    ]
    mesh = np.stack(np.meshgrid(*axes_, indexing="ij"), axis=-1)
    dens = np.exp(truth.logpdf(mesh))
    marg = [dens] if m == 1 else [_grid_marginal(axes_, dens, j) for j in range(m)]
    q = np.array([0.5 * (1.0 - confidence), 0.5, 0.5 * (1.0 + confidence)])
    stats = np.empty((m, 5))
    for j in range(m):
        x, f = axes_[j], marg[j]
        # Simpson's rule and a monotone cubic inverse: O(h^3) quantiles (linear
        # interpolation of a trapezoid CDF is only O(h^2): 2e-5 sd at h = 0.01 sd)
        cdf = integrate.cumulative_simpson(f, x=x, initial=0.0)
        total = cdf[-1]
        cdf /= total
        mean = float(integrate.simpson(x * f, x=x) / total)
        var = float(integrate.simpson((x - mean) ** 2 * f, x=x) / total)
        # strictly increasing nodes, away from the flat (underflowed) far tails
        keep = np.concatenate([[True], np.diff(cdf) > 1e-14])
        keep[1:] &= cdf[1:] < 1.0 - 1e-14
        lo, med, hi = interpolate.PchipInterpolator(cdf[keep], x[keep])(q)
        stats[j] = mean, math.sqrt(var), med, lo, hi
    grid_out = (axes_, dens)
    if m == 2:  # a coarser copy is enough for contour plots
        grid_out = ([a[::4] for a in axes_], dens[::4, ::4])
    return stats, grid_out


def _sample_summary(x: np.ndarray, prob: float, moments: bool):
    q = np.quantile(x, [0.5 * (1.0 - prob), 0.5, 0.5 * (1.0 + prob)], axis=0)
    m = x.shape[1]
    mean = x.mean(axis=0) if moments else np.full(m, np.nan)
    sd = x.std(axis=0, ddof=1) if moments else np.full(m, np.nan)
    return mean, sd, q[1], q[0], q[2]


# ---------------------------------------------------------------------- methods
def _normal_result(method, q: Normal, t0, truth, confidence, rng, kl_size) -> MethodResult:
    wall = time.perf_counter() - t0
    lo, hi = q.interval(confidence)
    kq = kp = None
    if truth is not None:
        kq = kl(q, truth, size=kl_size, rng=rng)
        kp = kl(truth, q, size=kl_size, rng=rng)
    return MethodResult(
        method,
        True,
        mean=q.mean,
        sd=q.std,
        median=q.mean,
        lower=lo,
        upper=hi,
        kl_q_truth=kq,
        kl_truth_q=kp,
        wall_time=wall,
        approximation=q,
    )


def _run_mcmc(posterior, lap: Normal, *, kernel, draws, chains, warmup, rng, progress, names):
    import arviz as az

    # Heavier tails than the target bound the weight p/q: a Student-t with df degrees of
    # freedom decays like |x|^-(df + m), the B-TLS density like |x|^-(m + 1), hence
    # df = 1 there (Mengersen and Tweedie 1996).
    df = 1.0 if isinstance(posterior, BTLSPosterior) else 4.0
    idata = _interface.run_mcmc(
        posterior.log_kernel,
        lap,
        draws=draws,
        chains=chains,
        warmup=warmup,
        kernel=kernel,
        df=df,
        rng=rng,
        progress=progress,
        var_names=list(names),
        stacklevel=4,  # an MCMCConvergenceWarning points at the caller of compare()
    )
    x = _interface.mcmc_draws(idata, names)
    if chains > 1:
        rhat = max(float(az.rhat(idata, var_names=[n])[n]) for n in names)
    else:
        rhat = math.nan
    ess_b = min(float(az.ess(idata, var_names=[n], method="bulk")[n]) for n in names)
    ess_t = min(float(az.ess(idata, var_names=[n], method="tail")[n]) for n in names)
    acc = float(np.mean(np.asarray(idata.sample_stats["acceptance_rate"])))
    diag = {"rhat": rhat, "ess_bulk": ess_b, "ess_tail": ess_t, "acceptance": acc}
    return x, diag, idata


def _exact_sampler(posterior: Any) -> str:
    """Describe the exact sampler of ``posterior`` ("" if it has none)."""
    if isinstance(posterior, BTLSPosterior):
        return "the Bingham rejection sampler of the direction (ACG envelope), mapped to theta"
    if isinstance(posterior, BGTLSPosterior):
        if not posterior.is_proper:
            return ""
        if posterior._gaussian:
            return "the Gaussian kernel (noise-free regressors: the posterior is its Laplace fit)"
    if posterior.dim == 1:
        return "inverse CDF on the exact quadrature of the density"
    return ""


def _exact_idata(x: np.ndarray, chains: int, names: Sequence[str], sampler: str):
    """I.i.d. draws ``(chains * per_chain, m)`` as InferenceData with ``chains`` chains."""
    import arviz as az

    per = x.shape[0] // chains
    post = {n: x[: chains * per, j].reshape(chains, per) for j, n in enumerate(names)}
    attrs = {"sampler": "exact i.i.d.", "method": sampler}
    if int(az.__version__.split(".")[0]) >= 1:  # pragma: no cover - ArviZ 1.x, Python >= 3.12
        out = az.from_dict({"posterior": post})  # an xarray.DataTree; attrs per tree
        out.attrs.update(attrs)
        return out
    return az.from_dict(posterior=post, attrs=attrs)


def _exact_result(posterior, truth, lap, *, draws, chains, confidence, rng, names, t0):
    m = posterior.dim
    sampler = _exact_sampler(posterior)
    heavy = truth is not None and truth.heavy_tailed
    grid = truth is not None and m <= 2 and not heavy
    if not sampler and not grid:
        return (
            MethodResult(
                "exact",
                False,
                f"no exact sampler for {type(posterior).__name__} with m = {m} and the "
                "density is summarised by quadrature for m <= 2 only; use 'mcmc'",
            ),
            None,
        )
    x = idata = None
    notes = []
    if sampler:
        per_chain = max(1, -(-draws // chains))
        x = posterior.sample((chains * per_chain,), rng=rng)
        idata = _exact_idata(x, chains, names, sampler)
        notes.append(f"exact i.i.d. draws ({chains * per_chain}, not MCMC): {sampler}")
    truth_grid = None
    if grid:
        stats, truth_grid = _grid_summary(truth, lap, confidence)
        mean, sd, med, lo, hi = (stats[:, k] for k in range(5))
        notes.insert(
            0,
            f"summary: the quadrature-normalised density on a {_GRID[m][1]}^{m} grid "
            f"(+-{_GRID[m][0]:g} Laplace sd)",
        )
    else:
        mean, sd, med, lo, hi = _sample_summary(x, confidence, moments=not heavy)
        if heavy:
            notes.insert(0, _HEAVY_NOTE + "; median and interval from the exact draws")
    wall = time.perf_counter() - t0
    zero = KLResult(0.0, 0.0, "analytic")
    res = MethodResult(
        "exact",
        True,
        mean=mean,
        sd=sd,
        median=med,
        lower=lo,
        upper=hi,
        kl_q_truth=zero,
        kl_truth_q=zero,
        wall_time=wall,
        draws=x,
        note="; ".join(notes),
        idata=idata,
        exact=True,
    )
    return res, truth_grid


def compare(
    posterior: Any,
    methods: Sequence[str] = METHODS,
    *,
    reference: str = "posterior",
    data: Any = None,
    rng: np.random.Generator | int | None = None,
    draws: int = 4000,
    chains: int = 4,
    warmup: int = 500,
    kernel: str = "independence",
    confidence: float = 0.95,
    progress: bool | None = None,
    kl_size: int = 200_000,
    names: Sequence[str] | None = None,
    prob: float = _interface.NOT_GIVEN,
) -> Comparison:
    r"""Compare approximations of a posterior in :math:`\theta` with a ground truth.

    Parameters
    ----------
    posterior : BTLSPosterior, NormalPriorTLSPosterior or BGTLSPosterior
        A posterior on :math:`\mathbb R^m`. With ``reference="posterior"`` it must be
        proper (a ``BGTLSPosterior`` needs :attr:`~BGTLSPosterior.is_proper`, e.g. a
        Normal prior); with ``"structural"`` a flat ``BGTLSPosterior`` is fine.
    methods : sequence of str, optional
        Any of ``"laplace"``, ``"eiv"``, ``"vb"``, ``"mcmc"``, ``"exact"`` (module
        docstring), each at most once.
    reference : {"posterior", "structural"}, optional
        The ground truth for KL (and, for ``"structural"``, coverage): the posterior
        itself, exactly normalised, or the structural EIV model's posterior sampled
        from ``data`` (module docstring). The table says which was used.
    data : array_like, shape (N, m + 1), optional
        With ``reference="structural"`` (required there): the rows given to
        ``from_data`` (without the column of ones of an intercept fit); checked against
        the posterior's ``Omega``.
    rng : numpy.random.Generator or int, optional
        Seed or generator (MCMC, exact draws, the structural reference, Monte Carlo KL
        and normaliser for m > 2).
    draws : int, optional
        Draws kept for ``"mcmc"``, exact draws and the structural reference, in total
        over the chains (rounded up to a multiple of ``chains``).
    chains : int, optional
        MCMC chains (overdispersed starts around the Laplace fit; all advance together,
        ``samplers.run(..., vectorized=True)``); exact draws are split into as many
        chains.
    warmup : int, optional
        MCMC warm-up steps per chain (also of the structural reference).
    kernel : {"independence", "rwm"}, optional
        MCMC kernel: independence Metropolis with a Student-t proposal (scale 1.5 times
        the Laplace covariance; 1 degree of freedom for the Cauchy-tailed B-TLS
        density, 4 otherwise), or Haario-adaptive random-walk Metropolis.
    confidence : float, optional
        Probability content of the central intervals.
    progress : bool, optional
        MCMC progress bar (default: only on a terminal).
    kl_size : int, optional
        Monte Carlo draws for KL divergences where quadrature is not used (m > 2).
    names : sequence of str, optional
        Parameter names; default ``theta0, theta1, ...``.
    prob : float, optional
        Deprecated name of ``confidence``.

    Returns
    -------
    Comparison
        The table (print it, ``to_dataframe()``, ``plot()``); ``table[method].idata``
        holds the draws of the sampling rows as ArviZ ``InferenceData``;
        ``table.reference`` names the ground truth.

    Raises
    ------
    TypeError
        If ``posterior`` is not a supported type, ``methods`` is not a sequence of
        strings, or a count is not an integer.
    ValueError
        For an unknown or repeated method, an unknown ``reference``, an improper
        ``BGTLSPosterior`` with ``reference="posterior"``, ``data`` missing, given
        without ``"structural"`` or not matching the posterior, a posterior the
        structural model cannot mirror (per-row noise, forgetting, a conjugate or
        Bingham prior matrix, noise-free regressors), ``confidence`` outside (0, 1),
        ``draws`` < 2, ``chains`` < 1, ``warmup`` < 0, an unknown ``kernel`` or wrong
        ``names``.

    Notes
    -----
    With ``reference="posterior"`` the ground truth is
    :func:`bingham_bayes.approx.ground_truth.ground_truth` (exactly normalised for B-TLS
    and for B-GTLS with noise-free regressors; quadrature for m <= 2, importance
    sampling above). For the B-TLS density :math:`KL(p\|q) = \infty` for every normal
    ``q`` and the mean does not exist (Cauchy-type tails); both are reported as such.
    The ``"exact"`` row has KL 0 by definition; sample-based rows have no density,
    hence no KL. With ``reference="structural"`` every row with a normal or draws is
    compared through Gaussian fits, the ``"exact"`` row included.

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes import Normal
    >>> from bingham_bayes.distributions.btls import NormalPriorTLSPosterior
    >>> rng = np.random.default_rng(1)
    >>> x = rng.standard_normal(50)
    >>> D = np.column_stack([x, 1.8 * x]) + np.sqrt(0.5) * rng.standard_normal((50, 2))
    >>> post = NormalPriorTLSPosterior.from_data(D, 0.5, prior=Normal([5.0], [[100.0]]))
    >>> table = compare(post, methods=("laplace", "vb", "exact"), rng=0)
    >>> table["vb"].kl_q_truth.value < table["laplace"].kl_q_truth.value
    True
    >>> table["exact"].exact, table["exact"].idata.posterior["theta0"].shape
    (True, (4, 1000))

    The structural reference, for the flat (improper) B-GTLS posterior of a line fit:

    >>> from bingham_bayes import BGTLSPosterior
    >>> D2 = np.column_stack([x, 0.5 + 1.8 * x]) + np.sqrt(0.5) * rng.standard_normal((50, 2))
    >>> flat = BGTLSPosterior.from_data(D2, 0.5 * np.eye(2), intercept=True)
    >>> t2 = compare(flat, methods=("laplace", "eiv"), reference="structural", data=D2,
    ...              draws=2000, rng=0)
    >>> t2.reference, t2.methods
    ('structural', ('laplace', 'eiv', 'structural'))
    """
    if not isinstance(posterior, BTLSPosterior | NormalPriorTLSPosterior | BGTLSPosterior):
        raise TypeError(
            "`posterior` must be a BTLSPosterior, NormalPriorTLSPosterior or "
            f"BGTLSPosterior; got {type(posterior).__name__}"
        )
    if reference not in REFERENCES:
        raise ValueError(f"`reference` must be one of {REFERENCES}; got {reference!r}")
    proper = posterior.is_proper
    if reference == "posterior":
        if data is not None:
            raise ValueError(
                "`data` is used only with reference='structural' (the posterior is its "
                "own ground truth otherwise)"
            )
        if not proper:
            raise ValueError(
                "`posterior` is improper in theta (a flat or conjugate B-GTLS posterior "
                "with noise on the regressors): give it a Normal prior, compare its "
                "direction, or use reference='structural' with its `data`"
            )
    methods = _as_methods(methods)
    draws = _as_int(draws, "draws", 2)
    chains = _as_int(chains, "chains", 1)
    warmup = _as_int(warmup, "warmup", 0)
    kl_size = _as_int(kl_size, "kl_size", 2)
    if kernel not in ("independence", "rwm"):
        raise ValueError(f"`kernel` must be 'independence' or 'rwm'; got {kernel!r}")
    confidence = _interface.as_confidence(confidence, prob, owner="compare", stacklevel=4)
    if progress is not None and not isinstance(progress, bool | np.bool_):
        raise TypeError(f"`progress` must be a bool or None; got {type(progress).__name__}")
    m = posterior.dim
    names = _as_names(names, m)
    structural = None
    if reference == "structural":  # validated before any long work
        structural, prior_desc = _structural_model(posterior, data)
    rng = _validate.as_rng(rng)
    rng_truth, rng_mcmc, rng_exact, rng_kl, rng_ref = rng.spawn(5)

    if proper and (reference == "posterior" or "exact" in methods):
        truth, truth_reason = _make_truth(posterior, rng_truth, kl_size)
    else:
        truth = None
        truth_reason = (
            "the posterior is improper in theta" if not proper else "not needed"
        )
    kl_truth = truth if reference == "posterior" else None
    heavy = truth is not None and truth.heavy_tailed
    lap = posterior.laplace()  # the proposal / grid guide; timed separately below
    truth_grid = None
    results = []
    for method in methods:
        t0 = time.perf_counter()
        if method == "laplace":
            q = posterior.laplace()
            results.append(_normal_result(method, q, t0, kl_truth, confidence, rng_kl, kl_size))
        elif method == "eiv":
            try:
                q = eiv_normal(posterior)
            except EIVUnavailableError as exc:
                results.append(MethodResult(method, False, str(exc)))
                continue
            results.append(_normal_result(method, q, t0, kl_truth, confidence, rng_kl, kl_size))
        elif method == "vb":
            if not hasattr(posterior, "vb"):
                reason = "no variational approximation for " + (
                    "the Bingham-prior posterior (the thesis's VB, eq. 5.33, needs a "
                    "normal prior on theta)"
                    if isinstance(posterior, BTLSPosterior)
                    else "the B-GTLS posterior (implemented for the normal-prior "
                    "B-TLS posterior only)"
                )
                results.append(MethodResult(method, False, reason))
                continue
            q = posterior.vb()
            results.append(_normal_result(method, q, t0, kl_truth, confidence, rng_kl, kl_size))
        elif not proper:  # mcmc, exact
            results.append(
                MethodResult(
                    method,
                    False,
                    "the posterior is improper in theta: it is not sampled in theta",
                )
            )
        elif method == "mcmc":
            import arviz  # noqa: F401  (a slow first import, kept out of the timing)

            t0 = time.perf_counter()
            x, diag, idata = _run_mcmc(
                posterior,
                lap,
                kernel=kernel,
                draws=draws,
                chains=chains,
                warmup=warmup,
                rng=rng_mcmc,
                progress=progress,
                names=names,
            )
            wall = time.perf_counter() - t0
            mean, sd, med, lo, hi = _sample_summary(x, confidence, moments=not heavy)
            note = f"MCMC ({kernel} Metropolis, {chains} vectorised chains)"
            if heavy:
                note += "; " + _HEAVY_NOTE + "; median and interval from the draws"
            results.append(
                MethodResult(
                    method,
                    True,
                    mean=mean,
                    sd=sd,
                    median=med,
                    lower=lo,
                    upper=hi,
                    wall_time=wall,
                    diagnostics=diag,
                    draws=x,
                    note=note,
                    idata=idata,
                )
            )
        elif method == "exact":
            res, grid = _exact_result(
                posterior,
                truth,
                lap,
                draws=draws,
                chains=chains,
                confidence=confidence,
                rng=rng_exact,
                names=names,
                t0=t0,
            )
            if reference != "posterior" and res.available:
                res = replace(res, kl_q_truth=None, kl_truth_q=None)
            results.append(res)
            truth_grid = grid if grid is not None else truth_grid
    reference_info = None
    if structural is not None:
        results, reference_info = _against_structural(
            structural,
            prior_desc,
            results,
            draws=draws,
            chains=chains,
            warmup=warmup,
            confidence=confidence,
            rng=rng_ref,
            names=names,
            heavy=heavy,
        )
    if truth_grid is None and truth is not None and m <= 2:
        truth_grid = truth.grid(201)
    return Comparison(
        posterior,
        results,
        truth=truth,
        truth_reason=truth_reason,
        confidence=confidence,
        names=names,
        truth_grid=truth_grid,
        reference=reference,
        reference_info=reference_info,
    )


# ---------------------------------------------------------------------- structural reference
def _structural_model(posterior: Any, data: Any):
    """Build the structural EIV model mirroring ``posterior`` on ``data`` (validated)."""
    if data is None:
        raise ValueError(
            "reference='structural' needs `data`: the rows given to from_data (the "
            "structural model is sampled from them)"
        )
    D = _tls._as_data(data, name="data")
    if isinstance(posterior, BGTLSPosterior):
        if posterior.heteroscedastic:
            raise ValueError(
                "reference='structural' needs a common noise covariance; this "
                "BGTLSPosterior has per-row covariances"
            )
        if posterior.has_intercept:
            D = _bgtls_input.with_intercept_rows(D)
        Sigma = posterior.Sigma
        expected = -0.5 * D.T @ D
        prior = posterior.prior
        desc = "the posterior's Normal prior on theta" if prior is not None else "flat prior"
    else:
        s2 = posterior.noise_var
        Sigma = s2 * np.eye(D.shape[1])
        expected = -(D.T @ D) / (2.0 * s2)
        if isinstance(posterior, NormalPriorTLSPosterior):
            prior, desc = posterior.prior, "the posterior's Normal prior on theta"
        else:
            prior = None
            desc = "flat prior on theta; the Bingham prior of the direction is not carried over"
    Om = posterior.Omega
    if expected.shape != Om.shape or not np.allclose(
        expected, Om, rtol=1e-9, atol=1e-12 * max(1.0, float(np.max(np.abs(Om))))
    ):
        raise ValueError(
            "`data` do not match the posterior (its Omega is not that of these rows): "
            "pass the rows given to from_data; a posterior with forgetting < 1 or a "
            "conjugate / Bingham prior matrix has no structural counterpart"
        )
    model = StructuralEIV(D, Sigma, prior=prior)
    return model, desc


def _gaussian_fit(x: np.ndarray) -> Normal:
    cov = np.atleast_2d(np.cov(x, rowvar=False))
    return Normal(x.mean(axis=0), cov)


def _kl_gauss(q: Normal, ref_all: Normal, ref_chains: list[Normal]) -> tuple[KLResult, KLResult]:
    """KL(q || ref) and KL(ref || q) of Gaussian fits, batch-means SE over the chains."""
    out = []
    for fwd in (True, False):
        val = q.kl(ref_all) if fwd else ref_all.kl(q)
        per = [q.kl(r) if fwd else r.kl(q) for r in ref_chains]
        se = float(np.std(per, ddof=1) / math.sqrt(len(per))) if len(per) > 1 else math.nan
        out.append(KLResult(float(val), se, "gaussian fit"))
    return out[0], out[1]


def _against_structural(model, prior_desc, results, *, draws, chains, warmup, confidence,
                        rng, names, heavy):  # fmt: skip
    """Sample the reference; KL and reference coverage of every row; the reference row."""
    import arviz as az

    t0 = time.perf_counter()
    per_chain = max(1, -(-draws // chains))
    idata = model.sample(draws=per_chain, chains=chains, warmup=warmup, rng=rng)
    wall = time.perf_counter() - t0
    th = np.asarray(idata.posterior["theta"])  # (chain, draw, m)
    x = th.reshape(-1, th.shape[-1])
    ref = _gaussian_fit(x)
    ref_chains = [_gaussian_fit(c) for c in th] if per_chain > th.shape[-1] + 1 else []
    out = []
    for r in results:
        if not r.available:
            out.append(r)
            continue
        q = r.approximation
        note = r.note
        if q is None and r.draws is not None and not heavy:
            q = _gaussian_fit(r.draws)
        kq = kp = None
        if q is not None:
            kq, kp = _kl_gauss(q, ref, ref_chains)
        elif r.draws is not None:
            note = "; ".join(filter(None, [note, "no KL to the reference (Cauchy-type tails)"]))
        else:
            note = "; ".join(filter(None, [note, "no KL to the reference (no normal, no draws)"]))
        inside = (x >= r.lower) & (x <= r.upper)
        out.append(
            replace(
                r, kl_q_truth=kq, kl_truth_q=kp, reference_coverage=inside.mean(axis=0), note=note
            )
        )
    def theta_stat(fn, **kw):
        return np.atleast_1d(np.asarray(fn(idata, var_names=["theta"], **kw)["theta"]))

    rhat = float(np.max(theta_stat(az.rhat))) if th.shape[0] > 1 else math.nan
    ess_b = float(np.min(theta_stat(az.ess, method="bulk")))
    ess_t = float(np.min(theta_stat(az.ess, method="tail")))
    acc = float(np.mean(np.asarray(idata.sample_stats["accepted"])))
    mean, sd, med, lo, hi = _sample_summary(x, confidence, moments=True)
    out.append(
        MethodResult(
            "structural",
            True,
            mean=mean,
            sd=sd,
            median=med,
            lower=lo,
            upper=hi,
            wall_time=wall,
            diagnostics={"rhat": rhat, "ess_bulk": ess_b, "ess_tail": ess_t, "acceptance": acc},
            draws=x,
            note="the reference: structural EIV posterior (latent true regressors, "
            f"{prior_desc}), independence Metropolis-Hastings",
            idata=idata,
        )
    )
    info = {
        "idata": idata,
        "gaussian": ref,
        "draws": int(x.shape[0]),
        "chains": int(th.shape[0]),
        "acceptance": acc,
        "rhat": rhat,
        "ess_bulk": ess_b,
        "prior": prior_desc,
    }
    return out, info


def _as_methods(methods: Any) -> tuple[str, ...]:
    if isinstance(methods, str):
        methods = (methods,)
    try:
        out = tuple(methods)
    except TypeError:
        raise TypeError(
            f"`methods` must be a sequence of method names; got {type(methods).__name__}"
        ) from None
    if not out:
        raise ValueError(f"`methods` must name at least one of {METHODS}")
    for name in out:
        if not isinstance(name, str):
            raise TypeError(f"`methods` must contain strings; got {name!r}")
        if name not in METHODS:
            raise ValueError(f"`methods` entries must be among {METHODS}; got {name!r}")
    if len(set(out)) != len(out):
        raise ValueError(f"`methods` must not repeat a method; got {out}")
    return out


def _as_names(names: Any, m: int) -> tuple[str, ...]:
    if names is None:
        return tuple(f"theta{j}" for j in range(m))
    if isinstance(names, str):
        names = (names,)
    out = tuple(names)
    if len(out) != m or not all(isinstance(n, str) and n for n in out):
        raise ValueError(f"`names` must be {m} non-empty strings; got {out!r}")
    if len(set(out)) != m:
        raise ValueError(f"`names` must be distinct; got {out!r}")
    return out
