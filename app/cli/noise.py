"""``accelcal noise SESSION|URL``: the Allan deviation of a still recording, its noise density, bias
instability and the recommended rest length (calib_engine.noise), as text, JSON, a plot and an
HTML report."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from calib_engine import quality
from calib_engine.sessions.recording import STANDARD_GRAVITY
from calib_engine.support.errors import EXIT_FAILED, EXIT_OK, CalibrationError, InputError

from app.cli.types import NON_NEGATIVE, POSITIVE
from app.cli.types import number as _number

BLOCK = 1 << 18  # samples per block fed to the analyser


def _budget(args: argparse.Namespace):
    from calib_engine.noise.characterise import RestBudget

    return RestBudget(max_sigma_bias_g=args.max_sigma_bias, max_sigma_scale=args.max_sigma_scale, poses=args.min_poses)


def _file_source(args: argparse.Namespace):
    """(blocks(), units, lsb_per_g, gravity, rate, source, sha256) of a session file, streamed
    in blocks of whole lines (calib_engine.noise.blocks)."""
    from app.cli.calibrate import read_options
    from calib_engine.noise.blocks import open_blocks

    return open_blocks(args.session, read_options(args), block=BLOCK)


def _live_analysis(args: argparse.Namespace, line):
    """(analyser of everything read, BlockSource of its units and of the samples again for
    ``--segment``, the LiveNoise that read them: closed by the caller) of a live device: ``--duration`` seconds of board time (default 60), analysed as
    the batches arrive (app.cli.noise_live); Ctrl-C or the end of the stream stops it early."""
    from calib_engine.noise.blocks import BlockSource
    from calib_engine.noise.characterise import NoiseAnalyser, ug_per_unit
    from devices import live as device_live

    from app.cli.calibrate import gravity_from_args
    from app.cli.noise_live import LiveNoise

    duration = args.duration or 60.0
    gravity = gravity_from_args(args)
    live: LiveNoise | None = None
    units = lsb = None
    try:
        for batch in device_live.live_batches(args.session):
            if live is None:  # the stream's units are known from its first batch
                units = args.units if args.units not in (None, "auto") else (batch.units or "g")
                lsb = args.lsb_per_g or batch.lsb_per_g
                try:
                    k = ug_per_unit(units, lsb, gravity)
                except ValueError as e:
                    raise InputError(f"{args.session}: {e}") from None
                live = LiveNoise(duration, lambda rate, k=k, u=units: NoiseAnalyser(rate, k, units=u),
                                 spool=bool(args.segment))
            done = live.feed(batch.t, batch.acc)
            line.update(f"noise: {live.seconds:.0f} of {duration:g} s read ({live.samples:,} samples, analysed as "
                        "they arrive); keep the board still", key=int(10 * live.seconds / duration))
            if done:
                break
    except KeyboardInterrupt:
        if live is not None:
            line.note(f"stopped by Ctrl-C: the noise of the {live.seconds:.1f} s read")
    line.done()
    an = None if live is None else live.finish()
    if an is None:
        raise InputError(f"{args.session}: the device sent no samples")
    src = BlockSource(live.spooled_blocks, units, lsb, float(gravity or STANDARD_GRAVITY), live.rate_hz,
                      args.session)
    return an, src, live


def run_noise(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except CalibrationError as e:  # a recording that moves or is too short: said as what it is, exit 1
        print(f"accelcal: noise: {e}", file=sys.stderr)
        return EXIT_FAILED


def _run(args: argparse.Namespace) -> int:
    from calib_engine.noise.characterise import NoiseAnalyser, ug_per_unit
    from calib_engine.support.atomic import check_writable
    from calib_engine.support.progress import ProgressLine
    from app.cli.calibrate import is_live

    if args.plot and Path(args.plot).suffix.lower() not in (".png", ".svg"):
        raise InputError(f"--plot {args.plot}: the plot is a .png or .svg file")
    for target in (args.json, args.plot, args.out):
        if target:
            check_writable(target)
    live = is_live(args.session)
    if not live and not Path(args.session).exists():
        raise InputError(f"{args.session}: no such file (give a session file or a device URL such as sim://)")
    line = ProgressLine()
    stream = None
    if live:
        an, src, stream = _live_analysis(args, line)
    else:
        src = _file_source(args)
    try:
        k = ug_per_unit(src.units, src.lsb_per_g, src.gravity)
    except ValueError as e:
        raise InputError(f"{args.session}: {e}") from None

    def analyse(window: tuple[float, float] | None) -> NoiseAnalyser:
        an = NoiseAnalyser(src.rate_hz, k, units=src.units)
        for t, x, done in src.blocks(window):
            an.push(t, x)
            line.update(f"noise: {an.n} samples ({done:.0%})", key="noise")
        line.done()
        return an

    try:
        return _report(args, an if live else analyse(None), analyse, src)
    finally:
        if stream is not None:
            stream.close()


def _report(args: argparse.Namespace, an, analyse, src) -> int:
    """Refuse motion (or take the longest still part, --segment), then print and write the result."""
    from calib_engine.noise.report import allan_svg, html_report, summary_text
    from calib_engine.support.atomic import write_text_atomic

    motion = an.motion()
    if motion.ranges:
        if not args.segment:
            still = motion.still
            hint = f" (t {still[0]:.2f}-{still[1]:.2f} s)" if still else ""
            raise CalibrationError(
                f"{args.session}: the recording moves at {motion.describe()}: the Allan deviation needs the sensor "
                f"still for the whole recording (windowed variance over {an.cfg.online_multiplier * an.cfg.hysteresis:g}x "
                "its rest level)",
                f"record it untouched on a steady surface, or pass --segment to use its longest still part{hint}")
        if motion.still is None:
            raise CalibrationError(f"{args.session}: the recording moves throughout ({motion.describe()})",
                                   "record the sensor still")
        a, b = motion.still
        print(f"using the longest still part: t {a:.3f}-{b:.3f} s ({b - a:.4g} s; the recording moves at "
              f"{motion.describe()})")
        an = analyse((a, b))
    try:
        rep = an.report(_budget(args))
    except ValueError as e:
        raise CalibrationError(f"{args.session}: {e}", "record the sensor still for longer") from None
    print(summary_text(rep))
    if args.json:
        d = rep.to_dict()
        d["source"] = {"file": str(args.session), "sha256": src.sha256, "units": src.units,
                       "lsb_per_g": src.lsb_per_g, "gravity": src.gravity}
        if motion.ranges:
            d["segment"] = {"t_start": motion.still[0], "t_end": motion.still[1],
                            "moves": [list(r) for r in motion.ranges]}
        write_text_atomic(args.json, json.dumps(d, indent=1) + "\n")
        print(f"wrote {args.json}")
    if args.plot:
        svg = allan_svg(rep)
        if Path(args.plot).suffix.lower() == ".svg":
            write_text_atomic(args.plot, svg)
        else:
            from app.gui.svg_png import write_png  # Qt, loaded only for a PNG

            write_png(svg, args.plot)
        print(f"wrote {args.plot}")
    if args.out:
        write_text_atomic(args.out, html_report(rep, str(args.session), src.sha256))
        print(f"wrote {args.out}")
    return EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    from app.cli.calibrate import add_input_options

    p = sub.add_parser("noise", help="Allan deviation, noise density, bias instability and rest length of a still recording",
                       description="Characterise a still sensor: the overlapping Allan deviation per axis with its "
                       "confidence band, the white-noise density (ADEV at 1 s), the bias instability (minimum / "
                       "0.664), the tau of the minimum and the recommended rest length for the sigma gates. "
                       "Exit status: 0 done, 1 the recording moves (or is too short), 2 bad usage.")
    p.add_argument("session", help="a still recording (session file) or a device URL (sim://, serial://, hid://)")
    p.add_argument("--json", metavar="OUT.json", help="write the numbers as JSON (calibrate --noise-profile reads it)")
    p.add_argument("--plot", metavar="OUT.png|OUT.svg", help="write the Allan deviation plot")
    p.add_argument("--out", metavar="REPORT.html", help="write a self-contained HTML report")
    p.add_argument("--segment", action="store_true",
                   help="a recording that moves: use its longest still part (default: refuse it, naming where it moves)")
    p.add_argument("--duration", type=POSITIVE,
                   help="live only: seconds of the board's samples to analyse as they arrive (default 60; Ctrl-C "
                   "stops earlier with the result of what was read)")
    d = quality.Gates()
    g = p.add_argument_group("the gates the rest length is chosen for")
    g.add_argument("--max-sigma-bias", type=NON_NEGATIVE, default=d.max_sigma_bias_g, help="g (default: %(default)s)")
    g.add_argument("--max-sigma-scale", type=NON_NEGATIVE, default=d.max_sigma_scale, help="fraction (default: %(default)s)")
    g.add_argument("--min-poses", type=_number(int, 1, strict=False), default=d.min_poses,
                   help="rests of the calibration (default: %(default)s)")
    add_input_options(p)
    p.set_defaults(func=run_noise)
