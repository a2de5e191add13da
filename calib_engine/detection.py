"""Static-pose (rest) detection: offline over a whole recording, and online batch by batch.

Both entry points share one core, so they find the same rests on the same stream:

1. ``MovingVariance``: the variance of each axis over a sliding window of ``w`` samples (odd,
   about ``window_s``), summed over the axes (the trace of the window's covariance, which does
   not depend on the orientation). O(n) from running sums, computed chunk by chunk with a
   local reference so the sums keep their precision over hours of raw counts.
2. ``NoiseFloor``: the sensor's own rest variance, estimated from the data with no assumption
   of an initial rest: the ``floor_quantile`` (5 %) quantile of the windowed variance, refined
   to the median of the values below 4x that (the rest population). A log-spaced histogram
   keeps it O(1) in memory for the online detector, which re-estimates it as data arrive.
   It never goes below the data's own quantisation (step^2 / 12 per axis).
3. ``StillSegmenter``: the still/moving state is PX4-like hysteresis on the windowed variance
   (still below the threshold, moving again only above ``hysteresis`` (4) times it): that
   is what the live view shows and its dwell counts. A rest is a run of quiet windows (below
   the threshold): since the threshold is a multiple of the sensor's own noise, a window above
   it inside a rest is a knock, so it splits the rest instead of entering a pose, and the
   rising variance of a move starting never enters one. A rest must have lasted
   ``min_rest_s`` (the union of its quiet windows); longer than ``max_rest_s`` it is cut into
   pieces (bounded memory online). A pose uses only the centres of the quiet windows: the rest
   trimmed by half a window at each edge (plus ``edge_trim_s``), so no sample of a move
   leaks into a pose.
4. Offline, what is not a rest is dropped (``screen_rests``: a mean that wanders beyond its
   noise, an axis clipped at full scale; impossible samples never enter), and each kept rest's
   edges can then be moved to where its own samples say the motion stops (``refine_edges``:
   what the calibration pipeline does; off by default here so the offline and the online
   detector find the same rests).

Offline (``detect_offline``, imu_tk-like) sweeps the threshold multiplier k over
``multipliers`` and keeps the k whose rests fit one calibration most consistently: a
Gauss-Newton solve of the 9-parameter model on the rest means, scored by the residual standard
deviation sqrt(sum r^2 / (K - 9)) in g (|a| = 1 in any input units). Candidates with fewer
than ``min_poses`` rests are not scored; scores within ``score_tolerance`` of the best count as
equal, and then the one keeping more samples (then more rests) wins. ``OnlineDetector`` uses a
single multiplier (``online_multiplier``, or ``multiplier``) with its adapting floor.

Hours at 1 kHz are millions of windows, so the sweep segments all its thresholds in one pass
(``quiet_runs``, the still segmenter's rests for each), screens every candidate rest at once
(the exact per-rest computation decides whatever is near a limit), and the shortcuts elsewhere
are taken only when counts prove they give the same answer: every rest, mean and score is
the one the straightforward per-candidate, per-rest computation gives, to the bit.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from .coverage import MERGE_DEG, distinct_directions, unit_directions
from .poses import Pose, pose_from_samples
from .recording import median_exact

# Offline work is done in chunks of this many samples (bounded memory, local precision).
CHUNK = 1 << 16
# Histogram of log10(windowed variance): bin width and range (any units from counts^2 to g^2).
_LOG_BIN = 0.01
_LOG_MIN, _LOG_MAX = -40.0, 40.0
_NBINS = int(round((_LOG_MAX - _LOG_MIN) / _LOG_BIN))
# The rest population lies below this many times the low quantile (refinement of the floor).
_REST_SPREAD = 4.0


@dataclass
class DetectorConfig:
    """Settings of both detectors. Times in seconds; thresholds on the windowed variance trace.

    ``threshold`` (input units squared) fixes the threshold outright (no floor, no sweep);
    ``noise_floor`` fixes the floor and keeps the multipliers; ``multiplier`` fixes k (no
    sweep) for both detectors; otherwise offline sweeps ``multipliers`` and online uses
    ``online_multiplier``.

    ``min_rest_s`` (1.2 s, PX4 holds 1.3 s) counts a rest from its first to its last quiet
    window's edge, so a real pause of 1.2 s or more is kept and its pose is that minus half a
    window at each end. Shorter pauses are mostly a hand hesitating: on the ROS recording
    ``data1`` (mostly motion) 1.0 s would accept 20 such pauses, 1.2 s accepts 8.
    ``refine_edges`` (offline; off here, on in the calibration pipeline) moves each pose's
    edges to its samples' own change point: the poses then no longer match the online
    detector's, and may take a few samples of a move that are indistinguishable from the rest.
    """

    window_s: float = 0.5
    multipliers: tuple[float, ...] = (2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0)
    multiplier: float | None = None
    online_multiplier: float = 5.0
    threshold: float | None = None
    noise_floor: float | None = None
    hysteresis: float = 4.0
    min_rest_s: float = 1.2
    max_rest_s: float | None = 120.0
    edge_trim_s: float = 0.0
    floor_quantile: float = 0.05
    min_poses: int = 12
    refine_edges: bool = False
    score_tolerance: float = 0.05
    warmup_s: float = 1.0

    def __post_init__(self) -> None:
        if not self.window_s > 0:
            raise ValueError(f"window_s must be > 0, got {self.window_s}")
        if not self.multipliers or any(not k > 0 for k in self.multipliers):
            raise ValueError(f"multipliers must be positive, got {self.multipliers}")
        self.multipliers = tuple(float(k) for k in self.multipliers)
        for name in ("multiplier", "threshold", "noise_floor"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise ValueError(f"{name} must be > 0 when given, got {v}")
        if not self.online_multiplier > 0:
            raise ValueError(f"online_multiplier must be > 0, got {self.online_multiplier}")
        if self.hysteresis < 1:
            raise ValueError(f"hysteresis must be >= 1 (moving above hysteresis x threshold), got {self.hysteresis}")
        if self.min_rest_s < 0 or self.edge_trim_s < 0 or self.warmup_s < 0:
            raise ValueError("min_rest_s, edge_trim_s and warmup_s must be >= 0")
        if self.max_rest_s is not None and self.max_rest_s < 2 * max(self.min_rest_s, self.window_s):
            raise ValueError(
                f"max_rest_s ({self.max_rest_s}) must be at least twice min_rest_s and window_s, or None"
            )
        if not 0 < self.floor_quantile < 0.5:
            raise ValueError(f"floor_quantile must be in (0, 0.5), got {self.floor_quantile}")
        if self.min_poses < 10:
            raise ValueError(f"min_poses must be >= 10 to score a 9-parameter fit, got {self.min_poses}")

    def window(self, rate_hz: float) -> int:
        """Window length in samples at ``rate_hz``: odd, at least 5."""
        w = max(int(round(self.window_s * rate_hz)), 5)
        return w if w % 2 else w + 1

    def to_dict(self) -> dict:
        d = asdict(self)
        d["multipliers"] = list(self.multipliers)
        return d


# ---------------------------------------------------------------------------------------------
# core 1: the windowed variance


class MovingVariance:
    """Windowed per-axis variance, summed over axes, of a stream pushed in any batch sizes.

    Stat j (0-based, over all pushes) is the trace of the covariance of samples [j, j + w),
    i.e. of the window centred on sample j + w // 2. Windows holding a non-finite sample give
    +inf (moving). ``step`` tracks the smallest non-zero change per axis (the quantisation).
    """

    def __init__(self, window: int) -> None:
        if window < 2:
            raise ValueError(f"window must be >= 2 samples, got {window}")
        self.window = int(window)
        self._tail = np.zeros((0, 3))
        self.n_in = 0
        self.n_out = 0
        self.step = np.full(3, np.inf)

    def push(self, x: np.ndarray) -> np.ndarray:
        """Add samples (m, 3); return the stats of every window completed by them."""
        x = np.asarray(x, dtype=float).reshape(-1, 3)
        self.n_in += len(x)
        if len(x) == 0:
            return np.zeros(0)
        out = []
        for i in range(0, len(x), CHUNK):
            out.append(self._push_chunk(x[i : i + CHUNK]))
        return np.concatenate(out) if len(out) > 1 else out[0]

    def _push_chunk(self, x: np.ndarray) -> np.ndarray:
        w = self.window
        z = np.concatenate([self._tail, x]) if len(self._tail) else x
        self._tail = z[-(w - 1) :].copy() if w > 1 else z[:0]
        if len(z) < w:
            return np.zeros(0)
        bad = None if np.isfinite(z).all() else ~np.all(np.isfinite(z), axis=1)
        if bad is not None:
            z = np.where(bad[:, None], 0.0, z)
            good = np.flatnonzero(~bad)
            ref = z[good[len(good) // 2]] if len(good) else np.zeros(3)
        else:
            ref = z[len(z) // 2]
        # one row per axis (contiguous): the same values as column-wise, in a fraction of the time;
        # rows 3-5 receive the squares
        c = np.empty((6, len(z)))
        np.subtract(z.T, ref[:, None], out=c[:3])
        self.step = np.minimum(self.step, _smallest_steps(c[:3]))
        stat = _window_variance_trace(c, w)
        if bad is not None:
            cb = np.concatenate([[0], np.cumsum(bad)])
            stat[(cb[w:] - cb[:-w]) > 0] = np.inf
        self.n_out += len(stat)
        return stat

    @property
    def quantisation_floor(self) -> float:
        """sum over axes of step^2 / 12: the variance a still, quantised sensor can show."""
        st = self.step[np.isfinite(self.step)]
        return float(np.sum(st * st) / 12.0) if len(st) else 0.0


def _smallest_steps(c: np.ndarray) -> np.ndarray:
    """Per row of c (3, m): the smallest non-zero change between consecutive values (inf if none)."""
    d = np.diff(c, axis=1)
    np.abs(d, out=d)
    return np.min(d, axis=1, where=d > 0, initial=np.inf)


def _window_variance_trace(c: np.ndarray, w: int) -> np.ndarray:
    """Sum over the axes of the variance of every window of w consecutive values (m - w + 1 of
    them), from running sums; c (6, m) holds the values centred on a local reference in rows
    0-2 and is overwritten (rows 3-5 get their squares: both running sums in one pass)."""
    np.multiply(c[:3], c[:3], out=c[3:])
    s = np.zeros((6, c.shape[1] + 1))
    np.cumsum(c, axis=1, out=s[:, 1:])
    a = s[:, w:] - s[:, :-w]
    a1, a2 = a[:3], a[3:]
    np.multiply(a1, a1, out=a1)
    a1 /= w
    np.subtract(a2, a1, out=a2)
    a2 /= w - 1
    np.maximum(a2, 0.0, out=a2)
    stat = a2[0] + a2[1]
    stat += a2[2]
    return stat


def moving_variance(x: np.ndarray, window: int) -> np.ndarray:
    """Windowed variance trace of samples x (n, 3): n - window + 1 values (see MovingVariance)."""
    return MovingVariance(window).push(x)


# ---------------------------------------------------------------------------------------------
# core 2: the noise floor


class NoiseFloor:
    """The rest level of the windowed variance, from a log histogram of every value seen.

    ``floor()`` = median of the values below 4x the ``quantile`` quantile (the lowest-variance
    population: the rests), never below ``minimum``. O(1) memory; ``update`` is vectorised.
    Bins are relative to the first positive value seen, so the estimate scales exactly with
    the data's units (g, counts, m/s^2 give the same rests).
    """

    def __init__(self, quantile: float = 0.05) -> None:
        self.quantile = float(quantile)
        self.counts = np.zeros(_NBINS + 1, dtype=np.int64)  # bin 0 holds zeros and underflow
        self.total = 0
        self.ref: float | None = None

    def update(self, stat: np.ndarray) -> None:
        """Count the finite values of ``stat``, in pieces (small temporaries: hours of windows)."""
        s = np.asarray(stat, float).reshape(-1)
        for i in range(0, len(s), CHUNK):
            self._count(s[i : i + CHUNK])

    def _count(self, s: np.ndarray) -> None:
        finite = np.isfinite(s)
        if not finite.all():
            s = s[finite]
        if not len(s):
            return
        positive = s > 0
        pos = s if positive.all() else s[positive]
        zeros = len(s) - len(pos)
        if len(pos):
            if self.ref is None:
                self.ref = float(pos[0])
            r = pos / self.ref
            np.log10(r, out=r)
            r -= _LOG_MIN
            r /= _LOG_BIN
            b = np.floor(r, out=r).astype(np.int64)
            b += 1
            np.clip(b, 0, _NBINS, out=b)
            self.counts += np.bincount(b, minlength=_NBINS + 1)
        self.counts[0] += zeros
        self.total += len(s)

    def _value(self, bin_index: int) -> float:
        if bin_index <= 0 or self.ref is None:
            return 0.0
        return float(self.ref * 10 ** (_LOG_MIN + (bin_index - 0.5) * _LOG_BIN))

    @staticmethod
    def _quantile_bin(count: float, cum: np.ndarray) -> int:
        return int(np.searchsorted(cum, max(count, 1), side="left"))

    def floor(self, minimum: float = 0.0) -> float:
        """The estimated rest variance (NaN before any data)."""
        if self.total == 0:
            return float("nan")
        cum = np.cumsum(self.counts)
        f0 = self._value(self._quantile_bin(self.quantile * self.total, cum))
        if f0 > 0:
            lim_bin = int(np.floor((np.log10(_REST_SPREAD * f0 / self.ref) - _LOG_MIN) / _LOG_BIN)) + 1
            lim_bin = min(max(lim_bin, 0), _NBINS)
            f = self._value(self._quantile_bin(0.5 * cum[lim_bin], cum))
        else:
            f = 0.0
        return max(f, float(minimum))


# ---------------------------------------------------------------------------------------------
# core 3: hysteresis segmentation


class StillSegmenter:
    """Still/moving hysteresis and quiet runs over a stream of windowed variances, any batch sizes.

    State (PX4-like): still when stat < thr, moving again only when stat > hysteresis * thr (or
    not finite); in between it holds. ``still_since`` is where the current still state began.
    Rests (what ``push`` returns): the runs [j0, j1) of quiet windows (stat < thr). With the
    threshold a multiple of the sensor's own noise, a window above it inside a rest is a knock
    or a touch, not noise, so it splits the rest rather than entering its pose; the rising
    variance of a move starting never enters either. Runs must last ``min_len`` samples (their
    windows' union, j1 - j0 + w - 1); a run reaching ``max_len`` is cut there and the piece
    returned at once.
    """

    def __init__(self, window: int, min_len: int, max_len: int | None, hysteresis: float) -> None:
        self.window = int(window)
        self.min_len = int(min_len)
        self.max_len = None if max_len is None else int(max_len)
        self.hysteresis = float(hysteresis)
        self.still = False
        self.still_since = 0
        self.quiet = False  # inside a run of quiet windows
        self.run_start = 0  # global index where the open quiet run began
        self.next_j = 0  # global index of the next stat to process

    def _split(self, j0: int, j1: int, runs: list[tuple[int, int]]) -> None:
        _split_run(j0, j1, self.window, self.min_len, self.max_len, runs)

    def push(self, stat: np.ndarray, thr: float) -> list[tuple[int, int]]:
        stat = np.asarray(stat, float)
        m = len(stat)
        base = self.next_j
        runs: list[tuple[int, int]] = []
        if m == 0:
            return runs
        low = stat < thr
        # hysteresis state: +1 quiet, -1 moving, 0 in between (holds); only the flips matter
        ev = low.view(np.int8) - (~(stat <= self.hysteresis * thr)).view(np.int8)
        pos = np.flatnonzero(ev)
        if len(pos):
            val = ev[pos]
            prior = np.int8(1 if self.still else -1)
            flips = np.flatnonzero(val != np.concatenate([[prior], val[:-1]]))
            if len(flips):
                last = int(flips[-1])
                self.still = bool(val[last] > 0)
                if self.still:
                    self.still_since = int(pos[last]) + base
        # quiet runs
        d = np.diff(low.view(np.int8), prepend=np.int8(1 if self.quiet else 0))
        starts = (np.flatnonzero(d == 1) + base).tolist()
        ends = (np.flatnonzero(d == -1) + base).tolist()
        si = 0
        if self.quiet and ends:
            self._split(self.run_start, ends[0], runs)
            ends = ends[1:]
        for e in ends:
            self._split(starts[si], e, runs)
            si += 1
        if si < len(starts):
            self.run_start = starts[si]
        self.quiet = bool(low[-1])
        self.next_j = base + m
        if self.quiet and self.max_len is not None:
            while self.next_j - self.run_start >= self.max_len:
                runs.append((self.run_start, self.run_start + self.max_len))
                self.run_start += self.max_len
        return runs

    def finish(self) -> list[tuple[int, int]]:
        """Close the open run at the end of the stream."""
        runs: list[tuple[int, int]] = []
        if self.quiet:
            self._split(self.run_start, self.next_j, runs)
            self.quiet = False
        self.still = False
        return runs


def _split_run(j0: int, j1: int, window: int, min_len: int, max_len: int | None,
               runs: list[tuple[int, int]]) -> None:
    """Append the rest(s) of the quiet run [j0, j1): pieces of max_len, then what is left if its
    windows span min_len samples."""
    if max_len is not None:
        while j1 - j0 >= max_len:
            runs.append((j0, j0 + max_len))
            j0 += max_len
    if j1 > j0 and (j1 - j0) + window - 1 >= min_len:
        runs.append((j0, j1))


def quiet_runs(stat: np.ndarray, thresholds, window: int, min_len: int,
               max_len: int | None) -> list[list[tuple[int, int]]]:
    """For each threshold, the rests a fresh StillSegmenter finds in the whole stream ``stat``
    (``push`` then ``finish``), from one pass over it: the offline sweep tries nine thresholds
    on millions of windows. Each window gets the number of thresholds it reaches, and the runs
    of each threshold are read off the (few) places where that number changes."""
    stat = np.asarray(stat, float)
    thr = np.asarray(thresholds, float)
    if not len(stat) or not np.all(np.isfinite(thr)):
        return [_segmenter_runs(stat, float(v), window, min_len, max_len) for v in thr]
    levels = np.unique(thr)
    level = np.searchsorted(levels, stat, side="right")  # quiet at levels[i] iff level <= i (NaN: never)
    change = np.flatnonzero(level[1:] != level[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(stat)]])
    at = level[starts]
    out = []
    for v in thr:
        quiet = np.concatenate([[0], (at <= np.searchsorted(levels, v)).view(np.int8), [0]])
        edge = np.diff(quiet)
        j0, j1 = starts[edge[:-1] == 1], ends[np.flatnonzero(edge == -1) - 1]
        n = j1 - j0
        long_enough = n + window - 1 >= min_len
        if max_len is not None:
            long_enough |= n >= max_len
        runs: list[tuple[int, int]] = []
        for a, b in zip(j0[long_enough].tolist(), j1[long_enough].tolist()):
            _split_run(a, b, window, min_len, max_len, runs)
        out.append(runs)
    return out


def _segmenter_runs(stat: np.ndarray, thr: float, window: int, min_len: int, max_len: int | None) -> list[tuple[int, int]]:
    """The rests of a fresh StillSegmenter over the whole stream (hysteresis does not shape them)."""
    seg = StillSegmenter(window, min_len, max_len, 1.0)
    return seg.push(stat, thr) + seg.finish()


def _sample_range(j0: int, j1: int, window: int, trim: int) -> tuple[int, int]:
    """Pose samples of still stats [j0, j1): the centres of the quiet windows, trimmed further."""
    h = window // 2
    return j0 + h + trim, j1 + h - trim


def _lengths(min_rest_s: float, max_rest_s: float | None, edge_trim_s: float, rate: float) -> tuple[int, int | None, int]:
    """min rest, max rest and extra trim in samples."""
    min_len = int(np.ceil(min_rest_s * rate))
    max_len = None if max_rest_s is None else int(round(max_rest_s * rate))
    trim = int(round(edge_trim_s * rate))
    return min_len, max_len, trim


# ---------------------------------------------------------------------------------------------
# consistency score

# Scoring solves converge in 2-6 iterations on every real recording; one that has not in 20
# will not (box faces only: the cross-axis terms are undetermined, and 100 iterations of step
# halvings cost 5x the whole detection of an accepted session), so the ellipsoid score stands in.
SCORE_MAX_ITER = 20
# Rests within this angle count as one direction (the one definition, coverage.MERGE_DEG); with
# fewer than 9 distinct ones the solve is not even tried (it cannot determine 9 parameters).
SCORE_DISTINCT_DEG = MERGE_DEG


def consistency(means: np.ndarray) -> tuple[float, str]:
    """How well rest means (K, 3), in any units, fit one 9-parameter calibration.

    A Gauss-Newton solve with |a| = 1 (so residuals are fractions of g whatever the units);
    the score is the residual standard deviation sqrt(sum r^2 / (K - 9)). If the solve cannot
    run (fewer than 9 distinct directions) or converge in SCORE_MAX_ITER iterations, the algebraic ellipsoid fit's residual stands in
    (about twice the norm error, halved). Returns (score, method).
    """
    means = np.asarray(means, float)
    k = len(means)
    if k <= 9:
        return float("nan"), "none"
    from .solvers import solve

    centre = 0.5 * (means.max(axis=0) + means.min(axis=0))  # rough: the bias, in any units
    try:
        if distinct_directions(unit_directions(means - centre), SCORE_DISTINCT_DEG, at_most=9) < 9:
            raise ValueError("fewer than 9 distinct directions: the 9 parameters are not determined")
        res = solve(means, None, method="gn", max_iter=SCORE_MAX_ITER)
        if res.converged and np.all(np.isfinite(res.residuals)):
            return float(np.sqrt(np.sum(res.residuals**2) / (k - 9))), "gn"
    except (ValueError, np.linalg.LinAlgError):
        pass
    centre = means.mean(axis=0)
    spread = float(np.sqrt(np.mean(np.sum((means - centre) ** 2, axis=1)))) or 1.0
    y = (means - centre) / spread
    x_, y_, z_ = y.T
    design = np.column_stack([x_ * x_, y_ * y_, z_ * z_, 2 * x_ * y_, 2 * x_ * z_, 2 * y_ * z_, 2 * x_, 2 * y_, 2 * z_])
    coef, *_ = np.linalg.lstsq(design, np.ones(k), rcond=None)
    r = design @ coef - 1.0
    return float(0.5 * np.sqrt(np.sum(r * r) / (k - 9))), "ellipsoid"


# ---------------------------------------------------------------------------------------------
# what is not a rest: samples no accelerometer produces, drifting "rests", clipped axes

# A sample is impossible when not finite or when |a| exceeds this many times the recording's
# median |a| (about 1 g in any units): no calibration session reads 1000 g.
IMPOSSIBLE_FACTOR = 1000.0
# A rest's mean may wander (drift_ratio) by at most this many times its sample noise. Over the
# ~300 rests of the realdata recordings the worst is 5.9 (a hand-held phone; xsens warming up
# over its 50 s first rest: 4.4); a board turned at 2 deg/s wanders 10-30x its noise in a second.
DRIFT_LIMIT = 8.0
# The blocks of drift_ratio's second view: a quarter second, at least 8 samples.
DRIFT_BLOCK_S = 0.25
# A rest is clipped on an axis when at least this fraction of its samples sit exactly on the
# recording's extreme value of that axis, or on a plausible full scale.
CLIPPED_FRACTION = 0.5
# Full scales of real parts: +-2/4/8/16 g, and the limits of 8- to 24-bit ADCs (signed or not).
FULL_SCALES_G = (2.0, 4.0, 8.0, 16.0)
ADC_LIMITS = tuple(sorted({float(v) for bits in (8, 10, 12, 14, 16, 18, 20, 24)
                           for v in (2**bits - 1, 2 ** (bits - 1) - 1, -(2 ** (bits - 1)))}))


def plausible_samples(x: np.ndarray) -> np.ndarray:
    """(n,) True for samples an accelerometer can produce: finite, |a| <= IMPOSSIBLE_FACTOR x the
    median |a| of the finite samples (no limit when that median is 0)."""
    if len(x) and _all_plausible(x):
        return np.ones(len(x), dtype=bool)
    finite = np.all(np.isfinite(x), axis=1)
    if not finite.any():
        return finite
    norm = np.sqrt(np.einsum("ij,ij->i", np.where(finite[:, None], x, 0.0), np.where(finite[:, None], x, 0.0)))
    med = float(np.median(norm[finite]))
    if med > 0:
        finite &= norm <= IMPOSSIBLE_FACTOR * med
    return finite


# Relative slack of the shortcut's bounds: far above the rounding of |a|^2 (a few 1e-16), far
# below anything that could change a verdict.
_BOUND_SLACK = 1e-9


def _all_plausible(x: np.ndarray) -> bool:
    """True when every sample is certainly plausible, decided without sorting n norms: all
    finite, and the largest |a| within IMPOSSIBLE_FACTOR x a level the median |a| provably
    reaches (fewer than half the samples lie below it). False: decide sample by sample."""
    x = np.asarray(x, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        level = 0.25 * float(np.median(_squared_norms(x[:: max(len(x) // 4096, 1)])))  # (half a guess of the median |a|)^2
        if not level > 0:
            return False
        top, below = 0.0, 0
        for i in range(0, len(x), CHUNK):
            sq = _squared_norms(x[i : i + CHUNK])
            chunk_top = float(sq.max())
            if not np.isfinite(chunk_top):  # a component is NaN or infinite (or |a|^2 overflows)
                return False
            top = max(top, chunk_top)
            below += int(np.count_nonzero(sq < level))
    if below > (len(x) - 1) // 2:
        return False
    floor_norm = np.sqrt(level) * (1 - _BOUND_SLACK)  # the median |a| is at least this
    return top * (1 + _BOUND_SLACK) <= (IMPOSSIBLE_FACTOR * floor_norm) ** 2


def _squared_norms(x: np.ndarray) -> np.ndarray:
    """|a|^2 of each sample (n, 3)."""
    sq = x[:, 0] * x[:, 0]
    sq += x[:, 1] * x[:, 1]
    sq += x[:, 2] * x[:, 2]
    return sq


def drift_ratio(seg: np.ndarray, step: np.ndarray, block: int) -> float:
    """How far a rest's mean wanders, in units of its own sample noise (the worst axis).

    Two views, the larger wins: the end-to-end change of the straight line fitted to each axis
    over the scatter about that line (a steady drift of a short rest), and the range of the
    means of consecutive blocks of ``block`` samples over the scatter within the blocks (a long
    "rest" that turns, where a line fits badly). The scatter is never taken below the
    quantisation step / sqrt 12. White noise gives about 1-2 on either view.
    """
    n = len(seg)
    if n < 3:
        return 0.0
    q = np.where(np.isfinite(step), step, 0.0) / np.sqrt(12.0)
    u = np.arange(n) - (n - 1) / 2.0
    c = seg - seg.mean(axis=0)
    slope = (u @ c) / float(u @ u)
    resid = c - np.outer(u, slope)
    sd = np.maximum(np.sqrt(np.sum(resid * resid, axis=0) / (n - 2)), q)
    ratios = [_ratio(np.abs(slope) * (n - 1), sd)]
    nb = n // block if block >= 2 else 0
    if nb >= 2:
        blocks = c[: nb * block].reshape(nb, block, -1)
        means = blocks.mean(axis=1)
        within = np.sqrt(np.sum((blocks - means[:, None, :]) ** 2, axis=(0, 1)) / (nb * (block - 1)))
        ratios.append(_ratio(means.max(axis=0) - means.min(axis=0), np.maximum(within, q)))
    return float(max(ratios))


def _ratio(change: np.ndarray, sd: np.ndarray) -> float:
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(sd > 0, change / sd, np.where(change > 0, np.inf, 0.0))
    return float(np.max(r))


def _full_scale_values(units: str | None) -> np.ndarray:
    """The plausible full scales in these units (none known when the units are not given)."""
    if units == "counts":
        return np.array(ADC_LIMITS)
    if units not in ("g", "m/s^2"):
        return np.zeros(0)
    v = np.array(FULL_SCALES_G) * (9.80665 if units == "m/s^2" else 1.0)
    return np.concatenate([v, -v])


def clipped_axes(seg: np.ndarray, lo: np.ndarray, hi: np.ndarray, units: str | None = None) -> list[tuple[int, float]]:
    """(axis, value) for each axis of a rest pinned at the recording's extreme (lo/hi per axis)
    or at a plausible full scale: CLIPPED_FRACTION of its samples on exactly that value."""
    out = []
    n = len(seg)
    fs = _full_scale_values(units)
    vmin, vmax = seg.min(axis=0), seg.max(axis=0)
    for i in range(seg.shape[1]):
        v = seg[:, i]
        candidates = [e for e in (hi[i], lo[i]) if vmin[i] <= e <= vmax[i]]
        near = fs[(fs >= vmin[i] * (1 - 1e-3) - 1e-12) & (fs <= vmax[i] * (1 + 1e-3) + 1e-12)] if len(fs) else fs
        hit = next((float(e) for e in candidates if np.count_nonzero(v == e) >= CLIPPED_FRACTION * n), None)
        if hit is None and len(near):
            vals, counts = np.unique(v, return_counts=True)
            j = int(np.argmax(counts))
            if counts[j] >= CLIPPED_FRACTION * n and np.any(np.isclose(vals[j], near, rtol=1e-3, atol=0)):
                hit = float(vals[j])
        if hit is not None:
            out.append((i, hit))
    return out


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
        mu = seg.mean(axis=0)
        sd = np.maximum(_std(seg, mu), q)
        if not np.all(sd > 0):
            out.append((a, b))
            continue
        lo = out[-1][1] if out else 0
        hi = ranges[k + 1][0] if k + 1 < len(ranges) else len(x)
        new_a = _change_point(x, mu, sd, max(a - reach, lo), a, min(a + reach, b - 2), start=True)
        new_b = _change_point(x, mu, sd, max(b - reach, new_a + 2), b, min(b + reach, hi), start=False)
        out.append((new_a, new_b) if new_b - new_a >= 2 else (a, b))
    return out


def _std(seg: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """seg.std(axis=0, ddof=1) given seg.mean(axis=0): the same numbers, by numpy's own steps,
    without a second pass for the mean."""
    d = seg - mean
    np.square(d, out=d)
    return np.sqrt(d.sum(axis=0) / (len(seg) - 1))


def _change_point(x, mu, sd, lo: int, edge: int, hi: int, start: bool) -> int:
    """The best edge in [lo, hi]: inside [edge, hi] for a start (trimming) the cost per sample
    is EDGE_CHI2, outside EDGE_CHI2_GROW (mirror for an end)."""
    if hi <= lo:
        return edge
    idx = np.arange(lo, hi)
    z = np.sum(((x[lo:hi] - mu) / sd) ** 2, axis=1)
    inside = idx >= edge if start else idx < edge
    z = z - np.where(inside, EDGE_CHI2, EDGE_CHI2_GROW)
    if start:  # cost of starting at lo + j: the samples from there on
        cost = np.concatenate([np.cumsum(z[::-1])[::-1], [0.0]])
    else:  # cost of ending at lo + j: the samples before
        cost = np.concatenate([[0.0], np.cumsum(z)])
    return lo + int(np.argmin(cost))


@dataclass
class _Screen:
    """What screening a candidate's rests keeps and why it drops the others."""

    kept: list[tuple[int, int]]
    drifting: list[tuple[int, int, float]]
    clipped: list[tuple[int, int, list[tuple[int, float]]]]
    # rests dropped as pieces of a slow turn (screen_still_periods), with their period's drift_ratio
    turning: list[tuple[int, int, float]] = field(default_factory=list)


class _BlockStats:
    """Sums over consecutive blocks of the whole recording, computed once, so that screening
    the rests of every candidate of the sweep costs O(blocks) per rest, not O(samples):
    block means and within-block sums of squares (drift_ratio's two views on whole blocks), and
    per-block counts of samples on each axis's extreme value or near a full scale (clipping).
    ``lo``/``hi`` (per axis) default to the recording's own extremes."""

    def __init__(self, x: np.ndarray, block: int, lo: np.ndarray | None, hi: np.ndarray | None, units: str | None):
        self.x, self.block, self.units = x, int(block), units
        self.fs = np.sort(_full_scale_values(units))
        nb = len(x) // self.block
        sums, sq = np.zeros((nb, 3)), np.zeros((nb, 3))
        bmin, bmax = np.zeros((nb, 3)), np.zeros((nb, 3))
        per = max(CHUNK // self.block, 1)  # blocks per chunk: bounded temporaries
        for j0 in range(0, nb, per):
            j1 = min(j0 + per, nb)
            xb = x[j0 * self.block : j1 * self.block].reshape(j1 - j0, self.block, 3)
            sums[j0:j1] = xb.sum(axis=1)
            sq[j0:j1] = np.einsum("ijk,ijk->ik", xb, xb)
            rows = np.ascontiguousarray(xb.transpose(2, 0, 1))  # axis, block, sample: fast extremes
            bmin[j0:j1], bmax[j0:j1] = rows.min(axis=2).T, rows.max(axis=2).T
        self.lo, self.hi = _extremes(x, nb * self.block, bmin, bmax) if lo is None or hi is None else (lo, hi)
        self.means = sums / self.block
        self.within = sq - sums * sums / self.block  # within-block sum of squares
        self.flag_counts = self._count_flags(bmin, bmax)
        self._flag_cum = np.concatenate([np.zeros((1, 3, 3), np.int64), np.cumsum(self.flag_counts, axis=0)])

    def _count_flags(self, bmin: np.ndarray, bmax: np.ndarray) -> np.ndarray:
        """Per block (nb, 3 axes, 3 kinds) the counts of ``_flags``, looking at the samples only of
        the blocks whose range can hold a flagged value (lo or hi within an axis's range, or a
        full scale within it widened by the 0.1 % tolerance): the others count none."""
        counts = np.zeros((len(bmin), 3, 3), dtype=np.int64)
        holds_hi = (bmin <= self.hi) & (self.hi <= bmax)  # (the recording's own extremes: bmax == hi)
        holds_lo = (bmin <= self.lo) & (self.lo <= bmax)
        maybe = np.any(holds_hi | holds_lo | np.isnan(bmin) | np.isnan(bmax), axis=1)
        if len(self.fs):
            tol = 1.001e-3 * np.maximum(np.abs(bmin), np.abs(bmax))
            i = np.searchsorted(self.fs, bmin - tol)
            maybe |= np.any((i < len(self.fs)) & (self.fs[np.minimum(i, len(self.fs) - 1)] <= bmax + tol), axis=1)
        blocks = self.x[: len(bmin) * self.block].reshape(len(bmin), self.block, 3)
        per = max(CHUNK // self.block, 1)
        where = np.flatnonzero(maybe)
        for i in range(0, len(where), per):  # bounded temporaries
            j = where[i : i + per]
            counts[j] = self._flags(blocks[j]).sum(axis=1)
        return counts

    def _flags(self, xs: np.ndarray) -> np.ndarray:
        """(..., 3 axes, 3 kinds) booleans: on hi, on lo, within 0.1 % of a full scale."""
        on_hi, on_lo = xs == self.hi, xs == self.lo
        if len(self.fs):
            i = np.clip(np.searchsorted(self.fs, xs), 1, len(self.fs) - 1) if len(self.fs) > 1 else np.zeros(xs.shape, int)
            near = np.minimum(np.abs(xs - self.fs[i]), np.abs(xs - self.fs[np.maximum(i - 1, 0)]))
            near_fs = near <= 1e-3 * np.abs(xs)
        else:
            near_fs = np.zeros(xs.shape, bool)
        return np.stack([on_hi, on_lo, near_fs], axis=-1)

    def maybe_clipped(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """For each rest x[a:b], whether clipped_axes may find an axis: the counts of the whole
        blocks inside it (with a margin for its partial ends) reach CLIPPED_FRACTION, or, for a
        rest shorter than two blocks, its samples' counts do. False: certainly not clipped."""
        j0, j1 = -(-a // self.block), b // self.block
        out = np.zeros(len(a), dtype=bool)
        wide = j1 - j0 >= 2
        counts = self._flag_cum[j1[wide]] - self._flag_cum[j0[wide]]
        n = (j1 - j0)[wide] * self.block
        out[wide] = np.any(counts + 2 * self.block >= CLIPPED_FRACTION * (n + 2 * self.block)[:, None, None], axis=(1, 2))
        for k in np.flatnonzero(~wide).tolist():
            out[k] = np.any(self._flags(self.x[a[k] : b[k]]).sum(axis=0) >= CLIPPED_FRACTION * (b[k] - a[k]))
        return out

    def drift(self, a: int, b: int, step: np.ndarray) -> float:
        """drift_ratio of x[a:b]; on the whole blocks inside it when there are at least four."""
        j0, j1 = -(-a // self.block), b // self.block
        if j1 - j0 < 4:
            return drift_ratio(self.x[a:b], step, self.block)
        q = np.where(np.isfinite(step), step, 0.0) / np.sqrt(12.0)
        m = self.means[j0:j1]
        sd = np.maximum(np.sqrt(self.within[j0:j1].sum(axis=0) / ((j1 - j0) * (self.block - 1))), q)
        u = np.arange(j1 - j0) - (j1 - j0 - 1) / 2.0
        slope = (u @ (m - m.mean(axis=0))) / float(u @ u)  # per block
        change = np.abs(slope) * (b - a - 1) / self.block
        return max(_ratio(change, sd), _ratio(m.max(axis=0) - m.min(axis=0), sd))

    def surely_steady(self, a: np.ndarray, b: np.ndarray, step: np.ndarray) -> np.ndarray:
        """For each rest x[a:b], True when its ``drift`` is certainly within DRIFT_LIMIT: the same
        two views computed for all rests at once (rounded differently, hence the margin).
        False: not certain, ``drift`` decides (rests of fewer than four whole blocks, a drift
        near or beyond the limit, noise too small beside the signal to trust the rounding)."""
        j0, j1 = -(-a // self.block), b // self.block
        out = np.zeros(len(a), dtype=bool)
        sel = np.flatnonzero(j1 - j0 >= 4)
        if not len(sel):
            return out
        first, count = j0[sel], (j1 - j0)[sel]
        offsets = np.concatenate([[0], np.cumsum(count)[:-1]])
        blocks = np.arange(int(count.sum())) - np.repeat(offsets - first, count)
        m = self.means[blocks]
        centred = m - np.repeat(np.add.reduceat(m, offsets, axis=0) / count[:, None], count, axis=0)
        u = (blocks - np.repeat(first, count)) - np.repeat((count - 1) / 2.0, count)
        slope = np.add.reduceat(u[:, None] * centred, offsets, axis=0) / (count * (count * count - 1) / 12.0)[:, None]
        q = np.where(np.isfinite(step), step, 0.0) / np.sqrt(12.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            sd = np.maximum(np.sqrt(np.add.reduceat(self.within[blocks], offsets, axis=0)
                                    / (count * (self.block - 1))[:, None]), q)
            change = np.abs(slope) * ((b - a)[sel] - 1)[:, None] / self.block
            top, bottom = np.maximum.reduceat(m, offsets, axis=0), np.minimum.reduceat(m, offsets, axis=0)
            ratio = np.maximum(change, top - bottom) / sd
            trusted = sd > 1e-9 * np.maximum(np.abs(top), np.abs(bottom))
        out[sel] = np.all(trusted & (ratio <= DRIFT_LIMIT * (1 - _DRIFT_MARGIN)), axis=1)
        return out


# Relative margin of the vectorised drift screen: a rest it calls steady has a drift below
# (1 - this) x DRIFT_LIMIT, far beyond the rounding differences of its sums (< 1e-9 of it).
_DRIFT_MARGIN = 1e-3


def _extremes(x: np.ndarray, whole: int, bmin: np.ndarray, bmax: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis min and max of x (n, 3) from its blocks' extremes and the samples after them."""
    parts_lo = [bmin.min(axis=0)] if len(bmin) else []
    parts_hi = [bmax.max(axis=0)] if len(bmax) else []
    if whole < len(x):
        parts_lo.append(x[whole:].min(axis=0))
        parts_hi.append(x[whole:].max(axis=0))
    if not parts_lo:
        return np.zeros(3), np.zeros(3)
    return np.min(parts_lo, axis=0), np.max(parts_hi, axis=0)


def screen_rests(x: np.ndarray, ranges: list[tuple[int, int]], step: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 units: str | None = None, block: int = 8, cache: dict | None = None,
                 stats: _BlockStats | None = None) -> _Screen:
    """Drop the rests whose mean drifts beyond their noise (not rests: a slow turn) and those
    with an axis clipped at full scale (their mean is not the reading of gravity). ``cache``
    keeps verdicts per range across the sweep's candidates; ``stats`` makes each O(blocks), and
    the clearly clean rests are told apart for all ranges at once."""
    out = _Screen([], [], [])
    cache = {} if cache is None else cache
    stats = stats or _BlockStats(x, block, lo, hi, units)
    todo = [r for r in dict.fromkeys(ranges) if r not in cache]
    if todo:
        a, b = np.array(todo, dtype=np.int64).reshape(-1, 2).T
        maybe, steady = stats.maybe_clipped(a, b), stats.surely_steady(a, b, step)
        for (ra, rb), may_clip, calm in zip(todo, maybe.tolist(), steady.tolist()):
            clip = clipped_axes(x[ra:rb], stats.lo, stats.hi, stats.units) if may_clip else []
            if clip:
                cache[(ra, rb)] = ("clipped", clip)
            else:
                cache[(ra, rb)] = ("steady", None) if calm else ("drift", stats.drift(ra, rb, step))
    for a, b in ranges:
        kind, val = cache[(a, b)]
        if kind == "clipped":
            out.clipped.append((a, b, val))
        elif kind == "drift" and val > DRIFT_LIMIT:
            out.drifting.append((a, b, val))
        else:
            out.kept.append((a, b))
    return out


# A still period that wanders (its span's drift_ratio above DRIFT_LIMIT) is a slow turn when its
# rests drift within themselves too: the mean over its rests and axes of the squared t statistic
# of each rest's own slope (1 for a still sensor with white noise) is above this. Two rests with
# a gentle tilt between them wander as a period but each is still: on the realdata recordings
# (lis3dh phone, 11 such periods) the mean is 0.9-1.1; steady turns of 2-10 deg/s read at any
# rate from 10 Hz give 6.5 and more (most above 20). A single rest's slope t grows with its
# length in samples, so it is not judged alone: a long rest with a slow thermal drift (xsens:
# up to 130) is steady against its noise, which is what drift_ratio asks.
TURN_SLOPE_T2 = 4.0
# ... and when those rests' own slopes carry this fraction of the step between neighbours (the
# median pair): a typical pair of a steady turn carries 0.3-1.3, the lis3dh phone's tilted
# pairs (one of them drifting, mean slope t^2 12) 0.01 at most.
TURN_CARRIED = 0.1


def slope_t2(seg: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Per axis, the squared t statistic of the slope of a straight line fitted to a rest's
    samples (slope over its standard error from the scatter about the line, the scatter never
    below the quantisation step / sqrt 12): about 1 on average for a still sensor, whatever the
    rest's length or sample rate; large for a rest that is turning, however slowly."""
    n = len(seg)
    if n < 4:
        return np.zeros(seg.shape[1])
    q = np.where(np.isfinite(step), step, 0.0) / np.sqrt(12.0)
    u = np.arange(n) - (n - 1) / 2.0
    uu = float(u @ u)
    c = seg - seg.mean(axis=0)
    slope = (u @ c) / uu
    resid = c - np.outer(u, slope)
    sd = np.maximum(np.sqrt(np.sum(resid * resid, axis=0) / (n - 2)), q)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(sd > 0, slope * np.sqrt(uu) / sd, 0.0)
    return t * t


def _turns(x: np.ndarray, rests: list[tuple[int, int]], step: np.ndarray) -> bool:
    """Whether the rests of one wandering still period are a slow turn: they drift within
    themselves (mean ``slope_t2`` above TURN_SLOPE_T2) and their own drift accounts for the step
    from one to the next (``carried_fraction`` of a typical neighbour pair above TURN_CARRIED)."""
    if float(np.mean([slope_t2(x[a:b], step) for a, b in rests])) <= TURN_SLOPE_T2:
        return False
    carried = [abs(carried_fraction(x[a0:b0], x[a1:b1], (a1 + b1 - a0 - b0) / 2.0))
               for (a0, b0), (a1, b1) in zip(rests[:-1], rests[1:])]
    return float(np.median(carried)) > TURN_CARRIED


def carried_fraction(first: np.ndarray, second: np.ndarray, distance: float) -> float:
    """How much of the step between two neighbouring rests' means their own slopes carry: the
    pooled slope (per sample) of both, times the ``distance`` between their centres (samples),
    along the step, over the step. About 1 when they are pieces of one steady turn; about 0 for
    two still rests with a tilt between them (the step happens in the gap)."""
    d = second.mean(axis=0) - first.mean(axis=0)
    dd = float(d @ d)
    if not dd > 0:
        return 0.0
    num, den = np.zeros(first.shape[1]), 0.0
    for seg in (first, second):
        n = len(seg)
        u = np.arange(n) - (n - 1) / 2.0
        num += u @ (seg - seg.mean(axis=0))  # slope x sum(u^2): pooled with weights sum(u^2)
        den += float(u @ u)
    if not den > 0:
        return 0.0
    return float((num / den) @ d) * distance / dd


def still_periods(stat: np.ndarray, runs: list[tuple[int, int]], moving_threshold: float) -> np.ndarray:
    """For each quiet run [j0, j1) (sorted, as ``quiet_runs`` gives them), the number of the still
    period it belongs to: consecutive runs share one when no window between them rises above
    ``moving_threshold`` (the hysteresis level at which the still segmenter calls it moving),
    i.e. nothing moved the board between them. Pieces of one run cut at the maximum rest length
    start a period of their own (each is judged whole already)."""
    if not runs:
        return np.zeros(0, dtype=np.int64)
    j = np.asarray(runs, dtype=np.int64).reshape(-1, 2)
    new = np.ones(len(j) - 1, dtype=bool)
    gap = j[1:, 0] > j[:-1, 1]
    if gap.any():
        bounds = np.column_stack([j[:-1, 1][gap], j[1:, 0][gap]]).ravel()
        top = np.maximum.reduceat(stat, bounds)[::2]  # the highest window of each gap (all bounds < len(stat))
        new[gap] = ~(top <= moving_threshold)  # NaN and inf windows are moving
    return np.concatenate([[0], np.cumsum(new)])


def screen_still_periods(stat: np.ndarray, runs: list[tuple[int, int]], moving_threshold: float, window: int,
                         trim: int, screen: _Screen, stats: _BlockStats, step: np.ndarray) -> _Screen:
    """Drop the kept rests of every still period (``still_periods``) that is a slow turn: rests
    with no move between them are one stretch of the board's motion, and when that stretch's
    mean wanders beyond its noise (drift_ratio over all its samples) while its rests drift
    within themselves (``slope_t2`` above TURN_SLOPE_T2 on average), its quiet runs were a
    steady turn cut by noise, not rests. Both tests count samples, not seconds. A genuine rest
    split by a knock stays (its pieces point the same way), and so do two still rests with a
    gentle tilt between them (each is steady inside).

    Why: a rest's own drift test sees only its own length, and the windowed variance only a
    window; both are set in seconds, so at a sample rate assumed too low a steady turn of a
    few degrees per second falls into hundreds of short "rests", each too short to show its
    drift. The still period is as long as the turn, whatever the rate."""
    if len(screen.kept) < 2:
        return screen
    period = still_periods(stat, runs, moving_threshold)
    owner: dict[tuple[int, int], int] = {}
    for (j0, j1), g in zip(runs, period.tolist()):
        a, b = _sample_range(j0, j1, window, trim)
        owner[(a, min(b, len(stats.x)))] = g
    span: dict[int, list[int]] = {}  # first sample of the period's first kept rest, end of its last
    members: dict[int, int] = {}
    for a, b in screen.kept:  # in order
        g = owner[(a, b)]
        span.setdefault(g, [a, b])[1] = b
        members[g] = members.get(g, 0) + 1
    ratio = {g: stats.drift(span[g][0], span[g][1], step) for g, m in members.items() if m >= 2}
    wandering = {g for g, r in ratio.items() if r > DRIFT_LIMIT}
    if not wandering:
        return screen
    inside: dict[int, list[tuple[int, int]]] = {}
    for a, b in screen.kept:
        if owner[(a, b)] in wandering:
            inside.setdefault(owner[(a, b)], []).append((a, b))
    turning = {g for g, rests in inside.items() if _turns(stats.x, rests, step)}
    if not turning:
        return screen
    kept = [r for r in screen.kept if owner[r] not in turning]
    dropped = [(a, b, ratio[owner[(a, b)]]) for a, b in screen.kept if owner[(a, b)] in turning]
    return _Screen(kept, screen.drifting, screen.clipped, sorted(screen.turning + dropped))


# ---------------------------------------------------------------------------------------------
# offline


@dataclass
class SweepRow:
    """One candidate multiplier of the offline sweep (for the CLI and the report)."""

    multiplier: float | None
    threshold: float
    poses: int
    samples: int
    score: float | None
    method: str
    chosen: bool = False
    note: str = ""

    def to_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in asdict(self).items()}


@dataclass
class DetectionResult:
    """Rests found in a recording and how: the poses, the chosen multiplier and threshold, the
    noise floor (input units squared, windowed variance trace), the window (samples) and the
    per-multiplier table."""

    poses: list[Pose]
    multiplier: float | None
    threshold: float
    noise_floor: float
    window: int
    rate_hz: float
    table: list[SweepRow]
    config: DetectorConfig
    n_samples: int
    score: float | None = None
    score_method: str = "none"
    message: str = ""
    extra: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def intervals(self) -> np.ndarray:
        """(K, 2) sample ranges [start, end) of the poses."""
        return np.array([[p.i_start, p.i_end] for p in self.poses], dtype=int).reshape(-1, 2)

    def summary(self) -> dict:
        """JSON-ready description (the calibration file's detection entry, the report)."""
        return {
            "poses": len(self.poses),
            "multiplier": self.multiplier,
            "threshold": float(self.threshold),
            "noise_floor": float(self.noise_floor),
            "noise_rms_per_axis": float(np.sqrt(self.noise_floor / 3)) if self.noise_floor > 0 else 0.0,
            "window": int(self.window),
            "window_s": float(self.window / self.rate_hz) if self.rate_hz else None,
            "rate_hz": float(self.rate_hz),
            "score": self.score,
            "score_method": self.score_method,
            "table": [r.to_dict() for r in self.table],
            "message": self.message,
            **({"notes": list(self.notes)} if self.notes else {}),
            **self.extra,
        }

    def format_table(self) -> str:
        """The sweep as a small text table."""
        lines = ["   k   threshold  poses  samples  score (g)", "  --  ----------  -----  -------  ---------"]
        for r in self.table:
            k = "  -" if r.multiplier is None else f"{r.multiplier:4.1f}"
            sc = "      -  " if r.score is None or not np.isfinite(r.score) else f"{r.score:9.2e}"
            mark = "  <- chosen" if r.chosen else ""
            note = f"  ({r.note})" if r.note else ""
            lines.append(f"{k}  {r.threshold:10.3e}  {r.poses:5d}  {r.samples:7d}  {sc}{mark}{note}")
        return "\n".join(lines)


def _rate(t: np.ndarray) -> float:
    if len(t) < 2:
        raise ValueError("rest detection needs at least two samples to know the sample rate")
    dt = median_exact(np.diff(t))
    if not dt > 0:
        raise ValueError(f"timestamps do not increase (median step {dt} s): cannot know the sample rate")
    return 1.0 / dt


# Segment sums go through the recording a region of this many samples at a time: one
# contiguous copy of a region's axes, extended to the end of the longest rest starting in it
# (so bounded by the region plus the longest rest: max_rest_s, 120 s by default), and fast sums.
_REGION = 1 << 18


def _segment_means_many(x: np.ndarray, range_lists: list[list[tuple[int, int]]]) -> list[np.ndarray]:
    """Means of x over each list of disjoint, sorted ranges [a, b) (the sweep's candidates'
    rests) in one O(n) pass: one copy of each region of the recording (and of the rests that
    start in it) serves them all, with the same sums as reduceat over rows of three (a range's sum depends only on
    its own samples); empty lists cost nothing."""
    bounds = [np.array(r, dtype=np.int64).reshape(-1, 2) for r in range_lists]
    sums = [np.zeros((len(b), x.shape[1])) for b in bounds]
    for r0 in range(0, len(x), _REGION):
        starting = [np.flatnonzero((b[:, 0] >= r0) & (b[:, 0] < r0 + _REGION)) for b in bounds]
        if not any(len(i) for i in starting):
            continue
        r1 = max(int(b[i, 1].max()) for b, i in zip(bounds, starting) if len(i))  # the last range ends here
        rows = np.ascontiguousarray(x[r0 : max(r1, min(r0 + _REGION, len(x)))].T)
        for out, b, i in zip(sums, bounds, starting):
            if len(i):
                idx = _reduceat_index(b[i] - r0, rows.shape[1])
                for k, row in enumerate(rows):
                    out[i, k] = np.add.reduceat(row, idx)[::2]
    return [sm / (b[:, 1] - b[:, 0]).astype(float).reshape(-1, 1) for sm, b in zip(sums, bounds)]


def _reduceat_index(ranges, n: int) -> np.ndarray:
    """reduceat indices whose even segments are the ranges (a last end at n is implied)."""
    flat = np.asarray(ranges, dtype=np.int64).ravel()
    return flat[:-1] if len(flat) and flat[-1] >= n else flat


def _runs_to_ranges(runs, window: int, trim: int, n: int) -> list[tuple[int, int]]:
    out = []
    for j0, j1 in runs:
        a, b = _sample_range(j0, j1, window, trim)
        b = min(b, n)
        if b - a >= 2:
            out.append((a, b))
    return out


def detect_offline(
    t: np.ndarray,
    acc: np.ndarray,
    config: DetectorConfig | None = None,
    temp: np.ndarray | None = None,
    rate_hz: float | None = None,
    units: str | None = None,
) -> DetectionResult:
    """Find the rests of a whole recording (samples acc (n, 3) at times t) in any units.

    Sweeps the multiplier unless the config fixes it or the threshold; see the module docstring.
    Samples no accelerometer produces are left out (counted; a rest around one stays whole);
    candidate rests that drift beyond their noise or sit clipped at full scale are dropped
    (``units`` names the full scales to look for), each said in ``notes``.
    """
    cfg = config or DetectorConfig()
    t = np.asarray(t, float)
    x = np.asarray(acc, float)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"acc must have shape (n, 3), got {x.shape}")
    if len(t) != len(x):
        raise ValueError(f"t has {len(t)} samples but acc has {len(x)}")
    rate = float(rate_hz) if rate_hz else _rate(t)
    n = len(x)
    notes: list[str] = []
    extra: dict = {}
    kept_idx = None
    good = plausible_samples(x)
    if not good.all():
        kept_idx = np.flatnonzero(good)
        bad = np.flatnonzero(~good)
        extra["rejected_samples"] = int(len(bad))
        notes.append(f"{len(bad)} sample(s) no accelerometer produces (not finite, or |a| above "
                     f"{IMPOSSIBLE_FACTOR:g}x the median) left out, the first at sample {int(bad[0])} "
                     f"(t {t[bad[0]]:.3f} s)")
        t, x = t[kept_idx], x[kept_idx]
        temp = None if temp is None else np.asarray(temp, float)[kept_idx]
    w = cfg.window(rate)
    min_len, max_len, trim = _lengths(cfg.min_rest_s, cfg.max_rest_s, cfg.edge_trim_s, rate)
    nk = len(x)
    mv = MovingVariance(w)
    stat = mv.push(x)
    if cfg.noise_floor is not None:
        floor = float(cfg.noise_floor)
    else:
        nf = NoiseFloor(cfg.floor_quantile)
        nf.update(stat)
        floor = nf.floor(minimum=mv.quantisation_floor)
    if len(stat) == 0:
        return DetectionResult([], cfg.multiplier, float("nan"), floor, w, rate, [], cfg, n,
                               message=f"{n} samples are fewer than one detection window ({w} samples)",
                               extra=extra, notes=notes)

    if cfg.threshold is not None:
        candidates = [(None, float(cfg.threshold))]
    elif cfg.multiplier is not None:
        candidates = [(float(cfg.multiplier), float(cfg.multiplier) * floor)]
    else:
        candidates = [(k, k * floor) for k in cfg.multipliers]

    block = max(int(round(DRIFT_BLOCK_S * rate)), 8)
    verdicts: dict = {}
    stats = _BlockStats(x, block, None, None, units)
    lo, hi = stats.lo, stats.hi
    rows: list[SweepRow] = []
    all_runs = quiet_runs(stat, [thr for _, thr in candidates], w, min_len, max_len)
    screens = [screen_still_periods(stat, runs, cfg.hysteresis * thr, w, trim,
                                    screen_rests(x, _runs_to_ranges(runs, w, trim, nk), mv.step, lo, hi, units, block,
                                                 verdicts, stats), stats, mv.step)
               for runs, (_, thr) in zip(all_runs, candidates)]
    scored = [sc.kept if len(candidates) > 1 and len(sc.kept) >= cfg.min_poses else [] for sc in screens]
    for (k, thr), sc, means in zip(candidates, screens, _segment_means_many(x, scored)):
        ranges = sc.kept
        samples = int(sum(b - a for a, b in ranges))
        if len(candidates) == 1:
            score, method, note = None, "none", "fixed"
        elif len(ranges) < cfg.min_poses:
            score, method, note = None, "none", f"fewer than {cfg.min_poses} rests"
        else:
            score, method = consistency(means)
            note = ""
            if not np.isfinite(score):
                score, note = None, "not scored"
        dropped = [f"{len(v)} {what}" for v, what in ((sc.drifting, "drifting"), (sc.clipped, "clipped"),
                                                      (sc.turning, "turning")) if v]
        if dropped:
            note = "; ".join(filter(None, [note, "dropped " + ", ".join(dropped)]))
        rows.append(SweepRow(k, thr, len(ranges), samples, score, method, note=note))

    best = _choose(rows, cfg.score_tolerance)
    rows[best].chosen = True
    chosen = rows[best]
    sc = screens[best]
    ranges = refine_edges(x, sc.kept, w // 2 + trim + 2, mv.step) if cfg.refine_edges else sc.kept
    poses = [pose_from_samples(t, x, a, b, temp) for a, b in ranges]
    if kept_idx is not None:  # sample numbers of the recording as given
        for p in poses:
            p.i_start, p.i_end = int(kept_idx[p.i_start]), int(kept_idx[p.i_end - 1]) + 1
    notes += _screen_notes(sc, t, kept_idx)
    extra.update(_screen_extra(sc, t, kept_idx))
    if len(poses) < cfg.min_poses:
        short = _short_segments(stat, candidates[-1][1], w, trim, nk, x, mv.step, rate, cfg, stats)
        if short is not None:
            extra["short_segments"] = short
    msg = ""
    if chosen.score is None and len(candidates) > 1:
        msg = f"no multiplier gave {cfg.min_poses} rests; kept the one with the most ({chosen.poses})"
    return DetectionResult(
        poses=poses,
        multiplier=chosen.multiplier,
        threshold=chosen.threshold,
        noise_floor=floor,
        window=w,
        rate_hz=rate,
        table=rows,
        config=cfg,
        n_samples=n,
        score=chosen.score,
        score_method=chosen.method,
        message=msg,
        extra=extra,
        notes=notes,
    )


def _original(i: int, kept_idx: np.ndarray | None) -> int:
    return int(i) if kept_idx is None else int(kept_idx[min(int(i), len(kept_idx) - 1)])


def _screen_notes(sc: _Screen, t: np.ndarray, kept_idx: np.ndarray | None) -> list[str]:
    notes = []
    if sc.clipped:
        a, b, clip = sc.clipped[0]
        axes = ", ".join(f"{'xyz'[i]} at {v:.6g}" for i, v in clip)
        notes.append(f"{len(sc.clipped)} rest(s) left out with an axis clipped at full scale (saturated), the first "
                     f"at t {t[a]:.1f}-{t[b - 1]:.1f} s ({axes}): its mean is not the reading of gravity; use a "
                     "wider range setting (e.g. +-4 g) or check the offset")
    if sc.drifting:
        a, b, r = sc.drifting[0]
        notes.append(f"{len(sc.drifting)} still-looking segment(s) left out because their mean drifts beyond their "
                     f"noise (a slow turn, not a rest), the first at t {t[a]:.1f}-{t[b - 1]:.1f} s ({r:.0f}x its noise, "
                     f"limit {DRIFT_LIMIT:g}x)")
    if sc.turning:
        a, b, r = sc.turning[0]
        notes.append(f"{len(sc.turning)} still-looking segment(s) left out because, taken with the segments next to "
                     f"them (no move in between), their mean drifts beyond their noise and each drifts inside: a slow "
                     f"continuous turn cut up by noise, not rests (judged in samples, whatever the sample rate), the "
                     f"first at t {t[a]:.1f}-{t[b - 1]:.1f} s ({r:.0f}x the noise, limit {DRIFT_LIMIT:g}x)")
    return notes


def _screen_extra(sc: _Screen, t: np.ndarray, kept_idx: np.ndarray | None) -> dict:
    out: dict = {}
    if sc.clipped:
        out["clipped_rests"] = [{"i_start": _original(a, kept_idx), "i_end": _original(b - 1, kept_idx) + 1,
                                 "t_start": float(t[a]), "t_end": float(t[b - 1]),
                                 "axes": {"xyz"[i]: v for i, v in clip}} for a, b, clip in sc.clipped]
    if sc.drifting:
        out["drifting_rests"] = [{"i_start": _original(a, kept_idx), "i_end": _original(b - 1, kept_idx) + 1,
                                  "t_start": float(t[a]), "t_end": float(t[b - 1]), "drift_over_noise": float(r)}
                                 for a, b, r in sc.drifting]
    if sc.turning:
        out["turning_rests"] = [{"i_start": _original(a, kept_idx), "i_end": _original(b - 1, kept_idx) + 1,
                                 "t_start": float(t[a]), "t_end": float(t[b - 1]), "drift_over_noise": float(r)}
                                for a, b, r in sc.turning]
    return out


def _short_segments(stat, thr, w, trim, n, x, step, rate, cfg, stats) -> dict | None:
    """The still segments (at the most permissive threshold, screened like rests) shorter than
    min_rest_s: how many, the longest, and the --min-rest that would keep up to min_poses."""
    runs = quiet_runs(stat, [thr], w, w, None)[0]
    sc = screen_rests(x, _runs_to_ranges(runs, w, trim, n), step, stats.lo, stats.hi, stats.units, stats.block,
                      stats=stats)
    sc = screen_still_periods(stat, runs, cfg.hysteresis * thr, w, trim, sc, stats, step)
    spans = np.array([(b - a + 2 * (w // 2 + trim)) / rate for a, b in sc.kept])  # back to the run's span
    spans = spans[spans < cfg.min_rest_s]
    if not len(spans):
        return None
    lengths = np.sort(spans)[::-1]
    kth = lengths[min(cfg.min_poses, len(lengths)) - 1]
    suggest = max(np.floor(kth * 10) / 10, 0.1)
    return {"count": int(len(lengths)), "longest_s": float(lengths[0]), "min_rest_s": float(cfg.min_rest_s),
            "suggested_min_rest_s": float(suggest)}


def _choose(rows: list[SweepRow], tolerance: float) -> int:
    """Lowest score; ties (within tolerance) go to the most samples (more data, not more
    fragments), then the most poses. Nothing scored: the most poses, then samples."""
    scored = [i for i, r in enumerate(rows) if r.score is not None]
    if scored:
        best = min(rows[i].score for i in scored)
        near = [i for i in scored if rows[i].score <= best * (1 + tolerance)]
        return max(near, key=lambda i: (rows[i].samples, rows[i].poses, -i))
    return max(range(len(rows)), key=lambda i: (rows[i].poses, rows[i].samples, -i))


def detect_recording(rec, config: DetectorConfig | None = None) -> DetectionResult:
    """``detect_offline`` on a calib_engine.recording.Recording."""
    return detect_offline(rec.t, rec.acc, config, temp=rec.temp)


# ---------------------------------------------------------------------------------------------
# online


class OnlineDetector:
    """Rest detection fed batch by batch (the live GUI): the offline core with one multiplier.

    ``feed(t, acc)`` returns the rests completed by this batch as Poses (sample indices count
    from the first sample fed). The noise floor adapts as data arrive (after ``warmup_s``
    worth of windows, whose decisions wait for it), unless the config fixes the threshold or
    the floor, or ``noise_floor`` is given. ``finish()`` closes a rest still open at the end.
    The state lags the newest sample by half a window (the window is centred).
    """

    def __init__(
        self,
        config: DetectorConfig | None = None,
        rate_hz: float = 100.0,
        noise_floor: float | None = None,
    ) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self.config = cfg = config or DetectorConfig()
        self.rate_hz = float(rate_hz)
        self.window = cfg.window(self.rate_hz)
        self.multiplier = float(cfg.multiplier if cfg.multiplier is not None else cfg.online_multiplier)
        min_len, max_len, self._trim = _lengths(cfg.min_rest_s, cfg.max_rest_s, cfg.edge_trim_s, self.rate_hz)
        self._mv = MovingVariance(self.window)
        self._seg = StillSegmenter(self.window, min_len, max_len, cfg.hysteresis)
        self._floor_est = NoiseFloor(cfg.floor_quantile)
        self._fixed_floor = noise_floor if noise_floor is not None else cfg.noise_floor
        self._warmup = max(int(round(cfg.warmup_s * self.rate_hz)), 1)
        self._pending: list[np.ndarray] = []
        self._n_pending = 0
        self._chunks: list[tuple[int, np.ndarray, np.ndarray, np.ndarray | None]] = []
        self._stat_chunks: list[tuple[int, np.ndarray]] = []
        self._min_len, self._max_len = min_len, max_len
        self.samples = 0
        self.poses: list[Pose] = []
        self.threshold = float(cfg.threshold) if cfg.threshold is not None else float("nan")
        self.noise_floor = float(self._fixed_floor) if self._fixed_floor is not None else float("nan")

    # -- state
    @property
    def adaptive(self) -> bool:
        return self.config.threshold is None and self._fixed_floor is None

    @property
    def warming_up(self) -> bool:
        return self.adaptive and (self._n_pending > 0 or self._floor_est.total < self._warmup)

    @property
    def still(self) -> bool:
        return bool(self._seg.still)

    @property
    def state(self) -> str:
        """'warming up', 'still' or 'moving'."""
        if self.warming_up:
            return "warming up"
        return "still" if self._seg.still else "moving"

    @property
    def still_duration(self) -> float:
        """Seconds the still state has lasted (its windows' span, comparable to min_rest_s); 0 when moving."""
        if not self._seg.still:
            return 0.0
        return (self._seg.next_j - self._seg.still_since + self.window - 1) / self.rate_hz

    @property
    def current_mean(self) -> np.ndarray | None:
        """Mean of the pose being collected (its quiet windows' centres so far), or None."""
        if not self._seg.quiet:
            return None
        a, b = _sample_range(self._seg.run_start, self._seg.next_j, self.window, 0)
        seg = self._samples(a, b)
        return None if seg is None else seg[1].mean(axis=0)

    # -- feeding
    def feed(self, t: np.ndarray, acc: np.ndarray, temp: np.ndarray | None = None) -> list[Pose]:
        """Add a batch (times (m,), samples (m, 3), optional temperature (m,)); return new rests."""
        t = np.asarray(t, float).reshape(-1)
        x = np.asarray(acc, float).reshape(-1, 3)
        if len(t) != len(x):
            raise ValueError(f"batch has {len(t)} times but {len(x)} samples")
        if len(x) == 0:
            return []
        tp = None if temp is None else np.asarray(temp, float).reshape(-1)
        self._chunks.append((self.samples, t, x, tp))
        self.samples += len(x)
        stat = self._mv.push(x)
        if len(stat):
            self._stat_chunks.append((self._mv.n_out - len(stat), stat))
        runs = self._process(stat, final=False)
        return self._emit(runs)

    def finish(self) -> list[Pose]:
        """End of stream: decide what waited for the warm-up and close an open rest."""
        runs = self._process(np.zeros(0), final=True)
        runs += self._seg.finish()
        return self._emit(runs)

    def _process(self, stat: np.ndarray, final: bool) -> list[tuple[int, int]]:
        if not self.adaptive:
            if self.config.threshold is None:
                self.threshold = self.multiplier * float(self._fixed_floor)
            return self._seg.push(stat, self.threshold)
        self._floor_est.update(stat)
        if self._n_pending or self._floor_est.total < self._warmup:
            self._pending.append(stat)
            self._n_pending += len(stat)
            if self._n_pending < self._warmup and not final:
                return []
            stat = np.concatenate(self._pending)
            self._pending, self._n_pending = [], 0
        if not len(stat):
            return []
        self.noise_floor = self._floor_est.floor(minimum=self._mv.quantisation_floor)
        self.threshold = self.multiplier * self.noise_floor
        return self._seg.push(stat, self.threshold)

    def _samples(self, a: int, b: int):
        """(t, x, temp) of absolute samples [a, b) from the buffer, or None if not all there."""
        if b <= a:
            return None
        ts, xs, temps = [], [], []
        have_temp = True
        for start, t, x, tp in self._chunks:
            end = start + len(x)
            if end <= a or start >= b:
                continue
            lo, hi = max(a, start) - start, min(b, end) - start
            ts.append(t[lo:hi])
            xs.append(x[lo:hi])
            if tp is None:
                have_temp = False
            else:
                temps.append(tp[lo:hi])
        if not xs:
            return None
        xx = np.concatenate(xs)
        if len(xx) != b - a:
            return None
        return np.concatenate(ts), xx, (np.concatenate(temps) if have_temp and temps else None)

    def _stats(self, j0: int, j1: int) -> np.ndarray:
        parts = []
        for start, st in self._stat_chunks:
            end = start + len(st)
            if end <= j0 or start >= j1:
                continue
            parts.append(st[max(j0, start) - start : min(j1, end) - start])
        return np.concatenate(parts) if parts else np.zeros(0)

    def _revalidate(self, runs: list[tuple[int, int]]) -> list[tuple[int, int]]:
        """Re-decide each finished rest with the floor known now.

        Early in a stream the floor can be too high (a stream that starts with a move); by the
        time a rest ends, its own quiet windows have pulled the floor down, and re-segmenting
        the rest's windows at today's threshold cuts the motion off, as offline would. With an
        unchanged threshold this returns the rest unchanged.
        """
        out = []
        for j0, j1 in runs:
            seg = StillSegmenter(self.window, self._min_len, None, self.config.hysteresis)
            st = self._stats(j0, j1)
            seg.next_j = j0
            sub = seg.push(st, self.threshold) + seg.finish()
            out.extend(sub)
        return out

    def _emit(self, runs: list[tuple[int, int]]) -> list[Pose]:
        out = []
        if self.adaptive and runs:
            self.noise_floor = self._floor_est.floor(minimum=self._mv.quantisation_floor)
            self.threshold = self.multiplier * self.noise_floor
            runs = self._revalidate(runs)
        for a, b in _runs_to_ranges(runs, self.window, self._trim, self.samples):
            got = self._samples(a, b)
            if got is None:
                continue
            tt, xx, tp = got
            pose = pose_from_samples(tt, xx, 0, len(xx), tp)
            pose.i_start, pose.i_end = a, b
            out.append(pose)
        self.poses.extend(out)
        self._drop_old()
        return out

    def _drop_old(self) -> None:
        """Forget samples no future pose can need (before the open rest or the undecided stats)."""
        first_j = self._seg.run_start if self._seg.quiet else self._seg.next_j
        keep_from = first_j + self.window // 2
        while self._chunks and self._chunks[0][0] + len(self._chunks[0][2]) <= keep_from:
            self._chunks.pop(0)
        while self._stat_chunks and self._stat_chunks[0][0] + len(self._stat_chunks[0][1]) <= first_j:
            self._stat_chunks.pop(0)
