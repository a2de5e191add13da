"""Benchmark of offline rest detection: wall time and peak memory against recording length.

Target (issue 2): one hour at 1 kHz (3.6 M samples) in under 3 s and 500 MB. Recordings are
simulated MPU-6050 sessions (``calib_engine.sim.simulate``); the input array itself (86 MB at
3.6 M samples) is not counted in the detector's peak, which tracemalloc measures on a second
run (tracing slows numpy allocations a little, so time is measured on an untraced run).

    accelcal bench detection [--sizes 36000,360000,3600000] [--rate 1000] [--online]
                             [--sessions 80] [--profiles noisy-50hz,quiet-100hz] [--no-accuracy]
                             [--no-long]
    python -m app.bench.detection

Then (unless ``--no-long``) "detect 1 h at 1 kHz (calibrate_recording)": wall and CPU time of
the whole calibration after the read (detection, solve, gates) on the session ``accelcal bench
session_io --long`` writes, simulated in memory (issue 10: <= 1.2 s, so that read + detect +
solve of 1 h stays under 2.5 s). The load average is printed beside it: on a shared machine
the wall time is only comparable between quiet runs.

Then the cost of a session that must be refused (box faces only) beside an accepted one of
the same length (issue 10: no more), and the accuracy profiles of
``app.bench.accuracy_profiles``: end-to-end error against the Cramer-Rao bound beside
the solver given the true rests, and their paired difference, the loss due to detection
(issue 11: goal <= 0.05 on a noisy 50 Hz part with 1.5-3 s rests).
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
import tracemalloc

import numpy as np

from app.bench.accuracy_profiles import PROFILES, format_results, run_profile
from calib_engine.detection.config import DetectorConfig
from calib_engine.detection.online import OnlineDetector
from calib_engine.detection.offline import detect_offline
from calib_engine.sim.parts import mpu6050
from calib_engine.sim.simulate import simulate_recording

DEFAULT_SIZES = (36_000, 360_000, 3_600_000)


def _parse_sizes(text: str) -> list[int]:
    try:
        sizes = [int(float(s)) for s in text.split(",") if s.strip()]
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"--sizes wants comma-separated sample counts, got {text!r}") from e
    if not sizes or any(s < 100 for s in sizes):
        raise argparse.ArgumentTypeError(f"--sizes wants counts of at least 100 samples, got {text!r}")
    return sizes


def _online_time(t: np.ndarray, acc: np.ndarray, rate: float, batch: int) -> tuple[float, int]:
    det = OnlineDetector(DetectorConfig(), rate)
    t0 = time.perf_counter()
    found = 0
    for i in range(0, len(t), batch):
        found += len(det.feed(t[i : i + batch], acc[i : i + batch]))
    found += len(det.finish())
    return time.perf_counter() - t0, found


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="accelcal bench detection", description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", type=_parse_sizes, default=list(DEFAULT_SIZES), help="sample counts, comma separated")
    p.add_argument("--rate", type=float, default=1000.0, help="sample rate of the simulated recordings (Hz)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--online", action="store_true", help="also time the online detector fed in 33 ms batches")
    p.add_argument("--sessions", type=int, default=80, help="simulated sessions per accuracy profile")
    p.add_argument("--profiles", default=",".join(PROFILES), help=f"accuracy profiles: {', '.join(PROFILES)}")
    p.add_argument("--no-accuracy", action="store_true", help="only the timing tables")
    p.add_argument("--no-long", action="store_true", help="skip the 1 h, 1 kHz calibrate_recording row")
    try:
        args = p.parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)

    head = f"{'samples':>10} {'hours':>6} {'sim s':>6} {'detect s':>9} {'peak MB':>8} {'true':>5} {'poses':>6} {'k':>5}"
    if args.online:
        head += f" {'online s':>9} {'online':>7}"
    print(f"offline rest detection, simulated MPU-6050 at {args.rate:g} Hz (targets: 3.6 M samples < 3 s, < 500 MB)")
    print(head)
    print("-" * len(head))
    for n in args.sizes:
        t0 = time.perf_counter()
        rec, truth = simulate_recording(mpu6050(), rate_hz=args.rate, duration_s=n / args.rate, seed=args.seed)
        sim_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = detect_offline(rec.t, rec.acc)
        wall = time.perf_counter() - t0
        tracemalloc.start()
        detect_offline(rec.t, rec.acc)
        peak = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()
        k = "-" if res.multiplier is None else f"{res.multiplier:g}"
        line = (
            f"{n:>10d} {n / args.rate / 3600:>6.2f} {sim_s:>6.2f} {wall:>9.3f} {peak:>8.1f} "
            f"{len(truth.rests):>5d} {len(res.poses):>6d} {k:>5}"
        )
        if args.online:
            on_s, on_n = _online_time(rec.t, rec.acc, args.rate, max(int(args.rate * 0.033), 1))
            line += f" {on_s:>9.3f} {on_n:>7d}"
        print(line)
        sys.stdout.flush()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"process max RSS {rss:.0f} MB (includes the simulated recordings and Python itself)")
    print()
    print(_refused_versus_accepted())
    if not args.no_long:
        print()
        print(long_calibration_table())
    if not args.no_accuracy:
        names = [n.strip() for n in args.profiles.split(",") if n.strip()]
        unknown = [n for n in names if n not in PROFILES]
        if unknown:
            print(f"unknown profile(s) {', '.join(unknown)}: choose from {', '.join(PROFILES)}", file=sys.stderr)
            return 2
        print()
        print(format_results([run_profile(PROFILES[n], args.sessions) for n in names]))
    return 0


def _refused_versus_accepted(repeats: int = 5) -> str:
    """Detection time of a box-faces-only session (refused later) beside a well-spread one."""
    faces = np.repeat(np.vstack([np.eye(3), -np.eye(3)]), 4, axis=0)
    rows = [f"{'session (100 Hz, 24 rests)':<34} {'samples':>8} {'detect ms':>10} {'rests':>6}"]
    for name, dirs in (("well spread (accepted)", None), ("box faces only (refused)", faces)):
        rec, _ = simulate_recording(mpu6050(), directions=dirs, n_poses=24, seed=3)
        best = float("inf")
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = detect_offline(rec.t, rec.acc)
            best = min(best, time.perf_counter() - t0)
        rows.append(f"{name:<34} {len(rec.t):>8d} {1e3 * best:>10.1f} {len(res.poses):>6d}")
    return "\n".join(rows)


def long_calibration_table(duration_s: float = 3600.0, repeats: int = 3) -> str:
    """calibrate_recording on the long benchmark session (1 kHz, 3-6 s rests, 1-3 s moves, seed
    3: what ``bench session_io --long`` writes and reads back): the best wall and CPU time of
    ``repeats`` runs, the rests found and the load average when measured."""
    import os

    from calib_engine.pipeline import calibrate_recording

    rec, truth = simulate_recording(rate_hz=1000, duration_s=duration_s, rest_s=(3, 6), motion_s=(1, 3), seed=3)
    wall = cpu = float("inf")
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        cal = calibrate_recording(rec)
        wall, cpu = min(wall, time.perf_counter() - w0), min(cpu, time.process_time() - c0)
    span = f"{duration_s / 3600:g} h" if duration_s >= 3600 else f"{duration_s:g} s"
    name = f"detect {span} at 1 kHz (calibrate_recording)"
    head = f"{'task':<46} {'samples':>9} {'wall s':>7} {'cpu s':>6} {'true':>5} {'rests':>6} {'load':>5}"
    row = (f"{name:<46} {len(rec):>9d} {wall:>7.3f} {cpu:>6.3f} {len(truth.rests):>5d} "
           f"{len(cal.poses):>6d} {os.getloadavg()[0]:>5.2f}")
    return "\n".join([f"after the read: detection + solve + gates (target 1 h <= 1.2 s wall), best of {repeats}",
                      head, "-" * len(head), row])


if __name__ == "__main__":
    raise SystemExit(main())
