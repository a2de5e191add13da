"""Rest detection gives exactly what it gave before it was made faster (issue 10).

``fixtures/detection_before_speedup.json`` was written by the detector as it was at commit
d2e7996, before the speed-up, on the sessions below: the sample ranges of every rest and the
exact bits of each pose mean (float.hex). It is not to be regenerated: a change that moves one
rest or one bit of a mean is a change of results, not of speed. The other tests pin the fast
paths against what they stand in for (the still segmenter, np.median, np.cov, the full counts).
"""

import json
from pathlib import Path

import numpy as np
import pytest

from calib_engine.detection import offline as detection
from calib_engine.detection import edges
from calib_engine.detection import screening
from calib_engine.coverage import distinct_directions, merge_directions
from calib_engine.detection.config import DetectorConfig
from calib_engine.detection.online import OnlineDetector
from calib_engine.detection.segments import StillSegmenter, quiet_runs
from calib_engine.detection.offline import detect_offline
from calib_engine.pipeline import CalibrateOptions, detect
from calib_engine.poses import sample_cov
from calib_engine.sessions.recording import Recording, median_exact
from calib_engine.sim.parts import mpu6050
from calib_engine.sim.simulate import simulate_recording

PINNED = json.loads((Path(__file__).resolve().parents[2] / "fixtures" / "detection_before_speedup.json").read_text())


def long_style_session(seed: int = 3) -> Recording:
    """The 1 h benchmark session's kind (1 kHz, 3-6 s rests, 1-3 s moves), 4 minutes of it."""
    rec, _ = simulate_recording(mpu6050(), rate_hz=1000, duration_s=240, rest_s=(3, 6), motion_s=(1, 3), seed=seed)
    return rec


def hostile_session() -> Recording:
    """The same kind of session with what detection must leave out: missing and impossible
    samples, a rest turned slowly (drifting), an axis clipped at full scale."""
    rec = long_style_session(seed=4)
    acc = rec.acc.copy()
    acc[[1234, 50_000, 50_001, 123_456], [0, 1, 2, 0]] = np.nan
    acc[77_777] = 5000.0
    acc[150_000:154_000, 1] += np.linspace(0.0, 0.08, 4000)
    acc[:, 2] = np.minimum(acc[:, 2], 0.9)
    return Recording(rec.t, acc, "g", temp=rec.temp)


SESSIONS = {"long_style": long_style_session, "hostile": hostile_session}


def pinned_view(poses) -> dict:
    return {"rests": [[int(p.i_start), int(p.i_end)] for p in poses],
            "means": [[float(v).hex() for v in p.mean] for p in poses]}


@pytest.mark.parametrize("name", sorted(SESSIONS))
def test_the_pipeline_finds_the_rests_and_means_it_found_before_the_speedup(name):
    det = detect(SESSIONS[name](), CalibrateOptions())
    want = PINNED[f"{name} refined"]
    assert pinned_view(det.poses) == {"rests": want["rests"], "means": want["means"]}
    assert det.multiplier == want["multiplier"] and det.notes == want["notes"]


@pytest.mark.parametrize("name", sorted(SESSIONS))
def test_offline_detection_finds_the_rests_and_means_it_found_before_the_speedup(name):
    rec = SESSIONS[name]()
    det = detect_offline(rec.t, rec.acc, units=rec.units)
    want = PINNED[f"{name} offline"]
    assert pinned_view(det.poses) == {"rests": want["rests"], "means": want["means"]}
    assert det.multiplier == want["multiplier"] and det.notes == want["notes"]


def test_the_online_detector_finds_the_poses_it_found_before_the_speedup():
    rec, _ = simulate_recording(mpu6050(), seed=5, start_moving=True)
    det = OnlineDetector(DetectorConfig(), 100.0)
    poses = []
    for i in range(0, len(rec.t), 33):
        poses += det.feed(rec.t[i : i + 33], rec.acc[i : i + 33], rec.temp[i : i + 33])
    poses += det.finish()
    assert pinned_view(poses) == PINNED["online"]


def _segmenter_runs(stat, thr, window, min_len, max_len):
    seg = StillSegmenter(window, min_len, max_len, 4.0)
    return seg.push(stat, thr) + seg.finish()


