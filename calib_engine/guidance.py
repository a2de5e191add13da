"""Which orientation to hold next, how well the calibration would be known if they stopped now,
and how to say an orientation in words a technician can follow.

Convention (the same as coverage.py): a *direction* is the gravity reading of a rest in the
sensor frame, normalised. At rest the accelerometer reads +1 g along the axis that points up,
so lying flat with +Z up is the direction (0, 0, 1) and upside down is (0, 0, -1). Directions
may have any non-zero length; they are normalised.

Model and units: theta = [sx, sy, sz, sxy, sxz, syz, bx, by, bz], a = S (y - b) with S
symmetric, |a| = 1 at rest (1 g). ``theta=None`` means the nominal sensor (S = I, b = 0: raw
readings in g). ``noise_sd`` is the per-sample noise of each raw axis and ``n_per_pose`` the
samples averaged per rest, in the raw units of theta; each rest's mean then has covariance
noise_sd^2 / n_per_pose * I (or pass the measured ``mean_covs``). The information matrix is
``fisher.information_matrix`` (directions as nuisance parameters): J_k^T J_k / sigma_k^2 per rest.

API
---
``next_pose(directions_so_far, theta=None, noise_sd=0.003, n_per_pose=200) -> Suggestion``
    ``Suggestion.direction`` (3,) unit vector to show on the sphere, ``.gain`` (nats: the
    increase of log det of the information), ``.score`` in [0, 1) = 1 - exp(-gain / 18), the
    geometric-mean fraction by which the nine axes of the uncertainty ellipsoid would shrink
    (0.08: the sigmas get about 8 % smaller), ``.text`` (the instruction and why),
    ``.description`` (``describe_direction`` of the direction), ``.kind`` ("face", "corner" or
    "tilt").
``candidate_gains(directions_so_far, candidates, theta=None, ...) -> (M,)`` the same gain for any
    candidate directions (a heat map for the sphere).
``predicted_sigma(directions, theta=None, noise_sd=0.003, n_per_pose=200) -> dict[str, GroupSigma]``
    keys "scale" (%), "cross-axis" (%), "bias" (mg): the predicted 1-sigma accuracy (Cramer-Rao
    bound) of each parameter if they stopped now. ``GroupSigma.worst`` is inf, ``.identifiable``
    False and ``.reason`` says why when the rests cannot determine that group.
``describe_direction(direction) -> str`` e.g. "Lay it flat: +Z up",
    "Start lying flat (+Z up), then tilt so +X points 45 degrees down".
``information_rank(directions, theta=None, ...) -> int`` how many of the nine parameter
    combinations the rests determine (9: all).
``axis_elevations(direction) -> (3,)`` degrees each sensor axis points above the horizontal;
``simple_directions() -> (m, 3)`` the easy rests guidance prefers;
``parameter_scales(theta) -> (9,)`` the natural size of each parameter (for dimensionless use).
Every function taking rests also takes ``mean_covs`` (n, 3, 3), the measured covariances of the
rests' means, which then replace noise_sd^2 / n_per_pose. Each call costs about 2-3 ms.

Criterion: D-optimal (maximise the increase of log det of the information). It does not
depend on the units or gauge of the parameters (scales are dimensionless, biases in g: any
rescaling adds the same constant to every candidate's log det), whereas A-optimality (the trace
of the covariance) would need an arbitrary exchange rate between % of scale and mg of bias.
For one added rest it has a closed form, gain = log(1 + j^T A^-1 j / sigma^2): the best rest is
where the current fit's prediction of |a| is most uncertain relative to that rest's noise, so
every candidate on a 2000-point grid is scored in one matrix product.

Before nine well-spread rests the information is singular. Guidance then adds a weak prior
(what any MEMS part satisfies: scale and cross-axis within about 5 %, bias within 0.1 g,
``PRIOR_SD_*``): with the default noise it is about 5 x 10^4 times weaker than one rest's
information, so it only fills the directions the rests do not determine yet, and the D-optimal
rule then picks the rest that determines the most of what is still unknown. The prior never enters ``predicted_sigma``.

Rests that are easy to hold (box faces, edges, corners, and tilts in steps of 15 degrees) are
preferred when they are within ``SIMPLE_TOLERANCE`` of the best gain, so the instruction reads
"tilt so +X points 30 degrees down" rather than "... 27 degrees ...".
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from calib_engine import coverage
from calib_engine.fit.fisher import ideal_means, information_matrix
from calib_engine.fit.models import PARAM_NAMES
from calib_engine.fit.residuals import residual_variances, residuals_and_jacobian

DEFAULT_NOISE_SD = 0.003  # g per sample: a consumer MEMS part at ~100 Hz bandwidth
DEFAULT_N_PER_POSE = 200  # samples per rest: 2 s at 100 Hz
PRIOR_SD_SCALE = 0.05  # relative
PRIOR_SD_CROSS = 0.05  # relative to sqrt(s_ii s_jj)
PRIOR_SD_BIAS_G = 0.1  # g
SIMPLE_TOLERANCE = 0.05  # nats of log det: an easy rest this close to the best one is preferred
N_CANDIDATES = 2000
NOMINAL_THETA = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
NULL_TOL = 1e-9  # eigenvalues of the scaled information below this x the largest are "zero"

_AXIS_LABELS = ("X", "Y", "Z")
GROUPS: dict[str, tuple[int, ...]] = {"scale": (0, 1, 2), "cross-axis": (3, 4, 5), "bias": (6, 7, 8)}
GROUP_UNITS = {"scale": "%", "cross-axis": "%", "bias": "mg"}
_OFF = ((0, 1), (0, 2), (1, 2))


# --------------------------------------------------------------------------- wording

def axis_elevations(direction: np.ndarray) -> np.ndarray:
    """(3,) angles in degrees that the sensor's +X, +Y, +Z axes point above the horizontal."""
    u = coverage.unit_directions(direction)[0]
    return np.degrees(np.arcsin(np.clip(u, -1.0, 1.0)))


