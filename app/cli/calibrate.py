"""``accelcal calibrate`` (a session file or a live device URL) and ``accelcal apply``."""

from __future__ import annotations

import argparse
import os
import re
import stat
import sys
from pathlib import Path

import numpy as np

from calib_engine import quality
from calib_engine.calibration.result import Calibration, CalibrationFileError
from calib_engine.detection.config import DetectorConfig
from calib_engine.support.errors import EXIT_GATE, EXIT_OK, InputError
from calib_engine.exporters.identity import with_provenance
from calib_engine.fit.gravity import normal_gravity
from calib_engine.pipeline import CalibrateOptions, calibrate_recording
from calib_engine.sessions.recording import Recording
from calib_engine.fit.solvers import METHODS
from calib_engine.production.summary import format_summary

from app.cli.types import NOISE, NON_NEGATIVE, POSITIVE, TEXT
from app.cli.types import number as _number

LIVE_SCHEMES = ("serial://", "hid://", "sim://", "replay://")




def add_input_options(p: argparse.ArgumentParser) -> None:
    """Options that say how to read a recording (shared with batch)."""
    g = p.add_argument_group("reading the recording")
    g.add_argument("--columns", help="the three acceleration columns, by name or 0-based index: ax,ay,az or 1,2,3")
    g.add_argument("--time-column", help="the time column by name or index (default: detected)")
    g.add_argument("--temp-column", help="the temperature column (degC) by name or index (default: a column "
                                         "named temp/temperature; a headerless file's only when given)")
    g.add_argument("--units", choices=("g", "m/s^2", "counts", "auto"),
                   help="units of the acceleration columns (default: from the file, else g)")
    g.add_argument("--lsb-per-g", type=POSITIVE, help="counts per g, for --units counts")
    g.add_argument("--delimiter", help="column separator (default: detected)")
    g.add_argument("--rate", type=POSITIVE, help="sample rate in Hz when the file has no time column")
    g.add_argument("--skip-rows", type=_number(int, 0, strict=False),
                   help="ignore this many leading lines (default: a preamble above the header is found by itself)")
    g.add_argument("--skip-bad-rows", action="store_true",
                   help="skip unparsable rows (counted and reported) instead of stopping at the first")
    g.add_argument("--time-scale", type=POSITIVE, help="seconds per unit of the time column (0.001 for ms)")
    grav = g.add_mutually_exclusive_group()
    grav.add_argument("--gravity", type=POSITIVE, help="local gravity in m/s^2 (default: from the file, else 9.80665)")
    grav.add_argument("--latitude", type=_number(float, -90.0, strict=False, high=90.0),
                      help="compute local gravity from latitude (deg) and --height")
    g.add_argument("--height", type=float, default=0.0, help="height in metres, with --latitude")


def add_solve_options(p: argparse.ArgumentParser) -> None:
    """Options of the solve and its gates (shared with batch)."""
    g = p.add_argument_group("solving")
    g.add_argument("--solver", choices=METHODS, default="gnls", help="gnls (default), lm or gn")
    g.add_argument("--model", choices=("symmetric", "upper-triangular", "diagonal"), default="symmetric",
                   help="symmetric or upper-triangular: the 9-parameter fit, in that gauge; diagonal: only 3 scales "
                   "and 3 biases (enough for box-face sessions and scale+offset consumers; cross-axis terms unknown)")
    g.add_argument("--output-units", choices=("g", "m/s^2"), help="units of the calibrated output")
    g.add_argument("--nominal-offset", help="x,y,z raw reading of zero g (an unsigned ADC: 32768,32768,32768)")
    g.add_argument("--refit-without-outliers", action="store_true", help="drop rests flagged as outliers and fit again")
    g.add_argument("--min-rest", type=NON_NEGATIVE, metavar="SECONDS",
                   help="shortest pause counted as a rest, in seconds, from the first to the last still window "
                   f"(default: {DetectorConfig().min_rest_s:g})")
    d = quality.Gates()
    gates = p.add_argument_group("quality gates")
    gates.add_argument("--min-poses", type=_number(int, 1, strict=False), default=d.min_poses,
                       help="fewest distinct rest directions (default: %(default)s; the diagonal model needs 6)")
    gates.add_argument("--max-scale-error", type=NON_NEGATIVE, default=d.max_scale_error, help="|s - 1|, fraction")
    gates.add_argument("--max-cross-axis", type=NON_NEGATIVE, default=d.max_cross_axis, help="fraction of the scale")
    gates.add_argument("--max-bias", type=NON_NEGATIVE, default=d.max_bias_g, help="g")
    gates.add_argument("--max-rms", type=NON_NEGATIVE, default=d.max_rms_residual_g, help="RMS of |a| - g, in g")
    gates.add_argument("--max-sigma-scale", type=NON_NEGATIVE, default=d.max_sigma_scale, help="fraction")
    gates.add_argument("--max-sigma-bias", type=NON_NEGATIVE, default=d.max_sigma_bias_g, help="g")
    gates.add_argument("--max-chi2-dof", type=POSITIVE, default=d.max_chi2_dof,
                       help="chi2 of the rests about the fit per degree of freedom (default: %(default)s)")
    g.add_argument("--thermal", type=_thermal_mode, default="auto", metavar="auto|off|N",
                   help="thermal terms: auto (default) fits them when the rests' temperatures span at least "
                   "2 degC, the order per axis chosen by BIC; off never; N (1..3) that polynomial order")


