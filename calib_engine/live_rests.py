"""Rests found live, batch by batch: the one loop behind ``calibrate URL``, ``verify`` and the window.

Every live path does the same four things: wait until about a second of samples has shown the
device's real rate (a serial board's rate is not known before it streams; a timestamp is),
build the online detector for that rate, feed it each batch, and after each new rest ask
whether the rests are enough for the solve and which pose to hold next. ``LiveRests`` is that
loop without threads, clocks or I/O: the caller feeds it what its stream delivers and reads
the answers, so the command line, ``verify``, the single-board window and the jig find the same
rests in the same samples (tests feed one recorded stream to all of them).

"Enough" is ``pipeline.ready`` (what the solve will accept) and the next pose is
``guidance.next_pose`` on the rests' rough directions; both are computed once per rest count,
never per batch (guidance costs milliseconds).

The part's noise: the samples of the first rest are analysed (calib_engine.noise: Allan
deviation, the rest level of the detector's windowed variance, the recommended hold), and the
next pose then says how long to hold it ("hold 1.5 s"). With ``noise_profile`` (from
``accelcal noise --json``) the detector is built with the profile's rest level and minimum rest
from the start; with ``learn_noise=True`` the measured profile replaces the detector's settings
after the first rest (only for a detector built here from a ``DetectorConfig``: ``calibrate URL
--noise-profile measure``, the window and the jig all learn it this way). Neither changes anything
before the first rest, and without them the rests found are exactly as before. A learned profile
stays across :meth:`LiveRests.restart` (the same board, reconnected); another board gets a
``LiveRests`` of its own. :func:`first_rest_profile` is the same learning over a recording, so a
session file gives the profile its live session learned (the window's final rests and a replay's
use it: the same samples, the same first rest, the same numbers).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from calib_engine.detection.config import DetectorConfig
from calib_engine.detection.online import OnlineDetector
from calib_engine.poses import Pose, stack
from calib_engine.sessions.recording import STANDARD_GRAVITY
from calib_engine.support.errors import CalibrationError

RATE_PROBE_S = 1.0  # samples looked at before the detector is built for the measured rate
RATE_PROBE_MIN_SAMPLES = 20  # and at least this many: a rate from two samples is a guess
# the probe holds at most this many samples: a second at 100 kHz, beyond any accelerometer's
# rate; a stream that has not shown a second of timestamps by then has a clock that does not advance
RATE_PROBE_MAX_SAMPLES = 100_000
MEASURING_RATE = "measuring rate"
MAX_MEASURED_REST_S = 130.0  # samples kept for measuring the first rest's noise (rests are cut at 120 s)


class LiveRests:
    """Feed samples, get new rests; ``enough()`` and ``next_pose()`` about all rests so far.

    ``detector``: the ``DetectorConfig`` of the online detector (None: its defaults), or
    ``make_detector(rate_hz)`` returning any object with ``feed(t, acc) -> list[Pose]`` (a test's
    own detector; the window and the jig pass a ``DetectorConfig`` through ``Backend.live_rests``). ``units``, ``lsb_per_g``,
    ``nominal_offset``, ``gravity`` and ``min_poses`` are the solve's, so "enough" means what
    the solve accepts. ``accept(rests, pose) -> bool`` filters the rests kept (``verify`` keeps
    only distinct directions); a rejected pose is neither returned nor counted. ``rate_hz``: the
    device's rate when the caller knows it already (a recording's, a test's): the detector is then
    built for it at once, and again on :meth:`restart`, with no probe.
    """

    def __init__(self, detector: DetectorConfig | None = None, *,
                 make_detector: Callable[[float], object] | None = None,
                 units: str = "g", lsb_per_g: float | None = None, nominal_offset=None,
                 gravity: float | None = None, min_poses: int = 12,
                 accept: Callable[[list[Pose], Pose], bool] | None = None,
                 probe_s: float = RATE_PROBE_S, probe_min_samples: int = RATE_PROBE_MIN_SAMPLES,
                 noise_profile=None, learn_noise: bool = False, rate_hz: float | None = None,
                 reach_deg: float | str | None = None, prior: bool = False):
        self._own = make_detector is None
        self._config = detector
        self.noise_profile = noise_profile  # a calib_engine.noise.profile.NoiseProfile, or None
        self.learn_noise = bool(learn_noise)
        self.noise = None  # the NoiseReport measured on the first rest
        self._make = make_detector or self._own_detector
        self.units, self.lsb_per_g = units, lsb_per_g
        self.nominal_offset = nominal_offset
        self.gravity = STANDARD_GRAVITY if gravity is None else float(gravity)
        self.min_poses = int(min_poses)
        self.accept = accept
        # a mounted board: only directions within reach_deg ("learn": the largest tilt so far) of
        # its first rest; ``prior``: the solve will have one (pipeline.ready_within_reach)
        self.reach_deg, self.prior = reach_deg, bool(prior)
        self.probe_s, self.probe_min_samples = float(probe_s), int(probe_min_samples)
        self.poses: list[Pose] = []
        self.detector = None
        self.rate_hz: float | None = None
        self._known_rate = None if rate_hz is None else float(rate_hz)
        if self._known_rate is not None and not self._known_rate > 0:
            raise ValueError(f"rate_hz must be positive, got {rate_hz}")
        self._probe: list[tuple[np.ndarray, np.ndarray, np.ndarray | None]] = []
        self._probe_n, self._probe_top = 0, -np.inf  # samples probed, their latest time
        self._judged: tuple[int, tuple[bool, str]] | None = None
        self._guided: tuple[int, str] | None = None
        self._recent: list[tuple[np.ndarray, np.ndarray, np.ndarray | None]] = []  # samples kept until the first rest is measured
        self._n_recent = 0
        self._index_offset = 0  # samples fed to detectors replaced since (their rests' indices continue)
        self._fed = 0

    def _own_detector(self, rate: float):
        cfg = self._config
        if self.noise_profile is not None:
            cfg = self.noise_profile.detector_config(cfg, self.units, self.lsb_per_g, self.gravity, rate)
        return OnlineDetector(cfg, rate_hz=rate, units=self.units)

    @property
    def hold_s(self) -> float | None:
        """How long to hold each pose (s): the profile's, else the hold measured on the first rest."""
        if self.noise_profile is not None:
            return float(self.noise_profile.rest_s)
        return None if self.noise is None else float(self.noise.recommended_rest_s)

    @property
    def follows_noise(self) -> bool:
        """The detector is built from a part's noise profile (given, or learned on the first rest)."""
        return self.noise_profile is not None and self._own

    def take_units(self, units: str | None, lsb_per_g: float | None = None) -> None:
        """The stream's units and LSB per g as its parser detected them (a batch's): the noise of
        the first rest is measured, and the detector built, in them. None leaves them as they are."""
        if units:
            self.units = str(units)
            self.lsb_per_g = lsb_per_g if units == "counts" else None

    # -- feeding ---------------------------------------------------------------------------------
    def feed(self, t: np.ndarray, acc: np.ndarray, temp: np.ndarray | None = None) -> list[Pose]:
        """The rests this batch completes (in arrival order); empty while the rate is measured.

        ``temp`` (n,) degC, NaN where the device sent none: each rest then keeps its mean
        temperature and its rate (``Pose.temp``, ``Pose.temp_rate``), as the offline detector's
        do, so the live rests can be judged in orientation x temperature and fitted with
        thermal terms; None (or a batch with no finite temperature) leaves them without one.
        A CalibrationError when RATE_PROBE_MAX_SAMPLES samples have not shown ``probe_s`` of
        timestamps ("timestamps do not advance"): the probe never holds more."""
        t = np.asarray(t, float)
        acc = np.asarray(acc, float).reshape(-1, 3)
        if not len(t):
            return []
        tp = None if temp is None else np.asarray(temp, float).reshape(-1)
        if tp is not None and (len(tp) != len(t) or not np.isfinite(tp).any()):
            tp = None
        if self.detector is None and self._known_rate is not None:
            self.rate_hz = self._known_rate
            self.detector = self._make(self.rate_hz)
        if self.detector is None:
            self._probe.append((t, acc, tp))
            self._probe_n += len(t)
            self._probe_top = max(self._probe_top, float(np.nanmax(t)) if np.isfinite(t).any() else -np.inf)
            # the batches are joined only once they may show the rate (a sample count and a time
            # that far), not at every batch: a stream of single samples costs O(n), not O(n^2)
            ready = (self._probe_n >= max(self.probe_min_samples, 2)
                     and self._probe_top >= float(self._probe[0][0][0]) + self.probe_s)
            full = self._probe_n >= RATE_PROBE_MAX_SAMPLES
            tt = np.concatenate([b[0] for b in self._probe]) if ready or full else None
            rate = probed_rate(tt, self.probe_s, self.probe_min_samples) if ready else None
            if rate is None:
                if full:
                    self.restart()  # bounded: the samples so far are let go
                    raise stalled_clock(tt, self.probe_s)
                return []
            self.rate_hz = rate
            self.detector = self._make(self.rate_hz)
            t, acc = tt, np.concatenate([b[1] for b in self._probe])
            temps = [b[2] for b in self._probe]
            tp = None if any(x is None for x in temps) else np.concatenate(temps)
            self._probe, self._probe_n, self._probe_top = [], 0, -np.inf
        measuring = self.noise is None and self.noise_profile is None
        if measuring:
            self._keep_recent(t, acc, tp)
        found = self.detector.feed(t, acc) if tp is None else self.detector.feed(t, acc, tp)
        self._fed += len(t)
        return self._keep(found, measuring)

    def _keep(self, found, measuring: bool = False) -> list[Pose]:
        """The rests of ``found`` the filter accepts, with indices continuing across a detector
        rebuilt from the measured noise; the first one is measured while ``measuring``. When that
        rebuilds the detector, the rests the old one found after it are dropped and the new one is
        fed from the sample after that rest: so where the detector changes, and every rest after
        it, does not depend on how the stream was cut into batches."""
        offset = self._index_offset
        for pose in found:
            if offset:
                pose.i_start += offset
                pose.i_end += offset
        first = next((p for p in found if not p.extra.get("clipped")), None) if measuring else None  # a clipped rest shows no noise
        tail = self._measure(first) if first is not None else None
        if tail is not None:
            found = found[:found.index(first) + 1]
        new = []
        for pose in found:
            if self.accept is None or self.accept(self.poses, pose):
                self.poses.append(pose)
                new.append(pose)
        if tail is not None and len(tail[0]):
            t, acc, tp = tail
            more = self.detector.feed(t, acc) if tp is None else self.detector.feed(t, acc, tp)
            new += self._keep(more)
        return new

    def _keep_recent(self, t: np.ndarray, acc: np.ndarray, temp: np.ndarray | None) -> None:
        """Samples of the last rest's length at most (bounded), until the first rest is measured."""
        self._recent.append((t, acc, temp))
        self._n_recent += len(t)
        limit = int(MAX_MEASURED_REST_S * (self.rate_hz or 1000.0))
        while self._n_recent - len(self._recent[0][0]) > limit:
            self._n_recent -= len(self._recent.pop(0)[0])

    def _measure(self, pose: Pose):
        """The part's noise from the samples of ``pose`` (the first rest). With ``learn_noise``, a
        detector built from the measured profile, and the samples after ``pose`` it is to be fed
        first ((t, acc, temp or None); None when the detector stays as it was)."""
        from calib_engine.noise.profile import NoiseProfile

        t = np.concatenate([b[0] for b in self._recent])
        x = np.concatenate([b[1] for b in self._recent])
        temps = [b[2] for b in self._recent]
        tp = None if any(v is None for v in temps) else np.concatenate(temps)
        first_index = self._fed - len(t)  # the samples kept end at the last one fed
        self._recent, self._n_recent = [], 0
        keep = (t >= pose.t_start) & (t <= pose.t_end)
        if keep.sum() < 8 or self.rate_hz is None:
            return None
        try:
            profile, self.noise = NoiseProfile.measure(t[keep], x[keep], self.rate_hz, self.units, self.lsb_per_g,
                                                       self.gravity)
        except ValueError:  # counts without an LSB per g: no ug, no hold
            return None
        if not (self.learn_noise and self._own):
            return None
        self.noise_profile = profile
        start = min(max(int(pose.i_end), first_index), self._fed)  # the sample after the rest
        self._index_offset = start
        self.detector = self._own_detector(self.rate_hz)
        k = start - first_index
        return t[k:], x[k:], None if tp is None else tp[k:]

    def finish(self) -> list[Pose]:
        """End the rest under way at the last sample fed (the stream stops or breaks here): the
        rests that completes, as :meth:`feed` returns them. Nothing while the rate is measured, or
        for a detector without ``finish()``."""
        end = getattr(self.detector, "finish", None)
        return [] if end is None else self._keep(end())

    def restart(self) -> None:
        """Forget the detector's state and the samples probed (the rests found stay): the next
        samples are not continuous with the last (a pause, a reconnect, a board busy elsewhere).
        A rest under way is dropped; call :meth:`finish` first to keep it."""
        self.detector = None
        self._probe, self._probe_n, self._probe_top = [], 0, -np.inf
        self._index_offset = self._fed = 0

    # -- what the caller shows -------------------------------------------------------------------
    @property
    def state(self) -> str:
        """The detector's state ("moving", "still", ...), or "measuring rate" before it exists."""
        return MEASURING_RATE if self.detector is None else str(getattr(self.detector, "state", ""))

    @property
    def rests(self) -> int:
        return sum(1 for p in self.poses if p.enabled)

    def enough(self) -> tuple[bool, str]:
        """(True, why) when the rests pass the solve's own identifiability checks and number at
        least ``min_poses`` (``pipeline.ready``); else (False, what is missing)."""
        n = len(self.poses)
        if self._judged is None or self._judged[0] != n:
            verdict = enough_rests(self.poses, self.units, self.lsb_per_g, self.nominal_offset,
                                   self.gravity, self.min_poses, reach_deg=self.reach_deg, prior=self.prior)
            self._judged = (n, verdict)
        return self._judged[1]

    def next_pose(self) -> str:
        """The orientation to hold next, in words; "" once the rests are enough."""
        if self.enough()[0]:
            return ""
        n = len(self.poses)
        if self._guided is None or self._guided[0] != n:
            self._guided = (n, next_pose_text(self.poses, self.units, self.nominal_offset, self.hold_s,
                                              reach_deg=self.reach_deg))
        return self._guided[1]


