"""Calibration of the unknown-noise-scale option: coverage over reliability and N.

Part of the calibration map (``python -m papers.thesis calibration``): the same
settings and grid as :mod:`papers.thesis.calibration` (two correlated regressors; the
B-GTLS setting with an error-free intercept and a flat prior, the B-TLS setting with the
weak prior ``N(0, 10^2 I)``), but the posteriors are built with
``noise_scale="unknown"`` (Jeffreys' prior on the factor ``c``) from a noise covariance
given ``GIVEN_FACTOR`` times the true one, so that the true ``c`` is
``1 / GIVEN_FACTOR``. Reported per cell: coverage of the default 95 % interval of each
parameter (with median |error| / sd of its Student-t scale, 0.674 when calibrated) and
of the 95 % interval of ``c`` (``scale_posterior().interval(0.95)``).
"""

from __future__ import annotations

import math

import numpy as np

from bingham_bayes.distributions.bgtls import BGTLSPosterior
from bingham_bayes.distributions.btls import NormalPriorTLSPosterior

GIVEN_FACTOR = 4.0


def _cell(setting: str, rel: float, n: int, reps: int, seed: int) -> list[dict]:
    from . import calibration as cal  # the map's settings (lazy: it imports this module)

    rng = np.random.default_rng([seed, 7, ("bgtls", "btls").index(setting), int(rel * 100), n])
    sd = cal.noise_sd(rel)
    theta = cal.THETA[setting]
    prior = cal._prior(setting, "fixed")
    m = theta.size
    hit = np.zeros(m + 1)
    ratio = [[] for _ in range(m)]
    ok = 0
    for _ in range(reps):
        D = cal.simulate(setting, theta, n, sd, rng)
        try:
            if setting == "bgtls":
                post = BGTLSPosterior.from_data(
                    D, GIVEN_FACTOR * cal.sigma(setting, sd), noise_scale="unknown"
                )
            else:
                post = NormalPriorTLSPosterior.from_data(
                    D, GIVEN_FACTOR * sd**2, prior=prior, noise_scale="unknown"
                )
            lo, hi = post.interval(cal.CONFIDENCE)
            clo, chi = post.scale_posterior().interval(cal.CONFIDENCE)
        except ValueError:
            continue
        ok += 1
        hit[:m] += (lo <= theta) & (theta <= hi)
        hit[m] += clo <= 1.0 / GIVEN_FACTOR <= chi
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo) / cal.Z
        for j in range(m):
            ratio[j].append(abs(mid[j] - theta[j]) / half[j])
    rows = []
    for j, name in enumerate(list(cal.NAMES[setting]) + ["c"]):
        cj = float(hit[j] / max(ok, 1))
        rows.append(
            {
                "setting": setting,
                "reliability": rel,
                "n": n,
                "parameter": name,
                "given_over_true": GIVEN_FACTOR,
                "coverage": cj,
                "coverage_se": math.sqrt(max(cj * (1 - cj), 0.05 * 0.95) / max(ok, 1)),
                "median_abs_err_over_sd": float(np.median(ratio[j])) if j < m and ok else None,
                "data_sets": ok,
                "failures": reps - ok,
            }
        )
    return rows


def noise_scale_calibration(cfg: dict, seed: int) -> list[dict]:
    """Rows of the unknown-scale part of the map over ``cfg``'s reliabilities and N."""
    return [
        r
        for setting in ("bgtls", "btls")
        for rel in cfg["reliabilities"]
        for n in cfg["ns"]
        for r in _cell(setting, rel, n, cfg["reps"], seed)
    ]


def markdown(rows: list[dict]) -> str:
    """Markdown table: coverage (median |error| / sd) per parameter and of ``c``."""
    if not rows:
        return ""
    out = [
        "",
        f"**Unknown noise scale** (`calibration_noise_scale.py`; `noise_scale=\"unknown\"`, "
        f"Jeffreys prior, the given noise {GIVEN_FACTOR:g} times the true one): 95% coverage "
        "of the default interval (median \\|err\\|/sd) per parameter, and of the interval "
        "of c",
        "",
        "| setting | reliability | N | parameters | c | data sets |",
        "|---|---|---|---|---|---|",
    ]
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["setting"], r["reliability"], r["n"]), []).append(r)
    for (setting, rel, n), rs in groups.items():
        pars = ", ".join(
            f"{r['coverage']:.3f} ({r['median_abs_err_over_sd']:.2f})" for r in rs[:-1]
        )
        out.append(
            f"| {setting} | {rel} | {n} | {pars} | {rs[-1]['coverage']:.3f} | "
            f"{rs[-1]['data_sets']} |"
        )
    out.append("")
    return "\n".join(out)