def _thermal_mode(text: str):
    from calib_engine.thermal.stage import parse_mode

    try:
        return parse_mode(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e).replace("--thermal ", "")) from None


def _triple(text: str | None, option: str) -> tuple[float, float, float] | None:
    if text is None:
        return None
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"{option} {text!r}: expected three numbers separated by commas") from None
    if len(vals) == 1:
        vals = vals * 3
    if len(vals) != 3:
        raise InputError(f"{option} {text!r}: expected three numbers separated by commas")
    return vals  # type: ignore[return-value]


def gravity_from_args(args: argparse.Namespace) -> float | None:
    if getattr(args, "latitude", None) is not None:
        try:
            return normal_gravity(args.latitude, args.height)
        except ValueError as e:
            raise InputError(f"--latitude: {e}") from None
    return getattr(args, "gravity", None)


def options_from_args(args: argparse.Namespace) -> CalibrateOptions:
    gates = quality.Gates(
        min_poses=args.min_poses,
        max_scale_error=args.max_scale_error,
        max_cross_axis=args.max_cross_axis,
        max_bias_g=args.max_bias,
        max_rms_residual_g=args.max_rms,
        max_sigma_scale=args.max_sigma_scale,
        max_sigma_bias_g=args.max_sigma_bias,
        max_chi2_dof=args.max_chi2_dof,
    )
    detector = None
    if args.min_rest is not None:
        detector = DetectorConfig(min_rest_s=args.min_rest)
    return CalibrateOptions(
        solver=args.solver,
        output_units=args.output_units,
        model=args.model,
        gates=gates,
        refit_without_outliers=args.refit_without_outliers,
        nominal_offset=_triple(args.nominal_offset, "--nominal-offset"),
        detector=detector,
        thermal=getattr(args, "thermal", "auto"),
    )


def _columns(text: str | None):
    if text is None:
        return None
    parts = [c.strip() for c in text.split(",")]
    if len(parts) != 3:
        raise InputError(f"--columns {text!r}: name exactly three columns, e.g. ax,ay,az or 1,2,3")
    return tuple(int(c) if c.lstrip("-").isdigit() else c for c in parts)


def read_options(args: argparse.Namespace) -> dict:
    """The keyword arguments of ``read_session`` that the reading options ask for (also used by batch)."""
    tcol, temp = args.time_column, getattr(args, "temp_column", None)
    if tcol is not None and tcol.lstrip("-").isdigit():
        tcol = int(tcol)
    if temp is not None and temp.lstrip("-").isdigit():
        temp = int(temp)
    return {
        "columns": _columns(args.columns),
        "time_column": tcol,
        "temp_column": temp,
        "units": args.units,
        "lsb_per_g": args.lsb_per_g,
        "gravity": gravity_from_args(args),
        "delimiter": args.delimiter,
        "rate_hz": args.rate,
        "skip_rows": args.skip_rows,
        "skip_bad_rows": args.skip_bad_rows,
        "time_scale": args.time_scale,
    }


