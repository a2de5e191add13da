"""The settings both detectors share (window, thresholds, rest lengths, sweep), in seconds and
input units squared, turned into sample counts for a given rate.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import numpy as np
from calib_engine.detection.edges import refine_edges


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