def test_quiet_runs_are_the_still_segmenters_rests_at_every_threshold():
    rng = np.random.default_rng(5)
    for trial in range(300):
        n = int(rng.integers(0, 2000))
        stat = np.exp(rng.normal(0, 1.5, n).cumsum() * 0.1) * 10.0 ** rng.integers(-6, 6)
        if n and trial % 4 == 0:
            stat[rng.integers(0, n, 5)] = np.inf
        if n and trial % 7 == 0:
            stat[rng.integers(0, n, 5)] = np.nan
        scale = np.median(stat[np.isfinite(stat)]) if np.isfinite(stat).any() else 1.0
        thresholds = list(rng.choice([2.0, 3, 4, 5, 6, 7, 8, 9, 10, 3], int(rng.integers(1, 10))) * scale / 5)
        if n and trial % 17 == 0:
            thresholds = [float(stat[0]), float(stat[n // 2])]  # a window exactly at a threshold
        if trial % 13 == 0:
            thresholds = [float("nan"), 1.0]
        w, min_len = int(rng.integers(2, 40)), int(rng.integers(0, 80))
        max_len = None if trial % 3 == 0 else int(rng.integers(max(2 * min_len, 2), 300))
        want = [_segmenter_runs(stat, thr, w, min_len, max_len) for thr in thresholds]
        assert quiet_runs(stat, thresholds, w, min_len, max_len) == want, trial


def _plausible_by_definition(x):
    finite = np.all(np.isfinite(x), axis=1)
    norm = np.sqrt(np.sum(np.where(finite[:, None], x, 0.0) ** 2, axis=1))
    med = np.median(norm[finite]) if finite.any() else 0.0
    return finite & (norm <= screening.IMPOSSIBLE_FACTOR * med) if med > 0 else finite


@pytest.mark.parametrize("n", [7, 3000, 200_000])
def test_plausible_samples_are_the_finite_ones_within_1000_times_the_median_norm(n):
    rng = np.random.default_rng(n)
    for trial in range(12):
        x = rng.normal(0, 1, (n, 3)) * 10.0 ** rng.integers(-3, 5)
        kind = trial % 6
        if kind == 1:
            x[rng.integers(0, n, 2)] *= 1e4  # beyond 1000 x the median
        elif kind == 2:
            x[rng.integers(0, n), 1] = np.nan
        elif kind == 3:
            x[rng.integers(0, n), 2] = -np.inf
        elif kind == 4:
            x[: n // 2 + 1] = 0.0  # median 0: no limit
        elif kind == 5:
            x[rng.integers(0, n)] = 1e200  # |a|^2 overflows
        with np.errstate(over="ignore", invalid="ignore"):
            want = _plausible_by_definition(x)
        assert np.array_equal(screening.plausible_samples(x), want), trial


def test_the_rates_median_step_is_numpys_median():
    rng = np.random.default_rng(6)
    for trial in range(200):
        n = int(rng.integers(1, 20_000))
        if trial % 2:
            d = rng.choice([0.01, 0.01, 0.0100001, 0.02, 0.009999], n)
        else:
            d = np.diff(np.sort(rng.random(n + 1)))
        if trial % 11 == 0:
            d[rng.integers(0, n)] = np.nan
        want = np.median(d)
        got = median_exact(d)
        assert got == want or (np.isnan(want) and np.isnan(got)), trial


@pytest.mark.parametrize("units", ["g", "m/s^2", "counts"])
def test_clipping_flags_counted_only_where_a_block_can_hold_one_are_the_full_counts(units):
    rec = long_style_session(seed=7)
    x = rec.acc[:60_000] * {"g": 1.0, "m/s^2": 9.80665, "counts": 16384.0}[units]
    if units == "counts":
        x = np.clip(np.round(x), -32768, 16383)
    stats = screening._BlockStats(x, 250, None, None, units)
    assert np.array_equal(stats.lo, x.min(axis=0)) and np.array_equal(stats.hi, x.max(axis=0))
    nb = len(x) // 250
    full = stats._flags(x[: nb * 250].reshape(nb, 250, 3)).sum(axis=1)
    assert np.array_equal(stats.flag_counts, full)
    assert full.sum() > 0


def test_a_rest_called_surely_steady_drifts_within_the_limit_and_a_drifting_one_is_never_called_so():
    rng = np.random.default_rng(8)
    n, block = 200_000, 25
    x = rng.normal(0, 0.004, (n, 3)) + [0.1, -0.2, 1.0]
    starts = np.sort(rng.choice(np.arange(0, n - 3000, 3000), 40, replace=False))
    a = starts + rng.integers(0, 300, len(starts))
    b = a + rng.integers(50, 2700, len(starts))
    for k, (i, j) in enumerate(zip(a, b)):  # turn some of them slowly, some just past the limit
        x[i:j, k % 3] += np.linspace(0, 1, j - i) * rng.choice([0.0, 0.01, 0.03, 0.035, 0.2])
    step = np.full(3, 1e-6)
    stats = screening._BlockStats(x, block, None, None, "g")
    steady = stats.surely_steady(a, b, step)
    drift = np.array([stats.drift(int(i), int(j), step) for i, j in zip(a, b)])
    assert np.all(drift[steady] <= screening.DRIFT_LIMIT)
    assert steady.any() and (drift > screening.DRIFT_LIMIT).any()


def test_rest_covariance_and_edge_noise_are_numpys_to_the_bit():
    rng = np.random.default_rng(9)
    for trial in range(60):
        x = rng.normal(rng.normal(0, 100, 3), 10.0 ** rng.uniform(-4, 2), (int(rng.integers(2, 6000)), 3))
        x = [x, np.asfortranarray(x), np.repeat(x, 2, axis=0)[::2]][trial % 3]
        mean = x.mean(axis=0)
        assert np.array_equal(sample_cov(x, mean), np.cov(x, rowvar=False))
        assert np.array_equal(edges._std(x, mean), x.std(axis=0, ddof=1))


def test_counting_distinct_directions_up_to_a_cap_agrees_below_it():
    rng = np.random.default_rng(10)
    for _ in range(30):
        d = rng.normal(0, 1, (int(rng.integers(1, 60)), 3))
        full = len(merge_directions(d, 10.0)[1])
        assert distinct_directions(d, 10.0) == full
        assert distinct_directions(d, 10.0, at_most=9) == min(full, 9)


def test_the_sweeps_segment_means_are_reduceat_over_rows_of_three_to_the_bit():
    rng = np.random.default_rng(11)
    x = rng.normal(1, 0.01, (700_000, 3))
    lists = []
    for k in (0, 1, 40, 300):
        cuts = np.sort(rng.choice(len(x) + 1, 2 * k, replace=False))
        if k == 40:
            cuts[-1] = len(x)  # a last rest running to the end
        lists.append([(int(a), int(b)) for a, b in cuts.reshape(-1, 2)])
    lists.append([(0, 300_000), (300_000, 650_000)])  # longer than a region, back to back
    for ranges, got in zip(lists, detection._segment_means_many(x, lists)):
        flat = np.array(ranges, dtype=np.int64).ravel()
        idx = flat[:-1] if len(flat) and flat[-1] == len(x) else flat
        lengths = np.diff(np.array(ranges).reshape(-1, 2), axis=1)
        want = np.add.reduceat(x, idx, axis=0)[::2] / lengths if ranges else np.zeros((0, 3))
        assert np.array_equal(got, want)


def test_screening_with_given_limits_inside_the_data_still_finds_the_clipped_axis():
    # limits a caller chose (not the recording's extremes): a block holding the limit must be looked at
    rng = np.random.default_rng(3)
    x = rng.normal([0.1, -0.2, 0.0], 0.004, (4000, 3))
    x[:, 2] = rng.choice([0.85, 0.9, 0.9, 0.9, 0.95], 4000)
    screened = screening.screen_rests(x, [(100, 3900)], 1e-6 * np.ones(3), -np.ones(3), np.array([1.0, 1.0, 0.9]),
                                      None, 25)  # fmt: skip
    assert screened.kept == [] and screened.clipped == [(100, 3900, [(2, 0.9)])]
