"""Simulated accelerometer recordings with a real part's errors, for tests, benchmarks and demos.

A sensor with true errors reads ``y = M f + b + noise`` where f is the specific force in g
(at rest: the unit "up" vector in the body frame) and ``M = S_true^-1``: calibrating with the
DESIGN model ``a = S (y - b)`` recovers f exactly. ``S_true`` comes from scale errors,
cross-axis couplings and a package misalignment, so it is not symmetric; only ``Q = S^T S``
is identifiable and the symmetric-gauge truth is ``to_symmetric(S_true)``.

The motion is what a technician does by hand: rests of varying length on a table (small,
slightly correlated vibration), then a smooth turn to the next orientation (minimum-jerk slerp)
with hand tremor and hand acceleration that fade in and out. Optional: a temperature drift of
the bias, outlier bumps (knocks on the table), quantisation to the part's LSB and saturation.

One core renders segments (a rest, or a move between two directions) into specific force and
then into readings. ``simulate_recording`` lays out a whole session with it; ``BoardSimulator``
streams the same segments forever for the live simulated board. Everything is deterministic
from a seed: the same seed gives the same samples whatever the batch sizes asked of the stream.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import lfilter

from calib_engine.fit.models import sb_to_theta, to_symmetric
from calib_engine.sessions.recording import STANDARD_GRAVITY, Recording

# Temperature at which SensorErrors.bias holds.
TEMP_REF = 25.0
# Fraction of a move over which the hand's tremor and acceleration ramp in (and out).
HAND_RAMP = 0.05


@dataclass
class SensorErrors:
    """A part's true errors in the model a = S (y - b), everything in g.

    ``matrix`` is S_true (3x3, any, e.g. non-symmetric); ``bias`` b (g); ``noise_sd`` white
    noise per axis (g rms per sample); ``lsb_per_g`` quantisation (None: none);
    ``full_scale_g`` saturation (None: none); ``temp_coeff`` bias change per degree C (g/C);
    ``bump_rate_hz`` outlier bumps per second and ``bump_g`` their peak size.
    """

    matrix: np.ndarray
    bias: np.ndarray
    noise_sd: np.ndarray
    lsb_per_g: float | None = None
    full_scale_g: float | None = None
    temp_coeff: np.ndarray = field(default_factory=lambda: np.zeros(3))
    bump_rate_hz: float = 0.0
    bump_g: float = 0.3
    name: str = "custom"

    def __post_init__(self) -> None:
        self.matrix = np.asarray(self.matrix, dtype=float).reshape(3, 3)
        self.bias = np.asarray(self.bias, dtype=float).reshape(3)
        self.noise_sd = np.broadcast_to(np.asarray(self.noise_sd, dtype=float), (3,)).copy()
        self.temp_coeff = np.broadcast_to(np.asarray(self.temp_coeff, dtype=float), (3,)).copy()
        if np.any(self.noise_sd < 0):
            raise ValueError(f"noise_sd must be >= 0, got {self.noise_sd}")
        if abs(np.linalg.det(self.matrix)) < 1e-12:
            raise ValueError("the calibration matrix S_true is singular")
        if self.lsb_per_g is not None and self.lsb_per_g <= 0:
            raise ValueError(f"lsb_per_g must be > 0, got {self.lsb_per_g}")

    @property
    def response(self) -> np.ndarray:
        """M = S_true^-1: raw = M f + b."""
        return np.linalg.inv(self.matrix)

    @property
    def theta(self) -> np.ndarray:
        """The truth in the paper's symmetric gauge [sx, sy, sz, sxy, sxz, syz, bx, by, bz] (g)."""
        return sb_to_theta(to_symmetric(self.matrix), self.bias)

    @classmethod
    def from_components(
        cls,
        scale: np.ndarray,
        cross_axis: np.ndarray,
        misalignment_rad: np.ndarray,
        bias: np.ndarray,
        noise_sd: float | np.ndarray,
        **kwargs,
    ) -> "SensorErrors":
        """Build S_true from a part's datasheet-like errors.

        The sensor responds ``M = diag(1 + scale) (I + X) R``: ``scale`` the three scale errors
        (fractions), ``cross_axis`` the six couplings X[i, j] in the order xy, xz, yx, yz, zx, zy
        (axis i's sensitivity to acceleration along j), ``misalignment_rad`` the small rotation
        (about x, y, z) of the package on the board. ``S_true = M^-1``.
        """
        scale = np.asarray(scale, float).reshape(3)
        c = np.asarray(cross_axis, float).reshape(6)
        x = np.array([[0.0, c[0], c[1]], [c[2], 0.0, c[3]], [c[4], c[5], 0.0]])
        m = np.diag(1.0 + scale) @ (np.eye(3) + x) @ rotation_matrix(np.asarray(misalignment_rad, float))
        return cls(matrix=np.linalg.inv(m), bias=bias, noise_sd=noise_sd, **kwargs)


