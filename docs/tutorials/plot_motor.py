r"""
Identifying a linear motor from a CSV record
============================================

A permanent-magnet linear synchronous motor (PMLSM) obeys the voltage equations
(thesis eq. 1.8) in the rotor frame,

.. math::

    u_d = R i_d + L_d \frac{di_d}{dt} - \frac{\pi}{\tau_s} L_q i_q v, \qquad
    u_q = R i_q + L_q \frac{di_q}{dt} + \frac{\pi}{\tau_s} (L_d i_d + \Psi_{PM}) v,

linear in :math:`\theta = [L_d, L_q, R, \Psi_{PM}]` but with *every* measured signal
(currents, voltages, position) noisy: an errors-in-variables problem.
PMLSM-RGTLS (thesis Algorithm 6) turns consecutive samples into two synthesized
measurements, runs a recursive B-GTLS estimator on each equation and fuses them into a
normal posterior of :math:`\theta` on :math:`\mathbb R^4` (Lebesgue measure).

This tutorial writes a short simulated record to CSV, identifies the motor with the
``bingham-bayes`` command line and with the Python API, and checks that the two agree.
"""

# %%
# A record to identify
# --------------------
# The thesis's Tab. 7.1 motor, sampled at :math:`T_s = 50\ \mu s`, driven by Gaussian
# voltages held for 17.24 ms (eq. 7.24), with a tenth of the noise covariance of
# eq. (7.25). A real record would come from the drive; only its layout matters here.
import tempfile
from pathlib import Path

import numpy as np

from bingham_bayes import pmlsm

motor = pmlsm.PMLSMParams.table_7_1()
rng = np.random.default_rng(0)
u = pmlsm.prgs(4000, T_s=pmlsm.TABLE_7_1_T_S, T_u=17.24e-3, rng=rng)
record = pmlsm.simulate(motor, u, T_s=pmlsm.TABLE_7_1_T_S,
                        noise_cov=0.1 * pmlsm.TABLE_7_1_NOISE_COV, rng=rng)
print(f"{len(record)} samples, T_s = {record.T_s:g} s, pole pitch {record.pole_pitch:g} mm")
print("true theta [L_d, L_q, R, Psi_PM]:", motor.theta)

# %%
# :func:`~bingham_bayes.pmlsm.write_csv` writes the columns ``i_d, i_q, u_d, u_q, l``
# (A, A, V, V, mm; for a simulation also the noise-free signals) and a sidecar JSON file
# with the sampling period, the pole pitch and the noise covariance, which the reader
# needs. Both files are written whole or not at all.
workdir = Path(tempfile.mkdtemp())
csv_path = pmlsm.write_csv(record, workdir / "motor.csv", provenance={"seed": 0})
with open(csv_path) as fh:
    print("header:", fh.readline().strip())
print("sidecar:", pmlsm.sidecar_path(csv_path).name)

# %%
# With the command line
# ---------------------
# The shell command is
#
# .. code-block:: bash
#
#    bingham-bayes pmlsm identify motor.csv --prior flat --output result/
#
# Here it runs in-process through :func:`bingham_bayes.cli.main` with the same
# arguments (plus ``--no-plots --no-progress`` to keep the page short, and
# ``--no-validate`` so that every sample identifies; by default the last 30 % of the
# record is held out to validate the fit). ``--prior flat`` says that nothing is known
# about the motor beforehand; ``--prior table-7.1`` is the thesis's prior for its own
# motor, and ``--prior FILE`` reads a normal prior from JSON or NPZ.
import json

from bingham_bayes import cli

out_dir = workdir / "result"
status = cli.main(["pmlsm", "identify", str(csv_path), "--prior", "flat",
                   "--output", str(out_dir), "--no-plots", "--no-progress", "--no-validate"])
print("exit status:", status)

# %%
# The command prints the posterior next to the truth the sidecar recorded (a
# simulation; a measured record has none) and, in the ``joint`` columns, a second
# posterior of both equations together with a lag-aware (sandwich) covariance.
# Everything the run assumed and found is in ``summary.json``: the posterior of each
# parameter (MAP, sd, 95% interval, in SI units), the prior that was used, and the
# package version, command line and seeds that reproduce it.
summary = json.loads((out_dir / "summary.json").read_text())
print("entries:", ", ".join(summary))
print("R:", summary["R"])
print("prior:", summary["prior"]["description"])
print("command:", summary["run"]["command"].replace(str(workdir), "."))