def _signed(axis: int, sign: float) -> str:
    return f"{'+' if sign > 0 else '-'}{_AXIS_LABELS[axis]}"


def _round5(x: float) -> int:
    return int(5 * round(x / 5.0))


def _kind_and_dominant(u: np.ndarray) -> tuple[str, int, list[tuple[int, int]]]:
    """("face" | "corner" | "tilt", dominant axis, [(axis, elevation rounded to 5 deg), ...])."""
    mags = np.abs(u)
    # ties (edges, corners) go to Z, then X, then Y: lying flat is where every session starts
    order = [2, 0, 1]
    best = max(mags)
    dom = next(i for i in order if mags[i] >= best - 0.02)
    others = [i for i in (0, 1, 2) if i != dom]
    tilts = [(i, _round5(float(np.degrees(np.arcsin(u[i]))))) for i in others]
    if all(t == 0 for _, t in tilts):
        return "face", dom, []
    if np.all(np.abs(mags - 1 / np.sqrt(3)) < 0.02):
        return "corner", dom, tilts
    return "tilt", dom, [(i, t) for i, t in tilts if t != 0]


def _start_phrase(dom: int, sign: float) -> str:
    if dom == 2:
        return "lying flat (+Z up)" if sign > 0 else "upside down (-Z up)"
    return f"on its side with {_signed(dom, sign)} up"


