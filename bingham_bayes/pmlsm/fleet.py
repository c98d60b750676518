"""Identify a fleet of motors: one :func:`~bingham_bayes.pmlsm.identify` per record, on Dask.

:func:`identify_many` maps the identification of every record file over a Dask scheduler
(the local process, a local pool, or a ``dask.distributed`` cluster given by address or
``Client``), writes one result folder per record (``OUTPUT/<record stem>/summary.json``)
and one fleet table (``OUTPUT/fleet.csv`` and ``OUTPUT/fleet.json``: record, status,
MAP, sd and 95 % interval per parameter, failed checks, notes, error). A record that
cannot be read or identified is a row of the table with its error, never the end of the
run. A re-run
skips the records whose ``summary.json`` is complete (same schema version), so an
interrupted fleet resumes where it stopped. Every file is written whole or not at all.

Each identification is deterministic (it draws no random numbers), so the table does not
depend on the scheduler: a cluster gives the sequential run's numbers bit for bit.
"""

from __future__ import annotations

import csv
import io as _io
import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from .. import _atomic

__all__ = ["SUMMARY_SCHEMA", "identify_many", "identify_record"]

#: Version of the per-record ``summary.json`` written by :func:`identify_record`
#: (2: the record checks of :mod:`bingham_bayes.pmlsm.checks`, as the command line's).
SUMMARY_SCHEMA = 2
PARAMS = ("L_d", "L_q", "R", "Psi_PM")
RECORD_SUFFIXES = (".csv", ".npz")
#: How long to wait for a scheduler address to answer.
CONNECT_TIMEOUT = "10s"


def _record_files(records) -> list[Path]:
    if isinstance(records, (str, os.PathLike)):
        records = [records]
    files: list[Path] = []
    for r in records:
        p = Path(r)
        if os.path.isdir(p):  # False, not an OSError, for a name too long
            files += sorted(q for q in p.iterdir() if q.suffix.lower() in RECORD_SUFFIXES)
        else:
            files.append(p)
    if not files:
        raise ValueError("`records` holds no record file (.csv or .npz)")
    return files


def _folders(files: list[Path], output: Path) -> list[Path]:
    """One folder per record, named by its stem (made unique by the suffix if needed)."""
    stems = [f.stem for f in files]
    return [
        output / (f.stem if stems.count(f.stem) == 1 else f"{f.stem}_{f.suffix[1:]}") for f in files
    ]


def _complete(folder: Path) -> dict | None:
    """Return the summary of a finished record, or None (absent, partial or another schema).

    Two layouts count, both of schema version :data:`SUMMARY_SCHEMA`:
    :func:`identify_record`'s (``parameters``) and that of the command line's
    ``pmlsm identify`` (top-level parameters).
    """
    try:
        s = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(s, dict):
        return None
    if s.get("schema_version") != SUMMARY_SCHEMA:
        return None  # another layout (or an older one): identified again
    p = _parameters(s)
    if not all(isinstance(p.get(k), dict) and "map" in p[k] for k in PARAMS):
        return None
    return s


def _parameters(summary: dict) -> dict:
    """Per-parameter results of either layout (``parameters`` or top-level, as the CLI)."""
    return summary.get("parameters", summary)


def identify_record(path: str, folder: str, options: dict) -> dict:
    """Identify one record file and write ``folder/summary.json`` (whole or not at all).

    Parameters
    ----------
    path : str
        A CSV (with its JSON sidecar) or NPZ record (:mod:`bingham_bayes.pmlsm.io`).
    folder : str
        Result folder (created).
    options : dict
        Keyword options of :func:`~bingham_bayes.pmlsm.identify`.

    Returns
    -------
    dict
        The summary written: ``schema_version``, ``record``, ``parameters`` (per
        parameter ``map``, ``sd``, ``interval95`` and the joint ones), ``joint_error``,
        ``n_skipped``, ``samples``, ``checks`` (every record check,
        :mod:`bingham_bayes.pmlsm.checks`) and ``notes`` (the failed ones).
    """
    from . import io
    from .identify import identify

    p = Path(path)
    rec = io.read_npz(p) if p.suffix.lower() == ".npz" else io.read_csv(p)
    res = identify(rec, **options)
    notes = list(res.notes)  # the failed record checks (identify raises on gross ones)
    if res.n_skipped:
        notes.append(f"{res.n_skipped} non-finite sample(s) skipped")
    summary = {
        "schema_version": SUMMARY_SCHEMA,
        "record": str(path),
        "samples": len(rec),
        "parameters": res.summary(),
        "joint_error": res.joint_error,
        "n_skipped": int(res.n_skipped),
        "checks": [c.to_json() for c in res.checks],
        "notes": notes,
    }
    Path(folder).mkdir(parents=True, exist_ok=True)
    _atomic.write_text(Path(folder) / "summary.json", json.dumps(summary, indent=1) + "\n")
    return summary


def _task(run, path: str, folder: str, options: dict) -> dict:
    """One record: its summary, or the error as a value (never raised)."""
    try:
        return {"summary": run(path, folder, options), "error": None}
    except Exception as exc:  # noqa: BLE001 - one bad record is a row, never the end
        return {"summary": None, "error": f"{type(exc).__name__}: {exc}"}