def first_rest_profile(t: np.ndarray, acc: np.ndarray, *, units: str = "g", lsb_per_g: float | None = None,
                       gravity: float | None = None, detector: DetectorConfig | None = None,
                       temp: np.ndarray | None = None, block: int = 4096):
    """The noise profile ``LiveRests(detector, learn_noise=True)`` learns on the first rest of
    these samples (a ``calib_engine.noise.profile.NoiseProfile``), or None when it measures none
    (no rest, counts without an LSB per g). Fed in blocks and stopped at that rest: the live loop's
    rests do not depend on how the stream was cut, so a session file gives exactly the profile its
    live session learned from the same samples."""
    live = LiveRests(detector, units=units, lsb_per_g=lsb_per_g, gravity=gravity, learn_noise=True)
    t = np.asarray(t, float)
    acc = np.asarray(acc, float).reshape(-1, 3)
    for i in range(0, len(t), int(block)):
        live.feed(t[i:i + block], acc[i:i + block], None if temp is None else temp[i:i + block])
        if live.noise_profile is not None or live.noise is not None:
            break
    return live.noise_profile


def probed_rate(t: np.ndarray, probe_s: float = RATE_PROBE_S,
                min_samples: int = RATE_PROBE_MIN_SAMPLES) -> float | None:
    """The sample rate shown by the first ``probe_s`` seconds of timestamps ``t`` (and at least
    ``min_samples`` samples), or None while ``t`` does not reach that far. Only those first
    samples count, so the rate (and every rest after it) does not depend on how the stream was
    cut into batches."""
    if not len(t):
        return None
    end = t[0] + probe_s  # compared as searchsorted compares: t[k] - t[0] may round below probe_s
    k = max(int(np.searchsorted(t, end, side="left")), max(int(min_samples), 2) - 1)
    if k >= len(t) or t[k] < end or t[k] <= t[0]:
        return None
    return k / float(t[k] - t[0])


