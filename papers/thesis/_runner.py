"""Shared runner of the thesis reproductions: discovery, parallel maps, JSON, tables.

Every module ``papers/thesis/<name>.py`` (not starting with ``_``) that defines a
module-level ``FIGURES`` dict ``{figure id: run}`` is a figure module. ``run`` has the
signature ``run(output_dir: Path, *, quick: bool, map_fn) -> dict``; it saves its PNG(s)
as ``output_dir / (stem(figure id) + ".png")`` and returns the numbers, which the runner
writes as JSON with the same stem. Modules with another entry point are adapted in
:func:`_adapt` (without editing them).

``map_fn(fn, items, *, desc=None) -> list`` is the parallel map over repetitions: ``fn``
must be a picklable module-level function (or ``functools.partial`` of one) of one
argument; results come back in the order of ``items``. Backends: serial (``--jobs 1``), a
``concurrent.futures.ProcessPoolExecutor`` (default: every core) and a Dask cluster
(``--scheduler ADDRESS``; ``dask.distributed`` is an optional import). A tqdm progress
bar counts finished repetitions.

Each JSON may hold a ``"comparison"`` list of rows ``{"quantity", "thesis", "ours",
"note"}``; :func:`render_table` turns the JSONs of a directory into the markdown table of
``papers/thesis/README.md`` (``python -m papers.thesis table --output DIR``).
"""

from __future__ import annotations

import concurrent.futures as cf
import importlib
import inspect
import json
import math
import os
import pkgutil
import re
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

PACKAGE = "papers.thesis"
HERE = Path(__file__).resolve().parent
README = HERE / "README.md"
#: The thesis figures reproduced here (7.12-7.14: a synthetic stand-in).
REQUIRED = ("2.1", "5.1", "6.1", "6.2", "6.3", "6.4", "6.5", "6.6", "6.7", "6.8",
            "7.1-7.3", "7.6", "7.7-7.9", "7.12-7.14")


# ------------------------------------------------------------------ names and JSON
def stem(fig_id: str) -> str:
    """File stem of a figure id: ``"7.1-7.3"`` -> ``"fig7_1-7_3"``."""
    return "fig" + re.sub(r"[^0-9A-Za-z\-]+", "_", fig_id.strip()).strip("_")


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.bool_ | bool):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating | float):
        v = float(x)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return v
    if isinstance(x, Path):
        return str(x)
    return x


def _stamp():
    """``benchmarks/_stamp.py``: the commit a run measured, the README blocks' writer."""
    if str(HERE.parents[1]) not in sys.path:
        sys.path.insert(0, str(HERE.parents[1]))  # the repository root (benchmarks/)
    import benchmarks._stamp

    return benchmarks._stamp


def meta(command: str | None = None) -> dict:
    """Where and when a result was measured: commit, date, machine, load, command.

    ``commit`` is :func:`benchmarks._stamp.commit` (``git rev-parse --short HEAD`` with
    ``-dirty`` when tracked code differs from it; results and markdown do not count;
    ``None`` outside a checkout), read once per process; the stamp of the generated
    README blocks.
    """
    import datetime
    import platform

    commit = _stamp().commit()
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        load = "load average {:.2f}, {:.2f}, {:.2f} (at the start)".format(*os.getloadavg())
    except OSError:
        load = "load not recorded"
    return {
        "commit": commit,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "machine": f"{cpu}, {os.cpu_count()} cores",
        "uptime": load,
        "command": command or "python -m papers.thesis " + " ".join(sys.argv[1:]),
    }


def write_json(path: Path, data: dict) -> None:
    path.write_text(json.dumps(_jsonable(data), indent=2, sort_keys=False) + "\n")


# ------------------------------------------------------------------ discovery
def _adapt(name: str, module) -> dict[str, Callable]:
    """Figures of a module: its ``FIGURES`` dict, or an adapter for another entry point."""
    figures = getattr(module, "FIGURES", None)
    if isinstance(figures, dict):
        return dict(figures)
    # modules with another entry point: a single ``run`` with a ``FIGURE``/``FIGURE_ID``
    fig_id = getattr(module, "FIGURE", None) or getattr(module, "FIGURE_ID", None)
    run = getattr(module, "run", None) or getattr(module, "main", None)
    if isinstance(fig_id, str) and callable(run):
        return {fig_id: _wrap(run)}
    return {}


