"""A kept rest's edges moved to where its own samples say the motion stops (the pipeline's option)."""

from __future__ import annotations

import numpy as np

from calib_engine.support.axis_sums import column_means, column_sums


# Edge refinement: a sample at a rest's edge belongs to the rest while its squared distance from
# the rest's mean, summed over the axes in units of each axis's noise (chi-square, 3 dof, mean
# 3), keeps the running evidence below a per-sample cost: EDGE_CHI2 to keep a sample inside
# the window-centre edges, EDGE_CHI2_GROW (stricter) to take one beyond them. Measured on 80
# simulated noisy 50 Hz sessions (``accelcal bench detection``): paired loss of detection
# against the true rests 0.18 without, 0.011 with 6/6, 0.045 with 6/4; on the realdata
# recordings 6/6 moves two calibrations by 1.05-1.1 sigma (it takes slow hand motion into the
# rests), 6/4 by at most 0.99 sigma, 6/3 0.85 but a loss of 0.053.
EDGE_CHI2 = 6.0


EDGE_CHI2_GROW = 4.0


def refine_edges(x: np.ndarray, ranges: list[tuple[int, int]], reach: int, step: np.ndarray) -> list[tuple[int, int]]:
    """Move each rest's edges, by at most ``reach`` samples either way (never past a neighbour),
    to the change point between motion and rest: the start s minimising sum_{i >= s} (z_i^2 -
    c) over the samples around it, z_i the sample's distance from the rest's mean in units of
    its per-axis noise (c = EDGE_CHI2 to trim, EDGE_CHI2_GROW to take samples beyond the
    window-centre edge); the end likewise. The half-window trim of the windowed variance both
    drops rest samples and, where a move starts or ends slowly, keeps a few of the move: the
    samples themselves say which is which."""
    q = np.where(np.isfinite(step), step, 0.0) / np.sqrt(12.0)
    out = []
    for k, (a, b) in enumerate(ranges):
        seg = x[a:b]
        if len(seg) < 3 or reach < 1:
            out.append((a, b))
            continue
        mu = column_means(seg)
        sd = np.maximum(_std(seg, mu), q)
        if not np.all(sd > 0):
            out.append((a, b))
            continue
        lo = out[-1][1] if out else 0
        hi = ranges[k + 1][0] if k + 1 < len(ranges) else len(x)
        new_a = change_point(x, mu, sd, max(a - reach, lo), a, min(a + reach, b - 2), start=True)
        new_b = change_point(x, mu, sd, max(b - reach, new_a + 2), b, min(b + reach, hi), start=False)
        out.append((new_a, new_b) if new_b - new_a >= 2 else (a, b))
    return out


def _std(seg: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """seg.std(axis=0, ddof=1) given seg.mean(axis=0): the same numbers, by numpy's own steps,
    without a second pass for the mean."""
    d = seg - mean
    np.square(d, out=d)
    return np.sqrt(column_sums(d) / (len(seg) - 1))


def change_point(x, mu, sd, lo: int, edge: int, hi: int, start: bool) -> int:
    """The best edge in [lo, hi]: inside [edge, hi] for a start (trimming) the cost per sample
    is EDGE_CHI2, outside EDGE_CHI2_GROW (mirror for an end). The cost of each candidate is a
    running sum of the samples' z^2 - c from the far end of the window, the candidate at the
    window's own end costing 0; the first lowest wins."""
    if hi <= lo:
        return edge
    z = np.sum(((x[lo:hi] - mu) / sd) ** 2, axis=1)
    split = min(max(edge - lo, 0), len(z))  # samples before the edge: outside for a start, inside for an end
    z[:split] -= EDGE_CHI2_GROW if start else EDGE_CHI2
    z[split:] -= EDGE_CHI2 if start else EDGE_CHI2_GROW
    if start:  # cost of starting at lo + j: the samples from there on; starting at hi costs 0
        cost = np.cumsum(z[::-1])[::-1]
        j = int(np.argmin(cost))
        return lo + (j if not cost[j] > 0.0 else len(z))  # (a NaN wins, as argmin's)
    cost = np.cumsum(z)  # cost of ending at lo + j + 1: the samples before; ending at lo costs 0
    j = int(np.argmin(cost))
    return lo + (j + 1 if not cost[j] >= 0.0 else 0)