# %%
# With the Python API
# -------------------
# :func:`~bingham_bayes.pmlsm.read_csv` reads the record back (with its sidecar) and
# :func:`bingham_bayes.pmlsm.identify` runs the same estimator. Without a prior the
# recursions need a starting point, ``theta0`` (the command line starts at zero).
rec = pmlsm.read_csv(csv_path)
result = pmlsm.identify(rec, prior=None, theta0=np.zeros(4))
post = result.posterior
print(post)
cli_map = np.array([summary[n]["map"] for n in ("L_d", "L_q", "R", "Psi_PM")])
print("largest |API - CLI| / sd:", f"{np.max(np.abs(post.mean - cli_map) / post.std):.1e}")

# %%
# Does each 95% interval cover the true parameter? With a few thousand samples
# :math:`\Psi_{PM}` is the least determined: its interval is wide.
lo, hi = post.interval(0.95)
for name, a, b, t in zip(("L_d", "L_q", "R", "Psi_PM"), lo, hi, motor.theta, strict=True):
    print(f"{name:7s} [{a:.4g}, {b:.4g}] contains {t:.4g}: {bool(a < t < b)}")

# %%
# How the estimate evolved over the record: the MAP with its 95% band and the two
# equations' surrogate estimates (cf. thesis Fig. 7.9). With a flat prior the first
# few hundred samples do not yet determine every parameter and their bands are
# enormous, so each panel is zoomed to between zero and twice the true value (the
# panels are in uH, mOhm and mWb).
import matplotlib.pyplot as plt

fig = pmlsm.plot_trajectory(result, truth=motor.theta)
for ax, true_value in zip(fig.axes, motor.theta * [1e6, 1e6, 1e3, 1e3], strict=True):
    ax.set_ylim(0.0, 2.0 * true_value)
plt.show()

# %%
# Does the record fit what it was said to be?
# -------------------------------------------
# :func:`~bingham_bayes.pmlsm.identify` checks the record once against its noise model
# and units (:mod:`bingham_bayes.pmlsm.checks`): the residuals of each voltage equation
# against the noise covariance (with a null that respects the rows' shared samples),
# the noise of each channel, the position range, the file's ``t`` column and metadata,
# the two equations' agreement, the signs of the MAPs, the time scale and the prior.
# On this clean record every check passes:
print([(c.name, c.severity) for c in result.checks])
print("notes:", result.notes)

# %%
# A position logged in metres while the noise covariance and the pole pitch are in
# millimetres is refused, naming the check and the likely cause (the command line exits
# with status 2; ``allow_inconsistent=True`` / ``--allow-inconsistent`` identifies it
# anyway and keeps the failed checks as notes):
import dataclasses

in_metres = dataclasses.replace(rec, l=rec.l / 1000.0, truth=None)
try:
    pmlsm.identify(in_metres)
except pmlsm.checks.InconsistentRecordError as exc:
    print("refused by:", [c.name for c in exc.checks])
    print(exc.checks[0].message[:220], "...")

# %%
# A noise covariance known only up to a factor (here 4 times the true one) fails the
# residual checks; ``noise_scale="estimate"`` (``--estimate-noise-scale``) estimates
# the factor of each equation from the record and rescales the intervals:
scaled = pmlsm.identify(rec, noise_cov=4.0 * rec.noise_cov, noise_scale="estimate")
for eq, s in scaled.noise_scale.items():
    print(f"{eq}: noise scale {s['scale']:.3f}, 95% interval "
          f"[{s['interval'][0]:.3f}, {s['interval'][1]:.3f}] (true 0.25)")
print("sd with the estimated scale / sd with the true noise:",
      np.round(scaled.posterior.std / post.std, 3))

# %%
# Short records
# -------------
# The normal (sandwich) intervals are large-sample intervals. On a record of a few
# voltage steps the objective is far from quadratic and they are too narrow (they
# covered 0.2-0.7 on the inductances, ``benchmarks/bench_pmlsm_short.py``);
# :meth:`~bingham_bayes.pmlsm.identify.IdentificationResult.intervals` widens them by
# the profile of the objective and keeps them positive, unbounded where the record does
# not bound a parameter, and the ``large_sample`` check says when to use them. On the
# first 1,000 samples (three voltage steps):
short = pmlsm.identify(rec.slice(0, 1000))
slo, shi = short.posterior.interval(0.95)
plo, phi = short.intervals(0.95)
for name, a, b, c, d, t in zip(("L_d", "L_q", "R", "Psi_PM"), slo, shi, plo, phi,
                               motor.theta, strict=True):
    print(f"{name:7s} normal [{a:.3g}, {b:.3g}]  short-record safe [{c:.3g}, {d:.3g}]"
          f"  truth {t:.3g}")
print([c.name for c in short.checks if c.failed])

# %%
# A longer or more strongly excited record narrows the intervals; a proper prior
# (``--prior FILE``) states what is known beforehand.
import shutil

shutil.rmtree(workdir)  # the record and the results were only for this page
