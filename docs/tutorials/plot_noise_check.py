r"""
When the error bars are wrong by a factor
=========================================

Every B-(G)TLS posterior takes the noise covariance as given. When it is wrong -- the
error bars were standard errors of a mean instead of standard deviations, or are in
other units, or the points scatter more than their error bars say -- the fit is still
the right line (GTLS is scale-invariant), but every interval is wrong by the factor.

This tutorial fits a line whose error bars are three times too small, lets the fit
check catch it, and fixes it with the unknown-scale option, which treats the noise as
:math:`c\,\Sigma_i` with :math:`c` unknown and integrates :math:`c` out:

.. math::

    p(\theta \mid D) \propto Q(\theta)^{-N/2}, \qquad
    Q(\theta) = \sum_i \frac{(y_i - a - b x_i)^2}{\sigma_{y,i}^2 + b^2\sigma_{x,i}^2}

(Jeffreys' prior on :math:`c`; a density of :math:`(b, a)` on :math:`\mathbb R^2`,
Lebesgue measure, unnormalised). The noise factor has its own posterior, an
inverse-gamma distribution with an interval.
"""

# %%
# Data whose error bars are three times too small
# -----------------------------------------------
# Forty points on :math:`y = 0.5 + 0.8 x` with per-point uncertainties on both
# coordinates. The analyst's error bars are a third of the true ones (so the variances
# given are a ninth of the true variances).
import warnings

import matplotlib.pyplot as plt
import numpy as np

from bingham_bayes import BGTLSPosterior, NoiseModelWarning, simulate_eiv

rng = np.random.default_rng(2)
n = 40
sx_true = rng.uniform(0.15, 0.3, n)
sy_true = rng.uniform(0.2, 0.4, n)
D = simulate_eiv(
    [0.8, 0.5], n, row_var=np.column_stack([sx_true, sy_true]) ** 2, intercept=True,
    x_range=(0.0, 5.0), rng=rng,
)
sx, sy = sx_true / 3, sy_true / 3  # the error bars as reported

# %%
# The fit check catches it
# ------------------------
# The first ``map()`` or ``interval()`` of a posterior runs its fit check and warns
# with :class:`~bingham_bayes.NoiseModelWarning` when the data contradict the noise
# model (a p-value below 1e-3 in either tail). Building the posterior stays cheap.
post = BGTLSPosterior.from_data(D, row_var=np.column_stack([sx, sy]) ** 2, intercept=True)
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always", NoiseModelWarning)
    slope, icept = post.map()
for w in caught:
    print(f"{w.category.__name__}: {w.message}")

# %%
# :meth:`~bingham_bayes.BGTLSPosterior.fit_check` gives the numbers: the standardised
# residual statistic :math:`Q(\hat\theta)`, its degrees of freedom :math:`N - m`,
# ``res_var`` (scipy.odr's reduced chi-square, the factor by which the given variances
# are too small) and the p-value with the null it used (at small N a parametric
# bootstrap of the fitted model, because the chi-square law is then only approximate).
fc = post.fit_check()
print(fc)
print(f"res_var = {fc.res_var:.2f} (the true factor is 9)")

# %%
# The fix: the noise known up to a factor
# ---------------------------------------
# ``noise_scale="unknown"`` keeps the relative sizes of the error bars and estimates
# their overall scale. With a flat prior the line is the same; the intervals now carry
# the estimated scale (and Student-t quantiles for its uncertainty).
fixed = BGTLSPosterior.from_data(
    D, row_var=np.column_stack([sx, sy]) ** 2, intercept=True, noise_scale="unknown"
)
print(fixed)
print("MAP unchanged:", np.allclose(fixed.map(), post.map()))
c_post = fixed.scale_posterior()
c_lo, c_hi = c_post.interval(0.95)
print(f"noise factor c: {c_post}, 95% interval {c_lo:.2f} - {c_hi:.2f}")
with warnings.catch_warnings():
    warnings.simplefilter("ignore", NoiseModelWarning)  # already reported above
    lo_wrong, hi_wrong = post.interval(0.95)
lo, hi = fixed.interval(0.95)
for j, name in enumerate(["slope", "intercept"]):
    print(
        f"{name}: given error bars [{lo_wrong[j]:.3f}, {hi_wrong[j]:.3f}], "
        f"unknown scale [{lo[j]:.3f}, {hi[j]:.3f}] (truth {[0.8, 0.5][j]})"
    )

# %%
# How often do the intervals cover?
# ---------------------------------
# Over 200 simulated data sets like the one above, the intervals built from the wrong
# error bars cover the true slope far less often than 95 %; with the unknown scale they
# are back at the nominal rate (a quick check with binomial standard error 0.015; the
# benchmark ``benchmarks/bench_noise_model.py`` measures it on 400 data sets per cell).
reps = 200
hits = np.zeros(2)
for _ in range(reps):
    Dr = simulate_eiv(
        [0.8, 0.5], n, row_var=np.column_stack([sx_true, sy_true]) ** 2, intercept=True,
        x_range=(0.0, 5.0), rng=rng,
    )
    rv = np.column_stack([sx, sy]) ** 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NoiseModelWarning)
        a_lo, a_hi = BGTLSPosterior.from_data(Dr, row_var=rv, intercept=True).interval(0.95)
    b_lo, b_hi = BGTLSPosterior.from_data(
        Dr, row_var=rv, intercept=True, noise_scale="unknown"
    ).interval(0.95)
    hits += [a_lo[0] <= 0.8 <= a_hi[0], b_lo[0] <= 0.8 <= b_hi[0]]
print(f"coverage of the slope: given error bars {hits[0] / reps:.3f}, "
      f"unknown scale {hits[1] / reps:.3f}")

# %%
# Pictures
# --------
# Left: the data with the reported error bars and the fitted line. Right: the posterior
# of the noise factor, with the value that was hidden in the data.
fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(9, 3.6))
ax0.errorbar(D[:, 0], D[:, 1], xerr=sx, yerr=sy, fmt=".", color="0.3", lw=0.8,
             label="data, reported error bars")
xs = np.linspace(D[:, 0].min(), D[:, 0].max(), 2)
ax0.plot(xs, icept + slope * xs, "C0", label="B-GTLS line")
ax0.set(xlabel="x", ylabel="y")
ax0.legend(loc="upper left", fontsize=8)
cs = np.linspace(c_post.ppf(0.0005), c_post.ppf(0.9995), 400)
ax1.plot(cs, c_post.pdf(cs), "C1")
ax1.axvspan(c_lo, c_hi, color="C1", alpha=0.2, label="95 % interval")
ax1.axvline(9.0, color="k", ls="--", label="true factor 9")
ax1.set(xlabel="noise factor c", ylabel="posterior density")
ax1.legend(fontsize=8)
fig.tight_layout()
plt.show()

# %%
# What the option means
# ---------------------
# * ``fit_check()`` tests the noise *as given*; with ``noise_scale="unknown"`` the scale
#   is estimated instead, so there is nothing left for it to test about the scale.
# * Only the overall scale is estimated: error bars whose *relative* sizes are wrong, or
#   scatter about the line beyond the measurement errors, need an intrinsic-scatter
#   model.
# * Given :math:`c`, the posterior is the known-noise one at :math:`c\,\Sigma_i`:
#   ``fixed.conditional(scale=c)`` returns it (its ``direction`` and ``sample`` are those
#   given :math:`c`); ``fixed.sample`` draws from the marginal where it is proper
#   (a Normal prior on the parameters and one parameter).
