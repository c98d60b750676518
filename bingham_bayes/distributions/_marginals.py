r"""Exact one-dimensional CDFs, quantiles and inverse-CDF draws by quadrature (private).

:class:`Quadrature1D` normalises a vectorised log density on an interval of
:math:`\mathbb R` with a composite Gauss-Legendre rule guided by a centre and a scale
(the Laplace fit): panel edges at ``centre + scale * u`` for
:math:`u = 0, \pm 1, \pm 2, \pm 3, \pm 5, \pm 8, \pm 12, \pm 20, \pm 40, \pm 60`,
clipped to the support, plus the finite ends of the support; 24 nodes per panel, error
estimate against 12. Further *tail guides* (e.g. the prior of a posterior whose
likelihood factor is bounded, so that its tails are the prior's, far wider than the
Laplace fit) add their panels outside the range of the first guide. The CDF at any
point is the tabulated mass up to the nearest tabulated point below plus a Gauss-Legendre
integral over the rest, and quantiles are found by Newton's method safeguarded by
bisection on that CDF, so both are exact to the quadrature's round-off (about 1e-12
relative; the tests compare them with ``scipy.integrate.quad``). Mass beyond 60 guide
scales on an unbounded side is neglected: the densities used here have Gaussian tails
there, or a tail guide covers them (or a bounded support).

:func:`marginal_log_density` makes the marginal of a two-dimensional density a
vectorised one-dimensional log density, integrating the other coordinate by the same
panels around its conditional mean under each guide; :func:`integrate` integrates a
(signed) function over R or R^2 the same way.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy import optimize

__all__ = ["Quadrature1D", "marginal_log_density", "integrate"]

_U = np.array([0.0, 1.0, 2.0, 3.0, 5.0, 8.0, 12.0, 20.0, 40.0, 60.0])
_EDGES = np.concatenate([-_U[:0:-1], _U])
_GL = {k: np.polynomial.legendre.leggauss(k) for k in (8, 12, 16, 24)}


def _panel_rule(a: np.ndarray, b: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    u, w = _GL[k]
    half = 0.5 * (b - a)[..., None]
    return half * u + 0.5 * (a + b)[..., None], half * w


def _edges(center, scale, *, lower=-np.inf, upper=np.inf, also=(), tails=()) -> np.ndarray:
    """Panel edges of the first guide, plus the tail guides' edges beyond its range."""
    prim = np.concatenate([float(c) + float(scale) * _EDGES for c in (center, *also)])
    parts = [prim]
    lo_p, hi_p = float(prim.min()), float(prim.max())
    for c, sd in tails:
        e = float(c) + float(sd) * _EDGES
        parts.append(e[(e < lo_p) | (e > hi_p)])
    e = np.concatenate(parts)
    e = e[(e > lower) & (e < upper)]
    ends = [v for v in (lower, upper) if np.isfinite(v)]
    edges = np.unique(np.concatenate([e, ends]))
    if edges.size < 2:
        raise ValueError("the quadrature guide does not overlap the support")
    return edges