def _wrap(run: Callable) -> Callable:
    """Call ``run`` with whichever of ``output_dir``/``quick``/``map_fn`` it accepts."""
    params = inspect.signature(run).parameters

    def adapted(output_dir: Path, *, quick: bool, map_fn) -> dict:
        kwargs = {}
        if "quick" in params:
            kwargs["quick"] = quick
        if "map_fn" in params:
            kwargs["map_fn"] = map_fn
        first = next(iter(params), None)
        out = run(output_dir, **kwargs) if first not in (None, "quick", "map_fn") else run(**kwargs)
        return out if isinstance(out, dict) else {"result": out}

    return adapted


def discover(errors: dict[str, str] | None = None) -> dict[str, Callable]:
    """Every figure id of ``papers/thesis/`` -> its ``run`` function.

    A module that fails to import is skipped (so one broken script does not stop the
    others) and its error recorded in ``errors`` (module name -> message) when given.
    """
    found: dict[str, Callable] = {}
    for info in sorted(pkgutil.iter_modules([str(HERE)]), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        try:
            module = importlib.import_module(f"{PACKAGE}.{info.name}")
        except Exception as exc:  # reported, not hidden
            if errors is not None:
                errors[info.name] = f"{type(exc).__name__}: {exc}"
            continue
        for fig_id, fn in _adapt(info.name, module).items():
            if fig_id in found:
                raise RuntimeError(f"figure {fig_id!r} is defined twice (second: {info.name})")
            found[fig_id] = fn
    return found


def _sort_key(fig_id: str) -> tuple:
    return tuple(int(p) if p.isdigit() else math.inf for p in re.split(r"[.\-]", fig_id))


def select(figures: dict[str, Callable], spec: str) -> list[str]:
    """Figure ids named by ``spec``: ``all``, an id, or a comma-separated list of ids.

    An id also matches a figure whose id range contains it (``6.2`` -> ``6.1-6.2``) and
    the ids it is the prefix of (``calibration`` -> ``calibration-map``,
    ``calibration-noise``).
    """
    if spec == "all":
        return sorted(figures, key=_sort_key)
    chosen: list[str] = []
    for part in (p.strip() for p in spec.split(",") if p.strip()):
        if part in figures:
            match = [part]
        else:
            # an id range contains it (6.2 -> 6.1-6.2), or a prefix of a group of ids
            # (calibration -> calibration-map, calibration-noise)
            match = [f for f in figures if part in _expand(f) or f.startswith(part + "-")]
        if not match:
            known = ", ".join(sorted(figures, key=_sort_key))
            raise SystemExit(f"unknown figure {part!r}; known figures: {known}, or 'all'")
        chosen += [m for m in match if m not in chosen]
    return chosen


def _expand(fig_id: str) -> set[str]:
    """``"7.1-7.3"`` -> ``{"7.1", "7.2", "7.3"}``; ``"6.1_6.2"`` style is not used."""
    m = re.fullmatch(r"(\d+)\.(\d+)-(\d+)\.(\d+)", fig_id)
    if not m or m.group(1) != m.group(3):
        return {fig_id}
    ch, lo, hi = m.group(1), int(m.group(2)), int(m.group(4))
    return {f"{ch}.{k}" for k in range(lo, hi + 1)}


# ------------------------------------------------------------------ parallel maps
class Mapper:
    """The ``map_fn`` handed to figure functions (serial, process pool or Dask).

    Parameters
    ----------
    jobs : int or None
        Worker processes; ``None`` is every core, 1 is serial.
    scheduler : str or None
        Address of a Dask scheduler; when given, ``jobs`` is ignored.
    progress : bool
        Show a tqdm bar per map.
    """

    def __init__(self, jobs: int | None = None, scheduler: str | None = None, progress=True):
        if jobs is not None and jobs < 1:
            raise ValueError(f"`jobs` must be at least 1; got {jobs}")
        self.jobs = jobs or os.cpu_count() or 1
        self.scheduler = scheduler
        self.progress = progress
        self._pool: cf.ProcessPoolExecutor | None = None
        self._client = None
        if scheduler is not None:
            try:
                from dask.distributed import Client
            except ImportError as exc:  # optional dependency
                raise SystemExit(
                    "--scheduler needs dask.distributed, which is not installed; install it "
                    "with `pip install 'dask[distributed]'` or run without --scheduler"
                ) from exc
            self._client = Client(scheduler)

    @property
    def backend(self) -> str:
        if self._client is not None:
            return f"dask ({self.scheduler})"
        return "serial" if self.jobs == 1 else f"process pool ({self.jobs} workers)"

    def __call__(self, fn: Callable, items: Iterable, *, desc: str | None = None) -> list:
        items = list(items)
        bar = _bar(len(items), desc, self.progress)
        try:
            if self._client is not None:
                return self._dask(fn, items, bar)
            if self.jobs == 1 or len(items) <= 1:
                out = []
                for x in items:
                    out.append(fn(x))
                    bar.update(1)
                return out
            if self._pool is None:
                self._pool = cf.ProcessPoolExecutor(max_workers=self.jobs)
            futures = [self._pool.submit(fn, x) for x in items]
            for _ in cf.as_completed(futures):
                bar.update(1)
            return [f.result() for f in futures]
        finally:
            bar.close()

    def _dask(self, fn: Callable, items: list, bar) -> list:
        from dask.distributed import as_completed

        futures = self._client.map(fn, items, pure=False)
        for _ in as_completed(futures):
            bar.update(1)
        return self._client.gather(futures)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
        if self._client is not None:
            self._client.close()
            self._client = None

    def __enter__(self) -> Mapper:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _bar(total: int, desc: str | None, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="rep", disable=not enabled, leave=False)


def seeds(base: int, n: int) -> list[np.random.SeedSequence]:
    """``n`` independent, reproducible seed sequences for repetitions (fixed ``base``)."""
    return np.random.SeedSequence(base).spawn(n)


# ------------------------------------------------------------------ running
def run_figures(
    spec: str,
    output: Path,
    *,
    quick: bool = False,
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    command: str | None = None,
) -> dict[str, dict]:
    """Run the figures named by ``spec`` into ``output``; return their JSON dicts.

    Each JSON gets a ``meta`` stamp (:func:`meta`) naming ``command``.
    """
    import traceback

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import_errors: dict[str, str] = {}
    figures = discover(import_errors)
    for name, msg in import_errors.items():
        print(f"[papers.thesis] skipped module {name}.py (import failed: {msg})", flush=True)
    ids = select(figures, spec)
    output = Path(output)
    output.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict] = {}
    failed: dict[str, str] = {}
    with Mapper(jobs, scheduler, progress) as mapper:
        start = meta(command)  # the code that runs is the code at the start
        for fig_id in ids:
            t0 = time.perf_counter()
            stamp = {**meta(command), "commit": start["commit"]}
            print(f"[papers.thesis] Fig. {fig_id} ({mapper.backend}, quick={quick})", flush=True)
            try:
                data = dict(figures[fig_id](output, quick=quick, map_fn=mapper))
            except Exception as exc:  # the others still run; reported below
                traceback.print_exc()
                failed[fig_id] = f"{type(exc).__name__}: {exc}"
                continue
            finally:
                plt.close("all")
            data.setdefault("figure", fig_id)
            data["quick"] = quick
            data["wall_s"] = round(time.perf_counter() - t0, 3)
            data["meta"] = stamp
            write_json(output / f"{stem(fig_id)}.json", data)
            results[fig_id] = data
            print(f"[papers.thesis] Fig. {fig_id} done in {data['wall_s']:.1f} s", flush=True)
    if failed or (import_errors and spec == "all"):
        lines = [f"Fig. {k}: {v}" for k, v in failed.items()]
        lines += [f"module {k}.py: {v}" for k, v in import_errors.items()]
        raise FigureError("some figures failed:\n  " + "\n  ".join(lines))
    return results


