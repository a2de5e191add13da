"""The C header export compiles, and its float, int16 and fixed-point apply functions match Python and `accelcal apply`."""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from calib_engine.calibration.result import Calibration
from calib_engine.exporters import ExportError, export, render
from calib_engine.exporters.c_header import FixedPoint, Int16Path
from calib_engine.exporters.identity import c_identifier
from devices.board.firmware_build import int16_readings
from tests.accelcal_apply import accelcal_apply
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


# ---- the 8-bit integer path (int16 counts in, Q15.16 out) ----------------------------------------------

def _run_i16(tmp_path, cal, raw: np.ndarray) -> np.ndarray:
    header, _ = render(cal, "header")
    ident = c_identifier(cal.device["id"])
    rows = ",\n".join("{%d, %d, %d}" % tuple(int(v) for v in r) for r in raw)
    body = f"""
    static const int16_t rs[{len(raw)}][3] = {{{rows}}};
    unsigned k;
    for (k = 0; k < {len(raw)}u; k++) {{
        int32_t q[3];
        {ident}_apply_i16(rs[k], q);
        printf("%ld %ld %ld\\n", (long)q[0], (long)q[1], (long)q[2]);
    }}"""
    return np.loadtxt(_run_c(tmp_path, {"cal.h": header}, body).splitlines(), dtype=np.int64, ndmin=2)


def _i16_max_err(header: str) -> float:
    return float(re.search(r"_I16_MAX_ERR ([0-9.e+-]+)f", header).group(1))


def _counts_calibration(lsb_per_g: float, out_units: str, offset_g=(0.021, -0.013, 0.035), cross=0.004) -> Calibration:
    """A counts calibration of any sensitivity and output unit (e.g. a 10-bit analog sensor in m/s^2)."""
    g = 9.80665 if out_units == "m/s^2" else 1.0
    s = np.array([[1.012, cross, -0.006], [cross, 0.991, 0.002], [-0.006, 0.002, 1.005]])
    return Calibration(matrix=s * g / lsb_per_g, offset=np.array(offset_g) * lsb_per_g, input_units="counts",
                       output_units=out_units, gravity=g, lsb_per_g=lsb_per_g, device={"id": "int16-board"})


@needs_cc
def test_int16_path_is_bit_identical_to_its_python_model_over_the_whole_int16_range(tmp_path):
    cal = make_calibration("counts")
    raw = int16_readings(300, 5)
    np.testing.assert_array_equal(_run_i16(tmp_path, cal, raw), Int16Path(cal).apply(raw))


@needs_cc
def test_int16_path_is_within_its_stated_bound_of_accelcal_apply_incl_the_rails(tmp_path):
    cal = make_calibration("counts")
    raw = int16_readings(300, 5)
    header, _ = render(cal, "header")
    bound = _i16_max_err(header)
    got = _run_i16(tmp_path, cal, raw) / 2.0**16
    expected = accelcal_apply(cal, raw, tmp_path / "cli")
    assert bound < 2.0**-16  # below one output LSB
    assert np.abs(got - expected).max() <= bound


@needs_cc
@pytest.mark.parametrize("lsb_per_g,out_units,offset_g", [
    (16384.0, "m/s^2", (0.021, -0.013, 0.035)),  # MPU-6050 +-2 g, SI output
    (2048.0, "g", (0.3, -0.2, 0.1)),  # +-16 g range, large offsets
    (205.0, "m/s^2", (2.5, 2.5, 2.5)),  # 10-bit analog sensor (ADC counts 0..1023, offset ~512)
    (64.0, "m/s^2", (-150.0, 100.0, 200.0)),  # coarse sensor, huge offsets: a smaller QM is chosen
    (21.0, "m/s^2", (0.5, -0.5, 1.0)),  # 6-bit part (MMA7660, 21 counts/g): no rounding shift left (n = 0)
])
def test_int16_path_holds_its_bound_for_any_sensitivity_and_offset(tmp_path, lsb_per_g, out_units, offset_g):
    cal = _counts_calibration(lsb_per_g, out_units, offset_g)
    raw = int16_readings(200, 5)
    path = Int16Path(cal)
    got = _run_i16(tmp_path, cal, raw)
    np.testing.assert_array_equal(got, path.apply(raw))
    assert np.abs(got / 2.0**16 - cal.apply(raw.astype(float))).max() <= path.max_error