def describe_direction(direction: np.ndarray) -> str:
    """The orientation in words: which axis points up, and how far the others are tilted.

    Faces: "Lay it flat: +Z up", "Turn it upside down: -Z up", "Stand it on its side: +X up".
    Corners: "Stand it on a corner: +X, -Y and +Z each point 35 degrees up".
    Otherwise the up-most axis (ties go to Z) and the elevations of the two others, in steps of
    5 degrees: "Start lying flat (+Z up), then tilt so +X points 45 degrees down". Elevation =
    the angle an axis points above (up) or below (down) the horizontal; together with the up-most
    axis' sign it fixes the direction.
    """
    u = coverage.unit_directions(direction)[0]
    kind, dom, tilts = _kind_and_dominant(u)
    sign = float(np.sign(u[dom]))
    if kind == "face":
        if dom == 2:
            return "Lay it flat: +Z up" if sign > 0 else "Turn it upside down: -Z up"
        return f"Stand it on its side: {_signed(dom, sign)} up"
    if kind == "corner":
        names = [_signed(i, u[i]) for i in (0, 1, 2)]
        return f"Stand it on a corner: {names[0]}, {names[1]} and {names[2]} each point 35 degrees up"
    parts = [f"+{_AXIS_LABELS[i]} points {abs(t)} degrees {'up' if t > 0 else 'down'}" for i, t in tilts]
    return f"Start {_start_phrase(dom, sign)}, then tilt so " + " and ".join(parts)


def simple_directions(step_deg: float = 15.0) -> np.ndarray:
    """Directions that are easy to hold and to say: every axis up or down, and tilts of the two
    other axes by multiples of ``step_deg`` (up to 45 degrees), plus the eight corners."""
    out = []
    steps = np.radians(np.arange(-45.0, 45.0 + 1e-9, step_deg))
    for dom in range(3):
        others = [i for i in range(3) if i != dom]
        for sign in (1.0, -1.0):
            for e1 in steps:
                for e2 in steps:
                    s1, s2 = np.sin(e1), np.sin(e2)
                    rest = 1.0 - s1 * s1 - s2 * s2
                    if rest < max(s1 * s1, s2 * s2) - 1e-9:  # the axis would not stay up-most
                        continue
                    v = np.zeros(3)
                    v[dom] = sign * np.sqrt(rest)
                    v[others[0]], v[others[1]] = s1, s2
                    out.append(v)
    corners = np.array([[x, y, z] for x in (1, -1) for y in (1, -1) for z in (1, -1)], float) / np.sqrt(3)
    return _unique_rows(np.round(np.vstack([np.array(out), corners]), 12))


def _unique_rows(a: np.ndarray) -> np.ndarray:
    """``np.unique(a, axis=0)`` of a float (n, k) array: the distinct rows in lexicographic order.
    Why not np.unique itself: with ``axis`` it imports numpy.ma, 45 ms of the window's connect."""
    order = np.lexsort(a.T[::-1])
    s = a[order]
    keep = np.ones(len(s), bool)
    keep[1:] = np.any(s[1:] != s[:-1], axis=1)
    return s[keep]


# --------------------------------------------------------------------------- information

def _theta(theta: np.ndarray | None) -> np.ndarray:
    t = NOMINAL_THETA.copy() if theta is None else np.asarray(theta, dtype=float).copy()
    if t.shape != (9,) or not np.all(np.isfinite(t)):
        raise ValueError(f"theta must be 9 finite numbers [sx, sy, sz, sxy, sxz, syz, bx, by, bz], got {theta!r}")
    return t


def _check_noise(noise_sd: float, n_per_pose: int) -> float:
    if not (np.isfinite(noise_sd) and noise_sd > 0):
        raise ValueError(f"noise_sd must be a positive number (per-sample noise in raw units), got {noise_sd}")
    if n_per_pose < 1:
        raise ValueError(f"n_per_pose must be at least 1 sample, got {n_per_pose}")
    return float(noise_sd) ** 2 / int(n_per_pose)


def parameter_scales(theta: np.ndarray) -> np.ndarray:
    """(9,) natural size of each parameter: |s_ii|, sqrt(s_ii s_jj), and 1 g expressed in raw units
    (1 / s_ii). Dividing by them makes the parameters dimensionless, whatever the raw units."""
    diag = np.abs(theta[:3])
    cross = np.array([np.sqrt(diag[i] * diag[j]) for i, j in _OFF])
    return np.concatenate([diag, cross, 1.0 / diag])


