"""UFF dataset 58 / 58b records: round trips written by pyuff, the boom node mapping, units,
derived channels, every bad input naming the file, and ``forcestate identify`` on a .uff."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import pyuff

from cases.cli import main
from joints.errors import InputError
from joints.io.record import Record
from joints.io.recordio import load_boom_record, load_record, save_record
from joints.measure.channels import complete
from tests.test_cli_identify import rig_record

# ASCII 58 in double precision is written 4E20.12 by the specification, %20.11e by pyuff:
# 12 significant digits, so a value is rounded by at most half a unit of the 12th digit,
# 5e-12 of its leading digit; the float parse adds ~1e-16.
ASCII_REL = 5e-12 * (1 + 1e-6)
# Binary 58b holds the float64 bytes: equal.

T0, DT = 0.1, 2e-4  # both exact in the 6 digits (E13.5) a UFF header keeps of the time axis
CODES = {"force": 13, "x": 8, "v": 11, "a": 12}


def _dset(data, code, node=1, *, binary=0, t0=T0, dt=DT, func_type=1, rsp_dir=1):
    data = np.asarray(data, dtype=float)
    return pyuff.prepare_58(
        binary=binary, func_type=func_type, rsp_node=node, rsp_dir=rsp_dir, ref_node=0,
        ref_dir=0, data=data, x=t0 + np.arange(data.size) * dt, abscissa_spacing=1,
        abscissa_spec_data_type=17, ordinate_spec_data_type=code, orddenom_spec_data_type=0,
        z_axis_spec_data_type=0, id1="forcestate test")


def _write(path: Path, dsets: list[dict]) -> Path:
    with warnings.catch_warnings():
        # pyuff's 58b writer reopens the file and leaves that handle to the garbage collector
        warnings.simplefilter("ignore", ResourceWarning)
        pyuff.UFF(str(path)).write_sets(dsets, mode="add")  # "overwrite" truncates 58b data
    return path


def _rig(rng: np.random.Generator, n: int = 60) -> Record:
    t = T0 + np.arange(n) * DT
    chans = {c: rng.standard_normal(n) * s for c, s in
             (("force", 10.0), ("x", 1e-3), ("v", 0.1), ("a", 9.81))}
    return Record(t=t, **chans)


def _error(path: Path, loader=load_record) -> str:
    with pytest.raises(InputError) as exc:
        loader(path)
    msg = str(exc.value)
    assert str(path) in msg
    return msg


# ----------------------------------------------------------------------------- reading

@pytest.mark.parametrize("binary", [0, 1], ids=["ascii-58", "binary-58b"])
@pytest.mark.parametrize("ext", ["uff", "unv"])
def test_rig_round_trip(tmp_path, rng, binary, ext):
    rec = _rig(rng)
    # channels in another order than t, force, x, v, a: the data type decides, not the order
    order = ("a", "x", "force", "v")
    path = _write(tmp_path / f"rig.{ext}",
                  [_dset(getattr(rec, c), CODES[c], binary=binary) for c in order])
    back = load_record(path)
    np.testing.assert_array_equal(back.t, rec.t)  # t0 + k dt, as the record was made
    for c in ("force", "x", "v", "a"):
        if binary:
            np.testing.assert_array_equal(getattr(back, c), getattr(rec, c))
        else:
            np.testing.assert_allclose(getattr(back, c), getattr(rec, c), rtol=ASCII_REL, atol=0)
    assert back.meta["format"] == "uff" and back.source == str(path)
    assert back.meta["uff_functions"]["a"]["dataset"] == 1
    assert back.meta["uff_functions"]["force"]["data_type"] == 13
    assert back.meta["uff_units"] is None  # no dataset 164: SI


def test_reaction_force_and_missing_channels(tmp_path, rng):
    rec = _rig(rng)
    path = _write(tmp_path / "rig.uff", [_dset(rec.force, 9), _dset(rec.v, 11)])
    back = load_record(path)
    np.testing.assert_allclose(back.force, rec.force, rtol=ASCII_REL, atol=0)
    assert back.x is None and back.a is None and back.meta["columns"] == ["t", "force", "v"]


def test_boom_record_numbers_the_response_nodes(tmp_path, rng):
    n = 40
    x = rng.standard_normal((n, 2)) * 1e-3
    a = rng.standard_normal((n, 2))
    f_tip = rng.standard_normal(n) * 5
    # file nodes 101 (next to the base) and 205 (tip); excitation at the tip only
    dsets = [_dset(x[:, 1], 8, 205, binary=1), _dset(x[:, 0], 8, 101, binary=1),
             _dset(a[:, 0], 12, 101, binary=1), _dset(a[:, 1], 12, 205, binary=1),
             _dset(f_tip, 13, 205, binary=1)]
    boom = load_boom_record(_write(tmp_path / "boom.uff", dsets))
    assert boom.n_nodes == 2 and boom.meta["uff_nodes"] == [101, 205]
    np.testing.assert_array_equal(boom.x, x)
    np.testing.assert_array_equal(boom.a, a)
    np.testing.assert_array_equal(boom.force[:, 1], f_tip)
    np.testing.assert_array_equal(boom.force[:, 0], 0.0)
    assert boom.meta["forced_nodes"] == [2] and boom.v is None
    assert boom.meta["uff_functions"]["x[1]"] == {"dataset": 2, "node": 101, "direction": 1,
                                                  "data_type": 8}


def test_boom_nodes_already_numbered_keep_their_numbers(tmp_path, rng):
    x = rng.standard_normal((30, 3))
    path = _write(tmp_path / "boom.uff", [_dset(x[:, i - 1], 8, i) for i in (3, 1, 2)])
    boom = load_boom_record(path)
    assert boom.meta["uff_nodes"] == [1, 2, 3]
    np.testing.assert_allclose(boom.x, x, rtol=ASCII_REL, atol=0)


def test_missing_channels_are_derived_as_from_csv(tmp_path):
    n, fs, f0 = 2000, 5000.0, 20.0
    t = np.arange(n) / fs
    w = 2 * np.pi * f0
    x = 1e-3 * np.sin(w * t)
    path = _write(tmp_path / "rig.uff", [_dset(np.cos(w * t), 13, binary=1, t0=0.0, dt=1 / fs),
                                         _dset(x, 8, binary=1, t0=0.0, dt=1 / fs)])
    from_uff = load_record(path)
    assert from_uff.v is None and from_uff.a is None
    save_record(from_uff, tmp_path / "rig.csv")
    from_csv = load_record(tmp_path / "rig.csv")
    a, b = complete(from_uff), complete(from_csv)
    assert set(a.meta["derived"]) == {"v", "a"} and a.meta["derived"] == b.meta["derived"]
    for c in ("t", "x", "v", "a"):
        np.testing.assert_array_equal(getattr(a, c), getattr(b, c))
    # and the derivative is the velocity (Savitzky-Golay error 1e-3 of amplitude, by design)
    np.testing.assert_allclose(a.v, 1e-3 * w * np.cos(w * t), rtol=0, atol=1e-3 * 1e-3 * w)


def test_dataset_164_units_are_applied(tmp_path, rng):
    rec = _rig(rng)
    mm = pyuff.prepare_164(units_code=5, units_description="mm (milli newton)", temp_mode=1,
                           length=1000.0, force=1000.0, temp=1.0, temp_offset=273.15)
    path = _write(tmp_path / "mm.uff", [mm, _dset(rec.force * 1e3, 13),
                                        _dset(rec.x * 1e3, 8), _dset(rec.a * 1e3, 12)])
    back = load_record(path)
    # rounding of the file (12 digits) and of the scaling (two operations)
    for c in ("force", "x", "a"):
        np.testing.assert_allclose(getattr(back, c), getattr(rec, c), rtol=ASCII_REL + 1e-15)
    assert back.meta["uff_units"] == {"dataset": 1, "code": 5, "length": 1000.0,
                                      "force": 1000.0}


# ----------------------------------------------------------------------------- bad inputs

def test_non_time_function_type(tmp_path, rng):
    rec = _rig(rng)
    path = _write(tmp_path / "frf.uff", [_dset(rec.force, 13),
                                         _dset(rec.x, 8, func_type=4)])
    msg = _error(path)
    assert "dataset 2" in msg and "func_type 4" in msg and "frequency response" in msg


def test_mismatched_time_axes(tmp_path, rng):
    rec = _rig(rng)
    path = _write(tmp_path / "axes.uff", [_dset(rec.force, 13), _dset(rec.x, 8, dt=1e-4)])
    msg = _error(path)
    assert "datasets 1 and 2" in msg and "0.0002" in msg and "0.0001" in msg
    path = _write(tmp_path / "lengths.uff", [_dset(rec.force, 13), _dset(rec.x[:-1], 8)])
    assert "60 samples" in _error(path) and "59 samples" in _error(path)


def test_unknown_data_type(tmp_path, rng):
    rec = _rig(rng)
    path = _write(tmp_path / "p.uff", [_dset(rec.force, 13), _dset(rec.x, 15)])
    msg = _error(path)
    assert "dataset 2" in msg and "data type 15 (pressure)" in msg and "8 displacement -> x" in msg


def test_duplicate_channel_and_rotation(tmp_path, rng):
    rec = _rig(rng)
    path = _write(tmp_path / "dup.uff", [_dset(rec.force, 13), _dset(rec.x, 8, 1),
                                         _dset(rec.x, 8, 2)])
    assert "datasets 2 and 3 are both 'x'" in _error(path)
    path = _write(tmp_path / "rot.uff", [_dset(rec.force, 13), _dset(rec.x, 8, rsp_dir=-5)])
    assert "dataset 2" in (msg := _error(path)) and "direction -5 is a rotation" in msg


def _truncated(path: Path, rng) -> Path:
    _write(path, [_dset(rng.standard_normal(60), 13)])
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:16] + lines[-1:]))  # 13 header lines, 3 of 15 data lines
    return path


def _bad_header(path: Path, rng) -> Path:
    _write(path, [_dset(rng.standard_normal(60), 13)])
    lines = path.read_text().splitlines(keepends=True)
    lines[8] = "   garbled" + lines[8][10:]  # record 7, ordinate data type
    path.write_text("".join(lines))
    return path


@pytest.mark.parametrize(("make", "expected"), [
    (lambda p, rng: (p.write_bytes(b""), p)[1], "empty file"),
    (lambda p, rng: (p.write_text("t,force,x\n0,1,2\n"), p)[1], "not a UFF file"),
    (_truncated, "dataset 1 (58): holds 12 values, its header (num_pts) says 60"),
    (_bad_header, "dataset 1 (type 58) is garbled"),
    (lambda p, rng: _write(p, [pyuff.prepare_164(units_code=1, length=1.0, force=1.0,
                                                 temp=1.0, temp_offset=273.15)]),
     "no dataset 58"),
], ids=["empty", "csv-text", "truncated", "garbled-header", "units-only"])
def test_empty_or_garbled_file(tmp_path, rng, make, expected):
    path = make(tmp_path / "bad.uff", rng)
    assert expected in _error(path)
    assert expected in _error(path, load_boom_record)


def test_uff_is_read_not_written(tmp_path, rng):
    with pytest.raises(InputError, match="read, not written"):
        save_record(_rig(rng), tmp_path / "rig.uff")
    assert not (tmp_path / "rig.uff").exists()


# ----------------------------------------------------------------------------- CLI

# ``identify`` on the ASCII UFF of a record and on its CSV: the UFF rounds every value to 12
# significant digits (relative 5e-12) and builds t as k * 1e-3 where the CSV holds k / 1000
# (up to 1 ulp apart); the least-squares parameters move by that order times the fit's
# conditioning.  Measured: 2.7e-13 at most (c); 1e-10 leaves a factor of ~400.
CLI_PARAM_REL = 1e-10


def test_identify_on_uff_matches_csv(tmp_path, capsys):
    rec = rig_record()
    save_record(rec, tmp_path / "rig.csv")
    fs = 1.0 / (rec.t[1] - rec.t[0])
    _write(tmp_path / "rig.uff", [_dset(getattr(rec, c), CODES[c], t0=0.0, dt=1 / fs)
                                  for c in ("force", "x", "v", "a")])
    results = {}
    for ext in ("csv", "uff"):
        code = main(["identify", str(tmp_path / f"rig.{ext}"), "--mass", "2", "--terms",
                     "linear,coulomb", "--no-drift", "-o", str(tmp_path / f"{ext}.json"),
                     "--json"])
        out, err = capsys.readouterr()
        assert code == 0, err
        results[ext] = json.loads(out)["terms"]
    assert [t["type"] for t in results["uff"]] == ["linear", "coulomb"]
    for t_csv, t_uff in zip(results["csv"], results["uff"], strict=True):
        for key, value in t_csv.items():
            if isinstance(value, float):
                assert t_uff[key] == pytest.approx(value, rel=CLI_PARAM_REL), key
