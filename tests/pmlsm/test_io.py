"""Tests of bingham_bayes.pmlsm.io: CSV / NPZ round trips and malformed files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bingham_bayes.pmlsm import (
    CHANNELS,
    TABLE_7_1_NOISE_COV,
    MeasurementRecord,
    PMLSMParams,
    PMSMParams,
    prgs,
    read_csv,
    read_npz,
    sidecar_path,
    simulate,
    write_csv,
    write_npz,
)
from bingham_bayes.pmlsm import io as pmlsm_io
from bingham_bayes.pmlsm.io import MissingMetadataError, read_provenance

T_S = 50e-6


@pytest.fixture(scope="module")
def record():
    p = PMLSMParams.table_7_1()
    u = prgs(300, T_s=T_S, T_u=2e-3, rng=1)
    return simulate(p, u, T_s=T_S, noise_cov=TABLE_7_1_NOISE_COV, rng=2)


def _assert_same(a: MeasurementRecord, b: MeasurementRecord) -> None:
    np.testing.assert_array_equal(a.signals(), b.signals())
    assert a.T_s == b.T_s
    assert a.pole_pitch == b.pole_pitch
    assert a.position_unit == b.position_unit
    np.testing.assert_array_equal(a.noise_cov, b.noise_cov)
    assert a.params == b.params
    if a.truth is None:
        assert b.truth is None
    else:
        np.testing.assert_array_equal(a.truth.signals(), b.truth.signals())
        np.testing.assert_array_equal(a.truth.v, b.truth.v)


@pytest.mark.parametrize("fmt", ["csv", "npz"])
def test_round_trip_is_exact(record, tmp_path, fmt):
    path = tmp_path / f"run.{fmt}"
    if fmt == "csv":
        write_csv(record, path)
        back = read_csv(path)
        meta = json.loads(sidecar_path(path).read_text())
        assert meta["units"]["l"] == "mm" and meta["units"]["v_true"] == "mm/s"
        assert meta["T_s"] == T_S and meta["pole_pitch"] == pytest.approx(30.0)
    else:
        write_npz(record, path)
        back = read_npz(path)
    _assert_same(record, back)


def test_rotary_record_round_trip_keeps_unit_and_params(tmp_path):
    p = PMSMParams(L_d=2e-3, L_q=3e-3, R=0.5, Psi_PM=0.05, J=2e-5, p_p=4)
    rec = simulate(p, np.ones((50, 2)), T_s=1e-4, noise_cov=None)
    write_csv(rec, tmp_path / "rot.csv")
    back = read_csv(tmp_path / "rot.csv")
    _assert_same(rec, back)
    assert back.position_unit == "rad" and isinstance(back.params, PMSMParams)


def test_measured_only_csv_without_sidecar_takes_T_s_from_t_or_argument(tmp_path):
    path = tmp_path / "meas.csv"
    lines = ["i_q,t,l,u_d,i_d,u_q"]  # any column order
    for k in range(5):
        lines.append(f"{k + 0.5},{k * T_S!r},{0.1 * k},{-k},{2 * k},{k / 3}")
    path.write_text("\n".join(lines) + "\n")
    rec = read_csv(path, pole_pitch=32.0)
    assert rec.T_s == pytest.approx(T_S)
    np.testing.assert_allclose(rec.i_d, [0, 2, 4, 6, 8])
    np.testing.assert_allclose(rec.i_q, [0.5, 1.5, 2.5, 3.5, 4.5])
    assert rec.truth is None and rec.noise_cov is None and rec.pole_pitch == 32.0
    # without t and without metadata T_s must be given
    path2 = tmp_path / "meas2.csv"
    path2.write_text("i_d,i_q,u_d,u_q,l\n1,2,3,4,5\n1,2,3,4,5\n")
    with pytest.raises(ValueError, match="sampling period is unknown"):
        read_csv(path2)
    assert read_csv(path2, T_s=1e-4).T_s == 1e-4


def test_flags_override_metadata(record, tmp_path):
    path = tmp_path / "run.csv"
    write_csv(record, path)
    back = read_csv(path, T_s=1e-4, pole_pitch=32.0, noise_cov=np.eye(5))
    assert back.T_s == 1e-4 and back.pole_pitch == 32.0
    np.testing.assert_array_equal(back.noise_cov, np.eye(5))


def _write(tmp_path, text: str, name: str = "bad.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("i_d,i_q,u_d,u_q\n1,2,3,4\n", r"line 1: missing column 'l'"),
        ("i_d,i_q,u_d,u_q,l,speed\n1,2,3,4,5,6\n", r"line 1, column 6: unexpected column 'speed'"),
        ("i_d,i_q,u_d,u_q,l,i_d\n1,2,3,4,5,6\n", r"line 1, column 6: repeated column 'i_d'"),
        (
            "i_d,i_q,u_d,u_q,l\n1,2,3,4,5\n1,2,x3,4,5\n",
            r"line 3, column 'u_d': 'x3' is not a number",
        ),
        ("i_d,i_q,u_d,u_q,l\n1,2,3,4,5\n1,2,,4,5\n", r"line 3, column 'u_d': '' is not a number"),
        ("i_d,i_q,u_d,u_q,l\n1,2,3,4,5\n1,2,3,4\n", r"line 3: expected 5 cells"),
        (
            "i_d,i_q,u_d,u_q,l\n1,2,3,4,5\n1,nan,3,4,5\n",
            r"line 3, column 'i_q': 'nan' is not finite",
        ),
        ("i_d,i_q,u_d,u_q,l,i_d_true\n1,2,3,4,5,6\n", r"truth columns must be all present"),
        ("", r"line 1: empty file"),
        ("i_d,i_q,u_d,u_q,l\n", r"no data lines"),
    ],
)
def test_malformed_csv_names_line_and_column(tmp_path, text, match):
    path = _write(tmp_path, text)
    with pytest.raises(ValueError, match=match):
        read_csv(path, T_s=T_S)


def test_invalid_sidecar_metadata_is_refused(record, tmp_path):
    path = tmp_path / "run.csv"
    write_csv(record, path)
    meta = json.loads(sidecar_path(path).read_text())
    meta["noise_cov"] = np.diag([0.3162, 0.3162, 0.1802, 0.1802, 8.4853e-6]).tolist()
    meta["noise_cov"][0][1] = meta["noise_cov"][1][0] = 0.37  # eq. (7.27): indefinite
    sidecar_path(path).write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="`noise_cov` must be positive semi-definite"):
        read_csv(path)
    sidecar_path(path).write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        read_csv(path)


def test_malformed_npz(record, tmp_path):
    cols = {c: getattr(record, c) for c in CHANNELS}
    p1 = tmp_path / "missing.npz"
    np.savez(p1, **{k: v for k, v in cols.items() if k != "l"})
    with pytest.raises(ValueError, match=r"missing arrays \['l'\]"):
        read_npz(p1, T_s=T_S)
    p2 = tmp_path / "extra.npz"
    np.savez(p2, speed=np.zeros(3), **cols)
    with pytest.raises(ValueError, match=r"unexpected arrays \['speed'\]"):
        read_npz(p2, T_s=T_S)
    p3 = tmp_path / "nonfinite.npz"
    bad = dict(cols)
    bad["u_q"] = bad["u_q"].copy()
    bad["u_q"][7] = np.inf
    np.savez(p3, **bad)
    with pytest.raises(ValueError, match=r"array 'u_q', index 7: .* is not finite"):
        read_npz(p3, T_s=T_S)
    p4 = tmp_path / "text.npz"
    bad = dict(cols)
    bad["i_d"] = np.array(["a", "b"])
    np.savez(p4, **bad)
    with pytest.raises(ValueError, match=r"array 'i_d' must be 1-D real numeric"):
        read_npz(p4, T_s=T_S)
    p5 = tmp_path / "short.npz"
    bad = dict(cols)
    bad["l"] = bad["l"][:-1]
    np.savez(p5, **bad)
    with pytest.raises(ValueError, match=r"`l` must have length 300"):
        read_npz(p5, T_s=T_S)


# ---------------------------------------------------------------------- damaged files
def test_truncated_npz_names_the_file(record, tmp_path):
    good = tmp_path / "good.npz"
    write_npz(record, good)
    raw = good.read_bytes()
    for cut in (len(raw) // 2, 40, len(raw) - 30):
        bad = tmp_path / f"cut{cut}.npz"
        bad.write_bytes(raw[:cut])
        with pytest.raises(ValueError, match=rf"{bad.name}: .*(damaged or truncated|not an NPZ)"):
            read_npz(bad)


def test_damaged_npz_member_names_the_array(record, tmp_path):
    good = tmp_path / "good.npz"
    cols = {c: getattr(record, c) for c in CHANNELS}
    np.savez(good, **cols)  # stored uncompressed: flip bytes inside the data of 'u_d'
    raw = bytearray(good.read_bytes())
    at = raw.find(b"u_d.npy") + 400
    raw[at : at + 8] = b"\xff" * 8
    bad = tmp_path / "flipped.npz"
    bad.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match=r"array 'u_d' cannot be read"):
        read_npz(bad, T_s=T_S)


def test_npz_object_array_is_refused_by_name(record, tmp_path):
    cols = {c: getattr(record, c) for c in CHANNELS}
    cols["u_q"] = np.array([1.0, "x", None], dtype=object)
    path = tmp_path / "obj.npz"
    np.savez(path, **cols)
    with pytest.raises(ValueError, match=r"obj.npz: array 'u_q' holds Python objects") as exc:
        read_npz(path, T_s=T_S)
    assert "allow_pickle" not in str(exc.value)


def test_random_bytes_and_npy_are_not_npz(tmp_path):
    rnd = tmp_path / "random.npz"
    rnd.write_bytes(np.random.default_rng(0).bytes(2000))
    with pytest.raises(ValueError, match=r"random.npz: not an NPZ archive") as exc:
        read_npz(rnd)
    assert "pickle" not in str(exc.value)
    npy = tmp_path / "single.npz"
    with npy.open("wb") as fh:
        np.save(fh, np.zeros(3))
    with pytest.raises(ValueError, match=r"single.npz: holds a single array"):
        read_npz(npy)


def test_complex_npz_array_is_refused_not_cast(record, tmp_path):
    cols = {c: getattr(record, c) for c in CHANNELS}
    cols["i_q"] = cols["i_q"] + 1j
    path = tmp_path / "complex.npz"
    np.savez(path, **cols)
    with pytest.raises(ValueError, match=r"'i_q' must be 1-D real numeric; got dtype complex"):
        read_npz(path, T_s=T_S)


def test_bad_npz_metadata(record, tmp_path):
    cols = {c: getattr(record, c) for c in CHANNELS}
    path = tmp_path / "meta.npz"
    np.savez(path, metadata=np.array([1.0, 2.0]), **cols)
    with pytest.raises(ValueError, match=r"array 'metadata' must be a 0-d string"):
        read_npz(path)
    np.savez(path, metadata=np.array("[1, 2]"), **cols)
    with pytest.raises(ValueError, match=r"array 'metadata' must hold a JSON object"):
        read_npz(path)


def test_non_utf8_csv_names_line(tmp_path):
    path = tmp_path / "latin1.csv"
    path.write_bytes("i_d,i_q,u_d,u_q,l\n1,2,3,4,5\n1,2,3,4,5 \xb5m\n".encode("latin-1"))
    with pytest.raises(ValueError, match=r"latin1.csv: line 3, byte 11 of the line: byte 0xb5 "
                       r"is not UTF-8 text; save the file as UTF-8"):  # fmt: skip
        read_csv(path, T_s=T_S)
    binary = tmp_path / "binary.csv"
    binary.write_bytes(np.random.default_rng(1).bytes(3000))
    with pytest.raises(ValueError, match=r"binary.csv: line \d+"):
        read_csv(binary, T_s=T_S)


def test_csv_errors_of_the_csv_module_name_line(tmp_path):
    path = tmp_path / "nul.csv"
    path.write_bytes(b"i_d,i_q,u_d,u_q,l\n1,2,3,4,5\n1,2\x00,3,4,5\n")
    with pytest.raises(ValueError, match=r"nul.csv: line 3, column 'i_q'"):
        read_csv(path, T_s=T_S)
    path = tmp_path / "huge.csv"
    path.write_text('i_d,i_q,u_d,u_q,l\n1,2,3,4,5\n1,"' + "9" * 200_000 + '",3,4,5\n')
    with pytest.raises(ValueError, match=r"huge.csv: line 3: not CSV text \(field larger"):
        read_csv(path, T_s=T_S)


def test_utf8_bom_csv_is_read(tmp_path):
    path = tmp_path / "bom.csv"
    path.write_bytes(b"\xef\xbb\xbfi_d,i_q,u_d,u_q,l\n1,2,3,4,5\n1,2,3,4,5\n")
    rec = read_csv(path, T_s=T_S)
    np.testing.assert_array_equal(rec.i_d, [1.0, 1.0])


def test_sidecar_problems_name_the_sidecar(record, tmp_path):
    path = tmp_path / "run.csv"
    write_csv(record, path)
    side = sidecar_path(path)
    side.write_bytes(b'{"T_s": 5e-05, "note": "\xb5"}')
    with pytest.raises(ValueError, match=r"run.json: line 1, .* is not UTF-8"):
        read_csv(path)
    side.unlink()
    side.mkdir()
    with pytest.raises(ValueError, match=r"run.json: is a folder"):
        read_csv(path)
    side.rmdir()
    side.write_text('{"T_s": -1.0}')
    with pytest.raises(ValueError, match=r"run.json: `T_s` must be a finite positive number"):
        read_csv(path)
    assert read_csv(path, T_s=1e-4).T_s == 1e-4  # the argument overrides the bad metadata
    with pytest.raises(ValueError, match=r"run.csv: `T_s` must be a finite positive number"):
        read_csv(path, T_s=-2.0)  # the argument's fault, not the sidecar's
    side.write_text('{"T_s": "fast"}')
    with pytest.raises(ValueError, match=r"run.json: `T_s` must be a number; got 'fast'"):
        read_csv(path)
    side.write_text('{"T_s": 5e-05, "params": [1, 2]}')
    with pytest.raises(ValueError, match=r"run.json: `params` must be a JSON object"):
        read_csv(path)


def test_missing_sampling_period_is_a_missing_metadata_error(tmp_path):
    path = _write(tmp_path, "i_d,i_q,u_d,u_q,l\n1,2,3,4,5\n1,2,3,4,5\n")
    with pytest.raises(MissingMetadataError) as exc:
        read_csv(path)
    assert exc.value.name == "T_s" and exc.value.source == str(path)
    assert isinstance(exc.value, ValueError)


# ---------------------------------------------------------------------- whole files
def test_provenance_round_trip(record, tmp_path):
    prov = {"seed": 7, "command_line": ["bingham-bayes", "pmlsm", "simulate"]}
    write_csv(record, tmp_path / "a.csv", provenance=prov)
    write_npz(record, tmp_path / "a.npz", provenance=prov)
    assert read_provenance(tmp_path / "a.csv") == prov
    assert read_provenance(tmp_path / "a.npz") == prov
    write_csv(record, tmp_path / "b.csv")
    assert read_provenance(tmp_path / "b.csv") is None
    _assert_same(record, read_npz(tmp_path / "a.npz"))


def _listing(folder):
    return {p.name: p.read_bytes() if p.is_file() else None for p in sorted(folder.iterdir())}


def test_write_csv_is_all_or_nothing(record, tmp_path):
    path = tmp_path / "run.csv"
    path.write_text("the user's old file\n")
    sidecar_path(path).mkdir()  # the sidecar cannot be written
    before = _listing(tmp_path)
    with pytest.raises(IsADirectoryError):
        write_csv(record, path)
    assert _listing(tmp_path) == before  # CSV not overwritten, no temporaries left


def test_write_npz_failure_leaves_folder_unchanged(record, tmp_path, monkeypatch):
    path = tmp_path / "run.npz"
    path.write_bytes(b"old")
    before = _listing(tmp_path)

    def fail(file, *args, **kwargs):  # half a file, then the disk is full
        if hasattr(file, "write"):
            file.write(b"PK half")
        else:
            with open(file, "wb") as fh:
                fh.write(b"PK half")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pmlsm_io, "_savez", fail)
    with pytest.raises(OSError, match="No space left"):
        write_npz(record, path)
    assert _listing(tmp_path) == before


def test_write_csv_refuses_json_name(record, tmp_path):
    with pytest.raises(ValueError, match=r"`path` must not end in .json"):
        write_csv(record, tmp_path / "x.json")


def test_npz_members_deflate_only_where_it_shrinks(record, tmp_path):
    """Noisy measured channels are stored (reading them is a copy, not an inflate);
    compressible members are deflated; numpy.load reads both back exactly."""
    import zipfile

    path = write_npz(record, tmp_path / "run.npz")
    kinds = {i.filename: i.compress_type for i in zipfile.ZipFile(path).infolist()}
    assert kinds["metadata.npy"] == zipfile.ZIP_DEFLATED
    assert all(kinds[f"{c}.npy"] == zipfile.ZIP_STORED for c in ("i_d", "i_q", "l"))
    with np.load(path) as z:
        for c in ("i_d", "i_q", "u_d", "u_q", "l"):
            np.testing.assert_array_equal(z[c], getattr(record, c))
    # a constant column deflates
    const = tmp_path / "const.npz"
    with open(const, "wb") as fh:
        pmlsm_io._savez(fh, {"x": np.zeros(100_000), "y": np.random.default_rng(0).random(9000)})
    kinds = {i.filename: i.compress_type for i in zipfile.ZipFile(const).infolist()}
    assert kinds == {"x.npy": zipfile.ZIP_DEFLATED, "y.npy": zipfile.ZIP_STORED}


_SMALL = [[1, 2, 3, 4, 5], [6, 7, 8, 9, 10.0]]


@pytest.mark.parametrize(("text", "expected"), [
    ("i_d,i_q,u_d,u_q,l\n1,2,3,4,5\n\n6,7,8,9,10\n", _SMALL),  # blank line: skipped
    ("i_d,i_q,u_d,u_q,l\r\n1,2,3,4,5\r\n6,7,8,9,10\r\n", _SMALL),
    ("i_d,i_q,u_d,u_q,l\n 1 , 2,3,4,5\n6,7,8,9,1e1\n", _SMALL),
    ('"i_d","i_q",u_d,u_q,l\n1,2,3,4,5\n6,7,8,9,10\n', _SMALL),  # quoted header: careful
    ('i_d,i_q,u_d,u_q,l\n"1",2,3,4,5\n6,7,8,9,10\n', _SMALL),  # quoted cell: careful
    ("i_d,i_q,u_d,u_q,l\n1,2,3,4,5\n   \n6,7,8,9,10\n", _SMALL),  # whitespace line
])
def test_csv_fast_and_careful_parsers_agree(text, expected, tmp_path, monkeypatch):
    """numpy's parser (plain files) and the csv-module parser give identical records."""
    path = tmp_path / "r.csv"
    path.write_bytes(text.encode())
    kw = {"T_s": 5e-5, "pole_pitch": 30.0, "noise_cov": TABLE_7_1_NOISE_COV}
    fast = read_csv(path, **kw)
    monkeypatch.setattr(pmlsm_io, "_plain_table", lambda text, path: None)
    careful = read_csv(path, **kw)
    np.testing.assert_array_equal(fast.signals(), expected)
    np.testing.assert_array_equal(careful.signals(), expected)


def test_csv_fast_path_reads_a_written_record_exactly(record, tmp_path, monkeypatch):
    path = tmp_path / "run.csv"
    write_csv(record, path)
    assert pmlsm_io._plain_table(path.read_text(), path) is not None  # the fast path ran
    fast = read_csv(path)
    monkeypatch.setattr(pmlsm_io, "_plain_table", lambda text, path: None)
    careful = read_csv(path)
    np.testing.assert_array_equal(fast.signals(), record.signals())
    np.testing.assert_array_equal(careful.signals(), fast.signals())
    np.testing.assert_array_equal(fast.truth.v, careful.truth.v)
