"""Solver benchmark: the paper's comparison reproduced and extended, and solve speed.

``accelcal bench solvers [--trials N] [--realdata DIR]`` prints:
1. GN, LM, GNLS and the paper's own fixed 1/r^2 weighting over many simulated sessions, once
   with equal noise per pose and once with unequal noise (sample counts differing 10x, one axis
   4x noisier): RMSE / CRLB and |bias| / CRLB per parameter, iterations, time per solve;
2. time of a 50-pose solve by each solver beside scipy.optimize.least_squares(method="lm") on
   the same residuals and analytic Jacobian, with the ratio scipy time / our time (>= 1.0: ours
   is at least as fast);
3. wall time of ``accelcal calibrate`` on imu_tk/xsens_acc.mat when the real data are present.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from calib_engine.fit.models import PARAM_NAMES, sb_to_theta, theta_to_sb
from calib_engine.sim.montecarlo import draw_means, noise_covs, run_trials
from calib_engine.fit.residuals import evaluate, jacobian
from calib_engine.sim.render import tour_directions
from calib_engine.fit.solvers import ellipsoid_fit, solve

THETA = sb_to_theta(
    np.array([[1.025, 0.008, -0.012], [0.008, 0.978, 0.010], [-0.012, 0.010, 1.041]]), np.array([0.035, -0.052, 0.021])
)
SCENARIOS = {
    "equal noise (4 mg, N=200 each)": ((4e-3, 4e-3, 4e-3), (200,)),
    "unequal noise (N 50..500, z 4x noisier)": ((3e-3, 3e-3, 12e-3), (50, 500, 120, 300)),
}


def _table(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    fmt = "  ".join(f"{{:>{w}}}" for w in widths)
    return "\n".join([fmt.format(*header), fmt.format(*["-" * w for w in widths]), *(fmt.format(*r) for r in rows)])


def comparison(trials: int, poses: int, seed: int) -> str:
    out = []
    rng = np.random.default_rng(seed)
    directions = tour_directions(poses, seed=seed)
    for title, (sd, n) in SCENARIOS.items():
        stats = run_trials(THETA, directions, noise_covs(poses, sd, n), trials, rng)
        header = ["solver", *[f"{p}" for p in PARAM_NAMES], "max", "max|bias|", "iter", "ms", "fail"]
        rows = [
            [s.name, *[f"{v:.3f}" for v in s.rmse_over_crlb], f"{s.rmse_over_crlb.max():.3f}",
             f"{np.abs(s.bias_over_crlb).max():.3f}", f"{s.mean_iterations:.1f}", f"{s.mean_ms:.2f}", str(s.failures)]
            for s in stats
        ]
        out.append(f"{title}: RMSE / CRLB per parameter, {trials} sessions of {poses} poses\n" + _table(rows, header))
    return "\n\n".join(out)


def _best_time(fn, repeats: int) -> float:
    """Seconds of the fastest of ``repeats`` calls.

    The fastest call is what the code costs; the machine's other load only adds to it (on a
    shared machine a mean moves by 2x from run to run, the minimum by a few percent).
    """
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def scipy_lm(means: np.ndarray, start: np.ndarray):
    """scipy's MINPACK LM on the same residuals and analytic Jacobian, from a given start.

    As a scipy user writes it: ``fun`` computes the residuals alone, ``jac`` the Jacobian alone
    (each from one evaluation: MINPACK asks for them separately).
    """
    def fun(th):
        return evaluate(th, means).r

    def jac(th):
        return jacobian(evaluate(th, means))

    return least_squares(fun, start, jac=jac, method="lm", xtol=1e-12, ftol=1e-14, gtol=1e-15)


def scipy_lm_same_work(means: np.ndarray):
    """What a scipy user does to get our lm's outputs: the ellipsoid start, the fit, the covariance."""
    centre = means.mean(axis=0)
    spread = float(np.sqrt(np.mean(np.sum((means - centre) ** 2, axis=1))))
    start = ellipsoid_fit((means - centre) / spread)
    s, b = theta_to_sb(start)
    sp = scipy_lm(means, sb_to_theta(s / spread, centre + spread * b))
    s2 = float(sp.fun @ sp.fun) / (len(means) - 9)
    return sp, np.linalg.inv(sp.jac.T @ sp.jac) * s2


