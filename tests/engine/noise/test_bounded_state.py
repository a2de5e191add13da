"""The noise analyser keeps bounded state however long the stream runs (a live board left for
hours is analysed as it arrives), and a motion seen long ago is still found, placed more coarsely."""

import pickle

import numpy as np
import pytest

from calib_engine.noise.characterise import NoiseAnalyser


def still(n, seed, start=0):
    rng = np.random.default_rng(seed)
    t = (start + np.arange(n)) / 100.0
    return t, rng.normal(0, 1e-3, (n, 3)) + [0.0, 0.0, 1.0]


def state_bytes(an):
    return len(pickle.dumps(an))


def test_the_analysers_state_does_not_grow_with_the_stream():
    an = NoiseAnalyser(100.0, 1e6, max_m=64, max_chunks=256)
    sizes = {}
    for k in range(40):  # 40 blocks of 20 000 samples: 8000 s at 100 Hz
        an.push(*still(20_000, k, start=20_000 * k))
        if k + 1 in (10, 40):
            sizes[k + 1] = state_bytes(an)
    assert an.n == 800_000
    assert sizes[40] <= 1.05 * sizes[10]  # four times the samples, the same state
    assert an.chunks_kept <= 256


def test_a_motion_long_before_the_chunks_are_merged_is_still_found():
    t, x = still(200_000, 1)
    x[3000:3100] += np.random.default_rng(2).normal(0, 0.5, (100, 3))  # a knock at 30-31 s
    merged = NoiseAnalyser(100.0, 1e6, max_m=64, max_chunks=64)
    full = NoiseAnalyser(100.0, 1e6, max_m=64)
    for i in range(0, len(t), 5000):
        merged.push(t[i:i + 5000], x[i:i + 5000])
        full.push(t[i:i + 5000], x[i:i + 5000])
    (exact,) = full.motion().ranges
    (coarse,) = merged.motion().ranges
    assert exact[0] == pytest.approx(29.7, abs=0.3) and exact[1] == pytest.approx(31.3, abs=0.3)
    assert coarse[0] <= exact[0] and coarse[1] >= exact[1]  # the same knock, in a wider range
    assert coarse[1] - coarse[0] < 2 * (2 * 2000 / 64) + 2  # two chunks at most, each 2/64 of the 2000 s