# Files from this size up (about 15 minutes at 1 kHz) are calibrated from a spill on disk
# (calib_engine.sessions.spill): memory stays bounded at any length; below it the in-memory
# read is as fast and its memory small. Either gives the same calibration, bit for bit.
STREAM_MIN_BYTES = 32 << 20


def read_recording(path: str, args: argparse.Namespace, extra_columns: bool = True,
                   spill=None) -> "Recording | StreamedRecording":
    """The recording at ``path`` read with the command's input options (``extra_columns=False``:
    only time, acceleration and temperature, all that calibrating needs; a long file costs less).
    With a ``spill`` (calib_engine.sessions.spill.Spill) and ``extra_columns=False``, a file of
    STREAM_MIN_BYTES or more keeps its samples there (a StreamedRecording, same numbers)."""
    from calib_engine.sessions.reader import read_session, read_session_streamed

    if spill is not None and not extra_columns and os.path.getsize(path) >= STREAM_MIN_BYTES:
        rec = read_session_streamed(path, spill, **read_options(args))
    else:
        rec = read_session(path, **read_options(args), extra_columns=extra_columns)
    if rec.metadata.get("read.column_evidence"):  # columns chosen by what the numbers do: say which and why
        print(f"reading {path}: {rec.metadata['read.column_evidence']}")
    return rec


def is_live(source: str) -> bool:
    """A device URL, or a bare path to a character device (a serial port, DESIGN.md)."""
    if source.startswith(LIVE_SCHEMES):
        return True
    try:
        return stat.S_ISCHR(os.stat(source).st_mode)
    except OSError:
        return False


def parse_exports(specs: list[str] | None) -> list[tuple[str, str]]:
    """``FORMAT:PATH`` specs checked before any work is done, so a typo costs no recording."""
    if not specs:
        return []  # the formats' modules are loaded only when something is exported
    from calib_engine.exporters import FORMATS

    out = []
    for spec in specs or []:
        fmt, sep, path = spec.partition(":")
        if not sep or not path:
            raise InputError(f"--export {spec!r}: use FORMAT:PATH, e.g. header:accel_cal.h")
        if fmt not in FORMATS:
            raise InputError(f"--export {spec!r}: unknown format {fmt!r}; use one of {', '.join(FORMATS)}")
        out.append((fmt, path))
    return out


def _pose_means_calibration(args: argparse.Namespace, opts: CalibrateOptions):
    """Calibrate from a table of pose means (one rest per row), e.g. published pose sets: the
    noise is --noise, else the fit's own scatter with its degrees of freedom said
    (calib_engine.pose_means)."""
    from calib_engine.pose_means import calibrate_means
    from calib_engine.sessions.recording import STANDARD_GRAVITY
    from calib_engine.sessions.pose_tables import read_pose_table

    table = read_pose_table(args.session, columns=_columns(args.columns), delimiter=args.delimiter,
                            skip_rows=args.skip_rows, units=args.units)
    gravity = gravity_from_args(args) or STANDARD_GRAVITY
    cal, how = calibrate_means(table.means, table.units, args.lsb_per_g, gravity, opts, noise=args.noise)
    per_rest = "" if args.noise is not None else "no per-rest noise: "
    cal.extra["input"] = f"pose means in {table.units} ({table.units_source}); {per_rest}{how}"
    print(cal.extra["input"])
    return cal


def _noise_profile(args: argparse.Namespace):
    """``--noise-profile FILE`` read (None for "measure" or none given)."""
    spec = getattr(args, "noise_profile", None)
    if spec is None or spec == "measure":
        return None
    from calib_engine.noise.profile import NoiseProfile

    return NoiseProfile.from_json(spec)


def _first_rest_profile(rec: Recording, opts: CalibrateOptions):
    """``--noise-profile measure`` on a file: the profile its first rest shows, learned as the live
    loop learns it (what the window's session and its replay use); None (said) when none is found."""
    from calib_engine.live_rests import first_rest_profile

    profile = first_rest_profile(rec.t, rec.acc, units=rec.units, lsb_per_g=rec.lsb_per_g, gravity=rec.gravity,
                                 detector=opts.detector, temp=rec.temp)
    if profile is None:
        print("--noise-profile measure: no rest measured (none found, or counts without --lsb-per-g): "
              "the detector's constants are used")
    return profile