def rotation_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (axis * angle, rad), by Rodrigues' formula."""
    rotvec = np.asarray(rotvec, float)
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-15:
        return np.eye(3)
    k = rotvec / angle
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * (kx @ kx)


def _random_part(
    rng: np.random.Generator,
    scale_pct: float,
    cross_pct: float,
    misalign_deg: float,
    bias_mg: tuple[float, float],
    noise_mg: float,
    **kwargs,
) -> SensorErrors:
    scale = rng.uniform(-scale_pct, scale_pct, 3) / 100
    cross = rng.uniform(-cross_pct, cross_pct, 6) / 100
    mis = np.deg2rad(rng.uniform(-misalign_deg, misalign_deg, 3))
    bias = rng.uniform(*bias_mg, 3) * rng.choice([-1.0, 1.0], 3) / 1000
    noise = noise_mg * rng.uniform(0.9, 1.15, 3) / 1000
    return SensorErrors.from_components(scale, cross, mis, bias, noise, **kwargs)


def mpu6050(seed: int = 6050, **overrides) -> SensorErrors:
    """An InvenSense MPU-6050 at +-2 g: scale errors ~ +-3 %, cross-axis ~ 1 %, bias 20-60 mg,
    ~4 mg rms noise at a ~1 kHz bandwidth, 16384 LSB/g, bias tempco ~0.3 mg/C (x, y), 0.5 (z)."""
    rng = np.random.default_rng(seed)
    kw = dict(lsb_per_g=16384.0, full_scale_g=2.0, name="MPU-6050")
    kw["temp_coeff"] = rng.uniform(-1, 1, 3) * np.array([0.3, 0.3, 0.5]) / 1000
    kw.update(overrides)
    return _random_part(rng, 3.0, 1.0, 0.5, (20.0, 60.0), 4.0, **kw)


def low_noise(seed: int = 355, **overrides) -> SensorErrors:
    """A low-noise part (ADXL355-like): ~1 mg rms, scale +-0.5 %, cross-axis 0.3 %, bias 5-25 mg,
    256000 LSB/g."""
    rng = np.random.default_rng(seed)
    kw = dict(lsb_per_g=256000.0, full_scale_g=2.0, name="low-noise")
    kw["temp_coeff"] = rng.uniform(-1, 1, 3) * 0.1 / 1000
    kw.update(overrides)
    return _random_part(rng, 0.5, 0.3, 0.3, (5.0, 25.0), 1.0, **kw)


def noisy(seed: int = 345, **overrides) -> SensorErrors:
    """A noisy cheap part (ADXL345-like, full resolution): ~10 mg rms, scale +-4 %, cross-axis 1.5 %,
    bias 30-100 mg, 256 LSB/g."""
    rng = np.random.default_rng(seed)
    kw = dict(lsb_per_g=256.0, full_scale_g=4.0, name="noisy")
    kw["temp_coeff"] = rng.uniform(-1, 1, 3) * 0.8 / 1000
    kw.update(overrides)
    return _random_part(rng, 4.0, 1.5, 1.0, (30.0, 100.0), 10.0, **kw)


PRESETS = {"mpu6050": mpu6050, "low-noise": low_noise, "noisy": noisy}


