"""The multi-threaded block parser of long files (calib_engine.sessions.arrow_csv, pyarrow) gives the exact
reader's numbers bit for bit, or hands the block back: the same rows, line numbers, errors,
warnings and SHA-256 as reading without it; its memory stays about the size of the output; and
short files never import it."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import warnings
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from calib_engine.sessions import arrow_csv as csv_fast, reader as session_io
from calib_engine.sessions import body
from calib_engine.sessions import writer
from calib_engine.support.errors import InputError
from calib_engine.sessions.names import SessionWarning
from calib_engine.sessions.reader import read_session
from tests.engine.sessions.test_session_fast_exact import _files, _outcome
from tests.engine.sessions.test_session_io import REAL

pytest.importorskip("pyarrow")

PROJECT = Path(__file__).resolve().parents[3]


@pytest.fixture
def arrow_blocks(monkeypatch):
    """The block parser on for files of any size, in small blocks; counts the blocks it took."""
    monkeypatch.setattr(csv_fast, "MIN_BODY_BYTES", 0)
    monkeypatch.setattr(csv_fast, "BLOCK_BYTES", 4096)
    taken = {"accepted": 0, "refused": 0}
    parse = csv_fast.ArrowBlocks.parse

    def counting(self, block, nlines):
        got = parse(self, block, nlines)
        taken["accepted" if got is not None else "refused"] += 1
        return got

    monkeypatch.setattr(csv_fast.ArrowBlocks, "parse", counting)
    return taken


def exact_outcome(path, skip_bad_rows: bool):
    """What the per-line parser alone gives (no block parser, no numpy fast path)."""
    return _outcome(path, skip_bad_rows, line_by_line=True)


def _rows(n: int, seed: int = 4, spell=repr) -> list[str]:
    rng = np.random.default_rng(seed)
    acc = rng.normal(0, 0.5, (n, 3)) + [0.01, -0.02, 1.0]
    temp = 25 + rng.normal(0, 0.1, n)
    return [f"{i / 1000!r},{spell(a)},{spell(b)},{spell(c)},{spell(tc)}\n"
            for i, (a, b, c), tc in zip(range(n), acc.tolist(), temp.tolist())]  # fmt: skip


HEADER = "# units: g\nt,ax,ay,az,temp\n"


def put(tmp_path, data: bytes, name: str = "s.csv") -> Path:
    p = tmp_path / name
    p.write_bytes(data)
    return p


def test_full_precision_numbers_read_bit_for_bit_as_the_exact_parser_reads_them(tmp_path, monkeypatch, arrow_blocks):
    spellings = [repr, lambda v: f"{v:.5f}", lambda v: f"{v:+.3e}", lambda v: f"{v:.25g}", lambda v: f"{v:.6E}"]
    lines = [ln for k, spell in enumerate(spellings) for ln in _rows(400, seed=k, spell=spell)]
    lines = [ln.replace("0.", ".", 1) if i % 7 == 0 else ln for i, ln in enumerate(lines)]  # ".5" as well as "0.5"
    p = put(tmp_path, (HEADER + "".join(lines)).encode())
    fast = _outcome(p, False)
    assert arrow_blocks["accepted"] >= 20 and arrow_blocks["refused"] == 0
    assert fast == exact_outcome(p, False)


def test_a_bom_and_crlf_line_ends_read_the_same_and_hash_the_raw_bytes(tmp_path, monkeypatch, arrow_blocks):
    data = ("\ufeff" + HEADER + "".join(_rows(3000))).replace("\n", "\r\n").encode()
    p = put(tmp_path, data)
    rec = read_session(p)
    assert arrow_blocks["accepted"] > 10
    assert rec.sha256 == hashlib.sha256(data).hexdigest()
    with monkeypatch.context() as m:
        m.setattr(csv_fast, "parser_for", lambda *a, **k: None)
        old = read_session(p)
    for a, b in ((rec.t, old.t), (rec.acc, old.acc), (rec.temp, old.temp)):
        assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("name, edit", [
    ("quoted fields", lambda ln: ",".join(f'"{f}"' for f in ln.rstrip("\n").split(",")) + "\n"),
    ("a trailing delimiter", lambda ln: ln.replace("\n", ",\n")),
    ("a blank line", lambda ln: ln + "\n"),
    ("a comment line", lambda ln: ln + "# moved the jig\n"),
    ("nan temperature", lambda ln: ln.rsplit(",", 1)[0] + ",nan\n"),
    ("an underscore in a number", lambda ln: ln.replace(",", ",1_0", 1)),
    ("a NaN payload", lambda ln: ln.rsplit(",", 1)[0] + ",nan(1)\n"),
    ("a non-ASCII digit", lambda ln: ln.replace("1", "\u0661", 1)),
    ("a latin-1 byte", lambda ln: ln.replace(",", "\xa0,", 1)),
    ("a field too many", lambda ln: ln.replace("\n", ",1\n")),
])  # fmt: skip
def test_lines_the_block_parser_is_unsure_of_get_the_exact_parsers_verdict(tmp_path, monkeypatch, arrow_blocks,
                                                                           name, edit):  # fmt: skip
    lines = _rows(3000)
    for i in (5, 1700, 2999):
        lines[i] = edit(lines[i])
    text = HEADER + "".join(lines)
    p = put(tmp_path, text.encode("latin-1" if "latin" in name else "utf-8"))
    for skip in (False, True):
        assert _outcome(p, skip) == exact_outcome(p, skip), name
    assert arrow_blocks["accepted"] > 10 and arrow_blocks["refused"] >= 1


def test_a_bad_row_deep_in_a_long_file_names_its_line_as_before(tmp_path, monkeypatch, arrow_blocks):
    lines = _rows(20000)
    lines[18765] = "18.765,0.01,oops,1.0,25\n"
    p = put(tmp_path, (HEADER + "".join(lines)).encode())
    with pytest.raises(InputError, match=r"line 18768: field 3 \('ay'\): 'oops' is not a number") as err:
        read_session(p)
    assert arrow_blocks["accepted"] > 100 and arrow_blocks["refused"] == 1
    with monkeypatch.context() as m:
        m.setattr(csv_fast, "parser_for", lambda *a, **k: None)
        with pytest.raises(InputError) as old:
            read_session(p)
    assert str(err.value) == str(old.value)


def test_an_unterminated_last_line_of_an_accelcal_session_is_still_skipped(tmp_path, arrow_blocks):
    text = "# format: accelcal.session\n" + HEADER + "".join(_rows(3000))
    p = put(tmp_path, text[:-3].encode())
    with pytest.warns(SessionWarning, match=r"line 3003: unterminated last line"):
        rec = read_session(p)
    assert len(rec) == 2999 and arrow_blocks["accepted"] > 10


def test_decimal_commas_in_a_semicolon_file_read_the_same(tmp_path, monkeypatch, arrow_blocks):
    lines = [ln.replace(",", ";").replace(".", ",") for ln in _rows(3000, spell=lambda v: f"{v:.6f}")]
    p = put(tmp_path, ("t;ax;ay;az;temp\n" + "".join(lines)).encode())
    assert _outcome(p, False) == exact_outcome(p, False)
    assert arrow_blocks["accepted"] > 10 and arrow_blocks["refused"] == 0


@settings(max_examples=100, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=_files())
def test_block_and_exact_readers_agree_on_any_file(tmp_path, monkeypatch, case):
    data, chunk = case
    p = put(tmp_path, data)
    with monkeypatch.context() as m:
        m.setattr(csv_fast, "MIN_BODY_BYTES", 0)
        m.setattr(csv_fast, "BLOCK_BYTES", 256)
        fast = [_outcome(p, s, chunk_bytes=chunk) for s in (False, True)]
    assert fast == [exact_outcome(p, s) for s in (False, True)]


# ---------------------------------------------------------------- single numbers

_SPELLING = st.text(alphabet="0123456789.+-eE_xinfatyINF \t", min_size=1, max_size=30)


def _arrow_value(text: str) -> float | None:
    got = csv_fast.ArrowBlocks(1, ",", False).parse(text.encode() + b"\n", 1)
    return None if got is None else float(got[0][0][0])


@settings(max_examples=400, deadline=None, derandomize=True)
@given(text=_SPELLING)
def test_a_spelling_the_block_parser_takes_is_one_python_reads_as_the_same_double(text):
    got = _arrow_value(text)
    if got is not None:
        assert np.float64(got).tobytes() == np.float64(float(text)).tobytes(), text


def test_decimal_strings_next_to_a_rounding_boundary_round_as_python_rounds_them():
    rng = np.random.default_rng(7)
    xs = np.concatenate([rng.normal(0, 1, 150), rng.normal(0, 1, 50) * 1e-300, rng.normal(0, 1, 50) * 1e300,
                         [5e-324, 2.2250738585072014e-308, 1.7976931348623157e308]])  # fmt: skip
    texts = []
    for x in xs.tolist():
        mid = (Decimal(x) + Decimal(float(np.nextafter(x, 0.0)))) / 2  # exactly halfway: ties to even
        texts += [repr(x), str(mid), str(mid.next_plus()), str(mid.next_minus()), f"{x:.17e}", f"{x:.40g}"]
    block = "\n".join(texts) + "\n"
    got = csv_fast.ArrowBlocks(1, ",", False).parse(block.encode(), len(texts))
    assert got is not None
    values = np.concatenate([g[0] for g in got])
    assert values.tobytes() == np.array([float(t) for t in texts]).tobytes()


# ---------------------------------------------------------------- when it is used, and what it costs

_PROBE = r"""
import json, sys
from calib_engine.sessions import arrow_csv as csv_fast, source
from calib_engine.sessions.reader import read_session
if sys.argv[2] != "default":
    csv_fast.MIN_BODY_BYTES, csv_fast.BLOCK_BYTES = 0, int(sys.argv[2])
    import pyarrow.csv  # its library pages, in the baseline
    csv_fast.ArrowBlocks(4, ",", False).parse(b"0,1,2,3\n", 1)
