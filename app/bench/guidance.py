"""Benchmark of the live guidance: the cost of one update when a new rest arrives.

The GUI and the live CLI recompute the next pose (``guidance.next_pose``, D-optimal over the
candidate directions) and the predicted sigma per parameter group (``guidance.predicted_sigma``)
on every new rest, so one update must stay well under a frame: target (issue 10) under 5 ms
at 300 rests. Rests are well-spread simulated directions with their mean covariances, as the
window passes them.

    accelcal bench guidance [--rests 20,100,300] [--repeat 30]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from calib_engine import coverage, guidance

TARGET_MS = 5.0


def _rests(n: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    d = coverage.fibonacci_sphere(n)[rng.permutation(n)]
    covs = np.repeat((np.eye(3) * (4e-3) ** 2 / 400)[None], n, axis=0)
    return d, covs


def time_update(n: int, repeat: int) -> dict[str, float]:
    """Median milliseconds of next_pose, predicted_sigma and both, over ``repeat`` calls."""
    d, covs = _rests(n)
    out = {}
    for name, fn in (("next_pose", lambda: guidance.next_pose(d, mean_covs=covs)),
                     ("predicted_sigma", lambda: guidance.predicted_sigma(d, mean_covs=covs))):
        fn()  # warm caches (candidate set, imports)
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            fn()
            times.append((time.perf_counter() - t0) * 1e3)
        out[name] = float(np.median(times))
    out["update"] = out["next_pose"] + out["predicted_sigma"]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="accelcal bench guidance", description=__doc__.split("\n\n")[0])
    ap.add_argument("--rests", default="20,100,300", help="rest counts, comma separated")
    ap.add_argument("--repeat", type=int, default=30, help="calls timed per row (median)")
    args = ap.parse_args(argv)
    try:
        sizes = [int(s) for s in args.rests.split(",") if s.strip()]
    except ValueError:
        print(f"accelcal bench guidance: --rests wants whole numbers, got {args.rests!r}", file=sys.stderr)
        return 2
    if not sizes or min(sizes) < 1 or args.repeat < 1:
        print("accelcal bench guidance: --rests and --repeat must be at least 1", file=sys.stderr)
        return 2
    print(f"live guidance, one update per new rest (median of {args.repeat}); target < {TARGET_MS:g} ms at 300")
    print(f"{'rests':>6} {'next_pose ms':>13} {'predicted_sigma ms':>19} {'update ms':>10}  verdict")
    for n in sizes:
        r = time_update(n, args.repeat)
        ok = r["update"] < TARGET_MS or n < 300
        print(f"{n:6d} {r['next_pose']:13.2f} {r['predicted_sigma']:19.2f} {r['update']:10.2f}  "
              f"{'ok' if ok else 'OVER TARGET'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
