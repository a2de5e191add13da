"""C header for firmware: the calibration as constants and an inline apply function.

The header holds, for a device whose id becomes the C prefix ``<id>`` (``identity.c_identifier``):

* an include guard ``ACCELCAL_<ID>_H`` and a comment block with device id, dates, solver,
  residual, gates and every parameter +- sigma;
* ``<ID>_INPUT_UNITS`` / ``<ID>_OUTPUT_UNITS`` strings and ``<ID>_LSB_PER_G`` when known;
* ``static const float <id>_matrix[3][3]`` and ``<id>_offset[3]`` with
  ``static inline void <id>_apply(const float raw[3], float out[3])``: out = matrix (raw - offset);
* an integer fixed-point variant for MCUs without an FPU,
  ``static inline void <id>_apply_q(const int32_t raw[3], int32_t out[3])``.

Fixed point (documented in the header too): the input is the raw reading as an integer with
``<ID>_Q_IN_FRAC`` fraction bits (0 for counts: the ADC value itself; 16 for g or m/s^2 inputs,
i.e. Q15.16); the output has ``<ID>_Q_OUT_FRAC`` = 16 fraction bits (Q15.16 of the output unit,
one LSB = 2^-16 = 15.3e-6 g or m/s^2). Internally the offset carries ``D`` more fraction bits
(7 for counts, 4 for Q15.16 inputs), the matrix is ``round(M * 2^QM)`` with QM chosen so every
coefficient is below 2^30 in magnitude, the offset-free input d is clamped to |d| <= 2^31 - 1
(i.e. |raw - offset| below 2^24 counts or 2048 units: far beyond any sensor's range), products
are summed exactly in int64 (|sum| < 3 * 2^61, no overflow for any int32 input) and the sum is
rounded once, half away from zero, by a portable shift (no right shift of negatives). ``<ID>_Q_MAX_ERR`` is the
worst difference from the exact double result M (x - b) for |raw - offset| <= ``<ID>_Q_RANGE``
input units (16 g of input), computed from the actual rounded constants; it is below one
output LSB, so the fixed-point result is within its resolution.
"""

from __future__ import annotations

import datetime as _dt
import math

import numpy as np

from ..calibration import Calibration
from .identity import c_identifier, device_id
from .units import local_gravity

SUFFIX = ".h"
DESCRIPTION = "C header: float and fixed-point (no FPU) apply functions"

OUT_FRAC = 16
COEF_BITS = 30  # |matrix_q| < 2^30
D_MAX = 2**31 - 1  # clamp of the offset-free input, so the int64 sums cannot overflow
FULL_SCALE_G = 16.0


def _f(x: float) -> str:
    s = f"{float(x):.9g}"
    if not any(c in s for c in ".en"):
        s += ".0"
    return s + "f"


def _comment(text: str) -> str:
    return " ".join(str(text).replace("*/", "* /").replace("/*", "/ *").split())