def test_int16_path_is_refused_with_the_reason_when_a_count_is_worth_more_than_it_can_hold():
    cal = _counts_calibration(8.0, "m/s^2")  # 1.2 m/s^2 per count
    text, warnings = render(cal, "header")
    assert "_apply_i16(" not in text and any("gain or offset is too large" in w for w in warnings)


def test_int16_path_is_offered_only_for_counts_inputs():
    assert "_apply_i16(" in render(make_calibration("counts"), "header")[0]
    for units in ("g", "m/s^2"):
        text = render(make_calibration(units), "header")[0]
        assert "_apply_i16(" not in text and "No board_7_apply_i16" in text


def test_int16_path_tables_are_progmem_on_avr_and_plain_const_elsewhere():
    text = render(make_calibration("counts"), "header")[0]
    avr, other = text.split("#ifdef __AVR__", 1)[1].split("#else", 1)
    assert "#define BOARD_7_ROM PROGMEM" in avr and "pgm_read_word" in avr and "<avr/pgmspace.h>" in avr
    assert "#define BOARD_7_ROM\n" in other.split("#endif", 1)[0]
    for table in ("i16_h", "i16_l", "i16_ch"):
        assert re.search(rf"static const u?int(16|32)_t board_7_{table}\[3\](\[3\])? BOARD_7_ROM = ", text)


def test_a_non_finite_number_is_refused_not_written_as_c():
    cal = make_calibration("counts")
    cal.matrix[1, 2] = float("nan")
    with pytest.raises(ExportError, match="matrix is nan"):
        render(cal, "header")


@pytest.mark.parametrize("lsb_per_g", ["16384\n#define X", float("inf"), -16384.0, [1]])
def test_an_lsb_per_g_that_is_no_positive_number_is_refused(lsb_per_g):
    cal = make_calibration("counts")
    cal.lsb_per_g = lsb_per_g
    with pytest.raises(ExportError, match="lsb_per_g"):
        render(cal, "header")


# ---- no input becomes code: hostile strings in every text field the header writes ----------------------

CXX = shutil.which("g++")
NM = shutil.which("nm")
needs_c_and_cxx = pytest.mark.skipif(None in (CC, CXX, NM), reason="needs gcc, g++ and nm (Debian gcc, g++, binutils)")
STRICT = ["-Wall", "-Wextra", "-pedantic", "-Werror", "-O0"]
TEXT_FIELDS = [("device", "id"), ("source", "file"), ("source", "sha256"), ("solver", "name"), ("solver", "converged"),
               ("solver", "iterations"), ("quality", "poses"), ("quality", "rms_residual"), ("quality", "chi2_dof"),
               ("created", None), ("output_units", None), ("input_units", None)]


def _hostile_calibration(text: str, counts: bool, k: int) -> Calibration:
    """The fixture calibration with ``text`` in every text field; input_units too unless ``counts``.

    The device id is ``h<k> <text>``, so each header gets its own prefix and all of them can be
    compiled in one translation unit.
    """
    cal = make_calibration("counts")
    for key, sub in TEXT_FIELDS:
        value = f"h{k} {text}" if key == "device" else text
        if key == "input_units" and counts:
            continue
        if sub is None:
            setattr(cal, key, value)
        else:
            getattr(cal, key)[sub] = value
    return cal


def _uses(headers: dict[str, str]) -> str:
    """A translation unit that includes the headers and references every function and macro they define."""
    out = ["#include <stdint.h>"]
    for prefix in headers:
        out.append(f'#include "{prefix}.h"')
    for prefix, header in headers.items():
        macro = prefix.upper()
        i16 = f"{prefix}_apply_i16(r16, q);" if f"{prefix}_apply_i16(" in header else "(void)r16;"
        out.append(f"""const char *{prefix}_use_units(int which) {{ return which ? {macro}_INPUT_UNITS : {macro}_OUTPUT_UNITS; }}
void {prefix}_use_apply(const float r[3], float o[3], const int16_t r16[3], const int32_t r32[3], int32_t q[3])
{{
    {prefix}_apply(r, o);
    {prefix}_apply_q(r32, q);
    {i16}
}}""")
    return "\n".join(out) + "\n"