class FigureError(RuntimeError):
    """One or more figures failed (the others were still run and written)."""


# ------------------------------------------------------------------ table
def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if x == 0:
            return "0"
        a = abs(x)
        return f"{x:.3g}" if (a < 1e-3 or a >= 1e5) else f"{x:.4g}"
    if isinstance(x, list):
        return "[" + ", ".join(_fmt(v) for v in x) + "]"
    return str(x).replace("|", "\\|")


def comparison_rows(data: dict, fig: str | None = None) -> list[str]:
    """Markdown rows of one figure JSON's ``comparison`` (``fig``: default its id)."""
    fig = data.get("figure", "") if fig is None else fig
    tag = " (quick)" if data.get("quick") else ""
    return [
        f"| {fig}{tag} | {_fmt(row.get('quantity'))} | {_fmt(row.get('thesis'))} | "
        f"{_fmt(row.get('ours'))} | {_fmt(row.get('note', ''))} |"
        for row in data.get("comparison", [])
    ]


def render_table(output: Path) -> str:
    """Markdown table of reproduced vs published numbers from the JSONs in ``output``."""
    output = Path(output)
    files = sorted(output.glob("fig*.json"), key=lambda p: _sort_key(p.stem[3:].replace("_", ".")))
    if not files:
        raise SystemExit(f"no fig*.json in {output}; run `python -m papers.thesis all` first")
    lines = [
        "| Fig. | quantity | thesis | ours | note |",
        "|---|---|---|---|---|",
    ]
    skipped = []
    for path in files:
        data = json.loads(path.read_text())
        rows = data.get("comparison")
        fig = data.get("figure", path.stem)
        if not rows:
            skipped.append(str(fig))
            continue
        lines += comparison_rows(data, fig)
    if skipped:
        lines.append("")
        lines.append("No comparison rows in the JSON of: " + ", ".join(skipped) + ".")
    done = {json.loads(p.read_text()).get("figure", "") for p in files}
    covered = set().union(*(_expand(f) for f in done))
    missing = [r for r in REQUIRED if not (_expand(r) <= covered)]
    lines.append("")
    lines.append(
        f"Thesis figures with a JSON in `{output}`: "
        + ", ".join(r for r in REQUIRED if r not in missing)
        + "."
        + (f" Not run into this directory: {', '.join(missing)}." if missing else "")
    )
    return "\n".join(lines) + "\n"