def _prior(theta: np.ndarray) -> np.ndarray:
    sd = parameter_scales(theta) * np.repeat([PRIOR_SD_SCALE, PRIOR_SD_CROSS, PRIOR_SD_BIAS_G], 3)
    return np.diag(1.0 / sd**2)


def _information(
    theta: np.ndarray, directions: np.ndarray, var: float, mean_covs: np.ndarray | None
) -> np.ndarray:
    d = np.asarray(directions, float)
    if d.size == 0:
        return np.zeros((9, 9))
    u = coverage.unit_directions(d)
    if mean_covs is None:
        covs = np.broadcast_to(var * np.eye(3), (len(u), 3, 3))
    else:
        covs = np.asarray(mean_covs, float)
        if covs.shape != (len(u), 3, 3):
            raise ValueError(f"mean_covs must have shape ({len(u)}, 3, 3), one per direction, got {covs.shape}")
    return information_matrix(theta, ideal_means(theta, u), covs)


_TERMS_CACHE: dict[tuple[bytes, int], tuple[np.ndarray, np.ndarray]] = {}


def _candidate_terms(theta: np.ndarray, candidates: np.ndarray, var: float) -> tuple[np.ndarray, np.ndarray]:
    """Jacobian rows (M, 9) and residual variances (M,) of one rest at each candidate direction.

    Both depend only on theta and the candidates (the variance scales linearly with ``var``), so
    the fixed candidate grid at a given theta is computed once: the live guidance asks again on
    every new rest, nearly always at the nominal theta.
    """
    key = (np.asarray(theta, float).tobytes(), id(candidates))
    grid = candidates is _candidates()[0]
    hit = _TERMS_CACHE.get(key) if grid else None
    if hit is None:
        means = ideal_means(theta, coverage.unit_directions(candidates))
        _, jac, _ = residuals_and_jacobian(theta, means)
        unit = residual_variances(theta, means, np.broadcast_to(np.eye(3), (len(means), 3, 3)))
        hit = (jac, unit)
        if grid:
            if len(_TERMS_CACHE) > 32:
                _TERMS_CACHE.clear()
            _TERMS_CACHE[key] = hit
    return hit[0], hit[1] * var


