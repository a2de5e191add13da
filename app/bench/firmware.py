"""Firmware benchmark: the C header's apply paths on a simulated 16 MHz ATmega328P, and the sketch's size.

``accelcal bench firmware [--samples N] [--seed S] [--lsb-per-g L] [--no-sketch]``

Rows, one per apply path of the exported header (``<id>_apply`` float, ``<id>_apply_i16``,
``<id>_apply_q`` 64-bit fixed point): cycles per call on simavr's cycle counter (median, min,
max over N int16 readings including the rails, less the call overhead of an empty function),
microseconds at 16 MHz, speed against the float path, flash and RAM of a program that uses only
that path (and 8 readings), and the worst error against the calibration's exact apply over the
same readings. Last, the example sketch's flash and RAM for an Arduino Uno. Needs gcc-avr,
avr-libc, libsimavr-dev (and arduino-core-avr for the sketch row); exit 1 naming what is missing,
or when the int16 path misses its target (faster than float, no RAM, within its stated bound).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from calib_engine.calibration.result import Calibration
from calib_engine.exporters.c_header import FixedPoint, Int16Path

from devices.board import firmware_build as fb


def bench_calibration(lsb_per_g: float) -> Calibration:
    """A typical MEMS calibration in counts: 1-2 % scale errors, small cross-axis terms, offsets of a few 10 mg."""
    s = np.array([[1.012, 0.004, -0.006], [0.004, 0.991, 0.002], [-0.006, 0.002, 1.005]])
    b = np.array([0.021, -0.013, 0.035])
    return Calibration(matrix=s / lsb_per_g, offset=b * lsb_per_g, input_units="counts", output_units="g",
                       lsb_per_g=lsb_per_g, device={"id": "bench"})


def _table(head: list[str], rows: list[list[str]]) -> None:
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    print("  ".join(h.ljust(w) for h, w in zip(head, widths)))
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="accelcal bench firmware", description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=500, help="int16 readings per path (default 500)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--lsb-per-g", type=float, default=16384.0, help="sensor sensitivity (default 16384: MPU-6050 +-2 g)")
    ap.add_argument("--no-sketch", action="store_true", help="skip building the example sketch")
    args = ap.parse_args(argv)
    absent = fb.missing("avr", "simavr")
    if absent:
        print("cannot run: not installed: " + ", ".join(absent))
        return 1
    cal = bench_calibration(args.lsb_per_g)
    raw = fb.int16_readings(args.samples, args.seed)
    exact = cal.apply(raw.astype(float))
    with tempfile.TemporaryDirectory(prefix="accelcal-bench-fw-") as tmp:
        work = Path(tmp)
        run = fb.run_header_on_avr(cal, raw, work / "all")
        sizes = {only: fb.build_header_check(cal, raw[:8], work / only, only=only)[1] for only in ("float", "i16", "q")}
        sketch = None
        if not args.no_sketch and not fb.missing("avr", "arduino"):
            sketch = fb.build_sketch(work / "sketch")[1]
    errors = {"float": np.abs(run.float_out - exact).max(), "i16": np.abs(run.i16_out / 2.0**16 - exact).max(),
              "q": np.abs(run.q_out / 2.0**16 - exact).max()}
    bounds = {"float": float("nan"), "i16": Int16Path(cal).max_error, "q": FixedPoint(cal).max_error}
    names = {"float": "bench_apply (float)", "i16": "bench_apply_i16 (int16 -> Q15.16)", "q": "bench_apply_q (int64)"}
    base = run.summary("float")["net_median"]
    overhead = run.summary("call")["median"]
    print(f"ATmega328P @ {fb.F_CPU / 1e6:.0f} MHz (simavr), {len(raw)} int16 readings incl. the rails, "
          f"{args.lsb_per_g:g} LSB/g; call overhead {overhead:.0f} cycles (subtracted)")
    rows = []
    for key in ("float", "i16", "q"):
        s = run.summary(key)
        bound = "-" if np.isnan(bounds[key]) else f"{bounds[key]:.3g}"
        rows.append([names[key], f"{s['net_median']:.0f}", f"{s['min'] - overhead:.0f}", f"{s['max'] - overhead:.0f}",
                     f"{s['net_median'] / fb.F_CPU * 1e6:.1f}", f"{base / s['net_median']:.2f}x",
                     str(sizes[key].flash), str(sizes[key].ram), f"{errors[key]:.3g}", bound])
    _table(["path", "net cycles", "min", "max", "us", "vs float", "flash B", "RAM B", "max |err| g", "stated bound g"], rows)
    i16, flt = run.summary("i16")["net_median"], run.summary("float")["net_median"]
    met = i16 < flt and sizes["i16"].ram == 0 and errors["i16"] <= bounds["i16"]
    print(f"target (int16 path faster than float, no RAM, within its bound): {'met' if met else 'MISSED'}")
    if sketch is not None:
        print(f"mpu6050_stream sketch for Arduino Uno: flash {sketch.flash} of {fb.UNO_FLASH} bytes, "
              f"RAM {sketch.ram} of {fb.UNO_RAM} bytes (static; the stack comes on top)")
    return 0 if met else 1


if __name__ == "__main__":
    raise SystemExit(main())
