"""Long recordings are streamed: read in blocks of whole lines, keeping only the columns asked for,
with the same numbers, line numbers and SHA-256 as reading the file whole."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from calib_engine.support.errors import InputError
from calib_engine.sessions.names import SessionWarning
from calib_engine.sessions.reader import read_session
from tests.engine.sessions.test_session_io import REAL


def _rows(n: int, seed: int = 2) -> str:
    rng = np.random.default_rng(seed)
    acc = np.round(rng.normal(0, 0.004, (n, 3)) + [0.01, -0.02, 1.0], 5)
    gyr = np.round(rng.normal(0, 0.5, (n, 3)), 3)
    temp = np.round(25 + np.arange(n) * 1e-4, 4)
    return "".join(f"{i / 1000:.3f},{a[0]!r},{a[1]!r},{a[2]!r},{g[0]!r},{g[1]!r},{g[2]!r},{tc!r}\n"
                   for i, (a, g, tc) in enumerate(zip(acc.tolist(), gyr.tolist(), temp.tolist())))  # fmt: skip


HEADER = "# device: bench\n# units: g\nt,ax,ay,az,gx,gy,gz,temp\n"


TINY_BLOCKS = dict(chunk_bytes=300, head_bytes=500)
"""Blocks of a few hundred bytes, so a small file crosses many block and chunk boundaries."""


def test_reading_in_small_blocks_gives_the_same_recording_and_sha256(tmp_path):
    p = tmp_path / "s.csv"
    p.write_bytes(("\ufeff" + HEADER + _rows(3000)).replace("\n", "\r\n").encode())
    whole = read_session(p)
    streamed = read_session(p, **TINY_BLOCKS)
    np.testing.assert_array_equal(streamed.t, whole.t)
    np.testing.assert_array_equal(streamed.acc, whole.acc)
    np.testing.assert_array_equal(streamed.temp, whole.temp)
    np.testing.assert_array_equal(streamed.columns["gz"], whole.columns["gz"])
    assert streamed.sha256 == whole.sha256 == hashlib.sha256(p.read_bytes()).hexdigest()


def test_a_bad_row_deep_in_a_streamed_file_names_its_line(tmp_path):
    lines = (HEADER + _rows(3000)).splitlines(keepends=True)
    lines[2500] = "2.497,0.01,oops,1.0,0,0,0,25\n"
    p = tmp_path / "s.csv"
    p.write_text("".join(lines))
    with pytest.raises(InputError, match=r"line 2501: field 3 \('ay'\): 'oops' is not a number"):
        read_session(p, **TINY_BLOCKS)


def test_a_zero_byte_deep_in_a_streamed_file_names_its_line(tmp_path):
    text = (HEADER + _rows(3000)).encode()
    at = text.index(b"\n2.000,") + 1
    p = tmp_path / "s.csv"
    p.write_bytes(text[:at] + b"\x00" + text[at:])
    line = text[:at].count(b"\n") + 1
    with pytest.raises(InputError, match=rf"line {line}: a zero byte"):
        read_session(p, **TINY_BLOCKS)


def test_zero_bytes_at_the_end_of_a_streamed_file_are_dropped(tmp_path):
    p = tmp_path / "s.csv"
    p.write_bytes((HEADER + _rows(3000)).encode() + b"\x00" * 700)
    with pytest.warns(SessionWarning, match="700 zero byte"):
        rec = read_session(p, **TINY_BLOCKS)
    assert len(rec) == 3000


def test_extra_columns_false_keeps_time_acceleration_and_temperature_only(tmp_path):
    p = tmp_path / "s.csv"
    p.write_text(HEADER + _rows(2000))
    full, lean = read_session(p), read_session(p, extra_columns=False)
    assert set(full.columns) == {"gx", "gy", "gz"} and lean.columns == {}
    np.testing.assert_array_equal(lean.t, full.t)
    np.testing.assert_array_equal(lean.acc, full.acc)
    np.testing.assert_array_equal(lean.temp, full.temp)
    assert lean.acc.flags["C_CONTIGUOUS"] and lean.t.flags["C_CONTIGUOUS"]


@pytest.mark.realdata
@pytest.mark.parametrize("rel, opts", [r[:2] for r in REAL], ids=[r[0] for r in REAL])
def test_every_real_recording_streams_to_the_same_numbers_in_small_blocks(realdata, rel, opts):
    whole = read_session(realdata / rel, **opts)
    lean = read_session(realdata / rel, extra_columns=False, chunk_bytes=4096, head_bytes=8192, **opts)
    np.testing.assert_array_equal(lean.t, whole.t)
    np.testing.assert_array_equal(lean.acc, whole.acc)
    assert (lean.temp is None) == (whole.temp is None)
    assert lean.sha256 == whole.sha256 and lean.units == whole.units
