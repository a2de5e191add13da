"""Which columns of a headerless recording hold the time and the accelerometer, by evidence.

Why: loggers write time, gyroscope, accelerometer and magnetometer triplets in any order, and
nothing but the numbers tells them apart. Position is no evidence; the physics is:

- the time column never goes backwards and moves on at almost every sample;
- an accelerometer's magnitude is close to constant across a calibration recording (it is
  mostly at rest) and near 1 g in the recording's units;
- a gyroscope's is near zero at rest and large while turning: it varies;
- a magnetometer's is constant too, but not near 1 g (tens of microtesla, or counts).

When the evidence points to one triplet it is taken and the reason is said in one line; when
it points to none or to several, the caller refuses and names ``--columns``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_SAMPLES = 200_000  # rows looked at (evenly spread) to judge a column
CONSTANT_SPREAD = 0.05  # window medians of |v| within 5 % of their median: a constant magnitude
MAX_ZERO_STEPS = 0.01  # a time column repeats its value in at most 1 % of the steps
# |v| of 1 g in each unit, as a plausible range (a miscalibrated part is within a factor of 2)
ONE_G_RANGE = {"g": (0.5, 2.0), "m/s^2": (4.9, 19.6)}


@dataclass
class Triplet:
    """The evidence about three adjacent columns: median |v| and its spread across the recording."""

    cols: tuple[int, int, int]
    magnitude: float
    spread: float  # median |window median - overall median| / overall median

    @property
    def constant(self) -> bool:
        return self.magnitude > 0 and self.spread <= CONSTANT_SPREAD


def _sample(values: np.ndarray) -> np.ndarray:
    step = max(1, len(values) // MAX_SAMPLES)
    return values[::step]


def time_columns(values: np.ndarray) -> list[int]:
    """Columns of ``values`` (n, k) that could be the clock: never decreasing and moving on at
    almost every step (a sample counter qualifies too); when none is, those that go forward in
    99 % of their steps (a clock that stepped back once, which the reader then names)."""
    strict, mostly = [], []
    if len(values) < 2:
        return strict
    for j in range(values.shape[1]):
        col = _sample(values[:, j]) if len(values) > 10 * MAX_SAMPLES else values[:, j]
        if not np.isfinite(col).all():
            continue
        d = np.diff(col)
        forward = np.count_nonzero(d > 0)
        if forward < (1 - MAX_ZERO_STEPS) * len(d):
            continue
        (strict if (d >= 0).all() else mostly).append(j)
    return strict or mostly


def triplet_evidence(values: np.ndarray, cols: tuple[int, int, int]) -> Triplet:
    """Median |v| of three columns over windows of the recording and how much it moves."""
    v = _sample(values[:, list(cols)])
    norms = np.sqrt(np.einsum("ij,ij->i", v, v))
    norms = norms[np.isfinite(norms)]
    if len(norms) == 0:
        return Triplet(cols, 0.0, np.inf)
    w = max(3, len(norms) // 200)
    k = max(1, len(norms) // w)
    wm = np.median(norms[: k * w].reshape(k, -1), axis=1) if len(norms) >= w else np.median(norms)[None]
    mag = float(np.median(wm))
    spread = float(np.median(np.abs(wm - mag)) / mag) if mag > 0 else np.inf
    return Triplet(cols, mag, spread)


def one_g_ranges(units: str | None, lsb_per_g: float | None) -> dict[str, tuple[float, float]] | None:
    """Where 1 g lies in the units given (None: anywhere, counts of unknown scale)."""
    if units in ONE_G_RANGE:
        return {units: ONE_G_RANGE[units]}
    if units == "counts":
        return {"counts": (0.5 * lsb_per_g, 2.0 * lsb_per_g)} if lsb_per_g else None
    return dict(ONE_G_RANGE)  # not stated: g or m/s^2


def _span(cols: tuple[int, ...]) -> str:
    return f"columns {cols[0]}-{cols[-1]}"


def _near(t: Triplet, ranges: dict[str, tuple[float, float]] | None) -> str | None:
    if ranges is None:
        return "counts"
    return next((u for u, (lo, hi) in ranges.items() if lo <= t.magnitude <= hi), None)


def _describe(t: Triplet, ranges) -> str:
    if not t.constant:
        return f"{_span(t.cols)} vary ({t.spread * 100:.0f} % across the recording: a gyroscope?)"
    unit = _near(t, ranges)
    if unit is None:
        return f"{_span(t.cols)} are constant at {t.magnitude:.4g}, not 1 g (a magnetometer?)"
    return f"{_span(t.cols)} are constant at {t.magnitude:.4g} (1 g in {unit}?)"


def choose_accelerometer(values: np.ndarray, candidates: list[int], units: str | None,
                         lsb_per_g: float | None) -> tuple[tuple[int, int, int] | None, str]:  # fmt: skip
    """The accelerometer's three columns among ``candidates`` (adjacent triplets of them), and
    the one-line reason; (None, reason) when the evidence is absent or ambiguous."""
    triplets = [tuple(candidates[i : i + 3]) for i in range(len(candidates) - 2)]
    evidence = [triplet_evidence(values, c) for c in triplets]  # type: ignore[arg-type]
    ranges = one_g_ranges(units, lsb_per_g)
    fit = [t for t in evidence if t.constant and _near(t, ranges) is not None]
    if len(fit) == 1:
        t = fit[0]
        unit = _near(t, ranges)
        why = (f"{_span(t.cols)} taken as ax, ay, az: |v| stays at {t.magnitude:.4g} (within "
               f"{t.spread * 100:.1f} %), 1 g in {unit}")  # fmt: skip
        others = [_describe(o, ranges) for o in evidence if o.cols != t.cols and not set(o.cols) & set(t.cols)]
        return t.cols, why + ("; " + "; ".join(others) if others else "")
    listing = "; ".join(_describe(t, ranges) for t in evidence)
    if not fit:
        return None, f"no three adjacent columns look like an accelerometer ({listing})"
    return None, f"{len(fit)} groups of three columns look like an accelerometer ({listing})"