class Quadrature1D:
    """A normalised density on ``(lower, upper)`` with exact CDF, quantiles and draws.

    Parameters
    ----------
    log_density : callable
        Vectorised unnormalised log density, ``(n,) -> (n,)``, finite inside the support.
    center, scale : float
        Guide (e.g. the Laplace mean and standard deviation), ``scale > 0``.
    lower, upper : float, optional
        Support (default the real line).
    refine : bool, optional
        Tabulate the CDF at every quadrature node as well (faster quantiles of many
        points, for sampling).
    also : sequence of float, optional
        Further centres with panels of the same scale (e.g. the periodic images of the
        mode of an angle).
    tails : sequence of (float, float), optional
        Tail guides ``(center, scale)``: their panels beyond the range of the first.
    error : bool, optional
        Estimate the normaliser's error (a second, 12-point rule; :attr:`rel_err` is
        NaN without).
    """

    def __init__(
        self,
        log_density: Callable[[np.ndarray], np.ndarray],
        center: float,
        scale: float,
        *,
        lower: float = -np.inf,
        upper: float = np.inf,
        refine: bool = False,
        also: tuple[float, ...] = (),
        tails: tuple[tuple[float, float], ...] = (),
        error: bool = True,
    ):
        self._f = log_density
        self.lower, self.upper = float(lower), float(upper)
        edges = _edges(center, scale, lower=self.lower, upper=self.upper, also=also, tails=tails)
        a, b = edges[:-1], edges[1:]
        x24, w24 = _panel_rule(a, b, 24)
        lk24 = self._eval(x24)
        ref = float(np.max(lk24))
        if not np.isfinite(ref):
            raise ValueError("the density vanishes on every quadrature node")
        self._ref = ref
        mass = np.sum(w24 * np.exp(lk24 - ref), axis=1)
        total = float(mass.sum())
        self._total = total
        #: log of the integral of exp(log_density)
        self.log_z = ref + float(np.log(total))
        #: relative error estimate of the normaliser (24- vs 12-point rules)
        self.rel_err = math.nan
        if error:
            x12, w12 = _panel_rule(a, b, 12)
            coarse = float(np.sum(w12 * np.exp(self._eval(x12) - ref)))
            self.rel_err = abs(total - coarse) / total
        pts, cum = edges, np.concatenate([[0.0], np.cumsum(mass)])
        if refine:
            inner = np.sort(np.concatenate([edges, x24.ravel()]))
            lo, hi = inner[:-1], inner[1:]
            xs, ws = _panel_rule(lo, hi, 16)
            sub = np.sum(ws * np.exp(self._eval(xs) - ref), axis=1)
            pts, cum = inner, np.concatenate([[0.0], np.cumsum(sub)])
        self._pts = pts
        self._cum = cum / cum[-1]
        # rule of the partial integrals from a tabulated point: 8 nodes between the
        # refined points (under 0.15 guide scales apart where the mass is), else 24
        self._k = 8 if refine else 24

    def _eval(self, x: np.ndarray) -> np.ndarray:
        v = np.asarray(self._f(x.ravel()), dtype=float).reshape(x.shape)
        return np.where(np.isnan(v), -np.inf, v)

    # ------------------------------------------------------------------ density
    def logpdf(self, x: np.ndarray) -> np.ndarray:
        """Normalised log density (``-inf`` outside the support)."""
        x = np.asarray(x, dtype=float)
        inside = (x > self.lower) & (x < self.upper)
        out = np.full(x.shape, -np.inf)
        if np.any(inside):
            out[inside] = self._eval(x[inside]) - self.log_z
        return out

    def _mass(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Normalised integral from ``a`` to ``b`` (elementwise, within one table step)."""
        xs, ws = _panel_rule(a, b, self._k)
        return np.sum(ws * np.exp(self._eval(xs) - self._ref), axis=-1) / self._total

    def cdf(self, x: np.ndarray) -> np.ndarray:
        """CDF at ``x`` (any shape)."""
        x = np.clip(np.asarray(x, dtype=float), self._pts[0], self._pts[-1])
        k = np.clip(np.searchsorted(self._pts, x, side="right") - 1, 0, self._pts.size - 2)
        return np.clip(self._cum[k] + self._mass(self._pts[k], x), 0.0, 1.0)

    def ppf(self, q: np.ndarray) -> np.ndarray:
        """Quantiles at probabilities ``q`` in [0, 1] (Newton safeguarded by bisection)."""
        q = np.asarray(q, dtype=float)
        shape = q.shape
        q = q.ravel()
        k = np.clip(np.searchsorted(self._cum, q, side="right") - 1, 0, self._pts.size - 2)
        lo, hi = self._pts[k].copy(), self._pts[k + 1].copy()
        c_lo, c_hi = self._cum[k], self._cum[k + 1]
        gap = np.where(c_hi > c_lo, c_hi - c_lo, 1.0)
        x = lo + (hi - lo) * np.clip((q - c_lo) / gap, 0.0, 1.0)
        base = self._pts[k]
        c0 = self._cum[k]
        ftol = np.maximum(1e-15 * np.minimum(q, 1.0 - q), 1e-300)
        act = np.arange(q.size)
        for _ in range(60):
            if act.size == 0:
                break
            xa, la, ha = x[act], lo[act], hi[act]
            F = c0[act] + self._mass(base[act], xa) - q[act]
            la = np.where(F < 0, xa, la)
            ha = np.where(F > 0, xa, ha)
            f = np.exp(self._eval(xa) - self._ref) / self._total
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                new = xa - F / f
            bad = ~np.isfinite(new) | (new <= la) | (new >= ha)
            new = np.where(bad, 0.5 * (la + ha), new)
            # converged: the CDF residual is at round-off, or the step / bracket is
            tiny = 4e-16 * np.maximum(np.abs(xa), 1e-300)
            ok = np.abs(F) <= ftol[act]
            done = ok | (np.abs(new - xa) <= tiny) | (ha - la <= tiny)
            x[act], lo[act], hi[act] = np.where(ok, xa, new), la, ha
            act = act[~done]
        return x.reshape(shape)

    def hdi(self, confidence: float, transform=None) -> tuple[float, float]:
        """Shortest interval of probability ``confidence`` (unimodal densities).

        With an increasing ``transform`` the interval is the shortest one of
        ``transform(x)``.
        """
        g = (lambda v: v) if transform is None else transform

        def width(a: float) -> float:
            lo, hi = g(self.ppf(np.array([a, a + confidence])))
            return float(hi - lo)

        res = optimize.minimize_scalar(
            width, bounds=(0.0, 1.0 - confidence), method="bounded", options={"xatol": 1e-10}
        )
        lo, hi = g(self.ppf(np.array([res.x, res.x + confidence])))
        return float(lo), float(hi)

    def interval(self, confidence: float, kind: str, transform=None) -> tuple[float, float]:
        """Equal-tailed or highest-density interval (of ``transform(x)`` if given)."""
        if kind == "hdi":
            return self.hdi(confidence, transform)
        g = (lambda v: v) if transform is None else transform
        lo, hi = g(self.ppf(np.array([0.5 * (1.0 - confidence), 0.5 * (1.0 + confidence)])))
        return float(lo), float(hi)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` exact draws by inverse CDF of uniforms."""
        return self.ppf(rng.random(n))


class _Inner:
    """Nodes and weights of the inner coordinate ``k`` given ``x_j`` (vectorised in x).

    Under each guide ``(mean, cov)`` the conditional law of coordinate ``k`` given
    ``x_j = x`` is normal with mean ``mu_k + slope (x - mu_j)`` and a fixed sd. The first
    guide's panels span +-40 of its conditional sd (16 nodes each); every tail guide adds
    panels (8 nodes) beyond that range: its edges clipped to the outside, so that the
    node count is the same for every x (zero-width panels weigh nothing).
    """

    def __init__(self, mean, cov, j, tails=()):
        self.j, self.k = j, 1 - j
        self.guides = []
        for mu, C in ((mean, cov), *tails):
            mu, C = np.asarray(mu, dtype=float), np.asarray(C, dtype=float)
            k = self.k
            slope = C[k, j] / C[j, j]
            sd = float(np.sqrt(max(C[k, k] - C[k, j] ** 2 / C[j, j], 0.0)))
            if sd <= 0:
                raise ValueError("a guide covariance is singular")
            self.guides.append((mu, slope, sd))
        inner = _EDGES[1:-1]  # +-40
        self._u, self._w = (v.ravel() for v in _panel_rule(inner[:-1], inner[1:], 16))
        self.size = self._u.size + 2 * 8 * (_EDGES.size - 1) * (len(self.guides) - 1)

    def nodes(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(y, w)`` of shape ``(n, size)`` for the points ``x`` (shape (n,))."""
        j, k = self.j, self.k
        mu, slope, sd = self.guides[0]
        c = mu[k] + slope * (x - mu[j])
        ys = [c[:, None] + sd * self._u[None, :]]
        ws = [np.broadcast_to(sd * self._w, ys[0].shape)]
        lo_p, hi_p = c - 40.0 * sd, c + 40.0 * sd
        for mu_t, slope_t, sd_t in self.guides[1:]:
            e = (mu_t[k] + slope_t * (x - mu_t[j]))[:, None] + sd_t * _EDGES[None, :]
            left = np.minimum(e, lo_p[:, None])
            right = np.maximum(e, hi_p[:, None])
            for E in (left, right):
                yy, ww = _panel_rule(E[:, :-1], E[:, 1:], 8)
                ys.append(yy.reshape(x.size, -1))
                ws.append(ww.reshape(x.size, -1))
        return np.concatenate(ys, axis=1), np.concatenate(ws, axis=1)

    def points(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        pts = np.empty(y.shape + (2,))
        pts[..., self.j] = x[:, None]
        pts[..., self.k] = y
        return pts


def marginal_log_density(
    log_kernel: Callable[[np.ndarray], np.ndarray],
    mean: np.ndarray,
    cov: np.ndarray,
    j: int,
    *,
    tails: tuple = (),
    chunk: int = 2_000_000,
) -> Callable[[np.ndarray], np.ndarray]:
    r"""Log of :math:`\int \exp(\text{log\_kernel}(x, y))\,dy` for coordinate ``j`` of 2.

    Parameters
    ----------
    log_kernel : callable
        Vectorised log density on :math:`\mathbb R^2`, ``(..., 2) -> (...)``.
    mean, cov : numpy.ndarray
        Gaussian guide (the Laplace fit): the other coordinate is integrated over the
        panels of this module out to 40 of its conditional standard deviations around
        its conditional mean given ``x`` (16-point rules).
    j : {0, 1}
        The kept coordinate.
    tails : sequence of (mean, cov), optional
        Tail guides (e.g. the prior), whose conditional panels beyond that range are
        added (8-point rules).
    chunk : int, optional
        Largest number of points passed to ``log_kernel`` at once.

    Returns
    -------
    callable
        ``(n,) -> (n,)``, the unnormalised marginal log density.
    """
    inner = _Inner(mean, cov, j, tails)
    per = max(1, chunk // inner.size)

    def f(x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float).ravel()
        out = np.empty(x.shape)
        for s in range(0, x.size, per):
            xs = x[s : s + per]
            y, w = inner.nodes(xs)
            with np.errstate(divide="ignore"):
                lk = np.asarray(log_kernel(inner.points(xs, y)), dtype=float) + np.log(w)
            lk = np.where(np.isnan(lk), -np.inf, lk)
            ref = np.max(lk, axis=1)
            ok = np.isfinite(ref)
            val = np.full(xs.shape, -np.inf)
            val[ok] = ref[ok] + np.log(np.sum(np.exp(lk[ok] - ref[ok, None]), axis=1))
            out[s : s + per] = val
        return out

    return f


def integrate(
    func: Callable[[np.ndarray], np.ndarray],
    mean: np.ndarray,
    cov: np.ndarray,
    *,
    tails: tuple = (),
    chunk: int = 2_000_000,
) -> tuple[float, float]:
    """Integrate a vectorised (signed) ``func`` over R^1 or R^2 guided by Gaussians.

    Parameters
    ----------
    func : callable
        ``(n, m) -> (n,)``.
    mean, cov : numpy.ndarray
        The main guide (m = 1 or 2).
    tails : sequence of (mean, cov), optional
        Tail guides.
    chunk : int, optional
        Largest number of points passed to ``func`` at once.

    Returns
    -------
    value, error : float
        The integral and an error estimate (24- vs 12-point outer rules).
    """
    mean, cov = np.atleast_1d(mean).astype(float), np.atleast_2d(cov).astype(float)
    m = mean.shape[0]
    if m not in (1, 2):
        raise ValueError(f"quadrature is available for m <= 2; here m = {m}")
    j = 0
    sd = float(np.sqrt(cov[j, j]))
    edges = _edges(mean[j], sd, tails=[(t[0][j], float(np.sqrt(t[1][j][j]))) for t in tails])
    a, b = edges[:-1], edges[1:]

    def outer(k: int) -> float:
        x, w = (v.ravel() for v in _panel_rule(a, b, k))
        if m == 1:
            return float(np.sum(w * func(x[:, None])))
        inner = _Inner(mean, cov, j, tails)
        per = max(1, chunk // inner.size)
        tot = 0.0
        for s in range(0, x.size, per):
            xs = x[s : s + per]
            y, wy = inner.nodes(xs)
            vals = np.asarray(func(inner.points(xs, y)), dtype=float)
            tot += float(np.sum(w[s : s + per, None] * wy * vals))
        return tot

    fine = outer(24)
    return fine, abs(fine - outer(12))
