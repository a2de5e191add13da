"""Benchmark of session-file I/O: read speed, the cost of the fast reader's agreement checks,
the streaming writer's CPU cost, and the memory of long recordings.

``accelcal bench session_io [--rows N] [--repeat R] [--realdata DIR] [--long]`` (or
``python -m app.bench.session_io``) prints one table row per measurement:

- read imu_tk/xsens_acc.mat (51,175 rows, whitespace, counts) when the real data are present;
- write_session and read_session of a synthetic 1-hour, 1 kHz session (3.6 M rows by default):
  the fast path (numpy's loadtxt), in rows/s of wall and of CPU time;
- the fast path on one chunk (1 MiB) against numpy's loadtxt alone: what its agreement checks
  (ASCII only, strict field counts; issue 11: at most 10 %) cost, and the files it used to
  parse with np.fromstring (a trailing delimiter on every line, every field quoted), now loadtxt
  too after removing what the line parser strips;
- SessionWriter: CPU seconds spent in write() per second of 1 kHz data, in 50-sample batches;
- with ``--long``: reading 1 h and 10 h at 1 kHz with ``extra_columns=False`` (what calibrate
  does), each in a fresh process: peak RSS (and the tracemalloc peak for 1 h, which does not see
  pyarrow's own allocations), rows/s (issue 10: 10 h below 1.2 GB, >= 2.5 M rows/s, memory linear
  in the length), and read + detect + solve of a simulated 1 h, 1 kHz calibration session (goal:
  under 2.5 s); then the peak memory of read + detect + solve against length (30 min, 2 h, 10 h
  at 1 kHz: issue 24 asks for a few hundred MB at any length) with the samples on disk (what
  ``calibrate FILE`` does for long files) and in memory, and whether both give the same JSON
  (``--memory-only`` prints just those rows, ``--lengths 0.5,2`` picks the lengths); Each with numpy's parser (the default install), and again with pyarrow's
  multi-threaded one (csv_fast) where the optional ``accelcal[fast-csv]`` is installed: faster,
  for about 50 MB more resident memory (its libraries); its bytes a row are counted above a
  process that imported it.

Wall times are the best of ``--repeat`` runs. On a shared machine wall time drifts with the
load; CPU time (all threads of the process) drifts less and is printed beside it.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from calib_engine.sessions import arrow_csv as csv_fast
from calib_engine.sessions.recording import Recording
from calib_engine.sessions.writer import SessionWriter, write_session
from calib_engine.sessions.reader import read_session

_DEFAULT_REALDATA = Path(__file__).resolve().parents[3] / "shared" / "realdata"


def _best(fn, repeat: int) -> tuple[float, float, object]:
    """(best wall s, CPU s of that run, result) over ``repeat`` calls."""
    best = (float("inf"), 0.0, None)
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        w, c = time.perf_counter() - w0, time.process_time() - c0
        if w < best[0]:
            best = (w, c, out)
    return best


def synthetic_recording(rows: int, seed: int = 1, start: int = 0) -> Recording:
    """``rows`` samples at 1 kHz of a still 5-digit sensor (times from row ``start``): the body the parsers race on."""
    rng = np.random.default_rng(seed)
    t = np.round(np.arange(start, start + rows) / 1000.0, 3)
    acc = np.round(rng.normal(0.0, 0.004, (rows, 3)) + [0.01, -0.02, 1.0], 5)  # a 5-digit sensor
    return Recording(t=t, acc=acc, units="g", metadata={"device": "synthetic", "rate_hz": "1000"})


def _write_long(path: Path, rows: int, block: int = 1_000_000) -> None:
    """A long 1 kHz session written block by block (the writer never holds it whole)."""
    with SessionWriter(path, {"device": "synthetic", "units": "g", "rate_hz": "1000"}, fsync=False,
                       overwrite=True) as w:  # fmt: skip
        for a in range(0, rows, block):
            part = synthetic_recording(min(block, rows - a), seed=a // block + 1, start=a)
            w.write(part.t, part.acc)
            w.flush()


def _body_start(path: Path) -> int:
    """Byte offset of the first data row of a session file written by SessionWriter."""
    with open(path, "rb") as f:
        head = f.read(1 << 16)
    at = head.index(b"\nt,") + 1
    return head.index(b"\n", at) + 1


def parser_rows(path: Path, repeat: int) -> list[tuple[str, str, str, str]]:
    """The same comma-separated body read by each candidate parser, as values (n, 4) float64:
    numpy's loadtxt, pandas' read_csv (its C engine, and its pyarrow engine), pyarrow's read_csv
    (whole buffer, threads) and its streaming open_csv (record batches), against read_session
    itself (``extra_columns=False``, what calibrate does). Every candidate must give the very
    numbers read_session gives (checked here), so the table compares like with like."""
    import importlib.util

    start = _body_start(path)
    ref = read_session(path, extra_columns=False)
    want = np.column_stack([ref.t, ref.acc])
    del ref
    rows = len(want)

    def body() -> io.BytesIO:
        with open(path, "rb") as f:
            f.seek(start)
            return io.BytesIO(f.read())

    def numpy_loadtxt():
        return np.loadtxt(body(), delimiter=",", comments=None, ndmin=2)

    cases = [("numpy loadtxt", numpy_loadtxt)]
    if importlib.util.find_spec("pandas") is not None:
        import pandas as pd

        cases.append(("pandas read_csv (C engine)",
                      lambda: pd.read_csv(body(), header=None, dtype=np.float64).to_numpy()))
        if importlib.util.find_spec("pyarrow") is not None:
            cases.append(("pandas read_csv (pyarrow engine)",
                          lambda: pd.read_csv(body(), header=None, dtype=np.float64, engine="pyarrow").to_numpy()))
    if importlib.util.find_spec("pyarrow") is not None:
        import pyarrow as pa
        import pyarrow.csv as pacsv

        names = ["t", "ax", "ay", "az"]
        read_opts = pacsv.ReadOptions(column_names=names, block_size=1 << 20)
        convert = pacsv.ConvertOptions(column_types={n: pa.float64() for n in names})

        def arrow_whole():
            t = pacsv.read_csv(pa.py_buffer(body().getbuffer()), read_options=read_opts, convert_options=convert)
            return np.column_stack([t.column(n).to_numpy() for n in names])

        def arrow_stream():
            reader = pacsv.open_csv(pa.py_buffer(body().getbuffer()), read_options=read_opts, convert_options=convert)
            return np.concatenate([np.column_stack([b.column(j).to_numpy() for j in range(4)]) for b in reader])

        cases += [("pyarrow read_csv (threads)", arrow_whole), ("pyarrow open_csv (streaming)", arrow_stream)]
    cases.append(("read_session (extra_columns=False)",
                  lambda: (lambda r: np.column_stack([r.t, r.acc]))(read_session(path, extra_columns=False))))
    out = []
    for name, fn in cases:
        wall, cpu, got = _best(fn, repeat)
        same = np.array_equal(np.asarray(got, np.float64), want)
        out.append((f"parse 1 kHz body: {name}", f"{rows:,} rows", f"{wall:.2f} s wall, {cpu:.2f} s CPU",
                    f"{rows / wall / 1e6:.2f} M rows/s wall, {rows / cpu / 1e6:.2f} CPU"
                    + ("" if same else "; DIFFERENT NUMBERS")))  # fmt: skip
        del got
    return out


def _agreement_cost(path: Path) -> list[tuple[str, str, str, str]]:
    """What the agreement checks cost per chunk, against the parse they guard."""
    from calib_engine.sessions import reader as sio
    from calib_engine.sessions import body

    data = path.read_bytes()[: 4 * body._CHUNK_BYTES]
    start = data.index(b"\nt,") + 1
    start = data.index(b"\n", start) + 1
    chunk = data[start : data.rfind(b"\n", 0, start + body._CHUNK_BYTES) + 1]
    nlines = chunk.count(b"\n")
    trailing = chunk.replace(b"\n", b",\n")  # the fallback: a trailing delimiter on every line
    quoted = b'"' + chunk.replace(b",", b'","').replace(b"\n", b'"\n"')[:-1]  # every field quoted
    reps = 5

    def per_call(fn) -> float:
        """Best CPU time of one call (CPU, not wall: the comparison must survive a loaded machine)."""
        best = float("inf")
        for _ in range(5):
            c0 = time.process_time()
            for _ in range(reps):
                fn()
            best = min(best, (time.process_time() - c0) / reps)
        return best

    loadtxt = fast = float("inf")
    for _ in range(4):  # alternated, so a burst of load on a shared machine hits both alike
        loadtxt = min(loadtxt, per_call(lambda: np.loadtxt(io.BytesIO(chunk), delimiter=",", comments=None, ndmin=2)))
        fast = min(fast, per_call(lambda: body._fast_chunk(chunk, 4, nlines, ",", False)))
    ascii_check = per_call(chunk.isascii)
    fallback = per_call(lambda: body._fast_chunk(trailing, 4, nlines, ",", False))
    unquoted = per_call(lambda: body._fast_chunk(quoted, 4, nlines, ",", False))
    for variant in (chunk, trailing, quoted):
        assert body._fast_chunk(variant, 4, nlines, ",", False) is not None
    rows = f"{nlines:,} rows, {len(chunk) / 2**20:.1f} MiB"
    rows += " (CPU)"
    return [
        ("numpy loadtxt alone", rows, f"{loadtxt * 1e3:.1f} ms", f"{nlines / loadtxt / 1e6:.2f} M rows/s"),
        ("fast path (with its checks)", rows, f"{fast * 1e3:.1f} ms",
         f"{nlines / fast / 1e6:.2f} M rows/s; checks {max(fast - loadtxt, 0) / loadtxt * 100:.1f} % "
         f"(ASCII {ascii_check / loadtxt * 100:.2f} %)"),
        ("fast path, trailing ','", rows, f"{fallback * 1e3:.1f} ms", f"{nlines / fallback / 1e6:.2f} M rows/s"),
        ('fast path, every field "quoted"', rows, f"{unquoted * 1e3:.1f} ms", f"{nlines / unquoted / 1e6:.2f} M rows/s"),
    ]  # fmt: skip


_CHILD = r"""
import json, sys, time, tracemalloc
mode, path, parser = sys.argv[1], sys.argv[2], sys.argv[3]
if parser == "numpy":
    sys.modules["pyarrow"] = None  # as where the optional pyarrow is not installed
