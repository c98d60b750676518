"""``bingham-bayes pmlsm identify FOLDER_OR_FILES... --output DIR [--scheduler A] [--jobs N]``.

More than one record (or a folder of them, or ``--scheduler`` / ``--jobs``) makes
``pmlsm identify`` a fleet run: :func:`bingham_bayes.pmlsm.identify_many` maps the
single-record identification of the command line (the same options, checks and result
folder, ``DIR/<record stem>/``) over a Dask scheduler and writes ``DIR/fleet.csv`` and
``DIR/fleet.json``. A refused or failing record is a row of the table; the exit code is
0 when every record succeeds and 2 when any was refused. A re-run skips the records
whose ``summary.json`` is complete.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from ._cli_common import CLIError, int_at_least, path_text

__all__ = ["add_options", "extend", "identify", "run", "wants_fleet"]


def extend(sub) -> None:
    """Give ``pmlsm identify`` (added by ``_cli_pmlsm.add_parser``) its fleet options."""
    pm = sub.choices["pmlsm"]
    pms = next(a for a in pm._actions if isinstance(a, argparse._SubParsersAction))
    idf = pms.choices["identify"]
    add_options(idf)
    idf.set_defaults(func=identify)


def identify(args: argparse.Namespace) -> int:
    """``pmlsm identify``: a fleet run for several records, else the single-record command."""
    from . import _cli_pmlsm

    if wants_fleet(args):
        from . import _startup

        _startup.resume_gc()  # a fleet's client runs Dask: the collector back at once
        return run(args)
    args.data = args.data[0]
    return _cli_pmlsm.pmlsm_identify(args)


def add_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--scheduler`` and ``--jobs`` to ``pmlsm identify``."""
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        type=path_text,
        help="Dask scheduler address for a fleet run (e.g. tcp://host:8786)",
    )
    parser.add_argument("--jobs", type=int_at_least(1), default=None, metavar="N",
                        help="local worker processes for a fleet run")  # fmt: skip


def wants_fleet(args: argparse.Namespace) -> bool:
    """Whether the command line asks for more than one record (or a scheduler)."""
    data = args.data if isinstance(args.data, list) else [args.data]
    return (
        len(data) > 1
        or _records_folder(data[0])
        or args.scheduler is not None
        or (args.jobs is not None)
    )


def _records_folder(path: str) -> bool:
    """Return whether ``path`` is a folder of record files (a fleet).

    A folder named like a record (``x.csv/``) or one without records is not: the
    single-record command refuses it ("is a folder ... DATA is a CSV or NPZ").
    """
    # os.path.isdir: False, not an OSError, for a name too long to look up
    if not os.path.isdir(path) or Path(path).suffix.lower() in (".csv", ".npz"):
        return False
    try:
        return any(q.suffix.lower() in (".csv", ".npz") for q in Path(path).iterdir())
    except OSError:
        return False


def run_one(path: str, folder: str, options: dict) -> dict:
    """Run the single-record ``pmlsm identify`` into ``folder``; return its summary."""
    from . import _cli_pmlsm as P
    from ._cli_common import check_output_dir, run_provenance
    from .pmlsm import io

    ns = argparse.Namespace(**options["args"])
    out, validate = Path(folder), not ns.no_validate
    check_output_dir(out, P.output_names(not ns.no_plots, validate))
    prior = P.resolve_prior(ns)
    rec = P._read_record(Path(path), ns)
    try:
        rec_prov = io.read_provenance(Path(path))
    except ValueError:
        rec_prov = None
    seeds = {"record": None if rec_prov is None else rec_prov.get("seeds")}
    return P.run_identification(
        rec, prior=prior, forgetting=ns.forgetting, form=ns.form, output=out,
        plots=not ns.no_plots, validate=validate, split=ns.validation_split, progress=False,
        record_every=ns.record_every, joint=not ns.no_joint, source=str(path),
        provenance=run_provenance(ns.argv, seeds),
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    """Run the fleet; print one line per record; 0 if all succeeded, 2 if any was refused."""
    from . import _cli_pmlsm as P
    from .pmlsm import fleet

    P.resolve_prior(args)  # a bad prior is refused before any work
    options = {k: v for k, v in vars(args).items() if k != "func"}  # picklable
    try:
        rows = fleet.identify_many(
            args.data, output=args.output, scheduler=args.scheduler, jobs=args.jobs,
            progress=not args.no_progress, run=run_one, args=options,
        )  # fmt: skip
    except (ValueError, ImportError) as exc:
        raise CLIError(str(exc).replace("`scheduler`", "--scheduler")
                       .replace("`output`", "--output").replace("`records`", "DATA")
                       ) from None  # fmt: skip
    bad = 0
    for r in rows:
        if r["status"] == "error":
            bad += 1
            print(f"{r['record']}: refused: {r['error']}")
        else:
            vals = ", ".join(f"{k} {r[k + '_map']:.5g}" for k in fleet.PARAMS)
            print(f"{r['record']}: {r['status']}: {vals}")
    out = Path(args.output)
    print(f"wrote {out / 'fleet.csv'}, {out / 'fleet.json'} ({len(rows)} record(s), "
          f"{bad} refused)")  # fmt: skip
    return 2 if bad else 0
