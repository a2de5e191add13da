"""A rest's edge moved to where its samples say the motion stops (detection.edges)."""

import numpy as np
import pytest

from calib_engine.detection.edges import EDGE_CHI2, EDGE_CHI2_GROW, change_point


def first_lowest_cost(x, mu, sd, lo, edge, hi, start):
    """The specification, candidate by candidate: the cost of an edge at j is the sum of
    z_i^2 - c_i over the samples it leaves inside the rest (i >= j for a start, i < j for an end),
    added from the window's far end; c is EDGE_CHI2 inside the window-centre edge, EDGE_CHI2_GROW
    outside it; the first lowest cost wins."""
    if hi <= lo:
        return edge
    z = {i: float(np.sum(((x[i] - mu) / sd) ** 2)) - (EDGE_CHI2 if (i >= edge) == start else EDGE_CHI2_GROW)
         for i in range(lo, hi)}
    costs = {}
    total = 0.0
    for j in (range(hi, lo - 1, -1) if start else range(lo, hi + 1)):
        if start and j < hi:
            total += z[j]
        costs[j] = total
        if not start and j < hi:
            total += z[j]
    return min(range(lo, hi + 1), key=lambda j: (costs[j], j))


@pytest.mark.parametrize("start", [True, False])
def test_the_edge_is_the_first_lowest_cost_of_every_candidate(start):
    rng = np.random.default_rng(11)
    smooth = np.cumsum(rng.normal(size=(20_000, 3)), axis=0) * 0.02 + rng.normal(size=(20_000, 3))
    ties = rng.integers(-2, 3, size=(20_000, 3)).astype(float)  # integer counts: equal costs happen
    for x in (smooth, ties):
        for _ in range(150):
            lo = int(rng.integers(0, 19_000))
            hi, edge = lo + int(rng.integers(-2, 80)), lo + int(rng.integers(-5, 90))
            mu, sd = rng.normal(size=3) * 0.5, np.abs(rng.normal(size=3)) + 0.5
            assert change_point(x, mu, sd, lo, edge, hi, start) == first_lowest_cost(x, mu, sd, lo, edge, hi, start)
