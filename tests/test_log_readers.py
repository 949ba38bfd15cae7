"""The log and parameter readers (issue 28): every defect of a CSV, Parquet or JSON file
is a ParameterError naming the file (and the line and column where there is one); a
property test feeds random bytes and rows (hypothesis, derandomized)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pneumri
from pneumri.identification import load_log, load_params

T = np.arange(60) * 0.001
GOOD = "t,u,x,p_v\n" + "".join(f"{t:.3f},5,0.01,200000\n" for t in T)


def _fuzz() -> settings:
    return settings(
        derandomize=True,
        max_examples=150,
        deadline=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    )


def _refusal(fn, path):
    with pytest.raises(pneumri.ParameterError) as info:
        fn(path)
    return str(info.value)


def _write(tmp_path, name, data):
    p = tmp_path / name
    p.write_bytes(data if isinstance(data, bytes) else data.encode())
    return p


@pytest.mark.parametrize(
    ("name", "data", "needles"),
    [
        ("latin1.csv", ("t,u,x,p_v\n# caf\xe9\n" + GOOD[10:]).encode("latin-1"),
         ["byte 15", "line 2", "UTF-8"]),
        ("binary.csv", b"\x00\xff\xfe" * 50, ["byte 1", "UTF-8"]),
        ("empty.csv", b"", ["header row"]),
        ("header.csv", "t,u,x,p_v\n", ["line 1", "data rows"]),
        ("ragged.csv", GOOD + "0.06,5\n", ["line 62", "2 fields", "4 comma-separated"]),
        ("semicolon.csv", GOOD.replace(",", ";"), ["line 1", "semicolon"]),
        ("cell.csv", GOOD.replace("5,0.01", "5,abc", 1), ["line 2", "column x", "'abc'"]),
        ("empty_cell.csv", GOOD.replace("5,0.01", "5,", 1), ["line 2", "column x"]),
        ("nan.csv", GOOD.replace("5,0.01", "nan,0.01", 1), ["line 2", "column u"]),
        ("dup_header.csv", GOOD + "t,u,x,p_v\n", ["line 62", "duplicated header"]),
        ("dup_column.csv", GOOD.replace("p_v\n", "x\n", 1), ["line 1", "column 4", "once"]),
        ("backwards.csv", GOOD + "0.01,5,0.01,200000\n", ["line 62", "column t", "increasing"]),
        ("uneven.csv", GOOD.replace("0.030,", "0.0305,"), ["line 32", "column t", "evenly"]),
        ("microns.csv", GOOD.replace(",0.01,", ",10000,"), ["line 2", "column x", "|x| <= 2"]),
        ("empty.parquet", b"", ["Parquet", "empty.parquet"]),
        ("garbage.parquet", b"PAR1" + b"\x07" * 200, ["Parquet", "garbage.parquet"]),
    ],
)  # fmt: skip
def test_each_csv_and_parquet_defect_is_named(tmp_path, name, data, needles):
    path = _write(tmp_path, name, data)
    msg = _refusal(load_log, path)
    assert str(path) in msg
    for n in needles:
        assert n in msg, msg


def test_comments_blank_lines_and_a_bom_are_accepted(tmp_path):
    rows = GOOD.splitlines(keepends=True)
    text = "\ufeff# rig 3, 2024-05-01\n" + "".join(rows[:20]) + "\n# pause\n" + "".join(rows[20:])
    log = load_log(_write(tmp_path, "c.csv", text))
    np.testing.assert_array_equal(log["t"], np.round(T, 3))
    assert set(log) == {"t", "u", "x", "p_v"}


def test_truncated_parquet_is_named(tmp_path):
    pd = pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    good = tmp_path / "good.parquet"
    pd.DataFrame({"t": T, "u": 5.0, "x": 0.01, "p_v": 2e5}).to_parquet(good)
    assert load_log(good)["t"].size == T.size
    bad = _write(tmp_path, "cut.parquet", good.read_bytes()[:-30])
    assert "cut.parquet" in _refusal(load_log, bad)


def test_special_files_are_refused_before_reading(tmp_path):
    zero = tmp_path / "zero.json"
    os.symlink("/dev/zero", zero)
    assert "a device or special file" in _refusal(load_params, zero)
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    assert "a FIFO" in _refusal(load_params, fifo)
    assert "a directory" in _refusal(load_params, tmp_path)
    os.symlink("/dev/zero", tmp_path / "zero.csv")
    assert "special file" in _refusal(load_log, tmp_path / "zero.csv")
    big = _write(tmp_path, "big.json", b" " * (2**20 + 1) + b"{}")
    assert "at most 1048576 bytes" in _refusal(load_params, big)


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        (b'{"m": ' + b"9" * 400 + b"}", "params.m = <an integer of 400 digits>"),
        (b'{"m": ' + b"9" * 5000 + b"}", "a JSON file"),
        (b'{"m": 1e400}', "params.m = inf"),
        (b'{"m": NaN}', "params.m = nan"),
        (b"[" * 100_000 + b"]" * 100_000, "nested"),
        (b'"m"', "a JSON object"),
        (b'{"m": {"a": 1}}', "params.m = <a JSON object>"),
        (b'{"m": "3"}', "params.m = '3'"),
        (b'{"m": true}', "params.m = True"),
        (b'{"m": 2.0, "\xc3\xa9": 1}', "params.\xe9"),
        (b'{"m": 2.0 \xe9}', "byte 10"),
    ],
)
def test_params_json_defects_are_named(tmp_path, data, needle):
    path = _write(tmp_path, "p.json", data)
    msg = _refusal(load_params, path)
    assert needle in msg, msg


def test_params_round_trip(tmp_path):
    path = _write(tmp_path, "p.json", json.dumps({"params": {"m": 2.5, "b": 12}}))
    p = load_params(path)
    assert (p.m, p.b) == (2.5, 12.0)


_CELLS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**30), 10**30).map(str),
    st.text(alphabet=',;#" \t\r\nabcnaei.-+0123456789\x00\u00e9', max_size=8),
)


@_fuzz()
@given(st.binary(max_size=400))
def test_random_bytes_only_raise_parameter_errors(tmp_path_factory, data):
    d = tmp_path_factory.mktemp("fuzz")
    for name, fn in (("f.csv", load_log), ("f.parquet", load_log), ("f.json", load_params)):
        path = _write(d, name, data)
        try:
            fn(path)
        except pneumri.ParameterError as exc:
            assert str(path) in str(exc) or "params." in str(exc)


@_fuzz()
@given(
    st.lists(st.lists(_CELLS, min_size=0, max_size=6), min_size=0, max_size=70),
    st.sampled_from(["t,u,x,p_v", "t,u,x,p_v,p_a", "t;u;x;p_v", "u,x,p_v", ""]),
)
def test_random_rows_only_raise_parameter_errors(tmp_path_factory, rows, header):
    d = tmp_path_factory.mktemp("rows")
    body = header + "\n" + "\n".join(",".join(r) for r in rows)
    path = _write(d, "rows.csv", body)
    try:
        log = load_log(path)
    except pneumri.ParameterError as exc:
        assert str(path) in str(exc)
    else:
        assert all(np.all(np.isfinite(v)) for v in log.values())


@_fuzz()
@given(
    st.recursive(
        st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=5),
        lambda kids: st.lists(kids, max_size=3) | st.dictionaries(st.text(max_size=4), kids),
        max_leaves=8,
    )
)
def test_random_json_only_raises_parameter_errors(tmp_path_factory, value):
    d = tmp_path_factory.mktemp("json")
    fields = list(pneumri.PlantParams().to_dict())
    for data in (value, {"params": value}, {fields[0]: value}):
        path = _write(d, "p.json", json.dumps(data))
        try:
            load_params(path)
        except pneumri.ParameterError:
            pass