def hwm():
    return next(int(ln.split()[1]) * 1024 for ln in open("/proc/self/status") if ln.startswith("VmHWM:"))
before = hwm()
if sys.argv[3] == "session":
    rows = len(read_session(sys.argv[1], extra_columns=False))
else:  # the reading alone, keeping t and the acceleration as read_session does
    table = source._read_table(sys.argv[1], delimiter=None, skip_rows=None, skip_bad_rows=False,
                               plan=lambda lay: [(1, 2, 3), (0,)])
    rows = len(table.body)
print(json.dumps({"rows": rows, "before": before, "after": hwm(), "pyarrow": "pyarrow" in sys.modules}))
"""


def _probe(path: Path, block: str, what: str = "session") -> dict:
    proc = subprocess.run([sys.executable, "-c", _PROBE, str(path), block, what], cwd=PROJECT, capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_a_short_file_is_read_without_importing_pyarrow(tmp_path):
    p = put(tmp_path, (HEADER + "".join(_rows(2000))).encode())
    assert _probe(p, "default")["pyarrow"] is False


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="peak RSS read from /proc")
def test_peak_memory_grows_by_the_output_alone_32_bytes_a_row_not_twice_that(tmp_path):
    rows = 1_000_000
    t = np.arange(rows) / 1000.0
    acc = np.round(np.random.default_rng(1).normal(0, 0.004, (rows, 3)) + [0.01, -0.02, 1.0], 5)
    lines = writer._format_rows([t, *acc.T], "%r,%r,%r,%r\n").splitlines(keepends=True)
    short, long = (put(tmp_path, ("t,ax,ay,az\n" + "".join(lines[:n])).encode(), f"{n}.csv") for n in (rows // 5, rows))
    del lines
    got = [_probe(p, str(256 << 10), "table") for p in (short, long)]  # small blocks: a small constant besides
    assert all(g["pyarrow"] for g in got) and got[1]["rows"] == rows
    per_row = ((got[1]["after"] - got[1]["before"]) - (got[0]["after"] - got[0]["before"])) / (rows - rows // 5)
    assert per_row < 1.25 * 32, f"{per_row:.1f} bytes a row for 4 float64 columns"


def test_without_pyarrow_a_long_file_reads_the_same_with_numpy(tmp_path, monkeypatch):
    p = put(tmp_path, (HEADER + "".join(_rows(3000))).encode())
    monkeypatch.setattr(csv_fast, "MIN_BODY_BYTES", 0)
    with_arrow = _outcome(p, False)
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow raises ImportError
    assert csv_fast.parser_for(5, ",", False, 1 << 30) is None
    assert _outcome(p, False) == with_arrow


def test_whitespace_separated_and_short_files_are_left_to_numpy():
    assert csv_fast.parser_for(4, None, False, 1 << 30) is None
    assert csv_fast.parser_for(4, ",", False, csv_fast.MIN_BODY_BYTES - 1) is None
    assert isinstance(csv_fast.parser_for(4, ",", False, csv_fast.MIN_BODY_BYTES), csv_fast.ArrowBlocks)


def test_warnings_are_the_same_with_the_block_parser(tmp_path, monkeypatch, arrow_blocks):
    lines = _rows(3000)
    lines[1000] = lines[1000].replace(",", ",,", 1)
    p = put(tmp_path, (HEADER + "".join(lines)).encode() + b"\x00" * 10)
    with warnings.catch_warnings(record=True) as fast:
        warnings.simplefilter("always")
        read_session(p, skip_bad_rows=True)
    with monkeypatch.context() as m, warnings.catch_warnings(record=True) as old:
        warnings.simplefilter("always")
        m.setattr(csv_fast, "parser_for", lambda *a, **k: None)
        read_session(p, skip_bad_rows=True)
    assert [str(w.message) for w in fast] == [str(w.message) for w in old] and len(fast) == 2


@pytest.mark.realdata
@pytest.mark.parametrize("rel, opts", [r[:2] for r in REAL], ids=[r[0] for r in REAL])
def test_every_real_recording_reads_bit_for_bit_the_same_through_the_block_parser(realdata, monkeypatch, rel, opts):
    old = read_session(realdata / rel, **opts)
    monkeypatch.setattr(csv_fast, "MIN_BODY_BYTES", 0)
    monkeypatch.setattr(csv_fast, "BLOCK_BYTES", 16384)
    new = read_session(realdata / rel, **opts)
    assert new.t.tobytes() == old.t.tobytes() and new.acc.tobytes() == old.acc.tobytes()
    assert (new.temp is None and old.temp is None) or new.temp.tobytes() == old.temp.tobytes()
    assert new.columns.keys() == old.columns.keys()
    for name, values in old.columns.items():
        assert np.array_equal(new.columns[name], values, equal_nan=values.dtype.kind == "f")
    assert new.sha256 == old.sha256 and new.metadata == old.metadata and new.units == old.units


def test_a_zero_byte_deep_in_a_block_parsed_file_names_its_line(tmp_path, arrow_blocks):
    text = (HEADER + "".join(_rows(3000))).encode()
    at = text.index(b"\n2.5,") + 1
    p = put(tmp_path, text[:at] + b"\x00" + text[at:])
    line = text[:at].count(b"\n") + 1
    with pytest.raises(InputError, match=rf"line {line}: a zero byte"):
        read_session(p)


def test_cr_only_line_ends_read_the_same_through_the_block_parser(tmp_path, monkeypatch, arrow_blocks):
    p = put(tmp_path, (HEADER + "".join(_rows(3000))).replace("\n", "\r").encode())
    assert _outcome(p, False) == exact_outcome(p, False)
    assert arrow_blocks["accepted"] > 10


def test_reading_leaves_numpys_huge_page_setting_as_it_was(tmp_path):
    setting = body._set_madvise_hugepage
    if setting is None:
        pytest.skip("this numpy has no huge-page switch")
    p = put(tmp_path, (HEADER + "".join(_rows(100))).encode())
    for wanted in (True, False, True):
        setting(wanted)
        read_session(p)
        assert setting(wanted) is wanted


_THREADS = r"""
import os, sys
if sys.argv[1] == "accelcal":
    from calib_engine.support.blas_threads import use_one_blas_thread
    use_one_blas_thread()  # as the command line does: one thread for numpy's BLAS, none of arrow's limited
from calib_engine.sessions import arrow_csv as csv_fast
csv_fast.ArrowBlocks(4, ",", False)
import pyarrow
print(pyarrow.cpu_count(), os.cpu_count())
"""


@pytest.mark.parametrize("who", ["accelcal", "user"])
def test_arrow_parses_on_every_core_unless_the_user_limited_the_threads(who):
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                                                             "OMP_NUM_THREADS")}  # fmt: skip
    if who == "user":
        env["OMP_NUM_THREADS"] = "1"
    proc = subprocess.run([sys.executable, "-c", _THREADS, who], cwd=PROJECT, capture_output=True, text=True,
                          env=env, timeout=60)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    threads, cores = map(int, proc.stdout.split())
    assert threads == (cores if who == "accelcal" else 1)
