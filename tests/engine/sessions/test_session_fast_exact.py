"""The fast numpy reader and the exact per-line reader always reach the same verdict: the same
rows with the same line numbers, or the same error naming the same line."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from calib_engine.sessions import source
from calib_engine.support.errors import InputError
from calib_engine.sessions.names import SessionWarning
from calib_engine.sessions.reader import read_session


def put(tmp_path, data: bytes, name: str = "s.csv"):
    p = tmp_path / name
    p.write_bytes(data)
    return p


def _outcome(path, skip_bad_rows: bool, **knobs):
    """What reading ``path`` gives: ("rows", t, acc, problems) or ("error", message); ``knobs``
    are the reader's tuning parameters (chunk_bytes, line_by_line)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SessionWarning)
        try:
            table = source._read_table(path, delimiter=None, skip_rows=None, skip_bad_rows=skip_bad_rows, **knobs)
        except InputError as e:
            return ("error", str(e))
    body = table.body
    return ("rows", body.values.tobytes(), body.lines.tolist(), [(p.line, p.message) for p in table.skipped])


def _both(path, chunk_bytes: int):
    """The outcomes of the fast paths and of the per-line parser alone, in chunks of ``chunk_bytes``."""
    fast = [_outcome(path, s, chunk_bytes=chunk_bytes) for s in (False, True)]
    exact = [_outcome(path, s, chunk_bytes=chunk_bytes, line_by_line=True) for s in (False, True)]
    return fast, exact


ROWS = "".join(f"{i * 0.01:.2f},{0.01 * (i % 7):.3f},-0.02,1.0{i % 10}\n" for i in range(40))


def test_a_short_row_and_a_later_long_row_do_not_shift_the_rows_between(tmp_path):
    lines = ROWS.splitlines(keepends=True)
    lines[5] = "0.05,0.0,1.0\n"  # a field missing
    lines[9] = "0.09,0.0,-0.02,1.0,7\n"  # a field too many
    p = put(tmp_path, ("t,ax,ay,az\n" + "".join(lines)).encode())
    with pytest.raises(InputError, match=r"line 7: expected 4 numbers, got 3 .*\(and 1 more bad row"):
        read_session(p)
    fast, exact = _both(p, 1 << 21)
    assert fast == exact


def test_the_same_holds_with_trailing_delimiters(tmp_path):
    lines = [ln.replace("\n", ",\n") for ln in ROWS.splitlines(keepends=True)]
    lines[3] = "0.03,0.0,1.0,\n"
    lines[8] = "0.08,0.0,-0.02,1.0,5,\n"
    p = put(tmp_path, ("t,ax,ay,az\n" + "".join(lines)).encode())
    with pytest.raises(InputError, match=r"line 5: expected 4 numbers, got 3"):
        read_session(p)


def test_a_whitespace_file_with_a_short_and_a_long_row_names_the_short_one(tmp_path):
    lines = [ln.replace(",", " ") for ln in ROWS.splitlines(keepends=True)]
    lines[4] = "0.04 0.0 1.0\n"
    lines[20] = "0.20 0.0 -0.02 1.0 3\n"
    p = put(tmp_path, "".join(lines).encode())
    with pytest.raises(InputError, match=r"line 5: expected 4 numbers, got 3"):
        read_session(p)


def test_a_latin1_no_break_space_is_not_utf8_on_the_fast_path_either(tmp_path):
    lines = [ln.replace(",", " ") for ln in ROWS.splitlines(keepends=True)]
    data = "".join(lines).encode().replace(b"0.03 ", b"0.03\xa0", 1)
    with pytest.raises(InputError, match=r"line 4: not UTF-8"):
        read_session(put(tmp_path, data))


def test_utf8_labels_in_a_text_column_read_the_same_on_both_paths(tmp_path):
    rows = "".join(f"{'Ruhe ü' if i < 10 else 'Lage ß'},{i},0,0,1\n" for i in range(20))
    p = put(tmp_path, ("part,samples,acc_x,acc_y,acc_z\n" + rows).encode())
    rec = read_session(p, rate_hz=10)
    assert list(rec.columns["part"]) == ["Ruhe ü"] * 10 + ["Lage ß"] * 10
    fast, exact = _both(p, 1 << 21)
    assert fast == exact


# ---------------------------------------------------------------- property: any file, same verdict

_number = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64).map(repr),
    st.integers(-40000, 40000).map(str),
    st.decimals(-100, 100, places=4, allow_nan=False).map(str),
    st.sampled_from(["1e3", ".5", "5.", "+1", "-0", "nan", "inf", "-Infinity", "1_0", "0x10", "1.5.2", "--1",
                     "", "abc", '"2.5"', "'3'", "1,5", " 7 "]),
)
_junk_line = st.sampled_from(["", "   ", "# a comment", "#", "\t", "x", "1", b"\xff\xfe".decode("latin1"),
                              "\u00e9t\u00e9", "1\u00a02", "\x0c"])


@st.composite
def _files(draw):
    delim = draw(st.sampled_from([",", ";", "\t", " ", "  "]))
    ncols = draw(st.integers(3, 6))
    nrows = draw(st.integers(1, 30))
    header = draw(st.booleans())
    out = []
    if header:
        out.append(delim.join(["t", "ax", "ay", "az", "g1", "g2"][:ncols]))
    good = st.lists(st.floats(-20, 20, allow_nan=False).map(lambda v: f"{v:.6g}"), min_size=ncols,
                    max_size=ncols)  # fmt: skip
    for _ in range(nrows):
        kind = draw(st.integers(0, 11))
        fields = draw(good)
        if kind == 6:
            fields = draw(st.lists(_number, min_size=ncols - 1, max_size=ncols + 1))
        elif kind == 7:
            fields[draw(st.integers(0, ncols - 1))] = draw(_number)
        elif kind == 8:
            out.append(draw(_junk_line))
            continue
        elif kind == 9:
            fields = fields + [""]  # a trailing delimiter
        elif kind == 10:
            fields = fields[:-1]  # a field missing
        elif kind == 11:
            fields = fields + fields[:1]  # a field too many
        out.append(delim.join(fields))
    text = "\n".join(out) + draw(st.sampled_from(["\n", "", "\r\n"]))
    data = text.encode("latin1" if draw(st.integers(0, 5)) == 0 else "utf-8", errors="replace")
    return data, draw(st.sampled_from([64, 200, 1 << 21]))


@settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=_files())
def test_fast_and_exact_readers_agree_on_any_file(tmp_path, case):
    data, chunk = case
    p = put(tmp_path, data)
    fast, exact = _both(p, chunk)
    assert fast == exact