def speed(poses: int = 50, repeats: int = 300, seed: int = 1) -> str:
    rng = np.random.default_rng(seed)
    d = tour_directions(poses, seed=seed)
    c = noise_covs(poses, (4e-3, 4e-3, 4e-3), (200,))
    means = draw_means(THETA, d, c, rng)
    start = solve(means, c, method="gn", max_iter=0).init
    ours = {m: solve(means, c, method=m) for m in ("gn", "lm", "gnls")}
    sp = scipy_lm(means, start)
    sp_full, sp_cov = scipy_lm_same_work(means)
    contenders = {
        **{m: (lambda m=m: solve(means, c, method=m)) for m in ours},
        "scipy lm": lambda: scipy_lm(means, start),
        "scipy lm+": lambda: scipy_lm_same_work(means),
    }
    times = {name: float("inf") for name in contenders}
    for _ in range(10):  # interleaved, so a burst of load elsewhere hits every contender alike
        for name, fn in contenders.items():
            times[name] = min(times[name], _best_time(fn, repeats // 10))
    agree = {m: float(np.abs(sp.x - r.theta).max()) for m, r in ours.items()}
    rows = [[m, f"{1e3 * times[m]:.3f}", str(r.iterations), f"{times['scipy lm'] / times[m]:.2f}",
             f"{times['scipy lm+'] / times[m]:.2f}", f"{agree[m]:.1e}"] for m, r in ours.items()]
    rows.append(["scipy lm", f"{1e3 * times['scipy lm']:.3f}", str(sp.nfev), "1.00", "-", "-"])
    rows.append(["scipy lm+", f"{1e3 * times['scipy lm+']:.3f}", str(sp_full.nfev), "-", "1.00",
                 f"{np.abs(sp_full.x - ours['lm'].theta).max():.1e}"])
    table = _table(rows, ["solver", "ms", "iter/nfev", "scipy lm / this", "scipy lm+ / this", "|theta - scipy lm|"])
    return (
        f"solve time for {poses} poses (target < 5 ms; ratio >= 1.0: at least as fast as scipy), "
        f"fastest of {repeats} calls each, interleaved\n"
        "ours: from the means to theta and its covariance (start, normalisation, fit, polish, covariance);\n"
        "scipy lm: least_squares(method='lm'), fun the residuals, jac the analytic Jacobian, given our start,\n"
        "no covariance;\n"
        "scipy lm+: the same work as ours (ellipsoid start + least_squares + covariance)\n" + table
    )


def calibrate_wall(realdata: Path) -> str:
    path = realdata / "imu_tk" / "xsens_acc.mat"
    if not path.exists():
        return f"accelcal calibrate on xsens_acc.mat: skipped ({path} not found)"
    cmd = [sys.executable, "-m", "app", "calibrate", str(path), "--units", "counts", "--gravity", "9.81744",
           "--output-units", "m/s^2", "--nominal-offset", "32768"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    return (f"accelcal calibrate on xsens_acc.mat (51175 samples): {wall:.2f} s wall (target < 1.5 s), "
            f"exit status {proc.returncode}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="accelcal bench solvers", description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=500)
    p.add_argument("--poses", type=int, default=18)
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--realdata", type=Path, default=Path(__file__).resolve().parents[3] / "shared" / "realdata")
    args = p.parse_args(argv)
    print(comparison(args.trials, args.poses, args.seed))
    print()
    print(speed())
    print()
    print(calibrate_wall(args.realdata))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
