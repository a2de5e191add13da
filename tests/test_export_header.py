"""The C header export compiles, and its float and fixed-point apply functions match Python."""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pytest

from calib_engine.exporters import export, render
from calib_engine.exporters.c_header import FixedPoint
from calib_engine.exporters.identity import c_identifier
from tests.export_fixtures import make_calibration

CC = shutil.which("cc") or shutil.which("gcc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler on this machine")


def _run_c(tmp_path, headers: dict[str, str], body: str) -> str:
    for name, text in headers.items():
        (tmp_path / name).write_text(text)
    includes = "".join(f'#include "{n}"\n' for n in headers)
    src = tmp_path / "main.c"
    src.write_text(f"#include <stdio.h>\n#include <stdint.h>\n{includes}\nint main(void)\n{{\n{body}\n    return 0;\n}}\n")
    exe = tmp_path / "main"
    subprocess.run([CC, "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O2", "-o", str(exe), str(src)],
                   check=True, capture_output=True, text=True)
    return subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout


def _program(ident: str, samples_float: np.ndarray, samples_int: np.ndarray) -> str:
    n = len(samples_float)
    fl = ",\n".join("{%s}" % ", ".join(f"{v:.9e}f" for v in row) for row in samples_float)
    it = ",\n".join("{%s}" % ", ".join(str(int(v)) for v in row) for row in samples_int)
    return f"""
    static const float xs[{n}][3] = {{{fl}}};
    static const int32_t qs[{n}][3] = {{{it}}};
    int k;
    for (k = 0; k < {n}; k++) {{
        float out[3];
        int32_t q[3];
        {ident}_apply(xs[k], out);
        {ident}_apply_q(qs[k], q);
        printf("%.9g %.9g %.9g %ld %ld %ld\\n", out[0], out[1], out[2], (long)q[0], (long)q[1], (long)q[2]);
    }}"""


def _max_err(header: str) -> float:
    return float(re.search(r"_Q_MAX_ERR ([0-9.e+-]+)f", header).group(1))


def _check(tmp_path, cal, samples_raw: np.ndarray, tol_float: float):
    header, _ = render(cal, "header")
    ident = c_identifier(cal.device["id"])
    fx = FixedPoint(cal)
    if cal.input_units == "counts":
        qs = np.rint(samples_raw).astype(np.int64)
        xs = qs.astype(float)  # integer counts are exact as floats
    else:
        qs = np.rint(samples_raw * 65536).astype(np.int64)
        xs = qs / 65536.0
    out = np.loadtxt(_run_c(tmp_path, {"cal.h": header}, _program(ident, xs, qs)).splitlines(), ndmin=2)
    expected = cal.apply(xs)
    float_err = np.abs(out[:, :3] - expected).max()
    fixed = out[:, 3:]
    fixed_err = np.abs(fixed / 2.0**16 - expected).max()
    return float_err, fixed_err, _max_err(header), fixed, fx.apply(qs)


def _samples(cal, n=60, seed=3):
    """Raw readings at random orientations and magnitudes up to 4 g, in the input units."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, 3))
    a *= (rng.uniform(0.05, 4.0, n) / np.linalg.norm(a, axis=1))[:, None] * cal.gravity
    return np.linalg.solve(cal.matrix, a.T).T + cal.offset


@needs_cc
def test_float_apply_matches_python_within_1e6_g_for_counts_input(tmp_path):
    cal = make_calibration("counts")
    float_err, _, _, _, _ = _check(tmp_path, cal, _samples(cal), 1e-6)
    assert float_err <= 1e-6


@needs_cc
def test_fixed_point_matches_python_within_its_documented_error_below_one_lsb(tmp_path):
    cal = make_calibration("counts")
    _, fixed_err, max_err, _, _ = _check(tmp_path, cal, _samples(cal), 1e-6)
    assert max_err < 2.0**-16
    assert fixed_err <= max_err


@needs_cc
def test_fixed_point_c_code_is_bit_identical_to_its_python_model(tmp_path):
    cal = make_calibration("counts")
    _, _, _, fixed_c, fixed_py = _check(tmp_path, cal, _samples(cal), 1e-6)
    np.testing.assert_array_equal(fixed_c, fixed_py)


@needs_cc
@pytest.mark.parametrize("units", ["g", "m/s^2"])
def test_float_and_fixed_point_hold_for_g_and_si_inputs_in_q15_16(tmp_path, units):
    cal = make_calibration(units)
    float_err, fixed_err, max_err, _, _ = _check(tmp_path, cal, _samples(cal), 1e-6)
    g = 1.0 if units == "g" else 9.80665
    assert float_err <= 1e-6 * g
    assert fixed_err <= max_err < 2.0**-16


@needs_cc
def test_awkward_device_names_become_c_identifiers_and_two_headers_coexist(tmp_path):
    a = make_calibration("counts", device="3-axis board #7 (rev.B) */")
    b = make_calibration("counts", device="static", seed=2)
    ha, _ = render(a, "header")
    hb, _ = render(b, "header")
    ia, ib = c_identifier(a.device["id"]), c_identifier(b.device["id"])
    assert re.fullmatch(r"[a-z_][a-z0-9_]*", ia) and ia.startswith("dev_3_axis")
    assert ib == "static_dev"
    body = f"""
    float raw[3] = {{1000.f, 2000.f, 16000.f}}, out[3];
    {ia}_apply(raw, out); printf("%g\\n", out[2]);
    {ib}_apply(raw, out); printf("%g\\n", out[2]);"""
    lines = _run_c(tmp_path, {"a.h": ha, "b.h": hb, "a_again.h": ha}, body).split()
    assert len(lines) == 2


def test_header_comment_names_device_date_solver_residual_and_sigma(tmp_path):
    cal = make_calibration("counts", device="imu-42")
    path = export(cal, "header", tmp_path / "imu.h").path
    text = path.read_text()
    head = text.split("*/", 1)[0]
    assert '"imu-42"' in head and cal.created in head and "gnls" in head
    assert "RMS residual" in head and "+- " in head
    assert "#ifndef ACCELCAL_IMU_42_H" in text and "#define IMU_42_LSB_PER_G 16384.0f" in text