def stalled_clock(t: np.ndarray, probe_s: float = RATE_PROBE_S) -> CalibrationError:
    """The error for a rate probe of ``t`` that never reached ``probe_s`` of timestamps: they do
    not advance (all equal), or advance far too slowly for a rate to be measured."""
    span = float(t[-1] - t[0])
    what = (f"all {len(t)} samples at t = {t[0]:.6g} s" if span == 0 else
            f"{len(t)} samples span {span:.3g} s, less than the {probe_s:g} s the rate is measured over")
    return CalibrationError(f"the stream's timestamps do not advance ({what}): its sample rate cannot be measured",
                            advice="check the device's clock (its firmware's timestamps and their units); "
                                   "or record to a file and calibrate that with --time-column none --rate HZ")


def enough_rests(poses: list[Pose], units: str = "g", lsb_per_g: float | None = None, nominal_offset=None,
                 gravity: float | None = None, min_poses: int = 12, *, reach_deg: float | str | None = None,
                 prior: bool = False) -> tuple[bool, str]:
    """(True, why) when ``poses`` are enough for the 9-parameter fit: at least ``min_poses``
    rests that pass the solve's own identifiability checks (``pipeline.ready`` with the same
    units, LSB/g, nominal offset and gravity, None: standard gravity); else (False, what is
    still missing). ``LiveRests.enough`` is this, judged once per rest count."""
    from calib_engine.pipeline import ready

    g = STANDARD_GRAVITY if gravity is None else float(gravity)
    try:
        if reach_deg is None:
            return ready(poses, units, lsb_per_g, g, nominal_offset, min_poses)
        return ready(poses, units, lsb_per_g, g, nominal_offset, min_poses, reach_deg=reach_deg, prior=prior)
    except ValueError as e:  # e.g. a lone rest in counts centred on itself has no direction yet
        n = sum(1 for p in poses if p.enabled)
        return False, f"{n} rests: need {min_poses}, well spread ({e})"


def next_pose_text(poses: list[Pose], units: str = "g", nominal_offset=None, hold_s: float | None = None, *,
                   reach_deg: float | str | None = None) -> str:
    """The orientation to hold next, in words ("Turn it upside down: -Z up"), from the rests so
    far: their directions centred as the solve's coverage check centres them
    (``pipeline.rough_directions``), then ``guidance.next_pose`` (D-optimal); with ``hold_s``
    (the part's measured rest length) it says how long to hold it (``guidance.with_hold``)."""
    from calib_engine import guidance, pipeline

    used = [p for p in poses if p.enabled]
    directions = np.zeros((0, 3))
    if used:
        means, _ = stack(used)
        try:
            directions = pipeline.rough_directions(means, units == "counts", nominal_offset)
        except ValueError:  # counts centred on the rests' own midpoint: a lone rest has no direction yet
            pass
    if reach_deg is not None:  # a mounted board: only what it can reach ("learn": the largest tilt so far)
        pose = guidance.next_reachable_pose(directions, None if reach_deg == "learn" else float(reach_deg))
    else:
        pose = guidance.next_pose(directions)
    return guidance.with_hold(pose.description, hold_s)