@dataclass
class Environment:
    """What the hands and the table add: all accelerations in g, angles in degrees, times in s.

    ``vibration_g`` table vibration (rms, correlated over ``vibration_tau_s``); during a move:
    ``tremor_deg`` rms tremor rotation (4-12 Hz band), ``hand_accel_g`` rms hand acceleration
    (below ~2 Hz). Temperature: ``temp_start`` + ``temp_rise`` (1 - exp(-t / temp_tau_s)).
    """

    vibration_g: float = 0.5e-3
    vibration_tau_s: float = 0.03
    tremor_deg: float = 1.5
    hand_accel_g: float = 0.05
    temp_start: float = TEMP_REF
    temp_rise: float = 0.0
    temp_tau_s: float = 600.0
    temp_noise: float = 0.02


def tour_directions(k: int = 24, seed: int = 0) -> np.ndarray:
    """k well-spread unit directions (k, 3): both hemispheres, not just the six box faces.

    A Fibonacci lattice (near-uniform on the sphere) turned by a fixed generic rotation, so no
    direction sits exactly on an axis, then ordered into a nearest-neighbour tour so consecutive
    rests are a comfortable turn apart.
    """
    if k < 1:
        raise ValueError(f"a tour needs at least 1 direction, got {k}")
    i = np.arange(k) + 0.5
    z = 1 - 2 * i / k
    r = np.sqrt(np.clip(1 - z * z, 0, None))
    phi = np.pi * (1 + 5**0.5) * i
    d = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    rot = rotation_matrix(np.random.default_rng(seed).normal(size=3) * 0.7 + np.array([0.3, 0.2, 0.1]))
    d = d @ rot.T
    # nearest-neighbour ordering from the direction closest to "z up" (board flat on the table)
    order = [int(np.argmax(d[:, 2]))]
    left = set(range(k)) - set(order)
    while left:
        cur = d[order[-1]]
        nxt = max(left, key=lambda j: float(d[j] @ cur))
        order.append(nxt)
        left.remove(nxt)
    return d[order]


# ---------------------------------------------------------------------------------------------
# the core: segments of specific force, then readings


def _smooth_noise(rng: np.random.Generator, n: int, rate_hz: float, sd: float, tau_s: float, dims: int = 3) -> np.ndarray:
    """Gaussian noise with rms ``sd`` correlated over ``tau_s`` (AR(1)), shape (n, dims)."""
    if sd <= 0 or n == 0:
        return np.zeros((n, dims))
    a = float(np.exp(-1.0 / max(tau_s * rate_hz, 1e-9)))
    e = rng.normal(0.0, sd * np.sqrt(1 - a * a), (n, dims))
    # start in the stationary distribution
    e[0] = rng.normal(0.0, sd, dims)
    if n == 1:
        return e
    out, _ = lfilter([1.0], [1.0, -a], e[1:], axis=0, zi=(a * e[0])[None, :])
    return np.vstack([e[:1], out])


def _tremor(rng: np.random.Generator, n: int, rate_hz: float, sd: float) -> np.ndarray:
    """Band-limited (about 4-12 Hz) noise of rms ``sd``: two AR(1) filters, a slow one subtracted."""
    if sd <= 0 or n == 0:
        return np.zeros((n, 3))
    fast = _smooth_noise(rng, n, rate_hz, 1.0, 1 / (2 * np.pi * 12))
    slow = _smooth_noise(rng, n, rate_hz, 1.0, 1 / (2 * np.pi * 4))
    x = fast - slow
    rms = float(np.sqrt(np.mean(x * x))) or 1.0
    return x * (sd / rms)


