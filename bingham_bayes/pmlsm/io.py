"""Read and write measurement records as CSV (with a sidecar JSON) or NPZ.

CSV layout
----------
One header line, then one line per sample, comma-separated, ``.`` as decimal point:

========== ======================================= ==========================
column     meaning                                 unit
========== ======================================= ==========================
``t``      sample time ``k T_s`` (optional)        s
``i_d``    measured direct current                 A
``i_q``    measured quadrature current             A
``u_d``    measured direct voltage                 V
``u_q``    measured quadrature voltage             V
``l``      measured position                       mm (linear) / rad (rotary)
``*_true`` noise-free ``i_d, i_q, u_d, u_q, l``    as above (optional, all or
           and ``v_true`` (speed)                  none); speed mm/s or rad/s
========== ======================================= ==========================

The columns may come in any order; a missing required column, an unknown or repeated
column, a row with the wrong number of cells, or a cell that is not a finite number
raises :class:`ValueError` naming the line (1 = header) and the column.

Metadata -- ``T_s`` [s], ``pole_pitch`` (unit of ``l``), ``position_unit``,
``noise_cov`` (5 x 5, channel order ``i_d, i_q, u_d, u_q, l``) and the true ``params`` --
go to a sidecar JSON file next to the CSV (:func:`sidecar_path`: ``data.csv`` ->
``data.json``). Without one, ``T_s`` comes from the argument or the ``t`` column.

NPZ layout
----------
Arrays ``i_d, i_q, u_d, u_q, l`` (and ``i_d_true, ..., v_true`` when the truth is known)
plus ``metadata``: the same JSON as the sidecar, as a 0-d string array (loaded with
``allow_pickle=False``).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from .model import (
    CHANNELS,
    MeasurementRecord,
    Truth,
    params_from_dict,
)

__all__ = [
    "TRUTH_COLUMNS",
    "units",
    "sidecar_path",
    "write_csv",
    "read_csv",
    "write_npz",
    "read_npz",
]

#: Columns holding the noise-free signals of a simulation.
TRUTH_COLUMNS: tuple[str, ...] = tuple(f"{c}_true" for c in CHANNELS) + ("v_true",)
_FORMAT = "bingham-bayes pmlsm record"
_VERSION = 1


def units(position_unit: str) -> dict[str, str]:
    """Units of every column for a record with position in ``position_unit``.

    Parameters
    ----------
    position_unit : {"mm", "rad"}
        Unit of ``l``.

    Returns
    -------
    dict
        Column name -> unit string.
    """
    u = {"t": "s", "i_d": "A", "i_q": "A", "u_d": "V", "u_q": "V", "l": position_unit}
    u.update({f"{c}_true": u[c] for c in CHANNELS})
    u["v_true"] = f"{position_unit}/s"
    return u


def sidecar_path(path: str | Path) -> Path:
    """Return the sidecar JSON path of a CSV file (``data.csv`` -> ``data.json``).

    Parameters
    ----------
    path : str or pathlib.Path
        The CSV file.

    Returns
    -------
    pathlib.Path
        The JSON file next to it.
    """
    return Path(path).with_suffix(".json")


def _metadata(record: MeasurementRecord) -> dict:
    return {
        "format": _FORMAT,
        "version": _VERSION,
        "T_s": record.T_s,
        "pole_pitch": record.pole_pitch,
        "position_unit": record.position_unit,
        "noise_cov": None if record.noise_cov is None else record.noise_cov.tolist(),
        "params": None if record.params is None else record.params.to_dict(),
        "channels": list(CHANNELS),
        "units": units(record.position_unit),
    }


def _columns(record: MeasurementRecord) -> dict[str, np.ndarray]:
    cols = {"t": record.t}
    cols.update({c: getattr(record, c) for c in CHANNELS})
    if record.truth is not None:
        cols.update({f"{c}_true": getattr(record.truth, c) for c in CHANNELS})
        cols["v_true"] = record.truth.v
    return cols


def write_csv(record: MeasurementRecord, path: str | Path, *, sidecar: bool = True) -> Path:
    """Write a record as CSV (17 significant digits: exact round trip) and its metadata.

    Parameters
    ----------
    record : MeasurementRecord
        The record.
    path : str or pathlib.Path
        CSV file to write.
    sidecar : bool, optional
        Also write the metadata JSON (:func:`sidecar_path`).

    Returns
    -------
    pathlib.Path
        The CSV path.

    Raises
    ------
    ValueError
        If ``record`` is not a :class:`MeasurementRecord`.
    """
    if not isinstance(record, MeasurementRecord):
        raise ValueError(f"`record` must be a MeasurementRecord; got {type(record).__name__}")
    path = Path(path)
    cols = _columns(record)
    data = np.column_stack(list(cols.values()))
    np.savetxt(path, data, fmt="%.17g", delimiter=",", header=",".join(cols), comments="")
    if sidecar:
        sidecar_path(path).write_text(json.dumps(_metadata(record), indent=2) + "\n")
    return path


def _parse_header(header: list[str], path: Path) -> list[str]:
    names = [h.strip() for h in header]
    allowed = ("t",) + CHANNELS + TRUTH_COLUMNS
    seen: set[str] = set()
    for j, name in enumerate(names, start=1):
        if name not in allowed:
            raise ValueError(
                f"{path}: line 1, column {j}: unexpected column {name!r}; "
                f"allowed columns are {', '.join(allowed)}"
            )
        if name in seen:
            raise ValueError(f"{path}: line 1, column {j}: repeated column {name!r}")
        seen.add(name)
    for name in CHANNELS:
        if name not in seen:
            raise ValueError(f"{path}: line 1: missing column {name!r} (required: "
                             f"{', '.join(CHANNELS)})")
    have_truth = [c for c in TRUTH_COLUMNS if c in seen]
    if have_truth and len(have_truth) != len(TRUTH_COLUMNS):
        missing = [c for c in TRUTH_COLUMNS if c not in seen]
        raise ValueError(
            f"{path}: line 1: truth columns must be all present or all absent; "
            f"missing {', '.join(missing)}"
        )
    return names


def _read_metadata(path: Path) -> dict:
    meta_path = sidecar_path(path)
    if not meta_path.exists():
        return {}
    try:
        meta = json.loads(meta_path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{meta_path}: not valid JSON: {exc}") from exc
    if not isinstance(meta, dict):
        raise ValueError(f"{meta_path}: must hold a JSON object")
    return meta


def _build(
    cols: dict[str, np.ndarray],
    meta: dict,
    source: str,
    *,
    T_s: float | None,
    pole_pitch: float | None,
    noise_cov: object,
    position_unit: str | None,
) -> MeasurementRecord:
    T = T_s if T_s is not None else meta.get("T_s")
    if T is None and "t" in cols and cols["t"].shape[0] >= 2:
        dt = np.diff(cols["t"])
        T = float(np.mean(dt))
        if not np.allclose(dt, T, rtol=1e-6, atol=0.0):
            raise ValueError(f"{source}: column 't' is not uniformly sampled; pass `T_s`")
    if T is None:
        raise ValueError(f"{source}: the sampling period is unknown; pass `T_s`")
    truth = None
    if "v_true" in cols:
        truth = Truth(**{c: cols[f"{c}_true"] for c in CHANNELS}, v=cols["v_true"])
    params = meta.get("params")
    return MeasurementRecord(
        T_s=T,
        **{c: cols[c] for c in CHANNELS},
        pole_pitch=pole_pitch if pole_pitch is not None else meta.get("pole_pitch"),
        position_unit=position_unit or meta.get("position_unit", "mm"),
        noise_cov=noise_cov if noise_cov is not None else meta.get("noise_cov"),
        params=None if params is None else params_from_dict(params),
        truth=truth,
    )


def read_csv(
    path: str | Path,
    *,
    T_s: float | None = None,
    pole_pitch: float | None = None,
    noise_cov: object = None,
    position_unit: str | None = None,
) -> MeasurementRecord:
    """Read a CSV record (and its sidecar JSON when present).

    Parameters
    ----------
    path : str or pathlib.Path
        CSV file in the layout of the module docstring.
    T_s : float, optional
        Sampling period [s]; overrides the metadata and the ``t`` column.
    pole_pitch : float, optional
        Pole pitch in the unit of ``l``; overrides the metadata.
    noise_cov : array_like, shape (5, 5), optional
        Noise covariance; overrides the metadata.
    position_unit : {"mm", "rad"}, optional
        Overrides the metadata (default ``"mm"``).

    Returns
    -------
    MeasurementRecord
        The record.

    Raises
    ------
    ValueError
        For a missing, unknown or repeated column, a row with the wrong number of cells,
        a cell that is not a finite number (the message names line and column), an
        unknown sampling period, invalid metadata (e.g. an indefinite ``noise_cov``).
    """
    path = Path(path)
    meta = _read_metadata(path)
    with path.open(newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            raise ValueError(f"{path}: line 1: empty file (expected a header)") from None
        names = _parse_header(header, path)
        ncol = len(names)
        rows: list[list[float]] = []
        for lineno, row in enumerate(reader, start=2):
            if not row or (len(row) == 1 and not row[0].strip()):
                continue  # blank line
            if len(row) != ncol:
                raise ValueError(
                    f"{path}: line {lineno}: expected {ncol} cells "
                    f"({', '.join(names)}); got {len(row)}"
                )
            vals = []
            for j, cell in enumerate(row):
                try:
                    x = float(cell)
                except ValueError:
                    raise ValueError(
                        f"{path}: line {lineno}, column {names[j]!r}: "
                        f"{cell!r} is not a number"
                    ) from None
                if not math.isfinite(x):
                    raise ValueError(
                        f"{path}: line {lineno}, column {names[j]!r}: {cell!r} is not finite"
                    )
                vals.append(x)
            rows.append(vals)
    if not rows:
        raise ValueError(f"{path}: no data lines after the header")
    data = np.array(rows)
    cols = {name: data[:, j] for j, name in enumerate(names)}
    return _build(
        cols, meta, str(path), T_s=T_s, pole_pitch=pole_pitch, noise_cov=noise_cov,
        position_unit=position_unit,
    )


def write_npz(record: MeasurementRecord, path: str | Path) -> Path:
    """Write a record as a compressed NPZ with its metadata.

    Parameters
    ----------
    record : MeasurementRecord
        The record.
    path : str or pathlib.Path
        File to write (NumPy appends ``.npz`` if missing).

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    ValueError
        If ``record`` is not a :class:`MeasurementRecord`.
    """
    if not isinstance(record, MeasurementRecord):
        raise ValueError(f"`record` must be a MeasurementRecord; got {type(record).__name__}")
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    cols = _columns(record)
    cols.pop("t")
    np.savez_compressed(path, metadata=np.array(json.dumps(_metadata(record))), **cols)
    return path


def read_npz(
    path: str | Path,
    *,
    T_s: float | None = None,
    pole_pitch: float | None = None,
    noise_cov: object = None,
    position_unit: str | None = None,
) -> MeasurementRecord:
    """Read an NPZ record written by :func:`write_npz`.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    T_s, pole_pitch, noise_cov, position_unit : optional
        Override the stored metadata, as in :func:`read_csv`.

    Returns
    -------
    MeasurementRecord
        The record.

    Raises
    ------
    ValueError
        If an array is missing, unexpected, not 1-D numeric or non-finite, the metadata is
        missing or invalid, or the lengths differ.
    """
    path = Path(path)
    with np.load(path, allow_pickle=False) as z:
        keys = set(z.files)
        allowed = set(CHANNELS) | set(TRUTH_COLUMNS) | {"metadata"}
        extra = sorted(keys - allowed)
        if extra:
            raise ValueError(f"{path}: unexpected arrays {extra}")
        missing = [c for c in CHANNELS if c not in keys]
        if missing:
            raise ValueError(f"{path}: missing arrays {missing}")
        truth_keys = [c for c in TRUTH_COLUMNS if c in keys]
        if truth_keys and len(truth_keys) != len(TRUTH_COLUMNS):
            raise ValueError(
                f"{path}: truth arrays must be all present or all absent; missing "
                f"{[c for c in TRUTH_COLUMNS if c not in keys]}"
            )
        meta: dict = {}
        if "metadata" in keys:
            try:
                meta = json.loads(str(z["metadata"]))
            except json.JSONDecodeError as exc:
                raise ValueError(f"{path}: array 'metadata' is not valid JSON: {exc}") from exc
        cols = {}
        for name in CHANNELS + tuple(truth_keys):
            arr = z[name]
            if arr.ndim != 1 or not np.issubdtype(arr.dtype, np.number):
                raise ValueError(
                    f"{path}: array {name!r} must be 1-D numeric; got dtype {arr.dtype}, "
                    f"shape {arr.shape}"
                )
            arr = arr.astype(float)
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise ValueError(f"{path}: array {name!r}, index {bad[0]}: {arr[bad[0]]!r} "
                                 "is not finite")
            cols[name] = arr
    return _build(
        cols, meta, str(path), T_s=T_s, pole_pitch=pole_pitch, noise_cov=noise_cov,
        position_unit=position_unit,
    )
