"""Benchmark: batch throughput (recordings per minute) for 10-minute 100 Hz recordings.

Simulated boards (``simulate.simulate_recording``, a well-spread tour cycled for the whole
duration) are written as session files, then calibrated by ``batch.run_batch`` with 1 and 2
worker processes; each run does everything a production batch does (read the file, detect the
rests, solve, gates, JSON + C header + HTML report, summary). One recording is also timed stage by
stage in this process. Run: ``accelcal bench batch [--recordings 24] [--minutes 10] [--rate 100]
[--jobs 1,2]``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path


def _make_sessions(folder: Path, n: int, minutes: float, rate: float) -> list[str]:
    from calib_engine.sessions.writer import write_session
    from calib_engine.sim.simulate import simulate_recording

    paths = []
    for i in range(n):
        rec, _ = simulate_recording(seed=100 + i, rate_hz=rate, duration_s=60.0 * minutes, units="counts")
        rec.metadata["device"] = f"bench-board-{i:03d}"
        paths.append(str(write_session(folder / f"board{i:03d}.csv", rec)))
    return paths


def _stages(path: str) -> list[tuple[str, float]]:
    from calib_engine.exporters import render
    from calib_engine.pipeline import CalibrateOptions, calibrate_recording
    from calib_engine.production.report import device_report
    from calib_engine.sessions.reader import read_session

    t0 = time.perf_counter()
    rec = read_session(path)
    t1 = time.perf_counter()
    cal = calibrate_recording(rec, CalibrateOptions())
    t2 = time.perf_counter()
    render(cal, "header")
    cal.to_json()
    device_report(cal)
    t3 = time.perf_counter()
    return [("read session file", t1 - t0), ("detect + solve + gates", t2 - t1), ("JSON + header + report", t3 - t2)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="accelcal bench batch", description=__doc__.split("\n\n")[0])
    ap.add_argument("--recordings", type=int, default=24, help="enough that pool start-up does not dominate")
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--jobs", default="1,2", help="worker counts to compare, e.g. 1,2")
    args = ap.parse_args(argv)
    from calib_engine.production.batch import BatchJob, run_batch

    jobs_list = [int(x) for x in args.jobs.split(",") if x.strip()]
    with tempfile.TemporaryDirectory(prefix="accelcal-bench-batch-") as tmp:
        folder = Path(tmp)
        t0 = time.perf_counter()
        paths = _make_sessions(folder / "in", args.recordings, args.minutes, args.rate)
        t_make = time.perf_counter() - t0
        size_mb = sum(os.path.getsize(p) for p in paths) / len(paths) / 1e6
        n_samples = int(args.minutes * 60 * args.rate)
        print(f"{args.recordings} recordings of {args.minutes:g} min at {args.rate:g} Hz ({n_samples} samples, "
              f"{size_mb:.1f} MB each), simulated and written in {t_make:.1f} s; {os.cpu_count()} CPUs")
        print()
        print(f"{'stage (one recording, in process)':36s} {'seconds':>8s}")
        for name, sec in _stages(paths[0]):
            print(f"{name:36s} {sec:8.3f}")
        print()
        print(f"{'workers':>7s} {'recordings':>10s} {'passed':>6s} {'wall s':>8s} {'s/recording':>11s} {'recordings/min':>14s}")
        for k in jobs_list:
            t = time.perf_counter()
            summary = run_batch([BatchJob(p) for p in paths], folder / f"out{k}", workers=k)
            wall = time.perf_counter() - t
            passed = sum(r.status == "passed" for r in summary.rows)
            print(f"{k:7d} {len(paths):10d} {passed:6d} {wall:8.2f} {wall / len(paths):11.3f} {60.0 * len(paths) / wall:14.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
