"""A calibration as text a technician reads: rests, parameters +- sigma in both gauges, gates."""

from __future__ import annotations

import numpy as np

from calib_engine.calibration.result import Calibration
from calib_engine.fit.models import split_tk, to_upper

_GROUPS = (("scale", ("sx", "sy", "sz")), ("cross-axis", ("sxy", "sxz", "syz")), ("bias", ("bx", "by", "bz")))


def _pm(value: float | None, sigma: float | None) -> str:
    if value is None:
        return "unknown"
    if sigma is None or not np.isfinite(sigma):
        return f"{value: .8g}"
    return f"{value: .8g} +- {sigma:.2g}"


def _rest(cal: Calibration, q: dict, i: int) -> str:
    """'rest 6 (t 31.2-34.0 s, 4.8 sigma)' for the pose at index i of cal.poses (numbered from 1)."""
    p = cal.poses[i]
    text = f"rest {i + 1} (t {p.t_start:.1f}-{p.t_end:.1f} s"
    z = q.get("normalized_residuals")
    index = q.get("pose_index", [])
    if z and i in index:
        text += f", {abs(z[index.index(i)]):.1f} sigma"
    return text + ")"


def format_summary(cal: Calibration) -> str:
    """Multi-line human summary of a calibration and its quality."""
    q = cal.quality
    lines = []
    det = cal.extra.get("detection", {})
    det_txt = f" (detector multiplier {det['multiplier']:g})" if "multiplier" in det else ""
    lines.append(f"rests found: {len(cal.poses)}, used: {q.get('poses', len(cal.poses))}{det_txt}")
    ident = q.get("identifiability", {})
    if ident:  # the distinct directions are the poses gate's (printed there, once)
        lines.append(f"normal matrix condition: {ident.get('condition', float('nan')):.3g}")
    s = cal.solver
    lines.append(
        f"solver: {s.get('name')} ({s.get('iterations')} iterations, "
        f"{'converged' if s.get('converged') else 'NOT converged'})"
    )
    lines.append(f"model: a = M (raw - b), raw in {cal.input_units}, a in {cal.output_units}")

    sym, sym_sig = cal.params("symmetric"), cal.sigma("symmetric")
    lines.append("symmetric gauge (Hassan & Bao): M = S symmetric")
    for group, names in _GROUPS:
        cells = [f"{n} = {_pm(sym.get(n), sym_sig.get(n))}" for n in names]
        lines.append(f"  {group:<10} " + "   ".join(cells))
    if cal.model == "diagonal":  # no cross-axis terms were fitted: nothing to show in another gauge
        lines.append("  diagonal model: only scales and biases were fitted; the cross-axis terms are unknown (not zero)")
    else:
        t, k = split_tk(to_upper(cal.matrix))
        up_sig = cal.sigma("upper-triangular")
        lines.append("upper-triangular gauge (imu_tk): M = T K")
        lines.append("  K diag     " + "   ".join(f"{n} = {_pm(k[i, i], up_sig.get(n))}" for i, n in enumerate(("kx", "ky", "kz"))))
        lines.append(
            "  T upper    "
            + "   ".join(f"{n} = {_pm(v, up_sig.get(n))}" for n, v in (("txy", t[0, 1]), ("txz", t[0, 2]), ("tyz", t[1, 2])))
        )
    rms_before = q.get("rms_residual_before")
    before = f" (before: {rms_before:.4g})" if rms_before is not None else ""
    lines.append(f"RMS of |a| - g: {q.get('rms_residual', float('nan')):.4g} {cal.output_units}{before}")
    chi2 = q.get("chi2_dof")
    if chi2 is not None and np.isfinite(chi2):
        lines.append(f"chi2/dof: {chi2:.3g}")
    if q.get("outliers"):
        lines.append("outlier rests (|residual| > 4 sigma): " + "; ".join(_rest(cal, q, i) for i in q["outliers"])
                     + " — rerun with --refit-without-outliers to drop them")
    if q.get("removed_outliers"):
        lines.append("removed outlier rests: " + "; ".join(_rest(cal, q, i) for i in q["removed_outliers"]))
    for note in q.get("notes", []):
        lines.append(f"note: {note}")
    lines.append("quality gates:")
    for c in q.get("checks", []):
        mark = "skip" if c.get("skipped") else "pass" if c["pass"] else "FAIL"
        shown = c.get("display") or f"{c['value']:.4g} (limit {c['limit']:.4g})"
        text = f"  [{mark}] {c['name']}: {shown}"
        if not c["pass"]:
            text += f": {c['reason']}; {c['advice']}"
        lines.append(text)
    lines.append("result: " + ("PASSED" if q.get("pass") else "FAILED a quality gate"))
    return "\n".join(lines)