from calib_engine.support.blas_threads import use_one_blas_thread
use_one_blas_thread()  # as `accelcal calibrate` starts
from calib_engine.sessions.reader import read_session, read_session_streamed
from calib_engine.sessions.spill import Spill
if mode == "trace":
    tracemalloc.start()
spill = Spill()
w0, c0 = time.perf_counter(), time.process_time()
rec = read_session_streamed(path, spill) if mode == "stream" else read_session(path, extra_columns=False)
w1, c1 = time.perf_counter(), time.process_time()
out = {"rows": len(rec), "wall": w1 - w0, "cpu": c1 - c0, "kind": type(rec).__name__}
if mode == "trace":
    out["trace_peak"] = tracemalloc.get_traced_memory()[1]
if mode in ("solve", "stream"):
    import hashlib
    from calib_engine.pipeline import calibrate_recording
    cal = calibrate_recording(rec)
    out.update(solve_wall=time.perf_counter() - w1, solve_cpu=time.process_time() - c1, rests=len(cal.poses))
    d = cal.to_dict()
    d.pop("created", None)
    d["solver"].pop("seconds", None)  # the only numbers that differ between two runs
    out["digest"] = hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:12]
spill.close()
out["parser"] = "pyarrow blocks" if sys.modules.get("pyarrow") is not None else "numpy"
# VmHWM: this process's own peak (ru_maxrss would include the parent's, inherited at fork)
out["rss"] = next(int(ln.split()[1]) * 1024 for ln in open("/proc/self/status") if ln.startswith("VmHWM:"))
print(json.dumps(out))
"""


def _child_env() -> dict:
    """The children's environment: the user's, without the thread limits this process set for
    itself (each child sets them again as the command line does), this source tree on the path."""
    from calib_engine.support.blas_threads import user_environment

    env = user_environment()
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[2])  # the project root: this tree, not an installed one
    return env


def measure_in_child(mode: str, path: Path, parser: str) -> dict:
    """Read, or calibrate (``mode``), ``path`` with ``parser`` in a fresh process: its peak memory and times."""
    env = _child_env()
    proc = subprocess.run([sys.executable, "-c", _CHILD, mode, str(path), parser], capture_output=True, text=True,
                          env=env, check=True)  # fmt: skip
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _baseline_rss(with_pyarrow: bool = False) -> int:
    """Peak RSS of a process that only imported the reader (and pyarrow, which long files are parsed
    with: about 50 MB of its library pages): what the rows below include."""
    env = _child_env()
    code = ("from calib_engine.support.blas_threads import use_one_blas_thread; use_one_blas_thread(); "
            "import calib_engine.sessions.reader" + ("; import pyarrow.csv" if with_pyarrow else "") +
            "; print(next(int(ln.split()[1]) * 1024 for ln in open('/proc/self/status') if ln.startswith('VmHWM:')))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    return int(proc.stdout) if proc.returncode == 0 else 0


def _parsers() -> list[str]:
    """The parsers a long file can be read with here: numpy's always, pyarrow's where the
    optional ``accelcal[fast-csv]`` is installed."""
    import importlib.util

    return ["numpy"] + (["pyarrow blocks"] if importlib.util.find_spec("pyarrow") is not None else [])


# issue 24: calibrating 10 h at 1 kHz should need a few hundred MB at most, whatever the length
CALIBRATE_MEMORY_TARGET = 400e6
CALIBRATE_LENGTHS_H = (0.5, 2.0, 10.0)


def _long_rows(tmp: Path, lengths_h=CALIBRATE_LENGTHS_H) -> list[tuple[str, str, str, str]]:
    out = []
    parsers = _parsers()
    bases = {"numpy": _baseline_rss()}
    if "pyarrow blocks" in parsers:
        bases["pyarrow blocks"] = _baseline_rss(with_pyarrow=True)
    out.append(("process with the reader imported", "-", "-", f"peak RSS {bases['numpy'] / 1e6:.0f} MB"
                + (f"; with pyarrow {bases['pyarrow blocks'] / 1e6:.0f} MB" if len(parsers) > 1 else "")))  # fmt: skip
    for hours in (1, 10):
        path = tmp / f"long_{hours}h.csv"
        rows = hours * 3_600_000
        _write_long(path, rows)
        size = path.stat().st_size
        for parser in parsers:
            r = measure_in_child("rss", path, parser)
            assert r["parser"] == parser, r
            tr = measure_in_child("trace", path, parser) if hours == 1 else None  # tracemalloc slows loadtxt ~10x: 1 h only
            per = (r["rss"] - bases[parser]) / rows
            traced = f", tracemalloc {tr['trace_peak'] / 1e9:.3f} GB" if tr else ""
            out.append((f"read {hours} h at 1 kHz (extra_columns=False, {parser})", f"{rows:,} rows, {size / 1e9:.2f} GB file",
                        f"{r['wall']:.2f} s wall, {r['cpu']:.2f} s CPU",
                        f"{rows / r['wall'] / 1e6:.2f} M rows/s wall, {rows / r['cpu'] / 1e6:.2f} CPU; peak RSS "
                        f"{r['rss'] / 1e9:.3f} GB ({per:.1f} B/row above the import){traced}"))  # fmt: skip
        path.unlink()
    out.extend(calibrate_memory_rows(tmp, parsers, lengths_h))
    from calib_engine.sim.simulate import simulate_recording

    rec, _ = simulate_recording(rate_hz=1000, duration_s=3600, rest_s=(3, 6), motion_s=(1, 3), seed=3)
    path = tmp / "calibration_1h.csv"
    write_session(path, rec, precision=6)
    del rec
    for parser in parsers:
        r = measure_in_child("solve", path, parser)
        total_w, total_c = r["wall"] + r["solve_wall"], r["cpu"] + r["solve_cpu"]
        out.append((f"read + detect + solve 1 h at 1 kHz ({parser})", f"{r['rows']:,} rows, {r['rests']} rests",
                    f"{total_w:.2f} s wall, {total_c:.2f} s CPU",
                    f"read {r['wall']:.2f} s + detect/solve {r['solve_wall']:.2f} s wall (goal: under 2.5 s)"))  # fmt: skip
    return out


def _write_calibration_session(path: Path, hours: float, base_s: float = 1800.0) -> int:
    """A simulated 1 kHz calibration session of ``hours``: one 30-minute tour (rests of 3-6 s,
    moves of 1-3 s) written again and again, time shifted, block by block; returns its rows."""
    from calib_engine.sim.simulate import simulate_recording

    rec, _ = simulate_recording(rate_hz=1000, duration_s=base_s, rest_s=(3, 6), motion_s=(1, 3), seed=3)
    span = float(rec.t[-1] - rec.t[0]) + 1e-3
    times = max(int(round(hours * 3600 / base_s)), 1)
    columns = ("t", "ax", "ay", "az") + (("temp",) if rec.temp is not None else ())
    with SessionWriter(path, {"device": "synthetic", "units": "g", "rate_hz": "1000"}, columns=columns,
                       precision=6, fsync=False, overwrite=True) as w:  # fmt: skip
        for k in range(times):
            for a in range(0, len(rec), 500_000):
                b = min(a + 500_000, len(rec))
                w.write(np.round(rec.t[a:b] + k * span, 6), rec.acc[a:b],
                        None if rec.temp is None else rec.temp[a:b])
            w.flush()
    return times * len(rec)


def calibrate_memory_rows(tmp: Path, parsers: list[str], lengths_h=CALIBRATE_LENGTHS_H,
                          tour_s: float = 1800.0) -> list[tuple[str, str, str, str]]:
    """Peak resident memory of read + detect + solve (``calibrate_recording``, each in a fresh
    process) against the recording's length (``lengths_h`` hours at 1 kHz), beside the issue's
    bound, for both paths: the samples kept on disk (``read_session_streamed``: what
    ``calibrate FILE`` does from STREAM_MIN_BYTES up) and in memory (``read_session``, what it does
    below); bytes a sample above a process that only imported the reader; and whether the two
    calibrations are the same, every number of their JSON (a digest of it). ``tour_s``: the
    length of the simulated tour the sessions repeat."""
    out = []
    base = {p: _baseline_rss(with_pyarrow=p != "numpy") for p in parsers}
    parser = parsers[-1]  # what calibrate uses here
    for hours in lengths_h:
        path = tmp / f"calibration_{hours:g}h.csv"
        rows = _write_calibration_session(path, hours, tour_s)
        runs = {mode: measure_in_child(mode, path, parser) for mode in ("stream", "solve")}
        same = "identical" if runs["stream"]["digest"] == runs["solve"]["digest"] else "DIFFERENT"
        for mode, r in runs.items():
            how = "in memory" if r["kind"] != "StreamedRecording" else "on disk"  # (a file only memory reads)
            per = (r["rss"] - base[parser]) / rows
            met = "yes" if r["rss"] <= CALIBRATE_MEMORY_TARGET else "NO"
            out.append((f"calibrate {hours:g} h at 1 kHz, samples {how} ({parser})",
                        f"{rows:,} rows, {r['rests']} rests",
                        f"{r['wall'] + r['solve_wall']:.1f} s wall, {r['cpu'] + r['solve_cpu']:.1f} s CPU",
                        f"peak RSS {r['rss'] / 1e6:.0f} MB ({(r['rss'] - base[parser]) / 1e6:.0f} MB, {per:.1f} B/sample "
                        f"above the import; bound "
                        f"{CALIBRATE_MEMORY_TARGET / 1e6:.0f} MB at any length: {met}); JSON {same} "
                        f"({r['digest']})"))  # fmt: skip
        path.unlink()
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="accelcal bench session_io", description=__doc__.split("\n")[0])
    ap.add_argument("--rows", type=int, default=3_600_000, help="rows of the synthetic session (1 h at 1 kHz)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--realdata", type=Path, default=_DEFAULT_REALDATA)
    ap.add_argument("--long", action="store_true", help="also 1 h and 10 h long-recording rows (writes ~1.4 GB)")
    ap.add_argument("--memory-only", action="store_true",
                    help="only the peak memory of calibrate against length, both paths (what --long ends with)")
    ap.add_argument("--lengths", type=lambda v: tuple(float(h) for h in v.split(",")), default=CALIBRATE_LENGTHS_H,
                    help="hours of the calibrate-memory rows (default: 0.5,2,10)")
    args = ap.parse_args(argv)
    if args.memory_only:
        with tempfile.TemporaryDirectory() as tmp:
            _print_table(calibrate_memory_rows(Path(tmp), _parsers(), args.lengths))
        return 0

    results: list[tuple[str, str, str, str]] = []
    xsens = args.realdata / "imu_tk" / "xsens_acc.mat"
    if xsens.is_file():
        wall, cpu, rec = _best(lambda: read_session(xsens, units="counts"), max(args.repeat, 5))
        results.append(("read xsens_acc.mat", f"{len(rec):,} rows", f"{wall * 1e3:.1f} ms", f"{cpu * 1e3:.1f} ms CPU"))
    else:
        results.append(("read xsens_acc.mat", "absent", "-", "-"))

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "synthetic.csv"
        rec = synthetic_recording(args.rows)
        wall, cpu, _ = _best(lambda: write_session(path, rec), 1)
        size = path.stat().st_size / 1e6
        results.append(("write_session synthetic", f"{args.rows:,} rows, {size:.0f} MB", f"{wall:.2f} s",
                        f"{cpu:.2f} s CPU"))  # fmt: skip
        del rec
        wall, cpu, back = _best(lambda: read_session(path), args.repeat)
        parser = _parsers()[-1] if path.stat().st_size >= csv_fast.MIN_BODY_BYTES else "numpy"  # as parser_for picks
        results.append((f"read_session synthetic ({parser})", f"{len(back):,} rows", f"{wall:.2f} s, {args.rows / wall / 1e6:.2f} "
                        f"M rows/s", f"{cpu:.2f} s CPU, {args.rows / cpu / 1e6:.2f} M rows/s"))  # fmt: skip
        del back
        results.extend(parser_rows(path, args.repeat))
        results.extend(_agreement_cost(path))

        live = Path(tmp) / "live.csv"
        seconds, batch = 60, 50
        gen = synthetic_recording(seconds * 1000, seed=2)
        spent = 0.0
        with SessionWriter(live, {"device": "bench", "units": "g"}, fsync=False) as w:
            for a in range(0, len(gen), batch):
                c0 = time.process_time()
                w.write(gen.t[a : a + batch], gen.acc[a : a + batch])
                spent += time.process_time() - c0
        results.append(("SessionWriter.write 1 kHz", f"{seconds} s of data, batches of {batch}",
                        f"{spent / seconds * 100:.3f} % of a core", f"{spent * 1e3:.0f} ms total"))  # fmt: skip
        if args.long:
            results.extend(_long_rows(Path(tmp), args.lengths))
    _print_table(results)
    return 0


def _print_table(results: list[tuple[str, str, str, str]]) -> None:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # kB on Linux
    head = ("case", "size", "time (best)", "rate / CPU / memory")
    widths = [max(len(r[i]) for r in results + [head]) for i in range(4)]
    print("  ".join(h.ljust(w) for h, w in zip(head, widths)))
    print("  ".join("-" * w for w in widths))
    for r in results:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths)))
    print(f"peak RSS of this process: {peak:.0f} MB; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")


if __name__ == "__main__":
    raise SystemExit(main())
