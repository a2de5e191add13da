"""One calibration, end to end: rests -> identifiability -> solve -> outliers -> gates -> Calibration.

The CLI, batch mode and the GUI all call ``calibrate_recording`` (a whole recording) or
``calibrate_poses`` (rests already found, e.g. live), so a result never depends on which tool
produced it. Units: the fit maps raw input units to output units; the target |a| is 1 g in
output units (1 for "g", the local gravity for "m/s^2").
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field, replace

import numpy as np

from calib_engine import quality
from calib_engine.calibration.result import Calibration
from calib_engine.coverage import distinct_directions
from calib_engine.detection.offline import DetectionResult, detect_offline
from calib_engine.detection.config import DetectorConfig
from calib_engine.detection.screening import clipped_rest
from calib_engine.support.errors import CalibrationError
from calib_engine.fit.models import FILE_MODELS, fit_model, to_symmetric, to_upper
from calib_engine.poses import Pose, stack
from calib_engine.sessions.recording import STANDARD_GRAVITY, Recording
from calib_engine.sessions.spill import NeedsMemory, StreamedRecording, is_spilled
from calib_engine.fit.solvers import METHODS, SolveResult, solve
from calib_engine.thermal import stage as thermal_stage
from calib_engine.fit.prior import Prior
from calib_engine.priors import PriorSpec, share_report


@dataclass
class CalibrateOptions:
    """What to solve and how to judge it. ``output_units`` None: g, or m/s^2 for m/s^2 input."""

    solver: str = "gnls"
    output_units: str | None = None
    # "symmetric"/"upper-triangular": the 9-parameter fit, written in that gauge; "diagonal": the
    # 6-parameter fit a = diag(s) (raw - b) (box-face sessions; cross-axis terms unknown)
    model: str = "symmetric"
    gates: quality.Gates = field(default_factory=quality.Gates)
    refit_without_outliers: bool = False
    nominal_offset: tuple[float, float, float] | None = None  # e.g. 32768 for an unsigned ADC
    detector: DetectorConfig | None = None  # None: the detector's defaults
    refine_edges: bool = True  # move each rest's edges to its samples' own change point
    device: dict = field(default_factory=dict)
    # thermal terms (calib_engine.thermal.stage): "auto" fits them when the rests' temperatures span
    # enough to determine them, "off" never, 1..3 that order; ``base`` a Calibration whose static
    # terms are kept (a soak: only the drift is fitted)
    thermal: str | int = "auto"
    base: Calibration | None = None
    # what is already known (calib_engine.priors): the fit becomes a MAP estimate, and rests that
    # cannot determine every parameter (a mounted board's few tilts) are used for what they can
    prior: PriorSpec | None = None

    def __post_init__(self) -> None:
        if self.solver not in METHODS:
            raise ValueError(f"unknown solver {self.solver!r}: choose one of {', '.join(METHODS)}")
        if self.output_units not in (None, "g", "m/s^2"):
            raise ValueError(f"output units must be 'g' or 'm/s^2', got {self.output_units!r}")
        if self.model not in FILE_MODELS:
            raise ValueError(f"model must be one of {', '.join(map(repr, FILE_MODELS))}, got {self.model!r}")
        self.thermal = thermal_stage.parse_mode(self.thermal)


def _input_scale(units: str, lsb_per_g: float | None, gravity: float) -> float | None:
    """One g in input units, or None for counts of unknown scale."""
    if units == "g":
        return 1.0
    if units == "m/s^2":
        return gravity
    return float(lsb_per_g) if lsb_per_g else None


def rough_directions(means: np.ndarray, counts: bool, nominal_offset=None) -> np.ndarray:
    """Gravity directions of rest means (K, 3), good enough to judge coverage before any fit.

    Readings in g or m/s^2 are taken as they are (bias << 1 g). Counts are centred on the
    nominal offset when given, else on the middle of the range the rests span (an unsigned ADC
    sits at mid-scale); a single rest has no range, so it is taken as it is.
    """
    if nominal_offset is not None:
        centre = np.asarray(nominal_offset, float)
    elif counts and len(means) > 1:
        centre = 0.5 * (means.max(axis=0) + means.min(axis=0))
    else:
        centre = np.zeros(3)
    return quality.unit(means - centre)


def ready(
    poses: list[Pose],
    input_units: str = "g",
    lsb_per_g: float | None = None,
    gravity: float = STANDARD_GRAVITY,
    nominal_offset=None,
    min_poses: int = 12,
    model: str = "symmetric",
    reach_deg: float | None = None,
    prior: bool = False,
) -> tuple[bool, str]:
    """(True, why) when these rests would pass ``calibrate_poses``'s identifiability checks and
    number at least ``min_poses``; else (False, what is missing and what pose to add).

    The live recorders stop on this, so "enough rests" means exactly what the solve will accept.
    It takes calibrate_poses's own arguments so callers pass the same ones to both; today's
    checks use only the units and the nominal offset.

    ``reach_deg``: the board reaches only directions within that angle of where it sits (its
    first rest); "enough" is then judged on that reachable set (``ready_within_reach``), and
    ``prior`` says whether the solve will have one to supply what the reach cannot show.
    """
    used = [p for p in poses if p.enabled and not p.extra.get("clipped")]
    if not used:
        return False, f"no rests yet (need {min_poses}, well spread)"
    means, _ = stack(used)
    directions = rough_directions(means, input_units == "counts", nominal_offset)
    if reach_deg is not None:
        if reach_deg == "learn":
            from calib_engine.guidance import learned_reach

            reach_deg = learned_reach(directions)
        return ready_within_reach(directions, float(reach_deg), prior, model)
    try:
        info = check_coverage(directions, model)
    except CalibrationError as e:
        return False, str(e)
    distinct = distinct_directions(directions, quality.GATE_DISTINCT_DEG)
    if distinct < min_poses:
        return False, (f"{len(used)} rests in {distinct} distinct directions: need {min_poses} directions "
                       "(another rest in the same orientation does not count)")
    return True, f"{len(used)} rests, {info['distinct_directions']} distinct directions, well spread"


MIN_FIELD_RESTS = 4  # distinct directions a reach-limited session with a prior needs at least


def ready_within_reach(directions: np.ndarray, reach_deg: float, prior: bool,
                       model: str = "symmetric") -> tuple[bool, str]:
    """"Enough" for a board that reaches only ``reach_deg`` around its first rest's direction.

    With a prior: at least MIN_FIELD_RESTS distinct directions covering REACHABLE_ENOUGH of the
    reachable set (``coverage.reachable_coverage``); more rests within the reach add little.
    Without one: the rests must determine every parameter by themselves, and once the
    reachable set is covered while they still cannot, more rests never will: the answer says
    so and names ``--prior``.
    """
    from calib_engine.coverage import REACHABLE_ENOUGH, reachable_coverage
    from calib_engine.guidance import reach_centre

    covered = reachable_coverage(directions, reach_deg, reach_centre(directions))
    distinct = distinct_directions(directions, quality.GATE_DISTINCT_DEG)
    where = f"{100 * covered:.0f} % of the directions within {reach_deg:g} degrees of where it sits"
    if not prior:
        try:
            check_coverage(directions, model)
        except CalibrationError as e:
            if covered >= REACHABLE_ENOUGH:
                return False, (f"{e.reason}; the rests cover {where}, so more rests within reach will not change "
                               "that: give what is already known with --prior (store, CAL.json or --prior-tolerance)")
            return False, f"{e.reason}; the rests cover {where}"
        return True, f"{len(directions)} rests, {distinct} distinct directions, {where}"
    if distinct < MIN_FIELD_RESTS:
        return False, f"{len(directions)} rests in {distinct} distinct directions: need {MIN_FIELD_RESTS} within reach"
    if covered < REACHABLE_ENOUGH:
        return False, f"the rests cover {where}: need {100 * REACHABLE_ENOUGH:.0f} %"
    return True, f"{len(directions)} rests, {distinct} distinct directions, {where}; the prior supplies the rest"


def calibrate_poses(
    poses: list[Pose],
    input_units: str = "g",
    lsb_per_g: float | None = None,
    gravity: float = STANDARD_GRAVITY,
    opts: CalibrateOptions | None = None,
    clipped: list[dict] | None = None,
) -> Calibration:
    """Calibrate from rests; raise CalibrationError when the rests cannot determine the result.

    The clipping gate is judged when the rests come from a detector that screens for clipping:
    ``clipped`` lists the rests it left out (``DetectionResult.extra["clipped_rests"]``; [] for
    none), and rests in ``poses`` flagged clipped (``extra["clipped"]``, the online detector's)
    are never fitted, whatever their ``enabled``, and join them. Neither given (a pose-means
    table): the gate is not judged."""
    opts = opts or CalibrateOptions()
    found_clipped = [clipped_rest(p) for p in poses if p.extra.get("clipped")]
    if found_clipped:
        clipped = sorted(list(clipped or []) + found_clipped, key=lambda r: r["t_start"])
    used = [p for p in poses if p.enabled and not p.extra.get("clipped")]
    means, covs = stack(used)
    in_scale = _input_scale(input_units, lsb_per_g, gravity)
    if len(used) == 0:
        raise CalibrationError(
            "no rests found in the recording",
            advice="hold the sensor still for a few seconds in each orientation, then turn it",
        )
    directions = rough_directions(means, input_units == "counts", opts.nominal_offset)
    if opts.base is not None:
        cal = calibrate_with_base(poses, input_units, lsb_per_g, gravity, opts)
        if clipped is not None:  # judged as on the static path (the matrix is the base's)
            cal.quality["checks"].append(quality.clipping_check(clipped, cal.matrix, cal.offset, cal.gravity,
                                                                input_units))
            quality.refresh_pass(cal.quality)
        return cal
    fit = fit_model(opts.model)
    output_units = opts.output_units or ("m/s^2" if input_units == "m/s^2" else "g")
    out_g = gravity if output_units == "m/s^2" else 1.0
    have_covs = bool(np.all(np.isfinite(covs)) and np.all(np.trace(covs, axis1=1, axis2=2) > 0))
    prior = _resolve_prior(opts, input_units, lsb_per_g, gravity, output_units, have_covs)
    try:
        coverage = _coverage(directions, opts.model, prior)
    except CalibrationError as e:
        raise _soak_advice(e, used, directions) from None
    result = _solve_checked(means, covs if have_covs else None, opts.solver, out_g, model=fit, prior=prior)
    conditioning = quality.check_conditioning(result)
    # the thermal stage: the extended fit replaces the static one when the rests determine it
    thermal = _thermal_stage(used, result, means, covs if have_covs else None, opts, out_g, fit, prior)
    if thermal.fitted:
        result = thermal.result
    # position in ``poses`` of each fitted rest
    index = [i for i, p in enumerate(poses) if p.enabled and not p.extra.get("clipped")]
    flagged = quality.outliers(result)
    removed: list[int] = []
    keep = np.arange(len(used))
    refit_note = ""
    if opts.refit_without_outliers and len(flagged):
        keep = np.setdiff1d(np.arange(len(used)), flagged)
        if len(keep) - result.n_params < quality.MIN_DOF:
            refit_note = (f"not refitted without the outlier rests: {len(keep)} rests would leave "
                          f"{len(keep) - result.n_params} degrees of freedom (at least {quality.MIN_DOF} needed)")
        else:
            coverage = _coverage(directions[keep], opts.model, prior)
            if thermal.fitted:
                thermal = thermal_stage.refit(thermal, [used[int(i)] for i in keep], means[keep],
                                              covs[keep] if have_covs else None, opts.solver, out_g)
                result = thermal.result
            else:
                result = _solve_checked(means[keep], covs[keep] if have_covs else None, opts.solver, out_g,
                                        init=result.theta, model=fit, prior=prior)
                conditioning = quality.check_conditioning(result)
            removed = [index[int(i)] for i in flagged]
            for i in removed:
                poses[i].enabled = False
            index = [index[int(i)] for i in keep]
            flagged = np.zeros(0, dtype=int)

    gates = model_gates(opts.gates, opts.model)
    checks = quality.evaluate_gates(result, gates, in_scale, out_g, opts.nominal_offset,
                                    directions=directions[keep] if removed else directions,
                                    noise_measured=all(p.n > 1 for p in used), input_units=input_units)
    prior_block = {}
    if prior is not None:
        # the data's share is a matter of geometry: judged on the posterior before any widening for misfit
        widened = float(result.extra.get("prior_widened_by", 1.0))
        prior_block = share_report(result.param_names, result.cov / widened, prior, result.free,
                                   directions[keep] if removed else directions, result.theta, widened)
        if widened > 1.0:
            prior_block["widened_by"] = widened
        prior_block["units"], prior_block["unit_factor"] = _change_units(result.param_names, in_scale, out_g)
        cross = prior.mean[3:6] / np.sqrt(np.diag(prior.covariance)[3:6])
        if fit == "diagonal" and np.any(np.abs(cross) > 2):
            prior_block["notes"].append(
                "the diagonal model holds sxy, sxz, syz at zero where the prior knows them (up to "
                f"{100 * np.max(np.abs(prior.mean[3:6] / np.sqrt(prior.mean[[0, 0, 1]] * prior.mean[[1, 2, 2]]))):.2g} "
                "% of the scale): near one orientation they act as "
                "biases, so the bias changes include them; fit the symmetric model to track the biases alone")
        _judge_poses_with_prior(checks, prior_block)
    matrix = model_matrix(result.matrix, opts.model)
    if clipped is not None:
        # rests left out as clipped are a verdict, not only a note: the part cannot read gravity there
        checks.append(quality.clipping_check(clipped, matrix, result.offset, out_g, input_units))
    qual = {
        "poses": len(index),
        "rms_residual": result.rms,
        "chi2_dof": result.chi2_dof,
        "pass": all(c["pass"] for c in checks),
        "checks": checks,
        "pose_index": index,
        "residuals": result.residuals.tolist(),
        "normalized_residuals": result.normalized_residuals.tolist() if have_covs else None,
        "outliers": [index[int(i)] for i in flagged],
        "removed_outliers": removed,
        "rms_residual_before": _rms_before(means, in_scale, out_g, opts.nominal_offset),
        "identifiability": {**coverage, **conditioning},
        "gates": gates.to_dict(),
    }
    if refit_note:
        qual["notes"] = [refit_note]
    qual["thermal"] = thermal.summary()
    if prior is not None:
        qual["pass"] = all(c["pass"] for c in checks)
    cal = Calibration(
        thermal=thermal.terms if thermal.fitted else None,
        matrix=matrix,
        offset=result.offset,
        input_units=input_units,
        output_units=output_units,
        model=opts.model,
        covariance=thermal.static_cov if thermal.fitted else result.cov,
        gravity=out_g,
        lsb_per_g=lsb_per_g,
        solver=solver_summary(result),
        quality=qual,
        poses=poses,
        device=dict(opts.device),
    )
    if prior_block:
        cal.prior = prior_block
    return cal


def _thermal_stage(used: list[Pose], result: SolveResult, means: np.ndarray, covs: np.ndarray | None,
                   opts: CalibrateOptions, out_g: float, fit: str, prior: Prior | None):
    """The thermal stage (calib_engine.thermal.stage), or why it is skipped: a MAP fit with a prior
    and the thermal terms' order choice are not made together (the order's BIC would judge the
    prior's pseudo-observations as data), so with ``--prior`` the thermal terms are left out under
    auto and refused when asked for."""
    if prior is not None:
        mode = thermal_stage.parse_mode(opts.thermal)
        if mode not in ("auto", "off"):
            raise CalibrationError(f"--thermal {mode} cannot be combined with a prior",
                                   advice="fit the thermal terms without --prior (a warm-up or chamber session "
                                          "turned through many orientations), or leave --thermal at auto")
        return thermal_stage.ThermalOutcome(False, "no thermal terms: a calibration with a prior fits the static "
                                                   "terms only (fit the thermal terms from a session without --prior)")
    return thermal_stage.run(used, result, means, covs, opts.thermal, opts.solver, out_g, fit,
                             allow_scale=opts.model != "upper-triangular")


def _change_units(names: tuple[str, ...], in_scale: float | None, out_g: float) -> tuple[dict, dict]:
    """How a change of each parameter reads: biases in mg (one g is ``in_scale`` input units),
    scale and cross-axis terms in % of the nominal scale (out_g / in_scale); raw where the input's
    scale is unknown (counts without LSB/g)."""
    units, factors = {}, {}
    for n in names:
        if in_scale is None:
            units[n], factors[n] = "", 1.0
        elif n.startswith("b"):
            units[n], factors[n] = "mg", 1000.0 / in_scale
        else:
            units[n], factors[n] = "%", 100.0 * in_scale / out_g
    return units, factors


def _resolve_prior(opts: CalibrateOptions, input_units: str, lsb_per_g: float | None, gravity: float,
                   output_units: str, have_covs: bool) -> Prior | None:
    """The options' prior in this fit's units, or None; CalibrationError when it cannot be used."""
    if opts.prior is None:
        return None
    if not have_covs:
        raise CalibrationError(
            "a prior needs each rest's noise (its information is absolute, the rests' must be too), and these "
            "rests have none", advice="give the rests' samples (a session file), or --noise with --means")
    try:
        return opts.prior.resolve(input_units, lsb_per_g, gravity, output_units, opts.nominal_offset)
    except ValueError as e:
        raise CalibrationError(f"the prior cannot be used: {e}",
                               advice="give another --prior, or calibrate without one") from None


SOAK_MAX_DIRECTIONS = 2  # a soak: its rests point one or two ways while the temperature changes


def _soak_advice(err: CalibrationError, used: list[Pose], directions: np.ndarray) -> CalibrationError:
    """A refusal for too few directions, with --base first in its advice when the rests look like
    a static soak (one or two orientations over at least the span that fits a drift): that is the
    way to calibrate such a recording, and the directions advice alone would hide it."""
    temps = np.array([p.temp for p in used if p.temp is not None], float)
    temps = temps[np.isfinite(temps)]
    span = float(np.ptp(temps)) if len(temps) else 0.0
    if span < thermal_stage.MIN_SPAN_DEGC or distinct_directions(directions) > SOAK_MAX_DIRECTIONS:
        return err
    soak = (f"this looks like a static soak (its rests span {span:.2f} degC in few orientations): give "
            "--base CAL.json, a calibration of the same board, to fit its drift along gravity; or ")
    return CalibrationError(err.reason, advice=soak + err.advice, details=err.details)


def _coverage(directions: np.ndarray, model: str, prior: Prior | None) -> dict:
    """check_coverage; with a prior, what the rests alone cannot determine is a note, not a refusal."""
    if prior is None:
        return check_coverage(directions, model)
    try:
        return check_coverage(directions, model)
    except CalibrationError as e:
        return {**quality.analyse_directions(directions), "data_alone": e.reason}


def _judge_poses_with_prior(checks: list[dict], block: dict) -> None:
    """With a prior the poses gate is not judged: the prior supplies what the rests do not, and
    the sigma gates judge the posterior. Its line says so and names what came from the prior."""
    from_prior = [n for n, b in block["determined_by"].items() if b == "prior"]
    for c in checks:
        if c["name"] == "poses" and not c["pass"]:
            told = f"from the prior: {', '.join(from_prior)}" if from_prior else "every parameter from the data"
            c.update(display=f"{c['display']}: not judged with a prior ({told}; the sigma gates judge the posterior)",
                     skipped=True, reason="", advice="")
            c["pass"] = True


def calibrate_with_base(poses: list[Pose], input_units: str, lsb_per_g: float | None, gravity: float,
                        opts: CalibrateOptions) -> Calibration:
    """A soak (``--base CAL.json``): the static terms are the base calibration's, only the thermal
    drift is fitted from the rests (which may all be in one orientation). Its gates: the rests'
    chi2/dof about the thermal fit and the RMS residual."""
    base = opts.base
    used = [p for p in poses if p.enabled and not p.extra.get("clipped")]
    means, covs = stack(used)
    if base.input_units != input_units:
        raise CalibrationError(f"--base is a calibration of raw {base.input_units}, the recording is in {input_units}",
                               advice="give the recording's units (--units) or a base made from the same units")
    output_units = base.output_units
    out_g = base.gravity
    have_covs = bool(np.all(np.isfinite(covs)) and np.all(np.trace(covs, axis1=1, axis2=2) > 0))
    directions = rough_directions(means, input_units == "counts", opts.nominal_offset)
    n_dir = distinct_directions(directions, quality.GATE_DISTINCT_DEG)
    thermal = thermal_stage.fit_with_base(used, base.matrix, base.offset, means, covs if have_covs else None, n_dir,
                                          opts.solver, out_g, opts.thermal)
    if not thermal.fitted:
        raise CalibrationError(thermal.why.replace("no thermal terms: ", "--base: no thermal drift to fit: "),
                               advice="let the temperature change more while the board rests (a cold start, a chamber)")
    result = thermal.result
    checks = [quality.poses_check(len(used), dataclasses.replace(opts.gates, min_poses=1), None)]
    rms_g = result.rms / out_g
    checks.append(quality._check("rms_residual", rms_g, opts.gates.max_rms_residual_g,
                                 rms_g <= opts.gates.max_rms_residual_g,
                                 f"RMS of |a| - g after the thermal correction is {1000 * rms_g:.2f} mg",
                                 "some rests were not still, or the base calibration is not this board's"))
    if opts.gates.max_chi2_dof is not None and have_covs and np.isfinite(result.chi2_dof):
        checks.append(quality.chi2_check(result.chi2_dof, opts.gates.max_chi2_dof))
    index = [i for i, p in enumerate(poses) if p.enabled]
    qual = {
        "poses": len(index), "rms_residual": result.rms, "chi2_dof": result.chi2_dof,
        "pass": all(c["pass"] for c in checks), "checks": checks, "pose_index": index,
        "residuals": result.residuals.tolist(), "thermal": thermal.summary(),
        "notes": list(thermal.notes), "base": {"source": dict(base.source), "created": base.created},
    }
    return Calibration(
        thermal=thermal.terms, matrix=np.array(base.matrix, dtype=float),  # the base's, exactly
        offset=result.offset, input_units=input_units, output_units=output_units, model=base.model,
        covariance=base.covariance, gravity=out_g, lsb_per_g=lsb_per_g if lsb_per_g else base.lsb_per_g,
        solver={"name": result.method, "iterations": result.iterations, "converged": True, "message": result.message,
                "history": list(result.history), "seconds": 0.0},
        quality=qual, poses=poses, device=dict(opts.device) or dict(base.device),
    )


def check_coverage(directions: np.ndarray, model: str = "symmetric") -> dict:
    """The identifiability check of the model being fitted (9 parameters, or the diagonal 6)."""
    if fit_model(model) == "diagonal":
        return quality.check_identifiable_diagonal(directions)
    return quality.check_identifiable(directions)


def model_gates(gates: quality.Gates, model: str) -> quality.Gates:
    """The gates as the fitted model reads them: the diagonal model's poses gate asks for at most
    6 distinct directions, the six-position design it is made for (ArduPilot's, PX4's and imucal's
    Ferraris calibrations all use six faces); everything else is judged alike."""
    if fit_model(model) == "diagonal" and gates.min_poses > quality.DIAGONAL_MIN_DIRECTIONS:
        return dataclasses.replace(gates, min_poses=quality.DIAGONAL_MIN_DIRECTIONS)
    return gates


def model_matrix(matrix: np.ndarray, model: str) -> np.ndarray:
    """The fitted matrix as the file writes it: the gauge asked for, or the diagonal model's own."""
    if model == "diagonal":
        return np.diag(np.diag(matrix))
    return to_symmetric(matrix) if model == "symmetric" else to_upper(matrix)


def _solve_checked(means, covs, method: str, gravity: float, init=None, model: str = "symmetric",
                   prior: Prior | None = None) -> SolveResult:
    """Solve, then refuse a result that is undetermined (conditioning) or unconverged, in that order."""
    try:
        result = solve(means, covs, method=method, gravity=gravity, init=init, model=model, prior=prior)
    except ValueError as e:
        if prior is None:
            raise
        raise CalibrationError(f"the {method} solver with a prior: {e}", advice="use --solver gnls") from None
    quality.check_conditioning(result)
    if not result.converged:
        raise CalibrationError(
            f"the {method} solver did not converge in {result.iterations} iterations ({result.message})",
            advice="check the rests for motion, or try another solver (--solver lm)",
        )
    return result


def solver_summary(result: SolveResult) -> dict:
    return {
        "name": result.method,
        "iterations": result.iterations,
        "converged": result.converged,
        "message": result.message,
        "history": list(result.history),
        "seconds": result.seconds,
    }


def _rms_before(means: np.ndarray, in_scale: float | None, out_g: float, nominal_offset) -> float | None:
    """RMS of |y| - g with the nominal calibration (for "before/after" in reports)."""
    if in_scale is None:
        return None
    off = np.zeros(3) if nominal_offset is None else np.asarray(nominal_offset, float)
    norms = np.linalg.norm(means - off, axis=1) / in_scale * out_g
    return float(np.sqrt(np.mean((norms - out_g) ** 2)))


def detect(rec: Recording, opts: CalibrateOptions) -> DetectionResult:
    """Offline rest detection with the options' detector configuration (None: its defaults),
    each rest's edges refined on its own samples unless ``opts.refine_edges`` is False; rests
    during which the recording's gyroscope (if any) turned are left out too."""
    cfg = replace(opts.detector or DetectorConfig(), refine_edges=opts.refine_edges)
    return detect_offline(rec.t, rec.acc, cfg, temp=rec.temp, units=rec.units, gyro=rec.gyro)


def refuse_short_rests(detection: DetectionResult) -> None:
    """No rests, but still segments that only --min-rest refused: say so, and the value to pass."""
    short = detection.extra.get("short_segments")
    if detection.poses or not short:
        return
    raise CalibrationError(
        f"{short['count']} still segment(s), all shorter than {short['min_rest_s']:g} s (the longest "
        f"{short['longest_s']:.2f} s): --min-rest {short['suggested_min_rest_s']:g} to use them",
        advice="or hold each rest longer: a few seconds in each orientation",
        details={"detection": detection.summary()},
    )


def _screened_temperature(rec: Recording, opts: CalibrateOptions) -> tuple[Recording, str, dict | None]:
    """The recording with its temperature samples screened (calib_engine.thermal.screen): bad
    samples dropped (NaN) and counted; a column that is no temperature at all is left out with
    a note (``--thermal auto``) or refused (``--thermal N``, ``--base``). A clean column, or
    --thermal off, leaves the recording as it is."""
    if rec.temp is None or opts.thermal == "off":
        return rec, "", None
    from calib_engine.thermal.screen import drops_nothing, screen_temperature

    if is_spilled(rec.temp):
        if drops_nothing(rec.temp, rec.t):
            return rec, "", None
        raise NeedsMemory("the temperature column has samples the screen may drop")

    header = re.fullmatch(r"line (\d+)", rec.metadata.get("read.header", ""))
    first_line = int(header.group(1)) + 1 if header and "read.skipped_lines" not in rec.metadata else None
    res = screen_temperature(rec.temp, rec.t, first_line)
    if res.refused:
        if opts.thermal != "auto" or opts.base is not None:
            raise CalibrationError(res.refused, advice="check which column is the temperature (--columns), or "
                                   "calibrate without thermal terms (--thermal off)")
        return replace(rec, temp=None), f"{res.refused}: left out, no thermal terms", res.summary()
    if not res.dropped:
        return rec, "", None
    return replace(rec, temp=res.temp), res.note(rec.t, first_line), res.summary()


def calibrate_recording(rec: Recording | StreamedRecording, opts: CalibrateOptions | None = None) -> Calibration:
    """Detect the rests of a whole recording and calibrate from them.

    ``rec`` may be kept on disk (``sessions.spill.StreamedRecording``): the same calibration,
    bit for bit, in memory that does not grow with its length; where only the whole recording
    can decide (``NeedsMemory``: implausible samples, a detection threshold that is not finite, a
    temperature column the screen drops samples of) it is loaded whole and calibrated as before."""
    if isinstance(rec, StreamedRecording):
        try:
            return calibrate_where_kept(rec, opts)
        except NeedsMemory:
            return calibrate_where_kept(rec.load(), opts)
    return calibrate_where_kept(rec, opts)


def calibrate_where_kept(rec: Recording | StreamedRecording, opts: CalibrateOptions | None) -> Calibration:
    """``calibrate_recording`` without its fallback: a recording kept on disk is calibrated there,
    or ``NeedsMemory`` says why it cannot be (what only the whole recording can decide)."""
    opts = opts or CalibrateOptions()
    if len(rec) < 2:
        raise CalibrationError(f"the recording has {len(rec)} samples", advice="record for longer")
    rec, temp_note, temp_screen = _screened_temperature(rec, opts)
    detection = detect(rec, opts)
    refuse_short_rests(detection)
    if opts.thermal != "off" and rec.temp is not None:
        from calib_engine.thermal.slices import MAX_SPAN_DEGC, slice_by_temperature

        from calib_engine.thermal.slices import rescue_drifting

        back, rescued = rescue_drifting(detection.extra.get("drifting_rests", []), rec.t, rec.acc, rec.temp,
                                        rec.nominal_g(), detection.rate_hz)
        if rescued:
            detection.poses = sorted(detection.poses + back, key=lambda p: p.i_start)
            detection.notes.append(f"{rescued} of those drifting segment(s) drift as the temperature explains "
                                   "(a line in T, then within the limit): kept as rests, in temperature slices")
        detection.poses, cut = slice_by_temperature(detection.poses, rec.t, rec.acc, rec.temp)
        if cut:
            detection.notes.append(f"{cut} rest(s) spanning more than {MAX_SPAN_DEGC:g} degC cut into temperature "
                                   f"slices for the thermal fit ({len(detection.poses)} rests now)")
    try:
        cal = calibrate_poses(detection.poses, rec.units, rec.lsb_per_g, rec.gravity, opts,
                              clipped=detection.extra.get("clipped_rests", []))
    except CalibrationError as e:
        e.details.setdefault("detection", detection.summary())
        extra = list(detection.notes)  # what the detector left out may be the true reason
        short = detection.extra.get("short_segments")
        if short and short["count"] > len(detection.poses):
            extra.append(f"{short['count']} more still segment(s) were shorter than {short['min_rest_s']:g} s: "
                         f"--min-rest {short['suggested_min_rest_s']:g} to use them")
        if extra:
            e.reason = f"{e.reason}; {'; '.join(extra)}"
            e.args = (e.reason,)
        raise
    if detection.notes:
        cal.quality.setdefault("notes", []).extend(detection.notes)
    if temp_note:
        cal.quality.setdefault("notes", []).append(temp_note)
    if temp_screen is not None and "thermal" in cal.quality:
        cal.quality["thermal"]["temperature_screening"] = temp_screen
    cal.source = {"file": rec.source, "sha256": rec.sha256, "samples": len(rec), "rate_hz": rec.rate_hz}
    cal.extra["detection"] = detection.summary()
    if not cal.device and rec.metadata.get("device"):
        cal.device = {"id": rec.metadata["device"]}
    return cal
