"""``accelcal write`` and ``accelcal verify``: the calibration onto the board, and the board checked.

``write`` sets the calibration on a board that speaks the calibration protocol
(devices/firmware/PROTOCOL.md), reads it back and compares every number bit for bit (the echo
check MotionCal does, made exact), and stores it only then: exit 0 only when the board holds
exactly what was sent. ``verify`` collects new rests of the board's corrected output (or applies
the calibration on the host for a board without the protocol) and checks |a| - g at each
against the calibration's predicted uncertainty: exit 0 pass, 3 fail.
"""

from __future__ import annotations

import argparse
import json
import sys

from calib_engine.errors import EXIT_FAILED, EXIT_GATE, EXIT_OK, EXIT_USAGE

FORMATS = ("auto", "csv", "plotter", "motioncal", "binary")


def _load_cal(path: str):
    from calib_engine.calibration import Calibration

    return Calibration.load(path)


def _url_overrides(args: argparse.Namespace) -> dict:
    return {"baud": args.baud, "format": args.format}


def run_write(args: argparse.Namespace) -> int:
    from devices.board_link import BoardLink, board_numbers, write_calibration
    from devices.board_verify import open_tap
    from devices.calproto import ProtocolError
    from devices.errors import DeviceURLError

    cal = _load_cal(args.calibration)
    try:
        tap = open_tap(args.url, **_url_overrides(args))
    except DeviceURLError as e:
        print(f"accelcal write: {e}", file=sys.stderr)
        return EXIT_USAGE
    try:
        link = BoardLink(tap, boot_s=args.timeout)
        try:
            hello = link.hello()
            board_numbers(cal, hello)  # a units mismatch is said before anything is sent
            report = write_calibration(link, cal, store=not args.no_store)
        except ValueError as e:
            print(f"accelcal write: {e}", file=sys.stderr)
            return EXIT_FAILED
        except ProtocolError as e:
            print(f"accelcal write: {e}", file=sys.stderr)
            return EXIT_FAILED
    finally:
        tap.close()
    if not report.exact:
        print(f"accelcal write: board {report.board_id} echoed a different calibration; nothing was stored:",
              file=sys.stderr)
        for name, sent, echo in report.mismatches:
            print(f"  {name}: sent {sent!r}, board holds {echo!r}", file=sys.stderr)
        return EXIT_FAILED
    where = "stored in the board's non-volatile memory" if report.stored else "active until the board resets (--no-store)"
    print(f"board {report.board_id}: calibration written, all 12 numbers echoed exactly; {where}")
    return EXIT_OK


def run_verify(args: argparse.Namespace) -> int:
    from devices.board_verify import verify_board
    from devices.calproto import ProtocolError
    from devices.errors import DeviceURLError

    if args.rests < 1:
        print("accelcal verify: --rests must be at least 1", file=sys.stderr)
        return EXIT_USAGE
    if not args.duration > 0:
        print("accelcal verify: --duration must be positive", file=sys.stderr)
        return EXIT_USAGE
    if not args.k > 0:
        print("accelcal verify: --k must be positive", file=sys.stderr)
        return EXIT_USAGE
    cal = _load_cal(args.cal)

    def progress(text: str) -> None:
        if not args.quiet:
            print(f"  {text}", file=sys.stderr, flush=True)

    protocol = {"auto": None, "board": True, "host": False}[args.apply_on]
    try:
        result = verify_board(args.url, cal, rests=args.rests, duration_s=args.duration, k=args.k,
                              protocol=protocol, progress=progress, **_url_overrides(args))
    except DeviceURLError as e:
        print(f"accelcal verify: {e}", file=sys.stderr)
        return EXIT_USAGE
    except (ProtocolError, ValueError) as e:
        print(f"accelcal verify: {e}", file=sys.stderr)
        return EXIT_FAILED
    ver = result.verification
    who = f"board {result.board_id}" if result.board_id else args.url
    how = "the board's own corrected output" if result.on_board else "raw output corrected on this computer"
    print(f"{who}: {len(ver.checks)} new rests of {how}, each |a| - 1 g against its predicted uncertainty "
          f"(k = {ver.k:g})")
    if result.holds_calibration is False:
        print(f"  note: the board holds other numbers than {args.cal} (run `accelcal write` to send it)")
    for i, c in enumerate(ver.checks, 1):
        print(f"  rest {i}: {c.residual_mg:+8.3f} mg  (limit +-{c.limit_mg:.3f} mg)  {'pass' if c.passed else 'FAIL'}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(result.to_dict(), f, indent=2)
    if len(ver.checks) < args.rests:
        print(f"accelcal verify: only {len(ver.checks)} of {args.rests} distinct rests in {args.duration:g} s: "
              "hold the board still in more orientations, or give --duration more time", file=sys.stderr)
        return EXIT_FAILED
    verdict = "PASSED" if ver.passed else "FAILED"
    print(f"verification {verdict}: rms {ver.rms_mg:.3f} mg, worst {ver.max_abs_mg:.3f} mg")
    return EXIT_OK if ver.passed else EXIT_GATE


def register(sub: argparse._SubParsersAction) -> None:
    w = sub.add_parser(
        "write", help="send a calibration to a board, read it back, store it",
        description="Set the calibration on a board that speaks AccelCal's calibration protocol "
                    "(devices/firmware/PROTOCOL.md: the example firmware and `accelcal sim` do), read it back "
                    "and compare every number exactly, then store it in the board's non-volatile memory. "
                    "Exit 0 only when the board holds exactly what was sent.")
    w.add_argument("url", help="device URL or serial port path")
    w.add_argument("calibration", help="calibration JSON (accelcal calibrate --out)")
    w.add_argument("--no-store", action="store_true", help="set it until the board resets, do not store it")
    w.add_argument("--timeout", type=float, default=3.0,
                   help="seconds to wait for the board to answer after the port opens (default 3: an Arduino "
                        "resets when its port opens)")
    w.add_argument("--baud", help="serial baud rate (default 115200)")
    w.add_argument("--format", choices=FORMATS, help="stream format (default: auto-detect)")
    w.set_defaults(func=run_write)

    v = sub.add_parser(
        "verify", help="check a calibrated board against gravity in new rests",
        description="Collect new rests from the board (its corrected output when it speaks the calibration "
                    "protocol, else its raw output corrected here with --cal) and check |a| - 1 g at each "
                    "against the calibration's predicted uncertainty. Exit 0 pass, 3 fail, 1 when not enough "
                    "rests were seen.")
    v.add_argument("url", help="device URL or serial port path")
    v.add_argument("--cal", required=True, help="the calibration the board should hold (its uncertainty is the yardstick)")
    v.add_argument("--rests", type=int, default=6, help="distinct new rests to check (default 6)")
    v.add_argument("--duration", type=float, default=180.0, help="give up after this many seconds (default 180)")
    v.add_argument("--k", type=float, default=3.0, help="a rest fails beyond k predicted sigmas (default 3)")
    v.add_argument("--apply-on", dest="apply_on", choices=("auto", "board", "host"), default="auto",
                   help="where the correction is applied: board (needs the protocol), host, or auto (default)")
    v.add_argument("--json", help="also write the verification (every rest) to this JSON file")
    v.add_argument("--baud", help="serial baud rate (default 115200)")
    v.add_argument("--format", choices=FORMATS, help="stream format (default: auto-detect)")
    v.add_argument("--quiet", "-q", action="store_true", help="no progress lines")
    v.set_defaults(func=run_verify)