RESULTS = HERE / "results"


def publish(output: Path, results: Path = RESULTS) -> list[str]:
    """Copy the figure JSONs of ``output`` into ``results`` and regenerate the README blocks.

    The committed blocks of ``papers/thesis/README.md`` (the table, the calibration map,
    Figs. 7.7-7.9) are rendered by ``scripts/tables.py`` from ``papers/thesis/results``,
    and a test fails when they differ; this is the one way to refresh them from a run.
    Quick-mode JSONs are refused (they would replace full runs). Returns the blocks that
    changed.
    """
    import shutil

    output, results = Path(output), Path(results)
    files = sorted(output.glob("fig*.json"))
    if not files:
        raise SystemExit(f"no fig*.json in {output}; run `python -m papers.thesis all` first")
    for path in files:
        if json.loads(path.read_text()).get("quick"):
            raise SystemExit(f"{path} is a --quick run; only full runs are published")
    results.mkdir(parents=True, exist_ok=True)
    for path in files:
        if path.resolve() != (results / path.name).resolve():  # (publishing results itself)
            shutil.copyfile(path, results / path.name)
    stamp = _stamp()
    return stamp.write_block(*stamp.tables().THESIS_BLOCKS)


# ------------------------------------------------------------------ command line
def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m papers.thesis",
        description="Reproduce the thesis figures (PNG + JSON per figure).",
    )
    parser.add_argument(
        "fig",
        help="figure id (e.g. 2.1, 7.1-7.3, or 7.2), 'calibration' (the interval calibration "
        "map), comma-separated ids, 'all', "
        "'list', or 'table' (render the reproduced-vs-published table from the JSONs)",
    )
    parser.add_argument("--output", "-o", type=Path, default=Path("out/thesis"))
    parser.add_argument("--quick", action="store_true", help="few repetitions (what CI runs)")
    parser.add_argument("--jobs", "-j", type=int, default=None, help="worker processes")
    parser.add_argument("--scheduler", default=None, help="Dask scheduler address")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument(
        "--write-readme",
        action="store_true",
        help="with 'table': copy the JSONs of --output to papers/thesis/results and "
        "regenerate the blocks of papers/thesis/README.md from them",
    )
    args = parser.parse_args(argv)
    if args.fig == "list":
        for fig_id in sorted(discover(), key=_sort_key):
            print(fig_id)
        return 0
    if args.fig == "table":
        if args.write_readme:
            for name in publish(args.output):
                print(f"rewrote {name}")
        else:
            sys.stdout.write(render_table(args.output))
        return 0
    try:
        run_figures(
            args.fig,
            args.output,
            quick=args.quick,
            jobs=args.jobs,
            scheduler=args.scheduler,
            progress=not args.no_progress,
            command=" ".join(
                ["python -m papers.thesis", args.fig, "--output OUT"]
                + (["--quick"] if args.quick else [])
                + ([f"--jobs {args.jobs}"] if args.jobs else [])
            ),
        )
    except FigureError as exc:
        print(f"[papers.thesis] {exc}", file=sys.stderr)
        return 1
    return 0
