"""Benchmark of session-file I/O: load times, the streaming writer's CPU cost, peak memory.

``accelcal bench session_io [--rows N] [--repeat R] [--realdata DIR]`` (or
``python -m calib_engine.bench_session_io``) prints one table row per measurement:

- read imu_tk/xsens_acc.mat (51,175 rows, whitespace, counts) when the real data are present;
- write_session and read_session of a synthetic 1-hour, 1 kHz session (3.6 M rows by default);
- SessionWriter: CPU seconds spent in write() per second of 1 kHz data, in 50-sample batches.

Targets (issue 2 / the session-I/O brief): the 1-hour file loads in a few seconds; recording at
1 kHz costs well under 1 % of a core. Wall times are the best of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from .recording import Recording
from .session_io import SessionWriter, read_session, write_session

_DEFAULT_REALDATA = Path(__file__).resolve().parents[2] / "shared" / "realdata"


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


def _synthetic(rows: int, seed: int = 1) -> Recording:
    rng = np.random.default_rng(seed)
    t = np.round(np.arange(rows) / 1000.0, 3)
    acc = np.round(rng.normal(0.0, 0.004, (rows, 3)) + [0.01, -0.02, 1.0], 5)  # a 5-digit sensor
    return Recording(t=t, acc=acc, units="g", metadata={"device": "synthetic", "rate_hz": "1000"})


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="accelcal bench session_io", description=__doc__.split("\n")[0])
    ap.add_argument("--rows", type=int, default=3_600_000, help="rows of the synthetic session (1 h at 1 kHz)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--realdata", type=Path, default=_DEFAULT_REALDATA)
    args = ap.parse_args(argv)

    results: list[tuple[str, str, str, str]] = []
    xsens = args.realdata / "imu_tk" / "xsens_acc.mat"
    if xsens.is_file():
        wall, cpu, rec = _best(lambda: read_session(xsens, units="counts"), max(args.repeat, 5))
        results.append(("read xsens_acc.mat", f"{len(rec):,} rows", f"{wall * 1e3:.1f} ms", f"{cpu * 1e3:.1f} ms"))
    else:
        results.append(("read xsens_acc.mat", "absent", "-", "-"))

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "synthetic.csv"
        rec = _synthetic(args.rows)
        wall, cpu, _ = _best(lambda: write_session(path, rec), 1)
        size = path.stat().st_size / 1e6
        results.append(("write_session synthetic", f"{args.rows:,} rows, {size:.0f} MB", f"{wall:.2f} s",
                        f"{cpu:.2f} s"))  # fmt: skip
        del rec
        wall, cpu, back = _best(lambda: read_session(path), args.repeat)
        rate = args.rows / wall / 1e6
        results.append(("read_session synthetic", f"{len(back):,} rows, {rate:.2f} M rows/s", f"{wall:.2f} s",
                        f"{cpu:.2f} s"))  # fmt: skip
        del back

        live = Path(tmp) / "live.csv"
        seconds, batch = 60, 50
        gen = _synthetic(seconds * 1000, seed=2)
        spent = 0.0
        with SessionWriter(live, {"device": "bench", "units": "g"}, fsync=False) as w:
            for a in range(0, len(gen), batch):
                c0 = time.process_time()
                w.write(gen.t[a : a + batch], gen.acc[a : a + batch])
                spent += time.process_time() - c0
        results.append(("SessionWriter.write 1 kHz", f"{seconds} s of data, batches of {batch}",
                        f"{spent / seconds * 100:.3f} % of a core", f"{spent * 1e3:.0f} ms total"))  # fmt: skip

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # kB on Linux
    widths = [max(len(r[i]) for r in results + [("case", "size", "wall (best)", "CPU")]) for i in range(4)]
    head = ("case", "size", "wall (best)", "CPU")
    print("  ".join(h.ljust(w) for h, w in zip(head, widths)))
    print("  ".join("-" * w for w in widths))
    for r in results:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths)))
    print(f"peak RSS of this process: {peak:.0f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