class FixedPoint:
    """The integer constants of the fixed-point variant and their error bound."""

    def __init__(self, cal: Calibration, full_scale_g: float = FULL_SCALE_G):
        m = np.asarray(cal.matrix, float)
        b = np.asarray(cal.offset, float)
        self.in_frac = 0 if cal.input_units == "counts" else 16
        self.d_shift = 7 if cal.input_units == "counts" else 4
        self.out_frac = OUT_FRAC
        biggest = float(np.max(np.abs(m)))
        self.qm = (COEF_BITS - 1) - int(math.floor(math.log2(biggest)))
        self.matrix_q = np.rint(m * 2.0**self.qm).astype(np.int64)
        if np.max(np.abs(self.matrix_q)) >= 2**COEF_BITS:
            raise ValueError("fixed-point matrix coefficient out of range")
        self.offset_frac = self.in_frac + self.d_shift
        self.offset_q = np.rint(b * 2.0**self.offset_frac).astype(np.int64)
        self.shift = self.qm + self.offset_frac - self.out_frac
        if self.shift < 1:
            raise ValueError(f"calibration matrix too large for the Q{self.out_frac} output (shift {self.shift})")
        if cal.input_units == "counts":
            per_g = cal.lsb_per_g or 2048.0  # 2^15 counts for 16 g when the scale is unknown
        elif cal.input_units == "m/s^2":
            per_g = local_gravity(cal)
        else:
            per_g = 1.0
        self.range = full_scale_g * per_g
        dm = np.abs(self.matrix_q / 2.0**self.qm - m)
        db = np.abs(self.offset_q / 2.0**self.offset_frac - b)
        per_axis = dm.sum(axis=1) * self.range + np.abs(m) @ db + 0.5 * 2.0**-self.out_frac
        self.max_error = float(per_axis.max())
        self.lsb = 2.0**-self.out_frac

    def apply(self, raw_q: np.ndarray) -> np.ndarray:
        """The same integer arithmetic as the C code (for checks from Python)."""
        raw_q = np.asarray(raw_q, dtype=np.int64)
        d = np.clip((raw_q << self.d_shift) - self.offset_q, -D_MAX, D_MAX)
        acc = [sum(int(self.matrix_q[i, j]) * int(row[j]) for j in range(3)) for row in d for i in range(3)]
        half = 1 << (self.shift - 1)
        out = [(a + half) >> self.shift if a >= 0 else -((-a + half) >> self.shift) for a in acc]
        return np.array(out, dtype=np.int64).reshape(-1, 3)


