"""Carry a calibration into other input/output units, covariance included.

A calibration ``a = M (y - b)`` from input units u_in to output units u_out becomes, in units
with ``k_in`` new input units per old one and ``k_out`` new output units per old one,
``a' = (k_out / k_in) M (y' - k_in b)``. Every matrix term scales by k_out/k_in and every bias by
k_in, so the symmetric-gauge covariance scales by the same diagonal Jacobian.

Unit sizes are "units per g": 1 for g, the local gravity for m/s^2, ``lsb_per_g`` for counts.
The local gravity is the calibration's own ``gravity`` when its output is m/s^2; otherwise the
``gravity`` argument, ``extra["local_gravity"]`` or standard gravity (9.80665), in that order.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from calib_engine.calibration.result import Calibration
from calib_engine.sessions.recording import STANDARD_GRAVITY


class UnitError(ValueError):
    """A conversion that needs a number the calibration does not carry (e.g. lsb_per_g)."""


def local_gravity(cal: Calibration, gravity: float | None = None) -> float:
    """Local gravity in m/s^2 that converts this calibration between g and m/s^2."""
    if gravity:
        return float(gravity)
    if cal.output_units == "m/s^2" and cal.gravity and cal.gravity > 2.0:
        return float(cal.gravity)
    extra = cal.extra.get("local_gravity") if isinstance(cal.extra, dict) else None
    return float(extra) if extra else STANDARD_GRAVITY


def units_per_g(units: str, g_local: float, lsb_per_g: float | None) -> float:
    if units == "g":
        return 1.0
    if units == "m/s^2":
        return float(g_local)
    if units == "counts":
        if not lsb_per_g:
            raise UnitError(
                "the calibration's input is raw counts of unknown scale (no lsb_per_g): "
                "give the sensor's LSB per g (e.g. --lsb-per-g 16384) to convert it"
            )
        return float(lsb_per_g)
    raise UnitError(f"unknown units {ascii(str(units)[:40])}: use 'g', 'm/s^2' or 'counts'")


def convert(
    cal: Calibration,
    input_units: str | None = None,
    output_units: str | None = None,
    gravity: float | None = None,
    lsb_per_g: float | None = None,
) -> Calibration:
    """The same calibration expressed for other input and/or output units (a new object)."""
    input_units = input_units or cal.input_units
    output_units = output_units or cal.output_units
    lsb = lsb_per_g or cal.lsb_per_g
    g_local = local_gravity(cal, gravity)
    k_in = units_per_g(input_units, g_local, lsb) / units_per_g(cal.input_units, g_local, lsb)
    k_out = units_per_g(output_units, g_local, lsb) / units_per_g(cal.output_units, g_local, lsb)
    r = k_out / k_in
    cov = None
    if cal.covariance is not None:
        jac = np.diag([r] * (len(cal.covariance) - 3) + [k_in] * 3)  # 9 params, or the diagonal model's 6
        cov = jac @ cal.covariance @ jac.T
    extra = dict(cal.extra or {})
    extra.setdefault("local_gravity", g_local)
    poses = [dataclasses.replace(p, mean=p.mean * k_in, cov=p.cov * k_in**2, mean_cov=p.mean_cov * k_in**2,
                                 batch_mean_cov=None if p.batch_mean_cov is None else p.batch_mean_cov * k_in**2)
             for p in cal.poses]  # the rests are raw readings: they move into the new input units too
    return Calibration(
        **{
            **cal.__dict__,
            "matrix": cal.matrix * r,
            "offset": cal.offset * k_in,
            "input_units": input_units,
            "output_units": output_units,
            "covariance": cov,
            "gravity": float(cal.gravity) * k_out,
            "lsb_per_g": lsb,
            "extra": extra,
            "poses": poses,
        }
    )