def _apply_noise_profile(profile, rec: Recording, opts: CalibrateOptions, args: argparse.Namespace) -> None:
    """The detector's rest level and minimum rest from the part's noise (--min-rest, when given, still wins)."""
    from dataclasses import replace

    try:
        cfg = profile.detector_config(opts.detector, rec.units, rec.lsb_per_g, rec.gravity, rec.rate_hz)
    except ValueError as e:
        raise InputError(f"--noise-profile: {e}") from None
    if args.min_rest is not None:
        cfg = replace(cfg, min_rest_s=args.min_rest)
    opts.detector = cfg
    print(profile.describe(rec.rate_hz))


def run_calibrate(args: argparse.Namespace) -> int:
    opts = options_from_args(args)
    if getattr(args, "base", None):
        try:
            opts.base = Calibration.load(args.base)
        except CalibrationFileError as e:
            raise InputError(f"--base {args.base}: {e}") from None
        except OSError as e:
            raise InputError(f"--base {args.base}: {e.strerror or e}") from None
    exports = parse_exports(args.export)
    live = is_live(args.session)
    profile = _noise_profile(args)
    if live:
        from devices.live import record_until_calibratable

        if args.record_to and Path(args.record_to).exists() and not args.overwrite:
            raise InputError(f"--record-to {args.record_to}: the file exists (pass --overwrite to replace it)")
        from calib_engine.support.atomic import check_writable

        for target in [args.out, *(path for _, path in exports)]:  # before recording: a recording cannot be repeated
            if target:
                check_writable(target)
        if (args.prior and (args.prior != "store" or args.device)) or args.prior_tolerance:
            from app.cli.prior import prior_from_args

            prior_from_args(args, args.device)  # a prior that cannot be had is said before the recording
        held: list = []
        rec = record_until_calibratable(args.session, duration=args.duration, out=args.record_to,
                                        overwrite=args.overwrite, min_poses=opts.gates.min_poses,
                                        nominal_offset=opts.nominal_offset, gravity=gravity_from_args(args),
                                        detector=opts.detector, noise_profile=profile,
                                        learn_noise=getattr(args, "noise_profile", None) == "measure",
                                        live_out=held, reach_deg=args.reach,
                                        prior=bool(args.prior or args.prior_tolerance))
        if profile is None and held and held[0].noise_profile is not None:
            profile = held[0].noise_profile  # measured on the first rest
    elif not Path(args.session).exists():
        raise InputError(f"{args.session}: no such file (give a session file or a device URL such as sim://)")
    if args.noise is not None and not args.means:
        raise InputError("--noise is the per-rest noise of a pose-means table: it goes with --means")
    from app.cli.prior import device_for, prior_from_args, refusal_with_hint

    with refusal_with_hint(opts):
        if args.means:
            if args.prior or args.prior_tolerance:
                if args.noise is None:
                    raise InputError("--prior with --means needs --noise: a prior's information is absolute, so "
                                     "the rests' noise must be known, not estimated from their scatter")
                opts.prior = prior_from_args(args, device_for(args, None, args.session))
            cal = _pose_means_calibration(args, opts)
        else:
            from calib_engine.sessions.spill import Spill

            with Spill() as spill:  # a long file's samples stay on disk while it is calibrated, then go
                rec = rec if live else read_recording(args.session, args, extra_columns=False, spill=spill)
                if not live and getattr(args, "noise_profile", None) == "measure":
                    profile = _first_rest_profile(rec, opts)
                if profile is not None:
                    _apply_noise_profile(profile, rec, opts, args)
                opts.prior = prior_from_args(args, device_for(args, rec.metadata, None if live else args.session))
                cal = calibrate_recording(rec, opts)
                del rec
    with_provenance(cal, device=args.device, session=None if live else args.session)
    print(format_summary(cal))
    from calib_engine.thermal.report import thermal_lines

    for line in thermal_lines(cal):
        print(line)
    if cal.prior:
        from calib_engine.priors import summary_lines

        print("\n".join(summary_lines(cal.prior)))
    if args.reach is not None:
        from app.cli.prior import reach_line

        print(reach_line(cal, args.reach))
    from app.cli.history import exit_status, judge_population, record_calibration

    judge_population(cal, args)  # --part: against the part's population (quality.population)
    if args.out:
        cal.save(args.out)
        print(f"wrote {args.out}")

    stored = record_calibration(cal, args, kept=args.out)  # after the file: a store failure loses nothing
    if stored:
        print(stored)
    from calib_engine.exporters import ExportError, export

    for fmt, path in exports:
        try:
            result = export(cal, fmt, path)
        except ExportError as e:  # e.g. offsets the autopilot refuses: the message says why and what to pass
            saved = f" (the calibration is in {args.out}: `accelcal export` takes the options)" if args.out else ""
            raise InputError(f"--export {fmt}:{path}: {e}{saved}") from None
        for warning in result or []:
            print(f"warning: {warning}", file=sys.stderr)
        print(f"wrote {path} ({fmt})")
    return exit_status(cal)