def _row(path: Path, status: str, summary: dict | None, error: str | None) -> dict:
    row: dict[str, Any] = {"record": str(path), "status": status}
    params = _parameters(summary or {})
    for k in PARAMS:
        p = params.get(k, {})
        lo, hi = p.get("interval95", [None, None])
        row.update({f"{k}_map": p.get("map"), f"{k}_sd": p.get("sd"),
                    f"{k}_lo95": lo, f"{k}_hi95": hi})  # fmt: skip
    failed = [c["check"] for c in (summary or {}).get("checks", [])
              if c.get("severity") in ("note", "error")]  # fmt: skip
    row["checks"] = " ".join(failed)  # the failed record checks, by name
    row["notes"] = "; ".join((summary or {}).get("notes", []))
    row["error"] = error or ""
    return row


def _client(scheduler):
    """Return a ``dask.distributed.Client`` for an address (checked now), or None."""
    if scheduler is None or scheduler in ("synchronous", "threads", "processes"):
        return None
    try:
        from dask.distributed import Client
    except ImportError as exc:
        raise ImportError(
            "a scheduler address needs dask.distributed: pip install 'bingham-bayes[dask]'"
        ) from exc
    if isinstance(scheduler, Client):
        return scheduler
    try:
        return Client(scheduler, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ValueError(
            f"`scheduler` {scheduler!r}: cannot reach a Dask scheduler there ({exc}); "
            "nothing was run"
        ) from None


def identify_many(
    records: Iterable[str | os.PathLike] | str | os.PathLike,
    *,
    output: str | os.PathLike,
    scheduler=None,
    jobs: int | None = None,
    progress: bool = True,
    run=None,
    **options,
) -> list[dict]:
    """Identify every record, mapped with Dask; one result folder each and a fleet table.

    Parameters
    ----------
    records : path or iterable of paths
        Record files (.csv with its sidecar, .npz) and folders of them.
    output : path
        Folder for ``<record stem>/summary.json``, ``fleet.csv`` and ``fleet.json``.
    scheduler : str or dask.distributed.Client, optional
        ``None``: the records one after the other in this process (``jobs`` unset) or on
        a local pool of ``jobs`` processes; ``"synchronous"``, ``"threads"``,
        ``"processes"``: that Dask scheduler; an address (``"tcp://host:8786"``) or a
        ``Client``: that cluster. An unreachable address raises before any work.
    jobs : int, optional
        Workers of the local pool (with ``scheduler=None``).
    progress : bool, optional
        A progress bar over records (tqdm, on stderr).
    run : callable, optional
        ``run(path, folder, options) -> summary dict`` for one record; default
        :func:`identify_record`. Must be importable by name on the workers.
    **options
        Keyword options of :func:`~bingham_bayes.pmlsm.identify` (e.g. ``prior=``,
        ``backend=``, ``record_every=``).

    Returns
    -------
    list of dict
        The fleet table, one row per record in the given order: ``record``, ``status``
        (``"identified"``, ``"complete"`` (skipped, already done) or ``"error"``), per
        parameter ``<name>_map``, ``_sd``, ``_lo95``, ``_hi95``, ``checks`` (the failed
        record checks by name), ``notes``, ``error``.

    Raises
    ------
    ValueError
        For no record, a bad ``jobs``, or an unreachable scheduler (before any work).
    """
    import dask

    if jobs is not None and (not isinstance(jobs, int) or jobs < 1):
        raise ValueError(f"`jobs` must be a positive integer; got {jobs!r}")
    run = identify_record if run is None else run
    files = _record_files(records)
    out = Path(output)
    problem = _atomic.dir_problem(out)
    if problem is not None:
        raise ValueError(f"`output` {out}: {problem}")
    client = _client(scheduler)  # an unreachable address: refused before anything is made
    out.mkdir(parents=True, exist_ok=True)
    folders = _folders(files, out)
    done = [_complete(f) for f in folders]
    todo = [i for i, s in enumerate(done) if s is None]
    tasks = [dask.delayed(_task)(run, str(files[i]), str(folders[i]), options) for i in todo]
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(files), initial=len(files) - len(todo), unit="record")
    try:
        if client is not None:
            from dask.distributed import as_completed

            futures = client.compute(tasks)
            for _ in as_completed(futures):
                if bar is not None:
                    bar.update(1)
            results = client.gather(futures)
        else:
            sched = scheduler or ("synchronous" if jobs is None else "processes")
            kw = {} if jobs is None else {"num_workers": jobs}
            results = []
            for t in tasks:  # one at a time for the bar when sequential
                if sched != "synchronous":
                    break
                results.append(dask.compute(t, scheduler=sched)[0])
                if bar is not None:
                    bar.update(1)
            if sched != "synchronous":
                results = list(dask.compute(*tasks, scheduler=sched, **kw))
                if bar is not None:
                    bar.update(len(tasks))
    finally:
        if bar is not None:
            bar.close()
        if client is not None and client is not scheduler:
            client.close()
    for i, r in zip(todo, results, strict=True):
        done[i] = r
    rows = []
    for i, f in enumerate(files):
        if i not in todo:
            rows.append(_row(f, "complete", done[i], None))
        elif done[i]["error"] is None:
            rows.append(_row(f, "identified", done[i]["summary"], None))
        else:
            rows.append(_row(f, "error", None, done[i]["error"]))
    _write_table(rows, out)
    return rows


def _write_table(rows: list[dict], out: Path) -> None:
    buf = _io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    _atomic.write_text(out / "fleet.csv", buf.getvalue())
    _atomic.write_text(out / "fleet.json", json.dumps(rows, indent=1) + "\n")
