"""The example sketch and the C header built for real targets, and the header run on a simulated AVR.

Needs Debian's gcc-avr, avr-libc, arduino-core-avr, gcc-arm-none-eabi, libnewlib-arm-none-eabi and
libsimavr-dev (installed by .ci/run); each test skips, naming the missing package, where one is absent.
"""

from __future__ import annotations

import numpy as np
import pytest

from calib_engine.exporters.c_header import FixedPoint, Int16Path
from devices.board import firmware_build as fb
from tests.accelcal_apply import accelcal_apply
from tests.export_fixtures import make_calibration


def _needs(*what: str):
    absent = fb.missing(*what)
    return pytest.mark.skipif(bool(absent), reason="not installed: " + ", ".join(absent))


@_needs("avr", "arduino")
def test_the_sketch_builds_for_an_atmega328p_with_werror_on_our_files_and_fits_an_uno(tmp_path, capsys):
    elf, size = fb.build_sketch(tmp_path / "sketch")
    with capsys.disabled():  # the size goes into the test log (avr-size), not only into an assertion
        print(f" [mpu6050_stream for ATmega328P: flash {size.flash} of {fb.UNO_FLASH} bytes, "
              f"RAM {size.ram} of {fb.UNO_RAM} bytes] ", end="")
    assert elf.stat().st_size > 0
    assert 0 < size.flash <= fb.UNO_FLASH and 0 < size.ram <= fb.UNO_RAM * 3 // 4  # room left for the stack


@_needs("avr")
def test_the_int16_path_keeps_its_tables_in_flash_on_avr(tmp_path):
    cal = make_calibration("counts")
    elf, size = fb.build_header_check(cal, fb.int16_readings(9, 11), tmp_path, only="i16")
    flash_syms = fb.avr_symbols(elf)
    assert {"cal_i16_h", "cal_i16_l", "cal_i16_ch"} <= flash_syms["flash"]
    assert not {s for s in flash_syms["ram"] if s.startswith("cal_")}
    assert size.ram == 0  # nothing of the header (nor of the program) in .data or .bss


@_needs("arm")
@pytest.mark.parametrize("units", ["counts", "g", "m/s^2"])
def test_the_header_compiles_for_cortex_m4f_with_double_promotion_and_conversion_as_errors(tmp_path, units):
    header = fb.header_for(make_calibration(units))
    i16 = "cal_apply_i16(r16, q);" if units == "counts" else "(void)r16;"
    body = f"""void use(const float r[3], float o[3], const int16_t r16[3], const int32_t r32[3], int32_t q[3])
{{
    cal_apply(r, o);
    cal_apply_q(r32, q);
    {i16}
}}"""
    obj = fb.arm_compile_header(header, tmp_path, body)
    assert fb.arm_undefined_symbols(obj) == set()  # all in FPU instructions: no double or soft-float helper


@pytest.fixture(scope="module")
def avr_run(tmp_path_factory):
    absent = fb.missing("avr", "simavr")
    if absent:
        pytest.skip("not installed: " + ", ".join(absent))
    cal = make_calibration("counts")
    raw = fb.int16_readings(160, 11)
    work = tmp_path_factory.mktemp("simavr")
    return cal, raw, fb.run_header_on_avr(cal, raw, work), accelcal_apply(cal, raw, work / "cli")


def test_the_float_path_on_a_simulated_atmega328p_matches_accelcal_apply_to_float_precision(avr_run):
    _, _, run, expected = avr_run
    # single precision: a few ulp of the largest term (|M raw| <= 2 g at the rails)
    assert np.abs(run.float_out - expected).max() <= 2e-6


def test_the_int16_path_on_a_simulated_atmega328p_is_its_model_bit_for_bit_and_within_its_bound(avr_run):
    cal, raw, run, expected = avr_run
    path = Int16Path(cal)
    np.testing.assert_array_equal(run.i16_out, path.apply(raw))
    assert np.abs(run.i16_out / 2.0**16 - expected).max() <= path.max_error


def test_the_64_bit_fixed_point_path_on_a_simulated_atmega328p_is_its_model_bit_for_bit(avr_run):
    cal, raw, run, expected = avr_run
    fx = FixedPoint(cal)
    np.testing.assert_array_equal(run.q_out, fx.apply(raw))
    assert np.abs(run.q_out / 2.0**16 - expected).max() <= fx.max_error


def test_every_apply_call_was_timed_on_the_simulated_cycle_counter(avr_run):
    _, raw, run, _ = avr_run
    for cycles in (run.cycles_float, run.cycles_i16, run.cycles_q, run.cycles_call):
        assert len(cycles) == len(raw) and min(cycles) > 0


@_needs("avr", "simavr")
def test_the_firmware_benchmark_prints_cycles_flash_and_ram_per_apply_path(capsys):
    from app.bench.firmware import main

    assert main(["--samples", "16", "--no-sketch"]) == 0
    out = capsys.readouterr().out
    rows = {ln.split(" (")[0]: ln.split() for ln in out.splitlines() if ln.startswith("bench_apply")}
    assert set(rows) == {"bench_apply", "bench_apply_i16", "bench_apply_q"}
    assert all(int(r[-9]) > 0 for r in rows.values())  # net cycles of every path


def test_a_missing_toolchain_is_named_by_its_debian_package(monkeypatch, tmp_path):
    monkeypatch.setattr(fb.shutil, "which", lambda name: None)
    monkeypatch.setattr(fb, "ARDUINO_AVR", tmp_path / "no-core")
    monkeypatch.setattr(fb, "SIMAVR_INCLUDE", tmp_path / "no-simavr")
    absent = " ".join(fb.missing("avr", "arduino", "arm", "simavr"))
    for package in ("gcc-avr", "avr-libc", "arduino-core-avr", "gcc-arm-none-eabi", "libnewlib-arm-none-eabi", "libsimavr-dev"):
        assert package in absent