def _rotate(v: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues rotation of one vector v about a unit axis by many angles: (n, 3)."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    return v * c + np.cross(axis, v) * s + axis * (axis @ v) * (1 - c)


def _move_axis(d0: np.ndarray, d1: np.ndarray) -> tuple[np.ndarray, float]:
    cr = np.cross(d0, d1)
    angle = float(np.arctan2(np.linalg.norm(cr), d0 @ d1))
    if np.linalg.norm(cr) < 1e-9:  # parallel or antipodal: any perpendicular axis
        helper = np.eye(3)[int(np.argmin(np.abs(d0)))]
        cr = np.cross(d0, helper)
    return cr / np.linalg.norm(cr), angle


@dataclass
class Segment:
    """One rendered piece of the stream: specific force f (n, 3) in g, the true direction per
    sample (n, 3), whether it is a rest, and the bump sample offsets inside it."""

    force: np.ndarray
    direction: np.ndarray
    rest: bool
    bumps: np.ndarray
    raw: np.ndarray | None = None
    temp: np.ndarray | None = None


def render_rest(direction: np.ndarray, n: int, rate_hz: float, env: Environment, rng: np.random.Generator) -> Segment:
    """A rest on a table: constant gravity direction plus table vibration."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    f = np.broadcast_to(d, (n, 3)) + _smooth_noise(rng, n, rate_hz, env.vibration_g, env.vibration_tau_s)
    return Segment(force=f, direction=np.broadcast_to(d, (n, 3)).copy(), rest=True, bumps=np.zeros(0, int))


def render_move(
    d0: np.ndarray, d1: np.ndarray, n: int, rate_hz: float, env: Environment, rng: np.random.Generator
) -> Segment:
    """A hand move from d0 to d1: minimum-jerk slerp, with tremor and hand acceleration that ramp in
    and out over the first and last HAND_RAMP of the move (the hand touches the board at once)."""
    d0 = np.asarray(d0, float) / np.linalg.norm(d0)
    d1 = np.asarray(d1, float) / np.linalg.norm(d1)
    tau = (np.arange(n) + 0.5) / max(n, 1)
    s = tau**3 * (10 - 15 * tau + 6 * tau * tau)  # minimum jerk: zero velocity and acceleration at both ends
    axis, angle = _move_axis(d0, d1)
    path = _rotate(d0, axis, s * angle)
    # tremor and hand acceleration start as soon as the hand holds the board: fast ramps
    envelope = np.clip(np.minimum(tau, 1 - tau) / HAND_RAMP, 0, 1)[:, None]
    tremor = _tremor(rng, n, rate_hz, np.deg2rad(env.tremor_deg)) * envelope  # small rotation vectors
    direction = path + np.cross(tremor, path)
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    hand = _smooth_noise(rng, n, rate_hz, env.hand_accel_g, 0.08) * envelope
    f = direction + hand + _smooth_noise(rng, n, rate_hz, env.vibration_g, env.vibration_tau_s)
    return Segment(force=f, direction=direction, rest=False, bumps=np.zeros(0, int))


def add_bumps(seg: Segment, errors: SensorErrors, rate_hz: float, rng: np.random.Generator) -> Segment:
    """Knocks on the table: Poisson in time, a 40 Hz ring decaying over ~15 ms along a random axis."""
    n = len(seg.force)
    if errors.bump_rate_hz <= 0 or n == 0:
        return seg
    count = rng.poisson(errors.bump_rate_hz * n / rate_hz)
    if count == 0:
        return seg
    at = np.sort(rng.integers(0, n, count))
    f = np.array(seg.force, copy=True)
    length = max(int(0.06 * rate_hz), 2)
    tt = np.arange(length) / rate_hz
    ring = np.exp(-tt / 0.015) * np.sin(2 * np.pi * 40 * tt + np.pi / 2)
    for i in at:
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        m = min(length, n - i)
        f[i : i + m] += errors.bump_g * ring[:m, None] * axis
    return Segment(force=f, direction=seg.direction, rest=seg.rest, bumps=at)


def temperature(t: np.ndarray, env: Environment, rng: np.random.Generator) -> np.ndarray:
    """The die temperature over time (C): an exponential warm-up plus sensor noise."""
    t = np.asarray(t, float)
    temp = env.temp_start + env.temp_rise * (1 - np.exp(-t / env.temp_tau_s))
    return temp + rng.normal(0.0, env.temp_noise, len(t)) if env.temp_noise > 0 else temp


def sense(errors: SensorErrors, force: np.ndarray, temp: np.ndarray | None, rng: np.random.Generator) -> np.ndarray:
    """Raw readings in g (before unit conversion) of specific force (n, 3) in g.

    raw = S_true^-1 f + b(temp) + white noise, then saturation at full scale and quantisation to
    the LSB (the reading is in g but on the part's grid). The core shared by every simulation.
    """
    force = np.asarray(force, float)
    raw = force @ errors.response.T + errors.bias
    if temp is not None and np.any(errors.temp_coeff):
        raw = raw + (np.asarray(temp, float)[:, None] - TEMP_REF) * errors.temp_coeff
    raw = raw + rng.normal(0.0, 1.0, raw.shape) * errors.noise_sd
    if errors.full_scale_g is not None:
        lim = errors.full_scale_g
        if errors.lsb_per_g:
            lim = (errors.full_scale_g * errors.lsb_per_g - 1) / errors.lsb_per_g
        raw = np.clip(raw, -errors.full_scale_g, lim)
    if errors.lsb_per_g:
        raw = np.round(raw * errors.lsb_per_g) / errors.lsb_per_g
    return raw


def to_units(raw_g: np.ndarray, units: str, lsb_per_g: float | None, gravity: float) -> np.ndarray:
    """Convert raw readings in g to 'g', 'counts' (needs lsb_per_g) or 'm/s^2'."""
    if units == "g":
        return raw_g
    if units == "counts":
        if not lsb_per_g:
            raise ValueError("units='counts' needs a sensor with lsb_per_g")
        return np.round(raw_g * lsb_per_g)
    if units == "m/s^2":
        return raw_g * gravity
    raise ValueError(f"units must be 'g', 'counts' or 'm/s^2', got {units!r}")


def truth_in_units(errors: SensorErrors, units: str, gravity: float) -> tuple[np.ndarray, np.ndarray]:
    """(matrix, offset) of the true calibration for raw data in ``units``.

    Output is g for 'g' and 'counts' inputs, m/s^2 for 'm/s^2' inputs (|a| = gravity there).
    """
    s, b = errors.matrix, errors.bias
    if units == "g":
        return s.copy(), b.copy()
    if units == "counts":
        lsb = float(errors.lsb_per_g)
        return s / lsb, b * lsb
    if units == "m/s^2":
        return s.copy(), b * gravity
    raise ValueError(f"units must be 'g', 'counts' or 'm/s^2', got {units!r}")


def _draw(rng: np.random.Generator, span: float | tuple[float, float]) -> float:
    if np.ndim(span) == 0:
        return float(span)
    lo, hi = span
    return float(rng.uniform(lo, hi))


# ---------------------------------------------------------------------------------------------
# a whole recording


@dataclass
class SimulationTruth:
    """What the simulator knows: the true calibration, where the rests really are, and why.

    ``matrix``/``offset`` calibrate the recording's raw units (to g for 'g'/'counts', to m/s^2
    for 'm/s^2'); ``theta`` is the same in the symmetric gauge. ``rests`` (K, 2) holds sample
    index ranges [start, end) of the true rests, ``directions`` (K, 3) their gravity directions
    in the body frame; ``bumps`` the sample indices of outlier bumps.
    """

    errors: SensorErrors
    matrix: np.ndarray
    offset: np.ndarray
    units: str
    gravity: float
    rate_hz: float
    rests: np.ndarray
    directions: np.ndarray
    bumps: np.ndarray
    seed: int

    @property
    def theta(self) -> np.ndarray:
        return sb_to_theta(to_symmetric(self.matrix), self.offset)


def simulate_recording(
    errors: SensorErrors | None = None,
    directions: np.ndarray | None = None,
    rate_hz: float = 100.0,
    rest_s: float | tuple[float, float] = (2.0, 6.0),
    motion_s: float | tuple[float, float] = (1.0, 3.0),
    seed: int = 0,
    units: str = "g",
    gravity: float = STANDARD_GRAVITY,
    n_poses: int = 24,
    duration_s: float | None = None,
    env: Environment | None = None,
    start_moving: bool = False,
) -> tuple[Recording, SimulationTruth]:
    """A continuous session: rest, move, rest, ... through ``directions`` (default a tour of
    ``n_poses`` well-spread ones), each rest ``rest_s`` long and each move ``motion_s`` (a
    number, or a (lo, hi) range drawn uniformly). With ``duration_s`` the directions are cycled
    until that long and the stream is cut there. ``start_moving`` begins with a move into the
    first rest instead of sitting on it. Returns the Recording and the SimulationTruth.
    """
    errors = errors or mpu6050()
    env = env or Environment()
    if rate_hz <= 0:
        raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
    dirs = tour_directions(n_poses) if directions is None else np.asarray(directions, float).reshape(-1, 3)
    dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    rng = np.random.default_rng(seed)
    target_n = None if duration_s is None else int(round(duration_s * rate_hz))

    pieces: list[Segment] = []
    rests: list[tuple[int, int]] = []
    rest_dirs: list[np.ndarray] = []
    total = 0
    prev = None
    if start_moving:
        prev = dirs[-1] if len(dirs) > 1 else -dirs[0]
    k = 0
    while True:
        d = dirs[k % len(dirs)]
        if prev is not None:
            seg = render_move(prev, d, max(int(round(_draw(rng, motion_s) * rate_hz)), 2), rate_hz, env, rng)
            pieces.append(add_bumps(seg, errors, rate_hz, rng))
            total += len(seg.force)
        n_rest = max(int(round(_draw(rng, rest_s) * rate_hz)), 2)
        seg = add_bumps(render_rest(d, n_rest, rate_hz, env, rng), errors, rate_hz, rng)
        pieces.append(seg)
        rests.append((total, total + n_rest))
        rest_dirs.append(d)
        total += n_rest
        prev = d
        k += 1
        if target_n is None and k >= len(dirs):
            break
        if target_n is not None and total >= target_n:
            break

    force = np.concatenate([p.force for p in pieces])
    offsets = np.cumsum([0] + [len(p.force) for p in pieces[:-1]])
    bumps = np.concatenate([p.bumps + o for p, o in zip(pieces, offsets)]).astype(int)
    rest_arr = np.array(rests, dtype=int)
    dir_arr = np.array(rest_dirs)
    if target_n is not None:
        force = force[:target_n]
        bumps = bumps[bumps < target_n]
        keep = rest_arr[:, 0] < target_n
        rest_arr, dir_arr = rest_arr[keep], dir_arr[keep]
        rest_arr[:, 1] = np.minimum(rest_arr[:, 1], target_n)
    n = len(force)
    t = np.arange(n) / rate_hz
    temp = temperature(t, env, rng)
    raw = to_units(sense(errors, force, temp, rng), units, errors.lsb_per_g, gravity)
    matrix, offset = truth_in_units(errors, units, gravity)
    rec = Recording(
        t=t,
        acc=raw,
        units=units,
        lsb_per_g=errors.lsb_per_g if units == "counts" else None,
        gravity=gravity,
        temp=temp,
        metadata={"device": f"simulated {errors.name}", "rate_hz": f"{rate_hz:g}", "seed": str(seed), "units": units},
        source=f"sim://?seed={seed}&rate={rate_hz:g}",
    )
    truth = SimulationTruth(
        errors=errors,
        matrix=matrix,
        offset=offset,
        units=units,
        gravity=gravity,
        rate_hz=rate_hz,
        rests=rest_arr,
        directions=dir_arr,
        bumps=bumps,
        seed=seed,
    )
    return rec, truth


# ---------------------------------------------------------------------------------------------
# the live simulated board


class BoardSimulator:
    """An endless simulated board: ``generate(n)`` returns the next n samples (t, raw, temp).

    With ``tour`` it follows ``tour_directions(tour_k)`` (rest, move, rest, ... cycling);
    ``set_direction(v)`` turns it smoothly from wherever it is to v and leaves it resting there
    (the tour pauses); ``set_tour(True)`` resumes the tour from the current orientation.
    Readings are in ``units`` ('g', 'counts', 'm/s^2'). Deterministic from the seed whatever
    the batch sizes: whole segments are rendered ahead and handed out in slices.
    """

    def __init__(
        self,
        errors: SensorErrors | None = None,
        rate_hz: float = 100.0,
        seed: int = 0,
        tour: bool = True,
        units: str = "g",
        gravity: float = STANDARD_GRAVITY,
        rest_s: float | tuple[float, float] = (2.0, 5.0),
        motion_s: float | tuple[float, float] = (1.0, 2.5),
        tour_k: int = 24,
        env: Environment | None = None,
    ) -> None:
        if rate_hz <= 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        to_units(np.zeros((1, 3)), units, (errors or mpu6050()).lsb_per_g, gravity)  # validates units
        self.errors = errors or mpu6050()
        self.rate_hz = float(rate_hz)
        self.seed = seed
        self.units = units
        self.gravity = gravity
        self.rest_s = rest_s
        self.motion_s = motion_s
        self.env = env or Environment()
        self.directions = tour_directions(tour_k)
        self._tour = bool(tour)
        self._tour_index = 0
        self._rng = np.random.default_rng(seed)
        self._n = 0  # samples handed out
        self._queue: list[Segment] = []
        self._queue_pos = 0  # samples of _queue[0] already handed out
        self._queue_end = 0  # absolute index one past the last queued sample
        self._current = self.directions[0].copy()  # direction at the end of the queue
        self._target: np.ndarray | None = None
        self._last_direction = self.directions[0].copy()
        self._last_rest = True

    # -- control
    @property
    def tour(self) -> bool:
        return self._tour

    def set_tour(self, on: bool) -> None:
        """Follow the built-in tour (True) or stay where set_direction put it (False)."""
        self._tour = bool(on)
        if on:
            self._target = None
            self._drop_future()

    def set_direction(self, v: np.ndarray) -> None:
        """Turn smoothly from the current orientation to gravity direction v (body frame), then rest."""
        v = np.asarray(v, float).reshape(3)
        if not np.linalg.norm(v) > 0:
            raise ValueError("a direction must be a non-zero vector")
        self._target = v / np.linalg.norm(v)
        self._tour = False
        self._drop_future()
        self._append(render_move(self._current, self._target, self._move_len(), self.rate_hz, self.env, self._rng))
        self._current = self._target.copy()

    # -- state
    @property
    def samples(self) -> int:
        return self._n

    @property
    def true_direction(self) -> np.ndarray:
        """The true gravity direction (body frame, unit) of the last sample handed out."""
        return self._last_direction.copy()

    @property
    def at_rest(self) -> bool:
        """True when the last sample handed out belongs to a true rest."""
        return self._last_rest

    def truth(self) -> tuple[np.ndarray, np.ndarray]:
        """The true (matrix, offset) for readings in this simulator's units."""
        return truth_in_units(self.errors, self.units, self.gravity)

    # -- stream
    def generate(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The next n samples: times (n,) s, readings (n, 3) in ``units``, temperature (n,) C."""
        n = int(n)
        if n < 0:
            raise ValueError(f"n must be >= 0, got {n}")
        raws, temps = [], []
        need = n
        while need > 0:
            if not self._queue:
                self._extend()
            seg = self._queue[0]
            take = min(need, len(seg.force) - self._queue_pos)
            sl = slice(self._queue_pos, self._queue_pos + take)
            raws.append(seg.raw[sl])
            temps.append(seg.temp[sl])
            self._last_direction = seg.direction[sl.stop - 1].copy()
            self._last_rest = seg.rest
            self._queue_pos += take
            need -= take
            if self._queue_pos >= len(seg.force):
                self._queue.pop(0)
                self._queue_pos = 0
        t = (self._n + np.arange(n)) / self.rate_hz
        self._n += n
        if n == 0:
            return t, np.zeros((0, 3)), np.zeros(0)
        return t, np.concatenate(raws), np.concatenate(temps)

    # -- internals
    def _move_len(self) -> int:
        return max(int(round(_draw(self._rng, self.motion_s) * self.rate_hz)), 2)

    def _append(self, seg: Segment) -> None:
        """Queue a segment, rendered to readings now (so batch sizes never change the samples)."""
        seg = add_bumps(seg, self.errors, self.rate_hz, self._rng)
        t = (self._queue_end + np.arange(len(seg.force))) / self.rate_hz
        seg.temp = temperature(t, self.env, self._rng)
        raw_g = sense(self.errors, seg.force, seg.temp, self._rng)
        seg.raw = to_units(raw_g, self.units, self.errors.lsb_per_g, self.gravity)
        self._queue.append(seg)
        self._queue_end += len(seg.force)

    def _drop_future(self) -> None:
        """Forget rendered samples not handed out yet; what follows starts from the current state."""
        self._queue = []
        self._queue_pos = 0
        self._queue_end = self._n
        self._current = self._last_direction.copy()

    def _extend(self) -> None:
        if self._tour:
            rest_n = max(int(round(_draw(self._rng, self.rest_s) * self.rate_hz)), 2)
            self._append(render_rest(self._current, rest_n, self.rate_hz, self.env, self._rng))
            self._tour_index = (self._tour_index + 1) % len(self.directions)
            nxt = self.directions[self._tour_index]
            self._append(render_move(self._current, nxt, self._move_len(), self.rate_hz, self.env, self._rng))
            self._current = nxt.copy()
        else:
            # resting where it is, one second at a time
            self._append(render_rest(self._current, max(int(round(self.rate_hz)), 2), self.rate_hz, self.env, self._rng))


# ---------------------------------------------------------------------------------------------
# recordings that are not calibration sessions (for the detector's refusals)


def simulate_slow_rotation(
    errors: SensorErrors | None = None,
    rate_hz: float = 95.0,
    duration_s: float = 240.0,
    deg_per_s: float = 6.0,
    seed: int = 0,
    env: Environment | None = None,
    turn_deg_per_s: float = 20.0,
) -> Recording:
    """A board turned slowly and steadily by hand, never pausing: the gravity direction sweeps
    at ``deg_per_s`` along a great circle whose heading turns (``turn_deg_per_s`` rms), plus
    hand tremor and acceleration (``env``). No
    sample of it is a rest; a detector that finds rests here is judging stillness wrongly. The
    gravity direction always moves at the full rate (a turn about the vertical would look still
    to an accelerometer, rightly)."""
    errors = errors or mpu6050()
    env = env or Environment()
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * rate_hz))
    t = np.arange(n) / rate_hz
    # gravity moves along a great circle whose heading turns slowly (a smooth random turn rate)
    turn = _smooth_noise(rng, n, rate_hz, np.deg2rad(turn_deg_per_s), 5.0, dims=1)[:, 0] / rate_hz
    step = np.deg2rad(deg_per_s) / rate_hz
    d = np.empty((n, 3))
    cur = np.array([0.0, 0.0, 1.0])
    head = np.array([1.0, 0.0, 0.0])
    c, s_ = np.cos(step), np.sin(step)
    for i in range(n):
        cur, head = c * cur + s_ * head, c * head - s_ * cur
        side = np.cross(cur, head)
        head = np.cos(turn[i]) * head + np.sin(turn[i]) * side
        cur /= np.linalg.norm(cur)
        head -= (head @ cur) * cur
        head /= np.linalg.norm(head)
        d[i] = cur
    tremor = _tremor(rng, n, rate_hz, np.deg2rad(env.tremor_deg))
    d = d + np.cross(tremor, d)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    force = d + _smooth_noise(rng, n, rate_hz, env.hand_accel_g, 0.08)
    temp = temperature(t, env, rng)
    raw = sense(errors, force, temp, rng)
    return Recording(t=t, acc=raw, units="g", gravity=STANDARD_GRAVITY, temp=temp,
                     metadata={"device": f"simulated {errors.name}", "rate_hz": f"{rate_hz:g}"},
                     source=f"sim://slow-rotation?seed={seed}")
