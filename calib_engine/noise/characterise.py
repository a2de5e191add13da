"""What a still recording says about the sensor: noise density, bias instability, quantisation,
where it moves, and how long each rest of a calibration should be held.

Conventions (IEEE Std 952, as allan_variance_ros and imu_utils print them): the white-noise
density is the Allan deviation at tau = 1 s (in ug/sqrt(Hz)); a recording shorter than that is
extrapolated along the white-noise slope -1/2 from its longest tau that still falls at about that
slope, and says so; the bias instability is the minimum of the deviation divided by 0.664 (the
flicker floor's factor sqrt(2 ln 2 / pi)), at the averaging time ``tau_min``. A minimum at the
longest tau of the recording is not a minimum: the output says the curve is still falling.

A rest's mean is an average over its hold T, so its noise is the Allan deviation at T (for
white noise the variance of one T-average is exactly the Allan variance at T); beyond the minimum
the bias wanders and a longer hold makes the mean worse. The recommended hold is the shortest
that makes every axis's rest mean small against what the sigma gates in force need from each
rest (``RestBudget``), never shorter than the detector can find reliably and never longer than
the minimum's tau; while no axis shows a minimum yet (a short recording, the first rest of a live
session) the deviation is extrapolated along the white-noise slope beyond its longest tau.

``NoiseAnalyser`` takes blocks of (t, samples) and keeps bounded state whatever the length of
the stream (a file of hours, or a live board for as long as it is left): the Allan sums, running
moments, the smallest step per axis, and the largest windowed variance of the detector in chunks
of half a window (they mark where the recording moves). At most ``max_chunks`` chunks are kept:
beyond, neighbours are merged in pairs (the larger variance kept, the span joined) and the chunks
to come are twice as long, so a long recording's motion is placed to a coarser time (each chunk
spans up to 2 / ``max_chunks`` of the recording), never forgotten.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from calib_engine.detection.config import DetectorConfig
from calib_engine.detection.variance import MovingVariance, NoiseFloor
from calib_engine.noise.allan import AllanAccumulator, AllanResult
from calib_engine.sessions.recording import STANDARD_GRAVITY

AXES = ("x", "y", "z")
BIAS_INSTABILITY_FACTOR = 0.664  # sqrt(2 ln 2 / pi): the flicker floor of the Allan deviation
QUANTISED_LSB = 3.0  # noise within this many steps of the quantum: quantisation is said
MIN_REST_SAMPLES = 100  # a rest shorter than this many samples (imu_tk's shortest interval) is not advised
_QUANTUM_CHECK = 1 << 16  # consecutive differences kept per axis to check a quantum
MAX_CHUNKS = 1 << 16  # windowed-variance chunks kept (4.5 h at full resolution for 0.5 s windows)


def ug_per_unit(units: str, lsb_per_g: float | None = None, gravity: float | None = None) -> float:
    """Micro-g per unit of samples in ``units`` ("g", "m/s^2" at ``gravity``, "counts" at ``lsb_per_g``)."""
    if units == "g":
        return 1e6
    if units == "m/s^2":
        return 1e6 / float(gravity or STANDARD_GRAVITY)
    if units == "counts":
        if not lsb_per_g:
            raise ValueError("samples in counts need their LSB per g (--lsb-per-g) to be given in ug")
        return 1e6 / float(lsb_per_g)
    raise ValueError(f"unknown units {units!r}")


@dataclass
class RestBudget:
    """What the sigma gates need from each rest's mean: with ``poses`` rests spread over the
    sphere each bias and scale is seen by about a third of them, and the scale-bias coupling of
    the 9-parameter fit about doubles the variance, so sigma_b ~ sigma_rest * sqrt(6 / poses);
    the budget keeps a factor ``margin`` below the tighter of the two gates."""

    max_sigma_bias_g: float = 5e-3
    max_sigma_scale: float = 2e-3
    poses: int = 12
    margin: float = 2.0

    @property
    def per_rest_ug(self) -> float:
        gate_g = min(self.max_sigma_bias_g, self.max_sigma_scale * 1.0)
        return gate_g * 1e6 * math.sqrt(self.poses / 6.0) / self.margin

    def describe(self) -> str:
        return (f"the sigma gates (bias {self.max_sigma_bias_g * 1e3:g} mg, scale {self.max_sigma_scale * 100:g} %, "
                f"over {self.poses} rests)")


@dataclass
class AxisNoise:
    """One axis: density (ug/sqrt(Hz)), bias instability (ug) at ``tau_min_s``, the per-sample
    standard deviation (ug) and the smallest step between readings (ug; None when the readings
    show no quantum)."""

    noise_density_ug_per_rthz: float
    density_note: str
    bias_instability_ug: float
    tau_min_s: float
    minimum_reached: bool
    sample_std_ug: float
    quantum_ug: float | None
    quantised: bool

    def to_dict(self) -> dict:
        return {
            "noise_density_ug_per_rthz": self.noise_density_ug_per_rthz,
            "density_note": self.density_note,
            "bias_instability_ug": self.bias_instability_ug,
            "tau_min_s": self.tau_min_s,
            "minimum_reached": self.minimum_reached,
            "sample_std_ug": self.sample_std_ug,
            "quantum_ug": self.quantum_ug,
            "quantised": self.quantised,
        }


@dataclass
class NoiseReport:
    """The whole characterisation: per axis, the Allan curve (in ug), the recommended hold."""

    axes: dict[str, AxisNoise]
    allan: AllanResult  # adev in ug
    recommended_rest_s: float
    reason: str
    best_rest_s: float
    budget: RestBudget
    rate_hz: float
    n: int
    duration_s: float
    t_range: tuple[float, float]
    window_s: float
    window_variance_ug2: float  # the detector's windowed variance trace at rest, in ug^2
    window_variance: float = float("nan")  # the same in the samples' own units squared
    units: str = ""
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        lo, hi = self.allan.band()
        return {
            "format": "accelcal.noise",
            "format_version": 1,
            "axes": {a: self.axes[a].to_dict() for a in AXES},
            "recommended_rest_s": self.recommended_rest_s,
            "recommended_rest_reason": self.reason,
            "best_rest_s": self.best_rest_s,
            "gates": {"max_sigma_bias_g": self.budget.max_sigma_bias_g, "max_sigma_scale": self.budget.max_sigma_scale,
                      "poses": self.budget.poses, "per_rest_budget_ug": self.budget.per_rest_ug},
            "rate_hz": self.rate_hz,
            "samples": self.n,
            "duration_s": self.duration_s,
            "t_start": self.t_range[0],
            "t_end": self.t_range[1],
            "stillness": {"window_s": self.window_s, "window_variance_ug2": self.window_variance_ug2,
                          "window_variance": self.window_variance, "units": self.units},
            "allan": {
                "tau_s": self.allan.tau.tolist(),
                "m": self.allan.m.tolist(),
                "stride": self.allan.stride.tolist(),
                "terms": self.allan.n_terms.tolist(),
                **{f"adev_ug_{a}": self.allan.adev[:, k].tolist() for k, a in enumerate(AXES)},
                **{f"low_ug_{a}": lo[:, k].tolist() for k, a in enumerate(AXES)},
                **{f"high_ug_{a}": hi[:, k].tolist() for k, a in enumerate(AXES)},
                "confidence": "68.3 % chi-squared interval, EDF from NIST SP 1065 Table 5",
            },
            "notes": list(self.notes),
        }


@dataclass
class Motion:
    """Where a recording moves: t ranges (s) and the longest still part between them."""

    ranges: list[tuple[float, float]]
    still: tuple[float, float] | None

    def describe(self, limit: int = 5) -> str:
        parts = [f"{a:.2f}-{b:.2f} s" for a, b in self.ranges[:limit]]
        more = f" and {len(self.ranges) - limit} more" if len(self.ranges) > limit else ""
        return ", ".join(parts) + more


def adev_at(allan: AllanResult, tau: float) -> np.ndarray:
    """The deviation (3,) at ``tau``: log-log interpolation between octaves, along the white-noise
    slope -1/2 below the first tau and beyond the last."""
    t, d = allan.tau, allan.adev
    if tau <= t[0]:
        return d[0] * math.sqrt(t[0] / tau)
    if tau >= t[-1]:
        return d[-1] * math.sqrt(t[-1] / tau)
    k = int(np.searchsorted(t, tau)) - 1
    f = (math.log(tau) - math.log(t[k])) / (math.log(t[k + 1]) - math.log(t[k]))
    return np.exp(np.log(d[k]) * (1 - f) + np.log(d[k + 1]) * f)


def _density(allan: AllanResult, ax: int) -> tuple[float, str]:
    t, d = allan.tau, allan.adev[:, ax]
    if allan.one_s is not None:  # computed at m = round(rate) itself
        tau, dev = allan.one_s  # tau = round(rate) / rate: 1 s but for a rate that is not whole
        if abs(tau - 1.0) <= 1e-3:
            return float(dev[ax]), "ADEV at tau = 1 s"
        return (float(dev[ax] * math.sqrt(tau)),
                f"ADEV at tau = {tau:.4g} s (the sample nearest 1 s), along the -1/2 slope to 1 s")
    # (a recording that reaches tau = 1 s always has one_s: its octave there has m >= round(rate))
    # the longest tau whose local slope is near -1/2 (white noise), else the longest tau
    k = len(t) - 1
    if len(t) >= 2:
        slopes = np.diff(np.log(d)) / np.diff(np.log(t))
        white = np.flatnonzero(np.abs(slopes + 0.5) < 0.15)
        if len(white):
            k = int(white[-1]) + 1
    return (float(d[k] * math.sqrt(t[k])),
            f"extrapolated along the -1/2 slope from tau = {t[k]:.3g} s (the recording reaches only {t[-1]:.3g} s)")


def recommended_rest(allan: AllanResult, budget: RestBudget, tau_min: float | None, floor_s: float) -> tuple[float, str]:
    """(hold in s, the reason in words): see the module doc. ``tau_min``: the tau of the
    earliest minimum among the axes, None when no axis shows one yet (the deviation still falls at
    the longest tau: it is then extrapolated along the white-noise slope, and no cap applies)."""
    need = budget.per_rest_ug
    worst = lambda T: float(np.max(adev_at(allan, T)))  # noqa: E731
    which = lambda T: AXES[int(np.argmax(adev_at(allan, T)))]  # noqa: E731
    if tau_min is not None and tau_min <= floor_s:
        T = _round_down(tau_min)
        return T, (f"hold {T:g} s: the rest mean is best after {tau_min:.3g} s ({worst(tau_min):.3g} ug, axis "
                   f"{which(tau_min)}) and worsens beyond it (the bias wanders), which is shorter than the detector's "
                   f"shortest reliable rest ({floor_s:.3g} s): hold no longer than needed to be found")
    top = tau_min if tau_min is not None else max(float(allan.tau[-1]), floor_s) * 1000.0
    grid = np.geomspace(floor_s, top, 400)
    ok = [T for T in grid if worst(T) <= need]
    if ok:
        T = _round_up(max(ok[0], floor_s))
        if tau_min is not None:
            T = min(T, max(_round_down(tau_min), _round_up(floor_s)))
        at = worst(T)
        if tau_min is not None:
            tail = (f"; holding up to {tau_min:.3g} s (the Allan minimum) would still improve it to "
                    f"{worst(tau_min):.3g} ug" if tau_min > 1.5 * T else "")
        else:
            tail = (f"; the deviation shows no minimum up to the longest tau measured ({float(allan.tau[-1]):.3g} s), "
                    "so beyond it this is extrapolated as white noise")
        lead = f"the detector's shortest reliable rest is {floor_s:.3g} s, " if T <= _round_up(floor_s) else ""
        return T, (f"hold {T:g} s: {lead}each rest mean is then within {at:.3g} ug (worst axis {which(T)}), inside the "
                   f"{need:.3g} ug per rest that {budget.describe()} need{tail}")
    T = _round_down(top)
    if tau_min is None:
        return T, (f"hold {T:g} s: {budget.describe()} ask for {need:.3g} ug per rest, which this sensor's white noise "
                   f"reaches only after {T:g} s (extrapolated: the recording shows no minimum yet); add rests rather "
                   "than holding that long, or record longer to see its bias instability")
    return T, (f"hold {T:g} s: the rest mean is best after {tau_min:.3g} s (the Allan minimum, {worst(tau_min):.3g} ug "
               f"on axis {which(tau_min)}) and worsens beyond it; {budget.describe()} ask for {need:.3g} ug per rest, "
               "more than one rest of this sensor gives: add rests rather than holding longer")


def _round_up(T: float) -> float:
    """Seconds rounded up to what a person can count: 0.1 s below 10 s, whole seconds above."""
    return math.ceil(T * 10 - 1e-9) / 10 if T < 10 else float(math.ceil(T - 1e-9))


def _round_down(T: float) -> float:
    """The same, rounded down (a hold that must not exceed ``T``), never below 0.1 s."""
    return max(math.floor(T * 10 + 1e-9) / 10 if T < 10 else float(math.floor(T + 1e-9)), 0.1)


class NoiseAnalyser:
    """The characterisation of a still stream fed in blocks (bounded memory).

    ``units_per_ug`` converts the samples' units to ug (``ug_per_unit``); ``counts`` says the
    samples are integer counts (the quantum is then one count at least). ``push(t, x)`` per
    block; ``motion()`` where it moves; ``report(budget)`` the result.
    """

    def __init__(self, rate_hz: float, ug_per_unit: float, *, config: DetectorConfig | None = None,
                 max_m: int | None = None, units: str = "", max_chunks: int = MAX_CHUNKS) -> None:
        self.units = units
        self.rate_hz = float(rate_hz)
        self.k = float(ug_per_unit)
        self.cfg = config or DetectorConfig()
        self.window = self.cfg.window(self.rate_hz)
        kw = {} if max_m is None else {"max_m": max_m, "decimation": max(2, min(512, max_m))}
        self.allan = AllanAccumulator(self.rate_hz, **kw)
        self.mv = MovingVariance(self.window)
        self.floor = NoiseFloor(self.cfg.floor_quantile)
        self.n = 0
        self._sum = np.zeros(3)
        self._sq = np.zeros(3)
        self._ref: np.ndarray | None = None
        self._step = np.full(3, np.inf)
        self._diffs: list[np.ndarray] = []
        self._n_diffs = 0
        self._last: np.ndarray | None = None
        self._t0: float | None = None
        self._t_last: float | None = None
        self._dt: float | None = None
        self.gaps = 0
        self._chunk = max(self.window // 2, 1)
        if max_chunks < 2:
            raise ValueError(f"max_chunks must be at least 2, got {max_chunks}")
        self.max_chunks = int(max_chunks)
        self._chunk_max: list[np.ndarray] = []  # per chunk of stats: its largest value
        self._stat_pending = np.zeros(0)
        self._t_list: list[np.ndarray] = []  # the sample index of each chunk's first window centre
        self._t_end: list[np.ndarray] = []  # and of the centre after its last window
        self._n_chunks = 0

    def push(self, t: np.ndarray, x: np.ndarray) -> None:
        t = np.asarray(t, float).reshape(-1)
        x = np.asarray(x, float).reshape(-1, 3)
        if not len(x):
            return
        if self._t0 is None:
            self._t0 = float(t[0])
            if len(t) > 1:
                self._dt = float(np.median(np.diff(t[: 10_000])))
        if self._dt and self._dt > 0:
            steps = np.diff(t) if self._t_last is None else np.diff(np.concatenate([[self._t_last], t]))
            self.gaps += int(np.count_nonzero(steps > 1.5 * self._dt))
        self._t_last = float(t[-1])
        if self._ref is None:
            self._ref = x[0].copy()
        c = x - self._ref
        self._sum += c.sum(axis=0)
        self._sq += np.einsum("ij,ij->j", c, c)
        d = np.diff(x, axis=0) if self._last is None else np.diff(np.concatenate([self._last[None], x]), axis=0)
        self._last = x[-1].copy()
        if len(d):
            ad = np.abs(d)
            self._step = np.minimum(self._step, np.min(ad, axis=0, where=ad > 0, initial=np.inf))
            if self._n_diffs < _QUANTUM_CHECK:
                self._diffs.append(ad[: _QUANTUM_CHECK - self._n_diffs])
                self._n_diffs += len(self._diffs[-1])
        self.n += len(x)
        self.allan.push(x)
        first_centre = self.mv.n_out  # index of the first window completed now
        stat = self.mv.push(x)
        self.floor.update(stat)
        self._chunks(stat, t, first_centre)

    def _chunks(self, stat: np.ndarray, t: np.ndarray, j0: int) -> None:
        """Keep the largest windowed variance of every chunk, with the time of its first window's centre."""
        z = np.concatenate([self._stat_pending, stat]) if len(self._stat_pending) else stat
        whole = len(z) // self._chunk * self._chunk
        if whole:
            self._chunk_max.append(z[:whole].reshape(-1, self._chunk).max(axis=1))
            done_before = j0 - len(self._stat_pending)  # stat index of z[0]
            starts = done_before + np.arange(0, whole, self._chunk) + self.window // 2  # sample index of centres
            self._t_list.append(starts.astype(float))
            self._t_end.append(starts + float(self._chunk))
            self._n_chunks += len(starts)
            if self._n_chunks > self.max_chunks:
                self._merge()
        self._stat_pending = z[whole:].copy()

    def _merge(self) -> None:
        """Halve the chunks kept: neighbours in pairs, the larger variance and the joined span;
        the chunks to come are twice as long, so every chunk spans about the same time."""
        mx, c0, c1 = (np.concatenate(v) for v in (self._chunk_max, self._t_list, self._t_end))
        k = len(mx) // 2 * 2
        mx = np.concatenate([np.maximum(mx[0:k:2], mx[1:k:2]), mx[k:]])
        c0 = np.concatenate([c0[0:k:2], c0[k:]])
        c1 = np.concatenate([c1[1:k:2], c1[k:]])
        self._chunk_max, self._t_list, self._t_end = [mx], [c0], [c1]
        self._n_chunks = len(mx)
        self._chunk *= 2

    # -- results ---------------------------------------------------------------------------------
    def _sample_time(self, i: np.ndarray) -> np.ndarray:
        return self._t0 + np.asarray(i, float) / self.rate_hz

    @property
    def chunks_kept(self) -> int:
        """How many chunks of windowed variance it holds for ``motion`` (at most ``max_chunks``)."""
        return sum(len(c) for c in self._chunk_max)

    def motion(self) -> Motion:
        """Where the windowed variance exceeds what moving means to the detector (its online
        multiplier times its hysteresis over the rest level), and the longest still part."""
        if not self._chunk_max:
            return Motion([], (self._t0 or 0.0, self._t_last or 0.0))
        mx = np.concatenate(self._chunk_max)
        centre = np.concatenate(self._t_list)
        centre_end = np.concatenate(self._t_end)
        level = self.floor.floor(minimum=self.mv.quantisation_floor)
        limit = self.cfg.online_multiplier * self.cfg.hysteresis * level
        moving = ~(mx <= limit)
        half = self.window / 2
        ranges: list[tuple[float, float]] = []
        if moving.any():
            d = np.diff(np.concatenate([[0], moving.astype(np.int8), [0]]))
            for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
                i0 = max(centre[a] - half, 0)
                i1 = min(centre_end[b - 1] + half, self.n - 1)
                ranges.append((float(self._sample_time(i0)), float(self._sample_time(i1))))
        if not ranges:
            return Motion([], (self._t0, self._t_last))
        # the longest still part between the moves (and the ends), by time
        edges = [self._t0] + [v for r in ranges for v in r] + [self._t_last]
        parts = [(edges[i], edges[i + 1]) for i in range(0, len(edges), 2)]
        best = max(parts, key=lambda p: p[1] - p[0])
        return Motion(ranges, best if best[1] > best[0] else None)

    def quantum(self) -> np.ndarray:
        """Per axis, the readings' quantum (input units), or NaN when they show none: the
        smallest step, kept only when (nearly) every step of the first ones is a whole number of it."""
        out = np.full(3, np.nan)
        if not self._diffs:
            return out
        d = np.concatenate(self._diffs)
        for ax in range(3):
            q = self._step[ax]
            if not np.isfinite(q) or q <= 0:
                continue
            r = d[:, ax] / q
            if np.mean(np.abs(r - np.round(r)) < 1e-3) >= 0.99:
                out[ax] = q
        return out

    def report(self, budget: RestBudget | None = None) -> NoiseReport:
        budget = budget or RestBudget()
        if self.n < 3:
            raise ValueError(f"{self.n} samples: an Allan deviation needs at least 3")
        res = self.allan.result()
        if not len(res.tau):
            raise ValueError(f"{self.n} samples: too few for an Allan deviation")
        one_s = None if res.one_s is None else (res.one_s[0], res.one_s[1] * self.k)
        allan = AllanResult(res.tau, res.m, res.adev * self.k, res.n_terms, res.stride, res.n, res.rate_hz, one_s)
        mean = self._sum / self.n
        var = np.maximum(self._sq / self.n - mean * mean, 0.0) * self.n / max(self.n - 1, 1)
        std_ug = np.sqrt(var) * self.k
        q = self.quantum()
        axes: dict[str, AxisNoise] = {}
        notes: list[str] = []
        low, high = allan.band()
        for ax, name in enumerate(AXES):
            dens, dnote = _density(allan, ax)
            k = int(np.argmin(allan.adev[:, ax]))
            # a minimum is one the curve rises from beyond its own confidence band (not the scatter
            # of the last few taus' few degrees of freedom)
            reached = bool(k < len(allan.tau) - 1 and np.max(low[k + 1 :, ax]) > high[k, ax])
            q_ug = float(q[ax] * self.k) if np.isfinite(q[ax]) else None
            quantised = bool(q_ug is not None and std_ug[ax] <= QUANTISED_LSB * q_ug)
            axes[name] = AxisNoise(dens, dnote, float(allan.adev[k, ax] / BIAS_INSTABILITY_FACTOR),
                                   float(allan.tau[k]), reached, float(std_ug[ax]), q_ug, quantised)
            if quantised:
                notes.append(f"{name}: quantisation: the noise is {std_ug[ax] / q_ug:.2g} LSB (the readings step by "
                             f"{q_ug:.3g} ug): within a few steps of the quantum, so the short-tau deviation and the "
                             "density partly measure the quantum, not the sensor")
            if not reached:
                notes.append(f"{name}: no minimum yet (the deviation does not rise beyond its confidence band up to "
                             f"the longest tau, {allan.tau[-1]:.3g} s): the bias instability is at most the value "
                             "given; record longer to find the minimum")
            if "extrapolated" in dnote:
                notes.append(f"{name}: noise density {dnote}")
        if self.gaps:
            notes.append(f"{self.gaps} gap(s) in the time stamps (steps over 1.5x the median): the Allan deviation "
                         "assumes evenly spaced samples")
        minima = [a.tau_min_s for a in axes.values() if a.minimum_reached]
        tau_min = min(minima) if minima else None
        floor_s = max(2 * self.cfg.window_s, MIN_REST_SAMPLES / self.rate_hz)
        rest, reason = recommended_rest(allan, budget, tau_min, floor_s)
        raw = self.floor.floor(minimum=self.mv.quantisation_floor)
        t0, t1 = self._t0 or 0.0, self._t_last or 0.0
        best = _round_down(tau_min) if tau_min is not None else _round_down(float(allan.tau[-1]))
        return NoiseReport(axes, allan, rest, reason, best, budget, self.rate_hz, self.n,
                           float(self.n / self.rate_hz), (t0, t1), self.cfg.window_s, float(raw * self.k * self.k),
                           float(raw), self.units, notes)


def characterise(t: np.ndarray, x: np.ndarray, rate_hz: float, ug_per_unit_: float,
                 budget: RestBudget | None = None, block: int = 1 << 18, units: str = "") -> tuple[NoiseReport, Motion]:
    """The characterisation and the motion of samples held in memory (fed in blocks)."""
    an = NoiseAnalyser(rate_hz, ug_per_unit_, units=units)
    for i in range(0, len(x), block):
        an.push(t[i : i + block], x[i : i + block])
    return an.report(budget), an.motion()
