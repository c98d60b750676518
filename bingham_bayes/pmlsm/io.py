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

The file is UTF-8 text (a byte-order mark is allowed). The columns may come in any
order; a missing required column, an unknown or repeated column, a row with the wrong
number of cells, a cell that is not a finite number, or bytes that are not UTF-8 raise
:class:`ValueError` naming the line (1 = header) and the column.

Metadata -- ``T_s`` [s], ``pole_pitch`` (unit of ``l``), ``position_unit``,
``noise_cov`` (5 x 5, channel order ``i_d, i_q, u_d, u_q, l``) and the true ``params`` --
go to a sidecar JSON file next to the CSV (:func:`sidecar_path`: ``data.csv`` ->
``data.json``). Without one, ``T_s`` comes from the argument or the ``t`` column.

NPZ layout
----------
Arrays ``i_d, i_q, u_d, u_q, l`` (and ``i_d_true, ..., v_true`` when the truth is known)
plus ``metadata``: the same JSON as the sidecar, as a 0-d string array (loaded with
``allow_pickle=False``). A damaged or truncated archive, a file that is no NPZ archive,
or an array of Python objects raises :class:`ValueError` naming the file and the array.

Writing
-------
:func:`write_csv` (the CSV and its sidecar together) and :func:`write_npz` write whole
files or nothing: the content goes to temporary files in the target folder that are
renamed into place only when complete (:class:`bingham_bayes._atomic.AtomicFiles`).
"""

from __future__ import annotations

import csv
import io
import json
import math
import warnings
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._atomic import AtomicFiles
from .model import (
    CHANNELS,
    MeasurementRecord,
    Truth,
    params_from_dict,
)

__all__ = [
    "FileOrigin",
    "MissingMetadataError",
    "TRUTH_COLUMNS",
    "units",
    "sidecar_path",
    "write_csv",
    "read_csv",
    "write_npz",
    "read_npz",
    "read_provenance",
]

#: Columns holding the noise-free signals of a simulation.
TRUTH_COLUMNS: tuple[str, ...] = tuple(f"{c}_true" for c in CHANNELS) + ("v_true",)
_FORMAT = "bingham-bayes pmlsm record"
_VERSION = 1


@dataclass(frozen=True)
class FileOrigin:
    """What a record's file said beyond the signals (kept for the record checks).

    Attributes
    ----------
    source : str
        The file.
    t : numpy.ndarray or None
        The file's ``t`` column [s] (``None`` without one).
    T_s_from : {"argument", "metadata", "t column"}
        Where the record's ``T_s`` came from.
    metadata : dict
        The metadata's ``format``, ``version`` and ``T_s`` as stored (keys absent
        where the file has none).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from bingham_bayes import pmlsm
    >>> p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    >>> rec = pmlsm.simulate(p, pmlsm.prgs(50, T_s=T_s, T_u=17.24e-3, rng=0), T_s=T_s,
    ...                      noise_cov=pmlsm.TABLE_7_1_NOISE_COV, rng=1)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     back = pmlsm.read_csv(pmlsm.write_csv(rec, Path(tmp) / "run.csv"))
    >>> o = back.origin
    >>> o.T_s_from, o.t.shape, o.metadata["version"], back.slice(0, 10).origin.t.shape
    ('metadata', (50,), 1, (10,))
    """

    source: str
    t: np.ndarray | None
    T_s_from: str
    metadata: dict

    def slice(self, s: slice) -> FileOrigin:
        """Return this origin with the ``t`` column restricted to the samples ``s``."""
        return FileOrigin(self.source, None if self.t is None else self.t[s], self.T_s_from,
                          self.metadata)  # fmt: skip


class MissingMetadataError(ValueError):
    r"""A quantity a record needs is neither in the file nor given (e.g. ``T_s``).

    Parameters
    ----------
    message : str
        The message.
    name : str
        The argument that supplies the quantity (``"T_s"``).
    source : str
        The file.

    Examples
    --------
    A CSV without a ``t`` column and without a sidecar does not say its sampling period;
    the error names the argument that supplies it:

    >>> import tempfile
    >>> from pathlib import Path
    >>> from bingham_bayes import pmlsm
    >>> from bingham_bayes.pmlsm.io import MissingMetadataError
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = Path(tmp) / "log.csv"
    ...     _ = path.write_text("i_d,i_q,u_d,u_q,l\n0,0,1,2,0\n0.1,0.2,1,2,0.01\n")
    ...     try:
    ...         pmlsm.read_csv(path)
    ...     except MissingMetadataError as exc:
    ...         print(f"{exc.name} missing ({type(exc).__name__} is a ValueError: "
    ...               f"{isinstance(exc, ValueError)})")
    ...     rec = pmlsm.read_csv(path, T_s=50e-6)
    T_s missing (MissingMetadataError is a ValueError: True)
    >>> rec.T_s, len(rec)
    (5e-05, 2)
    """

    def __init__(self, message: str, *, name: str, source: str):
        super().__init__(message)
        self.name = name
        self.source = source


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


def _metadata(record: MeasurementRecord, provenance: dict | None = None) -> dict:
    meta = {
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
    if provenance is not None:
        if not isinstance(provenance, dict):
            raise ValueError(f"`provenance` must be a dict; got {type(provenance).__name__}")
        try:
            json.dumps(provenance)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"`provenance` must be JSON-serialisable: {exc}") from None
        meta["provenance"] = provenance
    return meta


def _columns(record: MeasurementRecord) -> dict[str, np.ndarray]:
    cols = {"t": record.t}
    cols.update({c: getattr(record, c) for c in CHANNELS})
    if record.truth is not None:
        cols.update({f"{c}_true": getattr(record.truth, c) for c in CHANNELS})
        cols["v_true"] = record.truth.v
    return cols


def write_csv(
    record: MeasurementRecord,
    path: str | Path,
    *,
    sidecar: bool = True,
    provenance: dict | None = None,
) -> Path:
    """Write a record as CSV (17 significant digits: exact round trip) and its metadata.

    Both files are written whole or not at all (temporary files renamed into place
    together); on failure the folder is left as it was.

    Parameters
    ----------
    record : MeasurementRecord
        The record.
    path : str or pathlib.Path
        CSV file to write.
    sidecar : bool, optional
        Also write the metadata JSON (:func:`sidecar_path`).
    provenance : dict, optional
        JSON-serialisable notes on how the record was made (e.g. the seed), stored as
        ``"provenance"`` in the metadata and returned by :func:`read_provenance`.

    Returns
    -------
    pathlib.Path
        The CSV path.

    Raises
    ------
    ValueError
        If ``record`` is not a :class:`MeasurementRecord`, or ``path`` ends in ``.json``
        (the sidecar's name).
    OSError
        If the files cannot be written (nothing is left behind).

    Examples
    --------
    A simulated record round-trips exactly, signals, truth and metadata:

    >>> import tempfile
    >>> from pathlib import Path
    >>> import numpy as np
    >>> from bingham_bayes import pmlsm
    >>> p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    >>> u = pmlsm.prgs(200, T_s=T_s, T_u=17.24e-3, rng=0)
    >>> rec = pmlsm.simulate(p, u, T_s=T_s, noise_cov=pmlsm.TABLE_7_1_NOISE_COV, rng=1)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = pmlsm.write_csv(rec, Path(tmp) / "run.csv", provenance={"seed": 1})
    ...     print(sorted(f.name for f in Path(tmp).iterdir()))
    ...     back = pmlsm.read_csv(path)
    ...     notes = pmlsm.io.read_provenance(path)
    ['run.csv', 'run.json']
    >>> bool(np.array_equal(back.signals(), rec.signals()))
    True
    >>> bool(np.array_equal(back.truth.signals(), rec.truth.signals()))
    True
    >>> back.params == p, back.pole_pitch, notes
    (True, 30.0, {'seed': 1})
    """
    if not isinstance(record, MeasurementRecord):
        raise ValueError(f"`record` must be a MeasurementRecord; got {type(record).__name__}")
    path = Path(path)
    if sidecar and sidecar_path(path) == path:
        raise ValueError(f"`path` must not end in .json (the sidecar's name); got {str(path)!r}")
    cols = _columns(record)
    data = np.column_stack(list(cols.values()))
    meta = _metadata(record, provenance)
    with AtomicFiles() as files:
        with open(files.temp(path), "w", encoding="utf-8", newline="") as fh:
            np.savetxt(fh, data, fmt="%.17g", delimiter=",", header=",".join(cols), comments="")
        if sidecar:
            files.temp(sidecar_path(path)).write_text(
                json.dumps(meta, indent=2) + "\n", encoding="utf-8"
            )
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


def _decode(raw: bytes, path: Path) -> str:
    """UTF-8 text of a file (BOM allowed), or a ValueError naming line and column."""
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        start = exc.start
        line = raw.count(b"\n", 0, start) + 1
        col = start - (raw.rfind(b"\n", 0, start) + 1) + 1
        raise ValueError(
            f"{path}: line {line}, byte {col} of the line: byte 0x{raw[start]:02x} is not "
            "UTF-8 text; save the file as UTF-8 (or plain ASCII) text"
        ) from None


def _read_metadata(path: Path) -> dict:
    meta_path = sidecar_path(path)
    if meta_path == path or not (meta_path.exists() or meta_path.is_symlink()):
        return {}
    if meta_path.is_dir():
        raise ValueError(
            f"{meta_path}: is a folder; the metadata of {path.name} is read from a JSON file "
            "of this name (rename the folder, or pass the metadata as arguments)"
        )
    text = _decode(meta_path.read_bytes(), meta_path)
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{meta_path}: not valid JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{meta_path}: must hold a JSON object; got {type(meta).__name__}")
    return meta


def read_provenance(path: str | Path) -> dict | None:
    """Return the ``provenance`` a writer stored with a record (e.g. its seed), if any.

    Parameters
    ----------
    path : str or pathlib.Path
        A CSV record (its sidecar JSON is read) or an NPZ record.

    Returns
    -------
    dict or None
        The stored dict, or ``None`` when there is none.

    Raises
    ------
    ValueError
        As :func:`read_csv` / :func:`read_npz` for unreadable metadata.
    """
    path = Path(path)
    if path.suffix.lower() == ".npz":
        with _open_npz(path) as z:
            meta = _npz_metadata(z, path)
    else:
        meta = _read_metadata(path)
    prov = meta.get("provenance")
    return prov if isinstance(prov, dict) else None


_META_TYPES = {
    "T_s": "a number",
    "pole_pitch": "a number",
    "position_unit": "a string",
    "noise_cov": "a 5 x 5 list of numbers",
    "params": "a JSON object",
}


def _check_metadata(meta: dict, meta_source: str, overrides: dict) -> None:
    """JSON types of the metadata fields not overridden (values: checked by the record)."""
    for key, what in _META_TYPES.items():
        v = meta.get(key)
        if v is None or overrides.get(key) is not None:
            continue
        ok = {
            "a number": isinstance(v, int | float) and not isinstance(v, bool),
            "a string": isinstance(v, str),
            "a 5 x 5 list of numbers": isinstance(v, list),
            "a JSON object": isinstance(v, dict),
        }[what]
        if not ok:
            raise ValueError(f"{meta_source}: `{key}` must be {what}; got {v!r:.60}")


def _build(
    cols: dict[str, np.ndarray],
    meta: dict,
    source: str,
    *,
    T_s: float | None,
    pole_pitch: float | None,
    noise_cov: object,
    position_unit: str | None,
    meta_source: str | None = None,
) -> MeasurementRecord:
    T = T_s if T_s is not None else meta.get("T_s")
    T_from = "argument" if T_s is not None else "metadata"
    if T is None and "t" in cols and cols["t"].shape[0] >= 2:
        T_from = "t column"
        dt = np.diff(cols["t"])
        T = float(np.mean(dt))
        if not np.allclose(dt, T, rtol=1e-6, atol=0.0):
            raise MissingMetadataError(
                f"{source}: column 't' is not uniformly sampled; pass `T_s`",
                name="T_s", source=source,
            )  # fmt: skip
    if T is None:
        raise MissingMetadataError(
            f"{source}: the sampling period is unknown; pass `T_s`", name="T_s", source=source
        )
    try:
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
            origin=FileOrigin(source, cols.get("t"), T_from,
                              {k: meta[k] for k in ("format", "version", "T_s") if k in meta}),
        )
    except (ValueError, TypeError) as exc:
        msg = str(exc)
        given = {"T_s": T_s, "pole_pitch": pole_pitch, "noise_cov": noise_cov,
                 "position_unit": position_unit, "params": None}  # fmt: skip
        from_meta = [k for k, v in given.items() if v is None and k in meta and f"`{k}`" in msg]
        where = meta_source if from_meta and meta_source else source
        raise ValueError(f"{where}: {msg}") from None


def _plain_table(text: str, path: Path) -> tuple[list[str], np.ndarray] | None:
    """Header names and data of a plain CSV record by numpy's C parser, or None.

    None means "read it with the careful parser": a quoted header, or anything numpy
    refuses or reads as non-finite (a short row, a text cell, a whitespace line, nan),
    which the careful parser reports with its line and column. Both accept the same
    plain files and give the same numbers (both round correctly); this path is about
    twice as fast on a long record (``benchmarks/bench_pmlsm.py``).
    """
    end = text.find("\n")
    if end < 0 or '"' in text[:end]:
        return None
    names = _parse_header(next(csv.reader([text[:end].rstrip("\r")])), path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # numpy warns on a file without data lines
            data = np.loadtxt(io.StringIO(text), delimiter=",", comments=None, skiprows=1,
                              dtype=float, ndmin=2)  # fmt: skip
    except ValueError:
        return None
    if data.shape[0] == 0 or data.shape[1] != len(names) or not np.isfinite(data).all():
        return None
    return names, data


def read_csv(
    path: str | Path,
    *,
    T_s: float | None = None,
    pole_pitch: float | None = None,
    noise_cov: object = None,
    position_unit: str | None = None,
) -> MeasurementRecord:
    r"""Read a CSV record (and its sidecar JSON when present).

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

    Examples
    --------
    A measured log without a sidecar: ``T_s`` comes from the ``t`` column, the rest of
    the metadata from the arguments:

    >>> import tempfile
    >>> from pathlib import Path
    >>> from bingham_bayes import pmlsm
    >>> text = ("t,i_d,i_q,u_d,u_q,l\n"
    ...         "0,0.0,0.0,2,3,0.0\n"
    ...         "5e-5,0.5,1.0,2,3,0.0\n"
    ...         "1e-4,0.9,1.8,2,3,0.01\n")
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = Path(tmp) / "log.csv"
    ...     _ = path.write_text(text)
    ...     rec = pmlsm.read_csv(path, pole_pitch=30.0, noise_cov=pmlsm.TABLE_7_1_NOISE_COV)
    >>> rec
    MeasurementRecord(3 samples, T_s=5e-05 s, pole_pitch=30 (mm), noise_cov=given, params=unknown)
    >>> rec.i_q
    array([0. , 1. , 1.8])
    """
    path = Path(path)
    meta = _read_metadata(path)
    overrides = {"T_s": T_s, "pole_pitch": pole_pitch, "noise_cov": noise_cov,
                 "position_unit": position_unit}  # fmt: skip
    _check_metadata(meta, str(sidecar_path(path)), overrides)
    text = _decode(path.read_bytes(), path)
    fast = _plain_table(text, path)
    if fast is not None:
        names, data = fast
        cols = {name: data[:, j] for j, name in enumerate(names)}
        return _build(
            cols, meta, str(path), T_s=T_s, pole_pitch=pole_pitch, noise_cov=noise_cov,
            position_unit=position_unit, meta_source=str(sidecar_path(path)),
        )
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        try:
            header = next(reader)
        except StopIteration:
            raise ValueError(f"{path}: line 1: empty file (expected a header)") from None
        names = _parse_header(header, path)
        ncol = len(names)
        rows: list[list[float]] = []
        for row in reader:
            lineno = reader.line_num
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
    except csv.Error as exc:
        raise ValueError(f"{path}: line {reader.line_num}: not CSV text ({exc})") from None
    if not rows:
        raise ValueError(f"{path}: no data lines after the header")
    data = np.array(rows)
    cols = {name: data[:, j] for j, name in enumerate(names)}
    return _build(
        cols, meta, str(path), T_s=T_s, pole_pitch=pole_pitch, noise_cov=noise_cov,
        position_unit=position_unit, meta_source=str(sidecar_path(path)),
    )


def write_npz(
    record: MeasurementRecord, path: str | Path, *, provenance: dict | None = None
) -> Path:
    """Write a record as an NPZ with its metadata (whole or not at all).

    Parameters
    ----------
    record : MeasurementRecord
        The record.
    path : str or pathlib.Path
        File to write (``.npz`` is appended if missing, as NumPy does).
    provenance : dict, optional
        JSON-serialisable notes on how the record was made, as in :func:`write_csv`.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    ValueError
        If ``record`` is not a :class:`MeasurementRecord`.
    OSError
        If the file cannot be written (nothing is left behind).

    Examples
    --------
    One file holds the signals and the metadata:

    >>> import tempfile
    >>> from pathlib import Path
    >>> import numpy as np
    >>> from bingham_bayes import pmlsm
    >>> p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    >>> u = pmlsm.prgs(200, T_s=T_s, T_u=17.24e-3, rng=0)
    >>> rec = pmlsm.simulate(p, u, T_s=T_s, noise_cov=pmlsm.TABLE_7_1_NOISE_COV, rng=1)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = pmlsm.write_npz(rec, Path(tmp) / "run")
    ...     back = pmlsm.read_npz(path)
    >>> path.name, bool(np.array_equal(back.signals(), rec.signals())), back.params == p
    ('run.npz', True, True)
    """
    if not isinstance(record, MeasurementRecord):
        raise ValueError(f"`record` must be a MeasurementRecord; got {type(record).__name__}")
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    cols = _columns(record)
    cols.pop("t")
    meta = np.array(json.dumps(_metadata(record, provenance)))
    with AtomicFiles() as files:
        with open(files.temp(path), "wb") as fh:
            _savez(fh, {"metadata": meta, **cols})
    return path


def _savez(fh, arrays: dict[str, np.ndarray]) -> None:
    """``numpy.savez_compressed``, except that members deflate does not shrink are stored.

    Measured signals are noise in their low bits and deflate saves ~4 % of them at the
    cost of decompressing on every read (the bulk of reading a long record); piecewise-
    constant or smooth columns (e.g. the true voltages) still compress. ``numpy.load``
    reads both kinds of member.
    """
    with zipfile.ZipFile(fh, mode="w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name, arr in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asanyarray(arr), allow_pickle=False)
            raw = buf.getbuffer()
            probe = bytes(raw[:_PROBE_BYTES])
            shrinks = len(zlib.compress(probe, 1)) < 0.8 * len(probe)
            zf.writestr(zipfile.ZipInfo(name + ".npy", date_time=(1980, 1, 1, 0, 0, 0)),
                        raw, compress_type=zipfile.ZIP_DEFLATED if shrinks else
                        zipfile.ZIP_STORED)  # fmt: skip


_PROBE_BYTES = 1 << 16  # the leading bytes of a member that decide whether to deflate it


_NPZ_ADVICE = (
    "an NPZ record is a zip archive of the arrays i_d, i_q, u_d, u_q, l written by "
    "numpy.savez or bingham_bayes.pmlsm.write_npz"
)


def _open_npz(path: Path):
    try:
        z = np.load(path, allow_pickle=False)
    except (zipfile.BadZipFile, zlib.error, EOFError) as exc:
        raise ValueError(
            f"{path}: not a readable NPZ archive (damaged or truncated: {exc}); write the "
            "record again"
        ) from None
    except ValueError:
        # numpy found neither the zip nor the .npy signature and refused to unpickle
        raise ValueError(f"{path}: not an NPZ archive; {_NPZ_ADVICE}") from None
    if not hasattr(z, "files"):
        raise ValueError(
            f"{path}: holds a single array (.npy format), not an NPZ archive; {_NPZ_ADVICE}"
        )
    return z


def _npz_header(z, name: str, path: Path) -> tuple[tuple[int, ...], np.dtype]:
    """Shape and dtype of a member from its .npy header, without reading the data."""
    member = name if name in z.zip.namelist() else name + ".npy"
    try:
        with z.zip.open(member) as fh:
            version = np.lib.format.read_magic(fh)
            read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                    else np.lib.format.read_array_header_2_0)  # fmt: skip
            shape, _, dtype = read(fh)
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError) as exc:
        raise ValueError(
            f"{path}: array {name!r} cannot be read (damaged or truncated archive: {exc}); "
            "write the record again"
        ) from None
    return shape, dtype


def _npz_array(z, name: str, path: Path) -> np.ndarray:
    shape, dtype = _npz_header(z, name, path)
    if dtype.hasobject:
        raise ValueError(
            f"{path}: array {name!r} holds Python objects (dtype {dtype}), which are not read "
            "(loading them could run code); store it as a numeric array, e.g. "
            "numpy.asarray(x, dtype=float)"
        )
    try:
        return z[name]
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError) as exc:
        raise ValueError(
            f"{path}: array {name!r} cannot be read (damaged or truncated archive: {exc}); "
            "write the record again"
        ) from None


def _npz_metadata(z, path: Path) -> dict:
    if "metadata" not in z.files:
        return {}
    raw = _npz_array(z, "metadata", path)
    if raw.ndim != 0 or raw.dtype.kind != "U":
        raise ValueError(
            f"{path}: array 'metadata' must be a 0-d string holding JSON; got dtype "
            f"{raw.dtype}, shape {raw.shape}"
        )
    try:
        meta = json.loads(str(raw))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: array 'metadata' is not valid JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise ValueError(
            f"{path}: array 'metadata' must hold a JSON object; got {type(meta).__name__}"
        )
    return meta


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
        If the file is not an NPZ archive or is damaged, an array is missing,
        unexpected, of Python objects, not 1-D real numeric or non-finite, the metadata
        is missing or invalid, or the lengths differ (the message names the file and
        the array).
    """
    path = Path(path)
    with _open_npz(path) as z:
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
        meta = _npz_metadata(z, path)
        overrides = {"T_s": T_s, "pole_pitch": pole_pitch, "noise_cov": noise_cov,
                     "position_unit": position_unit}  # fmt: skip
        _check_metadata(meta, f"{path}: array 'metadata'", overrides)
        cols = {}
        for name in CHANNELS + tuple(truth_keys):
            arr = _npz_array(z, name, path)
            real = np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)
            if arr.ndim != 1 or not real:
                raise ValueError(
                    f"{path}: array {name!r} must be 1-D real numeric; got dtype {arr.dtype}, "
                    f"shape {arr.shape}"
                )
            arr = arr.astype(float, copy=False)
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise ValueError(f"{path}: array {name!r}, index {bad[0]}: {arr[bad[0]]!r} "
                                 "is not finite")
            cols[name] = arr
    return _build(
        cols, meta, str(path), T_s=T_s, pole_pitch=pole_pitch, noise_cov=noise_cov,
        position_unit=position_unit, meta_source=f"{path}: array 'metadata'",
    )