def render(cal: Calibration, name: str | None = None, full_scale_g: float = FULL_SCALE_G, **_: object) -> tuple[str, list[str]]:
    dev = name or device_id(cal)
    ident = c_identifier(dev)
    macro = ident.upper()
    fx = FixedPoint(cal, full_scale_g)
    warnings: list[str] = []
    q = cal.quality or {}
    solver = cal.solver or {}
    now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    lines = [
        "/*",
        f" * AccelCal accelerometer calibration for device \"{_comment(dev)}\"",
        f" * Calibrated: {_comment(cal.created)}   Header generated: {now}",
        f" * Solver: {_comment(solver.get('name', '?'))}, converged: {solver.get('converged', '?')}, "
        f"iterations: {solver.get('iterations', '?')}",
        f" * Poses: {q.get('poses', len(cal.poses))}   RMS residual: {q.get('rms_residual', '?')} {cal.output_units}"
        f"   chi2/dof: {q.get('chi2_dof', '?')}   Gates: {'PASS' if cal.passed else 'FAIL'}",
    ]
    src = cal.source or {}
    if src.get("file") or src.get("sha256"):
        lines.append(f" * Session: {_comment(src.get('file', '?'))}  sha256: {src.get('sha256', '?')}")
    lines += [
        f" * Model: a = M (raw - offset); raw in {cal.input_units}, a in {cal.output_units}.",
    ]
    sig = cal.sigma("symmetric")
    params = cal.params("symmetric")
    if sig:
        lines.append(" * Parameters (symmetric gauge, +- 1 sigma):")
    else:
        lines.append(" * Parameters (symmetric gauge; no covariance, so no sigma):")
    for k, v in params.items():
        lines.append(f" *   {k} = {v:.9g}" + (f" +- {sig[k]:.3g}" if k in sig else ""))
    lines += [
        " *",
        f" * Fixed point ({ident}_apply_q): raw is int32 with {macro}_Q_IN_FRAC fraction bits",
        f" * ({'the raw ADC counts' if fx.in_frac == 0 else 'Q15.16 of ' + cal.input_units}); out is Q15.16 of {cal.output_units}",
        f" * (resolution 2^-{fx.out_frac} = {fx.lsb:.3g} {cal.output_units}). Worst error against exact arithmetic:",
        f" * {fx.max_error:.3g} {cal.output_units} for |raw - offset| <= {fx.range:.6g} {cal.input_units}. Uses int64 products.",
        " */",
        f"#ifndef ACCELCAL_{macro}_H",
        f"#define ACCELCAL_{macro}_H",
        "",
        "#include <stdint.h>",
        "",
        f'#define {macro}_INPUT_UNITS "{cal.input_units}"',
        f'#define {macro}_OUTPUT_UNITS "{cal.output_units}"',
    ]
    if cal.lsb_per_g:
        lines.append(f"#define {macro}_LSB_PER_G {_f(cal.lsb_per_g)}")
    m = cal.matrix
    rows = ",\n".join("    {" + ", ".join(_f(v) for v in row) + "}" for row in m)
    lines += [
        "",
        f"/* a = {ident}_matrix * (raw - {ident}_offset) */",
        f"static const float {ident}_matrix[3][3] = {{\n{rows}\n}};",
        f"static const float {ident}_offset[3] = {{" + ", ".join(_f(v) for v in cal.offset) + "};",
        "",
        f"static inline void {ident}_apply(const float raw[3], float out[3])",
        "{",
        f"    const float d0 = raw[0] - {ident}_offset[0];",
        f"    const float d1 = raw[1] - {ident}_offset[1];",
        f"    const float d2 = raw[2] - {ident}_offset[2];",
    ]
    for i in range(3):
        lines.append(
            f"    out[{i}] = {ident}_matrix[{i}][0] * d0 + {ident}_matrix[{i}][1] * d1 + {ident}_matrix[{i}][2] * d2;"
        )
    qrows = ",\n".join("    {" + ", ".join(f"{int(v)}" for v in row) + "}" for row in fx.matrix_q)
    lines += [
        "}",
        "",
        "/* Fixed point: matrix_q = round(M * 2^QM), offset_q = round(offset * 2^(Q_IN_FRAC + D)). */",
        f"#define {macro}_Q_IN_FRAC {fx.in_frac}",
        f"#define {macro}_Q_OUT_FRAC {fx.out_frac}",
        f"#define {macro}_Q_D {fx.d_shift}",
        f"#define {macro}_Q_QM {fx.qm}",
        f"#define {macro}_Q_D_MAX INT64_C({D_MAX}) /* clamp of raw - offset, keeps the int64 sums in range */",
        f"#define {macro}_Q_SHIFT {fx.shift} /* QM + Q_IN_FRAC + D - Q_OUT_FRAC */",
        f"#define {macro}_Q_MAX_ERR {_f(fx.max_error)} /* {cal.output_units}, for |raw - offset| <= Q_RANGE */",
        f"#define {macro}_Q_RANGE {_f(fx.range)} /* {cal.input_units} */",
        f"static const int32_t {ident}_matrix_q[3][3] = {{\n{qrows}\n}};",
        f"static const int64_t {ident}_offset_q[3] = {{"
        + ", ".join(f"INT64_C({int(v)})" for v in fx.offset_q)
        + "};",
        "",
        f"static inline int32_t {ident}_q_round_shift(int64_t v)",
        "{",
        f"    const int64_t half = (int64_t)1 << ({macro}_Q_SHIFT - 1);",
        f"    return (int32_t)(v >= 0 ? (v + half) >> {macro}_Q_SHIFT : -((-v + half) >> {macro}_Q_SHIFT));",
        "}",
        "",
        f"static inline void {ident}_apply_q(const int32_t raw[3], int32_t out[3])",
        "{",
        "    int64_t d[3];",
        "    int i;",
        "    for (i = 0; i < 3; i++) {",
        f"        d[i] = (int64_t)raw[i] * ((int64_t)1 << {macro}_Q_D) - {ident}_offset_q[i];",
        f"        if (d[i] > {macro}_Q_D_MAX) d[i] = {macro}_Q_D_MAX;",
        f"        if (d[i] < -{macro}_Q_D_MAX) d[i] = -{macro}_Q_D_MAX;",
        "    }",
        "    for (i = 0; i < 3; i++) {",
        f"        const int64_t acc = (int64_t){ident}_matrix_q[i][0] * d[0] + (int64_t){ident}_matrix_q[i][1] * d[1]",
        f"                          + (int64_t){ident}_matrix_q[i][2] * d[2];",
        f"        out[i] = {ident}_q_round_shift(acc);",
        "    }",
        "}",
        "",
        f"#endif /* ACCELCAL_{macro}_H */",
        "",
    ]
    if not cal.passed:
        warnings.append("this calibration did not pass its quality gates; the header says so in its comment")
    return "\n".join(lines), warnings