def _scaled_eig(
    th: np.ndarray, directions: np.ndarray, var: float, mean_covs: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eigenvalues, eigenvectors and null mask of the dimensionless information (no prior)."""
    scales = parameter_scales(th)
    info_n = _information(th, directions, var, mean_covs) * np.outer(scales, scales)
    w, v = np.linalg.eigh(0.5 * (info_n + info_n.T))
    top = max(float(w[-1]), 0.0)
    null = w <= NULL_TOL * top if top > 0 else np.ones(9, dtype=bool)
    return w, v, null


def information_rank(
    directions: np.ndarray,
    theta: np.ndarray | None = None,
    noise_sd: float = DEFAULT_NOISE_SD,
    n_per_pose: int = DEFAULT_N_PER_POSE,
    mean_covs: np.ndarray | None = None,
) -> int:
    """How many independent parameter combinations these rests determine (9: all of them)."""
    th = _theta(theta)
    _, _, null = _scaled_eig(th, directions, _check_noise(noise_sd, n_per_pose), mean_covs)
    return int(np.sum(~null))


def candidate_gains(
    directions_so_far: np.ndarray,
    candidates: np.ndarray,
    theta: np.ndarray | None = None,
    noise_sd: float = DEFAULT_NOISE_SD,
    n_per_pose: int = DEFAULT_N_PER_POSE,
    mean_covs: np.ndarray | None = None,
) -> np.ndarray:
    """(M,) D-optimal gain (increase of log det of the prior-regularised information, in nats)
    of adding one rest at each candidate direction. The new rest's mean is taken to have
    covariance noise_sd^2 / n_per_pose * I, or, when ``mean_covs`` of the rests so far are
    given, their average variance (a new rest will be about as noisy as the measured ones)."""
    th = _theta(theta)
    var = _check_noise(noise_sd, n_per_pose)
    a = _information(th, directions_so_far, var, mean_covs) + _prior(th)
    if mean_covs is not None and np.size(mean_covs):
        # a new rest will be about as noisy as the measured ones
        measured = float(np.mean(np.trace(np.asarray(mean_covs, float), axis1=1, axis2=2))) / 3.0
        var = measured if np.isfinite(measured) and measured > 0 else var
    jac, resvar = _candidate_terms(th, candidates, var)
    # scale to dimensionless parameters so the solve is well conditioned in any raw units
    scales = parameter_scales(th)
    a_n = a * np.outer(scales, scales)
    j_n = jac * scales
    chol = np.linalg.cholesky(0.5 * (a_n + a_n.T))
    z = np.linalg.solve(chol, j_n.T)  # (9, M)
    return np.log1p(np.sum(z * z, axis=0) / resvar)


@dataclass
class Suggestion:
    """The next rest to collect: where (``direction``, unit (3,)), how much it helps, and in words."""

    direction: np.ndarray
    gain: float  # nats: increase of log det of the information
    score: float  # 1 - exp(-gain / 18): mean fraction by which the nine sigmas would shrink
    text: str
    description: str
    kind: str  # "face" | "corner" | "tilt"


@functools.cache
def _candidates() -> tuple[np.ndarray, np.ndarray]:
    """The candidate directions (the easy rests, then the fine grid) and which are easy; built on
    first use, not at import (the command line imports this module for its wording alone)."""
    simple = simple_directions()
    fine = coverage.fibonacci_sphere(N_CANDIDATES)
    return np.vstack([simple, fine]), np.arange(len(simple) + len(fine)) < len(simple)


def hold_text(hold_s: float) -> str:
    """"hold 1.5 s": the rest length the part's noise asks for, as a person counts it."""
    return f"hold {hold_s:.1f} s" if hold_s < 10 else f"hold {hold_s:.0f} s"


def with_hold(text: str, hold_s: float | None) -> str:
    """The next-pose text with how long to hold it (unchanged when the hold is not known)."""
    if hold_s is None or not text:
        return text
    return f"{text.rstrip('.')}; {hold_text(hold_s)}"


def next_pose(
    directions_so_far: np.ndarray,
    theta: np.ndarray | None = None,
    noise_sd: float = DEFAULT_NOISE_SD,
    n_per_pose: int = DEFAULT_N_PER_POSE,
    mean_covs: np.ndarray | None = None,
) -> Suggestion:
    """The most informative next rest (D-optimal over a 2000-point grid plus the easy rests).

    ``directions_so_far`` (n, 3), n may be 0; ``theta`` the current estimate (None: nominal);
    ``mean_covs`` (n, 3, 3) the measured covariances of the rests' means, if known (else every
    rest is assumed to have ``n_per_pose`` samples of ``noise_sd``).
    """
    candidates, is_simple = _candidates()
    gains = candidate_gains(directions_so_far, candidates, theta, noise_sd, n_per_pose, mean_covs)
    # easy rests win when nearly as good; exact ties (e.g. the 8 corners before any rest) go to
    # the one nearest lying flat, where a session naturally starts
    pool = is_simple & (gains >= gains.max() - SIMPLE_TOLERANCE)
    if not np.any(pool):
        pool = np.ones(len(gains), dtype=bool)
    top = np.max(gains[pool])
    tied = np.flatnonzero(pool & (gains >= top - 1e-9 * max(1.0, abs(top))))
    best = int(tied[np.argmax(candidates[tied, 2])])
    d = candidates[best].copy()
    gain = float(gains[best])
    description = describe_direction(d)
    kind = _kind_and_dominant(d)[0]
    score = float(1.0 - np.exp(-gain / 18.0))
    if information_rank(directions_so_far, theta, noise_sd, n_per_pose, mean_covs) < 9:
        why = "the rests so far cannot determine every parameter; this one adds the most"
    else:
        why = f"improves the accuracy by about {max(1, round(100 * score))} %"
    text = f"{description} ({why})"
    return Suggestion(direction=d, gain=gain, score=score, text=text, description=description, kind=kind)


# --------------------------------------------------------------------------- predicted accuracy

@dataclass
class GroupSigma:
    """Predicted 1-sigma accuracy of one parameter group if the session stopped now.

    ``params`` maps each parameter name to its sigma in ``unit`` (inf when not identifiable);
    ``worst`` is the largest; ``relative`` the same numbers before unit conversion (relative
    for scale and cross-axis, g for bias); ``reason`` says why the group is not determined (None
    when it is); ``notes`` lists weaknesses of the rests that make it poorly determined; ``text``
    a one-line summary such as "scale: +-0.012 % (worst sz)".
    """

    name: str
    unit: str
    worst: float
    params: dict[str, float]
    relative: dict[str, float]
    identifiable: bool
    reason: str | None
    notes: list[str]
    text: str


def _format(value: float, unit: str) -> str:
    if not np.isfinite(value):
        return "unknown"
    if value >= 100:
        return f"+-{value:.0f} {unit}"
    return f"+-{value:.2g} {unit}" if value < 0.1 else f"+-{value:.3g} {unit}"


def _group_reason(group: str, analysis: coverage.DirectionAnalysis, n: int) -> str:
    if n == 0:
        return "no rests yet"
    if group == "cross-axis" and analysis.box_faces_only:
        return next(p for p in analysis.problems if "box face" in p)
    if analysis.distinct < coverage.MIN_DISTINCT:
        return analysis.problems[0]
    return (
        "the rests do not determine these parameters (some combination of them changes no "
        "reading): add rests in orientations not covered yet"
    )


def predicted_sigma(
    directions: np.ndarray,
    theta: np.ndarray | None = None,
    noise_sd: float = DEFAULT_NOISE_SD,
    n_per_pose: int = DEFAULT_N_PER_POSE,
    mean_covs: np.ndarray | None = None,
) -> dict[str, GroupSigma]:
    """Cramer-Rao sigma of each parameter from these rests, grouped: "scale" and "cross-axis"
    in % (relative to the scale, as datasheets quote them), "bias" in mg.

    A parameter is not identifiable when it has a component along a null direction of the
    (dimensionless) information; its sigma is then inf and the group says why. Identifiable
    parameters get sqrt of the diagonal of the pseudo-inverse, exact for them even when others
    are not identifiable.
    """
    th = _theta(theta)
    var = _check_noise(noise_sd, n_per_pose)
    d = np.asarray(directions, float)
    n = 0 if d.size == 0 else len(coverage.unit_directions(d))
    w, v, null = _scaled_eig(th, d, var, mean_covs)
    in_null = np.sum(v[:, null] ** 2, axis=1) > 1e-6  # (9,) parameter touches the null space
    keep = ~null
    cov_n = (v[:, keep] / w[keep]) @ v[:, keep].T
    sd_n = np.sqrt(np.clip(np.diag(cov_n), 0.0, None))  # sigma / parameter scale
    sd_n[in_null] = np.inf
    analysis = coverage.analyse_directions(d)
    out: dict[str, GroupSigma] = {}
    for group, idx in GROUPS.items():
        unit = GROUP_UNITS[group]
        rel = {PARAM_NAMES[i]: float(sd_n[i]) for i in idx}  # relative, or g for the biases
        factor = 100.0 if unit == "%" else 1000.0
        vals = {k: r * factor for k, r in rel.items()}
        worst_name = max(vals, key=lambda k: vals[k])
        worst = vals[worst_name]
        ok = bool(np.all(np.isfinite(list(vals.values()))))
        reason = None if ok else _group_reason(group, analysis, n)
        notes = [p for p in analysis.problems if p != reason]
        text = f"{group}: {_format(worst, unit)} (worst {worst_name})" if ok else f"{group}: unknown ({reason})"
        out[group] = GroupSigma(group, unit, worst, vals, rel, ok, reason, notes, text)
    return out


# --------------------------------------------------------------------------- constrained rotation
# A board that cannot be turned freely (mounted in a vehicle or a fixture) reaches only the
# directions within some angle of where it sits: ``reach_deg`` around ``centre`` (its level
# orientation, by default the first rest's direction). Guidance then picks among those only.

MIN_LEARNED_REACH_DEG = 5.0  # a reach learned from rests that barely tilted: at least this


def reach_centre(directions: np.ndarray) -> np.ndarray:
    """The orientation a mounted board is tilted about: its first rest's direction (+Z up before any)."""
    d = np.asarray(directions, float)
    if d.size == 0:
        return np.array([0.0, 0.0, 1.0])
    return coverage.unit_directions(d)[0]


def learned_reach(directions: np.ndarray, centre: np.ndarray | None = None) -> float:
    """The largest tilt seen so far from ``centre`` (degrees; at least MIN_LEARNED_REACH_DEG): what
    the user has shown they can reach, when no ``--reach`` is given."""
    d = np.asarray(directions, float)
    if d.size == 0:
        return MIN_LEARNED_REACH_DEG
    c = reach_centre(d) if centre is None else coverage.unit_directions(centre)[0]
    return max(MIN_LEARNED_REACH_DEG, float(np.max(coverage.angles_deg(d, c))))


def reachable(candidates: np.ndarray, reach_deg: float, centre: np.ndarray) -> np.ndarray:
    """(M,) True for each candidate direction within ``reach_deg`` of ``centre``."""
    return coverage.angles_deg(candidates, centre)[:, 0] <= reach_deg + 1e-9


def next_reachable_pose(
    directions_so_far: np.ndarray,
    reach_deg: float | None = None,
    centre: np.ndarray | None = None,
    theta: np.ndarray | None = None,
    noise_sd: float = DEFAULT_NOISE_SD,
    n_per_pose: int = DEFAULT_N_PER_POSE,
    mean_covs: np.ndarray | None = None,
) -> Suggestion:
    """``next_pose`` among the directions the user can reach: within ``reach_deg`` (None: the
    largest tilt seen so far, ``learned_reach``) of ``centre`` (None: the first rest's)."""
    d = np.asarray(directions_so_far, float).reshape(-1, 3)
    c = reach_centre(d) if centre is None else coverage.unit_directions(centre)[0]
    reach = learned_reach(d, c) if reach_deg is None else float(reach_deg)
    candidates, is_simple = _candidates()
    cap = reachable(candidates, reach, c)
    candidates, is_simple = np.vstack([candidates[cap], c]), np.r_[is_simple[cap], True]
    gains = candidate_gains(d, candidates, theta, noise_sd, n_per_pose, mean_covs)
    pool = is_simple & (gains >= gains.max() - SIMPLE_TOLERANCE)
    if not np.any(pool):
        pool = np.ones(len(gains), dtype=bool)
    best = int(np.flatnonzero(pool)[np.argmax(gains[pool])])
    v = candidates[best].copy()
    gain = float(gains[best])
    score = float(1.0 - np.exp(-gain / 18.0))
    description = describe_direction(v)
    tilt = float(coverage.angles_deg(v, c)[0, 0])
    text = (f"{description} ({tilt:.0f} degrees from where it sits, within the reach of {reach:.0f} degrees; "
            f"improves the accuracy by about {max(1, round(100 * score))} %)")
    return Suggestion(direction=v, gain=gain, score=score, text=text, description=description,
                      kind=_kind_and_dominant(v)[0])