def _symbols_and_macros(work, headers: dict[str, str]) -> tuple[set[str], set[str]]:
    """What an object including the headers defines (nm; gcc and g++), and which macros the headers define."""
    work.mkdir(parents=True, exist_ok=True)
    for prefix, header in headers.items():
        (work / f"{prefix}.h").write_text(header)
    syms: set[str] = set()
    for compiler, ext, std in ((CC, "c", "-std=c99"), (CXX, "cpp", "-std=c++11")):
        src = work / f"use.{ext}"
        src.write_text(_uses(headers))
        obj = work / f"use_{ext}.o"
        p = subprocess.run([compiler, std, *STRICT, "-c", str(src), "-o", str(obj)], capture_output=True, text=True)
        assert p.returncode == 0, p.stderr[-3000:]
        out = subprocess.run([NM, "-C", str(obj)], check=True, capture_output=True, text=True).stdout
        syms |= {f"{ext}:{line.split(None, 1)[1].strip()}" for line in out.splitlines() if line.strip()}

    def macros(args: list[str]) -> set[str]:
        out = subprocess.run([CC, "-std=c99", "-dM", "-E", *args], check=True, capture_output=True, text=True, cwd=work).stdout
        return {line.split()[1].split("(")[0] for line in out.splitlines()}

    return syms, macros(["use.c"]) - macros(["-x", "c", "/dev/null"])


def _renamed(names: set[str], prefix: str) -> set[str]:
    return {n.replace("ref_", prefix + "_").replace("REF_", prefix.upper() + "_") for n in names}


@needs_c_and_cxx
@pytest.mark.parametrize("counts", [True, False], ids=["counts-input", "hostile-input-units"])
def test_hostile_strings_in_every_text_field_stay_text_the_header_compiles_and_defines_only_our_symbols(tmp_path, counts):
    from calib_engine.exporters.c_header import c_prefix
    from tests.fakes.hostile_strings import HOSTILE

    ref_cal = _hostile_calibration("x", counts, 0)
    ref_cal.device["id"] = "ref"
    ref_header, _ = render(ref_cal, "header")
    ref_syms, ref_macros = _symbols_and_macros(tmp_path / "ref", {"ref": ref_header})
    assert "c:T ref_use_apply" in ref_syms and "REF_INPUT_UNITS" in ref_macros

    headers: dict[str, str] = {}
    for k, text in enumerate(HOSTILE):
        cal = _hostile_calibration(text, counts, k)
        header, _ = render(cal, "header")
        assert set(header) <= set(map(chr, range(0x20, 0x7F))) | {"\n"}, repr(text)  # printable ASCII lines only
        no_session_line = text == ""  # an empty source.file and sha256: the header has no "Session:" line
        assert header.count("\n") == ref_header.count("\n") - no_session_line, repr(text)  # nothing added a line
        assert header.count("*/") == ref_header.count("*/"), repr(text)  # no comment ended early
        headers[c_prefix(cal.device["id"])] = header
    assert len(headers) == len(HOSTILE)
    syms, macros = _symbols_and_macros(tmp_path / "all", headers)
    expected_syms = set().union(*(_renamed(ref_syms, p) for p in headers))
    expected_macros = set().union(*(_renamed(ref_macros, p) for p in headers))
    assert syms - expected_syms == set() and expected_syms - syms == set()
    assert macros - expected_macros == set() and expected_macros - macros == set()


def test_units_reach_the_header_as_c_string_literals_that_hold_exactly_their_bytes():
    from calib_engine.exporters.c_header import c_string

    for text in ["m/s^2", '"; int x; "', "a\nb", "??/", "\u202e", "\\"]:
        literal = c_string(text)
        decoded = re.sub(r"\\([0-7]{3})", lambda m: chr(int(m.group(1), 8)), literal[1:-1]).encode("latin-1")
        assert decoded == text.encode("utf-8") and set(literal) <= set(map(chr, range(0x20, 0x7F)))


