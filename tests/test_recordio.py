"""Records on disk: round trips (CSV, NPZ, MAT) and every validation error naming file/column/row."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from joints.errors import InputError
from joints.io.record import BoomRecord, Record
from joints.io.recordio import MIN_SAMPLES, load_boom_record, load_record, save_record


def _record(rng: np.random.Generator, n: int = 50, **drop: bool) -> Record:
    t = np.arange(n) * 2e-4 + 0.1
    chans = {c: rng.standard_normal(n) * s for c, s in
             (("force", 10.0), ("x", 1e-3), ("v", 0.1), ("a", 9.81))}
    for c in drop:
        chans.pop(c)
    return Record(t=t, **chans, meta={"drive_hz": 20.0, "note": "rig"})


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _error(path: Path, loader=load_record) -> str:
    with pytest.raises(InputError) as exc:
        loader(path)
    return str(exc.value)


GOOD_ROWS = "".join(f"{0.01 * i},{i},{0.1 * i}\n" for i in range(8))


# ----------------------------------------------------------------------------- round trips

@pytest.mark.parametrize("ext", ["csv", "npz", "mat"])
def test_round_trip_is_exact(tmp_path, rng, ext):
    rec = _record(rng)
    path = tmp_path / f"rig.{ext}"
    save_record(rec, path)
    back = load_record(path)
    for c in ("t", "force", "x", "v", "a"):
        np.testing.assert_array_equal(getattr(back, c), getattr(rec, c))  # full precision
    assert back.meta["drive_hz"] == 20.0 and back.meta["format"] == ext
    assert back.source == str(path)


@pytest.mark.parametrize("ext", ["csv", "npz", "mat"])
def test_missing_motion_channels_stay_none(tmp_path, rng, ext):
    rec = _record(rng, v=True, a=True)
    path = tmp_path / f"rig.{ext}"
    save_record(rec, path)
    back = load_record(path)
    assert back.v is None and back.a is None
    np.testing.assert_array_equal(back.x, rec.x)


@pytest.mark.parametrize("ext", ["csv", "npz", "mat"])
def test_boom_round_trip(tmp_path, rng, ext):
    n, nodes = 40, 3
    t = np.arange(n) * 1e-3
    rec = BoomRecord(t=t, force=rng.standard_normal((n, nodes)), x=rng.standard_normal((n, nodes)),
                     a=rng.standard_normal((n, nodes)), link_force=rng.standard_normal((n, nodes)))
    path = tmp_path / f"boom.{ext}"
    save_record(rec, path)
    back = load_boom_record(path)
    assert back.n_nodes == nodes and back.v is None
    for c in ("force", "x", "a", "link_force"):
        np.testing.assert_array_equal(getattr(back, c), getattr(rec, c))


def test_save_is_atomic_and_leaves_no_temporary(tmp_path, rng):
    path = tmp_path / "rig.csv"
    save_record(_record(rng), path)
    assert [p.name for p in tmp_path.iterdir()] == ["rig.csv"]
    with pytest.raises(InputError, match="unknown extension"):
        save_record(_record(rng), tmp_path / "rig.xlsx")
    assert not (tmp_path / "rig.xlsx").exists()


def test_csv_comments_blank_lines_bom_and_crlf(tmp_path):
    text = "\ufeff# rig test 3\r\n\r\nt, force ,x\r\n0,1,2\r\n# half way\r\n0.1,1,2\r\n\r\n"
    text += "".join(f"{0.1 * i},1,2\r\n" for i in range(2, 6))
    rec = load_record(_write(tmp_path / "c.csv", text))
    assert rec.n == 6 and rec.x is not None and rec.v is None
    np.testing.assert_allclose(rec.t, 0.1 * np.arange(6))


def test_mat_row_vectors_and_extra_variables(tmp_path):
    t = np.arange(10) * 0.01
    scipy.io.savemat(tmp_path / "m.mat", {"t": t[None, :], "force": t[:, None], "a": t,
                                          "fs": 100.0, "label": "run 4"})
    rec = load_record(tmp_path / "m.mat")
    np.testing.assert_array_equal(rec.t, t)
    assert rec.a is not None and rec.x is None
    assert rec.meta["ignored_columns"] == ["fs"]


def test_boom_csv_partial_force_is_zero_elsewhere(tmp_path):
    rows = "".join(f"{i},{i},{i},{2 * i}\n" for i in range(6))
    rec = load_boom_record(_write(tmp_path / "b.csv", "t,force[2],x[1],x[2]\n" + rows))
    assert rec.n_nodes == 2 and rec.meta["forced_nodes"] == [2]
    np.testing.assert_array_equal(rec.force[:, 0], 0.0)
    np.testing.assert_array_equal(rec.force[:, 1], np.arange(6))
    np.testing.assert_array_equal(rec.x[:, 1], 2 * np.arange(6))
    node = rec.node(2)
    np.testing.assert_array_equal(node.x, 2 * np.arange(6))


def test_boom_npz_whole_arrays_and_matlab_style_names(tmp_path):
    t = np.arange(8) * 0.1
    x = np.arange(16.0).reshape(8, 2)
    np.savez(tmp_path / "b.npz", t=t, x=x)
    np.testing.assert_array_equal(load_boom_record(tmp_path / "b.npz").x, x)
    scipy.io.savemat(tmp_path / "b.mat", {"t": t, "x_1": x[:, 0], "x_2": x[:, 1], "force_1": t})
    rec = load_boom_record(tmp_path / "b.mat")
    np.testing.assert_array_equal(rec.x, x)
    assert rec.meta["forced_nodes"] == [1]


# ----------------------------------------------------------------------------- errors

def test_error_file_does_not_exist(tmp_path):
    msg = _error(tmp_path / "nope.csv")
    assert "nope.csv" in msg and "no such file" in msg


def test_error_unknown_extension(tmp_path):
    msg = _error(_write(tmp_path / "r.xlsx", "t,force,x\n"))
    assert "r.xlsx" in msg and "'.xlsx'" in msg and ".csv" in msg


def test_error_empty_file(tmp_path):
    msg = _error(_write(tmp_path / "e.csv", ""))
    assert "e.csv" in msg and "empty" in msg
    msg = _error(_write(tmp_path / "c.csv", "# only a comment\n\n"))
    assert "empty" in msg


def test_error_header_but_no_rows(tmp_path):
    msg = _error(_write(tmp_path / "h.csv", "t,force,x\n"))
    assert "h.csv" in msg and "no data rows" in msg


def test_error_missing_column(tmp_path):
    msg = _error(_write(tmp_path / "m.csv", "t,x,v\n" + GOOD_ROWS))
    assert "m.csv" in msg and "missing column 'force'" in msg
    msg = _error(_write(tmp_path / "m2.csv", "time,force,x\n" + GOOD_ROWS))
    assert "missing column 't'" in msg and "'time'" in msg


def test_error_header_missing(tmp_path):
    msg = _error(_write(tmp_path / "n.csv", GOOD_ROWS))
    assert "n.csv" in msg and "line 1" in msg and "not column names" in msg


def test_error_no_motion_channel(tmp_path):
    rows = "".join(f"{i},{i}\n" for i in range(8))
    msg = _error(_write(tmp_path / "n.csv", "t,force\n" + rows))
    assert "n.csv" in msg and "'x', 'v', 'a'" in msg


def test_error_boom_columns_given_to_load_record(tmp_path):
    msg = _error(_write(tmp_path / "b.csv", "t,force[1],x[1]\n" + GOOD_ROWS))
    assert "--boom BOOM.toml --link J" in msg


def test_error_duplicate_column(tmp_path):
    msg = _error(_write(tmp_path / "d.csv", "t,force,x,x\n0,1,2,3\n"))
    assert "d.csv" in msg and "line 1" in msg and "duplicate column 'x'" in msg
    assert "3 and 4" in msg


def test_error_duplicate_boom_node(tmp_path):
    rows = "".join(f"{i},{i},{i}\n" for i in range(8))
    msg = _error(_write(tmp_path / "d.csv", "t,x[1],x_1\n" + rows), load_boom_record)
    assert "'x[1]'" in msg and "'x_1'" in msg


@pytest.mark.parametrize("cell", ["abc", "", "1.2.3", "0x10"])
def test_error_non_numeric_cell_names_line_and_column(tmp_path, cell):
    text = "# comment\nt,force,x\n0,1,2\n0.1,1,2\n0.2,1," + cell + "\n0.3,1,2\n0.4,1,2\n"
    msg = _error(_write(tmp_path / "n.csv", text))
    assert "n.csv" in msg and "line 5" in msg and "column 'x'" in msg
    assert repr(cell) in msg


def test_error_ragged_row(tmp_path):
    msg = _error(_write(tmp_path / "r.csv", "t,force,x\n0,1,2\n0.1,1\n0.2,1,2\n"))
    assert "r.csv" in msg and "line 3" in msg and "2 cells" in msg and "3 columns" in msg


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf", "NaN"])
def test_error_nan_or_inf_names_column_row_and_line(tmp_path, bad):
    text = "t,force,x\n# calibration ok\n" + "".join(
        f"{0.01 * i},{bad if i == 4 else 1},{i}\n" for i in range(8))
    msg = _error(_write(tmp_path / "f.csv", text))
    assert "f.csv" in msg and "column 'force'" in msg
    assert "row 5" in msg and "line 7" in msg and "not finite" in msg
    assert bad.lower().lstrip("-") in msg.lower()


def test_error_nan_in_npz_names_row(tmp_path):
    x = np.zeros(10)
    x[6] = np.nan
    np.savez(tmp_path / "f.npz", t=np.arange(10.0), force=np.ones(10), x=x)
    msg = _error(tmp_path / "f.npz")
    assert "f.npz" in msg and "column 'x'" in msg and "row 7" in msg and "nan" in msg


def test_error_inf_in_boom_matrix_names_node(tmp_path):
    x = np.zeros((10, 3))
    x[2, 1] = np.inf
    np.savez(tmp_path / "b.npz", t=np.arange(10.0), x=x)
    msg = _error(tmp_path / "b.npz", load_boom_record)
    assert "column 'x' (node 2)" in msg and "row 3" in msg and "inf" in msg


@pytest.mark.parametrize("ext", ["npz", "mat"])
def test_error_unequal_lengths(tmp_path, ext):
    t = np.arange(10.0)
    cols = {"t": t, "force": t, "v": t[:9]}
    path = tmp_path / f"u.{ext}"
    if ext == "npz":
        np.savez(path, **cols)
    else:
        scipy.io.savemat(path, cols)
    msg = _error(path)
    assert f"u.{ext}" in msg and "column 'v' has 9 rows" in msg and "'t' has 10" in msg


def test_error_time_not_increasing_names_row(tmp_path):
    ts = [0.0, 0.1, 0.2, 0.2, 0.4, 0.5]
    text = "t,force,x\n" + "".join(f"{t},1,1\n" for t in ts)
    msg = _error(_write(tmp_path / "t.csv", text))
    assert "t.csv" in msg and "column 't'" in msg and "row 4 (line 5)" in msg
    assert "0.2 follows t = 0.2" in msg
    ts = [0.0, 0.1, 0.2, 0.15, 0.4, 0.5]
    text = "t,force,x\n" + "".join(f"{t},1,1\n" for t in ts)
    assert "row 4" in _error(_write(tmp_path / "t2.csv", text))


@pytest.mark.parametrize("n", [1, MIN_SAMPLES - 1])
def test_error_too_few_samples_states_minimum(tmp_path, n):
    text = "t,force,x\n" + "".join(f"{i},1,1\n" for i in range(n))
    msg = _error(_write(tmp_path / "s.csv", text))
    assert "s.csv" in msg and f"only {n} sample" in msg and f"at least {MIN_SAMPLES}" in msg


def test_error_non_numeric_npz_and_complex(tmp_path):
    t = np.arange(10.0)
    np.savez(tmp_path / "s.npz", t=t, force=np.array(["a"] * 10), x=t)
    assert "column 'force' is not numeric" in _error(tmp_path / "s.npz")
    np.savez(tmp_path / "c.npz", t=t, force=t, x=t.astype(complex))
    assert "column 'x' is complex" in _error(tmp_path / "c.npz")


def test_error_npz_with_objects_is_not_unpickled(tmp_path):
    t = np.arange(10.0)
    np.savez(tmp_path / "o.npz", t=t, force=t, x=np.array([{"a": 1}] * 10, dtype=object))
    msg = _error(tmp_path / "o.npz")
    assert "column 'x'" in msg and "no pickle" in msg


def test_error_corrupt_binary_files(tmp_path):
    assert "not a readable NPZ" in _error(_write(tmp_path / "z.npz", "not a zip"))
    assert "not a readable MATLAB" in _error(_write(tmp_path / "z.mat", "not a mat file"))


def test_error_boom_motion_channel_partial(tmp_path):
    rows = "".join(f"{i},{i},{i}\n" for i in range(8))
    msg = _error(_write(tmp_path / "p.csv", "t,x[1],x[3]\n" + rows), load_boom_record)
    assert "p.csv" in msg and "x[2] is missing" in msg


def test_error_boom_node_zero(tmp_path):
    rows = "".join(f"{i},{i}\n" for i in range(8))
    msg = _error(_write(tmp_path / "z.csv", "t,x[0]\n" + rows), load_boom_record)
    assert "'x[0]'" in msg and "numbered from 1" in msg


def test_every_error_names_the_file(tmp_path):
    # the CLI prints only the message: it must say which file is wrong
    cases = {"a.csv": "t,force,x\n0,1,zz\n", "b.csv": "", "c.csv": "t,force\n0,1\n"}
    for name, text in cases.items():
        msg = _error(_write(tmp_path / name, text))
        assert re.search(re.escape(name), msg), msg


def test_hdf5_record_is_read_from_any_group(tmp_path):
    h5py = pytest.importorskip("h5py")
    t = np.arange(50) / 100.0
    with h5py.File(tmp_path / "r.h5", "w") as fh:
        g = fh.create_group("acquisition")
        g["t"], g["force"], g["x"] = t, np.cos(t), np.sin(t)
        fh["label"] = np.bytes_("a text dataset is not a channel")
    r = load_record(tmp_path / "r.h5")
    assert r.meta["format"] == "hdf5" and np.array_equal(r.x, np.sin(t)) and r.v is None


def test_tdms_record_takes_its_time_from_the_waveform_increment(tmp_path):
    nptdms = pytest.importorskip("nptdms")
    t = np.arange(50) / 100.0
    with nptdms.TdmsWriter(tmp_path / "r.tdms") as w:
        w.write_segment([nptdms.ChannelObject("g", "force", np.cos(t),
                                              properties={"wf_increment": 0.01}),
                         nptdms.ChannelObject("g", "x", np.sin(t),
                                              properties={"wf_increment": 0.01})])
    r = load_record(tmp_path / "r.tdms")
    assert r.meta["format"] == "tdms" and np.allclose(r.t, t) and np.array_equal(r.x, np.sin(t))


@pytest.mark.parametrize("suffix, module", [(".h5", "h5py"), (".tdms", "nptdms")])
def test_garbage_hdf5_and_tdms_files_are_input_errors(tmp_path, suffix, module):
    pytest.importorskip(module)
    (tmp_path / f"g{suffix}").write_bytes(b"not what it claims" * 20)
    with pytest.raises(InputError, match=f"g{suffix}"):
        load_record(tmp_path / f"g{suffix}")
