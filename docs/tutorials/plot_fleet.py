r"""
A fleet of motors: every drive identified in one call, on Dask
==============================================================

A plant with many drives has one record per motor. :func:`bingham_bayes.pmlsm.identify_many`
identifies every record (one :func:`~bingham_bayes.pmlsm.identify` each), writes one
result folder per record and one fleet table (``fleet.csv``, ``fleet.json``), and maps
the records over a Dask scheduler: this process, a local pool (``jobs=N``) or the
plant's ``dask.distributed`` cluster (``scheduler="tcp://host:8786"``). A record that
cannot be read or identified is a row of the table with its error; it never stops the
others. A second call skips the records already done.

The command line does the same: ``bingham-bayes pmlsm identify FOLDER --output DIR
--scheduler ADDRESS`` (or ``--jobs N``). This page uses ``scheduler="synchronous"``.
"""

# %%
# Four records, one of them broken
# --------------------------------
# Three simulated drives of the thesis's Tab. 7.1 motor (0.25 s each, 1/100 of the
# eq. (7.25) noise), and a file damaged in transfer.
import json
import tempfile
from pathlib import Path

from bingham_bayes import pmlsm

root = Path(tempfile.mkdtemp())
records = root / "records"
records.mkdir()
p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
for k in range(3):
    u = pmlsm.prgs(5000, T_s=T_s, T_u=17.24e-3, rng=k)
    rec = pmlsm.simulate(p, u, T_s=T_s, noise_cov=1e-2 * pmlsm.TABLE_7_1_NOISE_COV, rng=10 + k)
    pmlsm.write_npz(rec, records / f"drive{k}.npz")
(records / "drive3.npz").write_bytes(b"PK\x03\x04 truncated")

# %%
# The fleet
# ---------
rows = pmlsm.identify_many(records, output=root / "results", scheduler="synchronous",
                           progress=False, record_every=0)
for r in rows:
    if r["error"]:
        print(f"{Path(r['record']).name}: {r['status']}: {r['error']}")
    else:
        print(f"{Path(r['record']).name}: {r['status']}: R = {r['R_map'] * 1e3:.2f} mOhm "
              f"[{r['R_lo95'] * 1e3:.2f}, {r['R_hi95'] * 1e3:.2f}], "
              f"Psi_PM = {r['Psi_PM_map']:.4f} Vs")
print("truth: R =", round(p.R * 1e3, 2), "mOhm, Psi_PM =", p.Psi_PM, "Vs")
print(sorted(q.name for q in (root / "results").iterdir()))

# %%
# A row of the table is the single-record :func:`~bingham_bayes.pmlsm.identify` of that
# record:
single = pmlsm.identify(pmlsm.read_npz(records / "drive0.npz"), record_every=0)
print("same MAP as identify():", rows[0]["R_map"] == float(single.posterior.mean[2]))

# %%
# Each folder holds the record's ``summary.json``; ``fleet.json`` is the table:
print(json.dumps(rows[0], indent=1)[:400], "...")

# %%
# Resuming
# --------
# A second call (after a crash, or with more records added) skips every record whose
# summary is complete and tries the others again:
again = pmlsm.identify_many(records, output=root / "results", scheduler="synchronous",
                            progress=False, record_every=0)
print([r["status"] for r in again])