def test_hostile_text_is_still_readable_in_the_comment():
    from calib_engine.exporters.c_header import comment_text

    assert comment_text("*/ x /*") == '"*\\/ x /\\*"'
    assert comment_text("a\nb\u202e") == '"a\\x0ab\\u202e"'
    assert comment_text("line\\") == '"line\\\\"'
    assert comment_text("??/") == '"?\\?/"'
    assert comment_text("A" * 500).endswith('...(+340 chars)"')
    assert comment_text("///") == '"/\\/\\/"'


@settings(max_examples=60, deadline=None, derandomize=True)
@given(lsb_per_g=st.floats(40.0, 65536.0), out_si=st.booleans(),
       scale=st.lists(st.floats(0.8, 1.25), min_size=3, max_size=3),
       cross=st.lists(st.floats(-0.05, 0.05), min_size=3, max_size=3),
       offset_g=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3))
def test_int16_path_never_overflows_int32_and_holds_its_bound_for_any_plausible_calibration(
        lsb_per_g, out_si, scale, cross, offset_g):
    g = 9.80665 if out_si else 1.0
    s = np.diag(scale) + np.array([[0, cross[0], cross[1]], [cross[0], 0, cross[2]], [cross[1], cross[2], 0]])
    cal = Calibration(matrix=s * g / lsb_per_g, offset=np.array(offset_g) * lsb_per_g, input_units="counts",
                      output_units="m/s^2" if out_si else "g", gravity=g, lsb_per_g=lsb_per_g)
    path = Int16Path(cal)
    raw = int16_readings(40, 1)
    got = path.apply(raw)  # the model asserts every int32 intermediate stays in range
    assert np.abs(got / 2.0**16 - cal.apply(raw.astype(float))).max() <= path.max_error
    assert path.max_error < 4 * 2.0**-16 * g  # a few output LSB at worst, for the coarsest sensors


def _unsigned_adc_calibration() -> Calibration:
    """imu_tk's published Xsens result: a 16-bit unsigned ADC, offsets near 33000 counts, m/s^2 out."""
    t = np.array([[1, -0.0033593, -0.00890639], [0, 1, -0.0213341], [0, 0, 1]])
    k = np.diag([0.00241278, 0.00242712, 0.00241168])
    return Calibration(matrix=t @ k, offset=np.array([33124.2, 33275.2, 32364.4]), input_units="counts",
                       output_units="m/s^2", gravity=9.81744, device={"id": "xsens"})


def test_unsigned_adc_header_has_no_int16_path_and_says_why_in_its_comment():
    text, warnings = render(_unsigned_adc_calibration(), "header")
    assert "xsens_apply_i16(" not in text and "XSENS_I16_" not in text
    comment = " ".join(line.lstrip(" /*") for line in text.split("*/", 1)[0].splitlines())
    assert "No xsens_apply_i16: the readings at +-1 g do not fit int16 counts" in comment
    assert "unsigned ADC" in comment and "xsens_apply_q" in comment
    assert any("do not fit int16 counts" in w and "unsigned ADC" in w for w in warnings)


def test_a_signed_sensor_whose_readings_fit_int16_keeps_the_int16_path():
    text, warnings = render(_counts_calibration(4096.0, "m/s^2", (1.0, -1.0, 0.5)), "header")
    assert "int16_board_apply_i16(" in text and not any("int16 counts" in w for w in warnings)


@needs_cc
def test_unsigned_adc_header_compiles_and_its_fixed_point_path_is_exact_on_its_readings(tmp_path):
    cal = _unsigned_adc_calibration()
    raw = _samples(cal)  # around 33000 counts, up to 4 g away: beyond int16, within int32
    assert raw.max() > 32767
    float_err, fixed_err, max_err, fixed_c, fixed_py = _check(tmp_path, cal, raw, 1e-6)
    np.testing.assert_array_equal(fixed_c, fixed_py)
    assert fixed_err <= max_err < 2 * 2.0**-16
    assert float_err <= 2e-5 * cal.gravity  # float32 of counts near 33000 less the offset