def _same_file(a: str, b: str) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _read_for(cal: Calibration, args: argparse.Namespace) -> Recording:
    """The raw session read in the units (and LSB/g) the calibration was made for, unless the
    options say otherwise; a file that states other units is refused (its samples would be
    calibrated as something they are not)."""
    import warnings

    from calib_engine.sessions.names import SessionWarning
    from calib_engine.sessions.reader import read_session

    opts = read_options(args)
    opts["finite_temperature"] = True  # a NaN or inf temperature is refused by line (or skipped), never written
    if opts["units"] is not None:
        rec = read_session(args.session, **opts)
    else:
        opts["units"] = cal.input_units
        if opts["lsb_per_g"] is None:
            opts["lsb_per_g"] = cal.lsb_per_g
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", SessionWarning)
            rec = read_session(args.session, **opts)
        stated = re.search(r"\(the file says ([^)]+)\)", rec.metadata.get("read.units_source", ""))
        if stated:
            raise InputError(
                f"{args.session}: samples are in {stated.group(1)} (the file says so) but {args.calibration} "
                f"expects {cal.input_units} (pass --units {cal.input_units} if the file's units are mislabelled)"
            )
        for w in caught:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if rec.units != cal.input_units:
        raise InputError(f"{args.session}: --units {rec.units} given but {args.calibration} expects {cal.input_units}")
    return rec


def _calibrated_gravity(cal: Calibration, session_gravity: float) -> float:
    """The local gravity (m/s^2) of ``apply``'s output: the one the calibration was made at (its
    output is scaled to it: |a| at rest is that g), else the raw session's own where the
    calibration does not know it (output in g with no recorded local gravity)."""
    if cal.output_units == "m/s^2" and cal.gravity and cal.gravity > 2.0:
        return float(cal.gravity)
    local = cal.extra.get("local_gravity") if isinstance(cal.extra, dict) else None
    return float(local) if local else float(session_gravity)


def apply_with_temperature(cal: Calibration, rec: Recording) -> tuple[np.ndarray, list[str]]:
    """The calibrated samples and the warnings: a thermal calibration applied at each sample's
    temperature (Calibration.apply_at), the samples outside [t_min, t_max] clamped and counted;
    without a temperature column it applies at t_ref, and says so."""
    th = cal.thermal
    if th is None:
        return cal.apply(rec.acc), []
    if rec.temp is None:
        return cal.apply(rec.acc), [f"the calibration has thermal terms but the session has no temperature column: "
                                    f"applied at its reference temperature t_ref = {th.t_ref:.2f} degC (no thermal "
                                    "correction)"]
    acc, outside = cal.apply_at(rec.acc, rec.temp)
    notes = []
    if outside:
        below = int(np.count_nonzero(rec.temp < th.t_min))
        above = int(np.count_nonzero(rec.temp > th.t_max))
        notes.append(f"{outside} of {len(rec)} samples had a temperature outside the calibrated range "
                     f"[{th.t_min:.2f}, {th.t_max:.2f}] degC ({below} below, {above} above): clamped to the range")
    return acc, notes


def run_apply(args: argparse.Namespace) -> int:
    from calib_engine.sessions.writer import write_session

    if _same_file(args.session, args.out):
        raise InputError(f"--out {args.out} is the raw session itself: write the calibrated samples to another file")
    if Path(args.out).exists() and not args.overwrite:
        raise InputError(f"--out {args.out}: the file exists (pass --overwrite to replace it)")
    try:
        cal = Calibration.load(args.calibration)
    except CalibrationFileError as e:
        raise InputError(str(e)) from None
    rec = _read_for(cal, args)
    acc, notes = apply_with_temperature(cal, rec)
    out = Recording(
        t=rec.t,
        acc=acc,
        units=cal.output_units,
        gravity=_calibrated_gravity(cal, rec.gravity),
        temp=rec.temp,
        columns=rec.columns,
        metadata={**rec.metadata, "units": cal.output_units, "calibration": str(args.calibration),
                  "calibrated_from": str(args.session)},
    )
    write_session(args.out, out)
    if rec.metadata.get("read.temperature"):
        print(f"{args.session}: {rec.metadata['read.temperature']}")
    for note in notes:
        print(f"warning: {note}", file=sys.stderr)
    norm = np.linalg.norm(out.acc, axis=1)
    print(f"wrote {args.out}: {len(out)} samples, |a| median {np.median(norm):.5g} {cal.output_units}")
    return EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="calibrate from a session file or a live device",
                       description="Detect the rests in a recording (or record them live), fit the 9-parameter "
                       "calibration, check the quality gates and write the calibration JSON. Exit status: 0 passed, "
                       "3 a gate failed, 4 (--part with a record store) every gate passed but an outlier of the part's "
                       "population, 1 could not calibrate, 2 bad usage.")
    p.add_argument("session", help="session file (CSV/TSV/space separated) or a device URL (sim://, serial://, hid://)")
    p.add_argument("--out", help="write the calibration JSON here")
    p.add_argument("--export", action="append", metavar="FORMAT:PATH", help="also export, e.g. header:cal.h (repeatable)")
    p.add_argument("--duration", type=POSITIVE, help="live only: stop recording after this many seconds")
    p.add_argument("--record-to", help="live only: keep the recording in this session file")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --record-to file")
    p.add_argument("--means", action="store_true",
                   help="SESSION is a table of pose means (one rest per row, e.g. a published pose set), not samples")
    p.add_argument("--noise", type=NOISE, metavar="SIGMA|SX,SY,SZ",
                   help="with --means: the noise (standard deviation) of one rest's mean, in the table's units, or "
                   "one per axis; default: estimated from the fit's scatter (with its degrees of freedom said)")
    p.add_argument("--noise-profile", metavar="NOISE.json|measure",
                   help="the part's noise (`accelcal noise --json`) sets the detector's stillness threshold and "
                   "minimum rest; 'measure' measures it on the first rest (live, or of the file: as the window's session and "
                   "its replay do)")
    p.add_argument("--base", metavar="CAL.json",
                   help="a soak: keep this calibration's static terms and fit only the thermal drift (rests at "
                   "several temperatures, one orientation is enough for the drift along gravity)")
    p.add_argument("--device", type=TEXT, help="device id stored with the calibration (default: from the session, else the file name)")
    p.add_argument("--history", nargs="?", const="", metavar="DIR",
                   help="also store the calibration in the record store (--store, else $ACCELCAL_STORE, else the "
                   "per-user accelcal.db; DIR: the folder of an accelcal.db)")
    from app.cli.history import add_store_options

    add_store_options(p)
    add_input_options(p)
    add_solve_options(p)
    from app.cli.prior import add_prior_options

    add_prior_options(p)
    p.set_defaults(func=run_calibrate)

    a = sub.add_parser("apply", help="apply a calibration to a session file")
    a.add_argument("calibration", help="calibration JSON")
    a.add_argument("session", help="session file with raw samples")
    a.add_argument("--out", required=True, help="calibrated session file to write")
    a.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    add_input_options(a)
    a.set_defaults(func=run_apply)
