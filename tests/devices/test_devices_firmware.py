"""The example firmware's portable C encoder, compiled with the system C compiler, speaks our format."""

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from devices.parsers import BinaryParser

FIRMWARE = Path(__file__).resolve().parents[2] / "devices" / "firmware"
CC = shutil.which("gcc") or shutil.which("cc")


@pytest.fixture(scope="module")
def encoder(tmp_path_factory) -> Path:
    if CC is None:
        pytest.skip("no C compiler")
    exe = tmp_path_factory.mktemp("fw") / "encode_demo"
    subprocess.run([CC, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic",
                    f"-I{FIRMWARE / 'mpu6050_stream'}", str(FIRMWARE / "encode_demo.c"),
                    str(FIRMWARE / "mpu6050_stream" / "accelcal_frame.c"), "-o", str(exe)],
                   check=True, capture_output=True, text=True)
    return exe


def test_frames_from_the_c_encoder_decode_to_the_same_samples(encoder):
    rng = np.random.default_rng(2)
    n = 400
    acc = rng.integers(-32768, 32768, (n, 3))
    temp = rng.integers(-4000, 8500, n)
    ts = rng.integers(0, 2**32, n)
    ts.sort()
    kinds = rng.integers(0, 4, n)  # every combination of temperature and timestamp
    lines = []
    for i in range(n):
        t_s = str(temp[i]) if kinds[i] & 1 else "-"
        ts_s = str(ts[i]) if kinds[i] & 2 else "-"
        lines.append(f"{acc[i, 0]} {acc[i, 1]} {acc[i, 2]} {t_s} {ts_s}")
    out = subprocess.run([str(encoder)], input=("\n".join(lines) + "\n").encode(), capture_output=True, check=True).stdout
    p = BinaryParser()
    got = p.feed(out)
    assert p.rejects.total == 0
    np.testing.assert_array_equal(got.acc, acc)
    has_t = (kinds & 1).astype(bool)
    np.testing.assert_allclose(got.temp[has_t], temp[has_t] * 0.01)
    assert np.isnan(got.temp[~has_t]).all()


def test_the_c_encoder_matches_the_python_encoder_byte_for_byte(encoder):
    from devices.parsers import encode_frame

    out = subprocess.run([str(encoder)], input=b"-1 2 16384 2550 123456\n5 6 7 - -\n", capture_output=True,
                         check=True).stdout
    assert out == encode_frame([-1, 2, 16384], 25.5, 123456) + encode_frame([5, 6, 7])


def test_the_arduino_sketch_uses_the_same_encoder_and_both_formats():
    sketch = (FIRMWARE / "mpu6050_stream" / "mpu6050_stream.ino").read_text()
    assert '#include "accelcal_frame.h"' in sketch
    assert "accelcal_encode_frame(" in sketch and "us,ax,ay,az,temp" in sketch


SKETCH = (FIRMWARE / "mpu6050_stream" / "mpu6050_stream.ino").read_text()


def _sketch_baud() -> int:
    import re

    return int(re.search(r"static const uint32_t BAUD = (\d+);", SKETCH).group(1))


def _avr_baud(f_cpu: int, baud: int) -> float:
    """The rate the Arduino AVR core really makes (HardwareSerial::begin: U2X on, UBRR rounded down)."""
    setting = (f_cpu // 4 // baud - 1) // 2
    return f_cpu / (8 * (setting + 1))


def test_the_sketch_baud_rate_is_made_exactly_by_a_16_mhz_avr():
    baud = _sketch_baud()
    assert abs(_avr_baud(16_000_000, baud) / baud - 1) < 0.005
    assert abs(_avr_baud(16_000_000, 230400) / 230400 - 1) > 0.03  # the old rate: 3.5 % off


def test_the_sketch_and_its_readme_tell_the_host_the_same_baud_rate():
    baud = _sketch_baud()
    readme = (FIRMWARE / "README.md").read_text()
    url = f"serial:///dev/ttyACM0?baud={baud}"
    assert url in SKETCH and url in readme
    from devices.urls import parse_url

    assert parse_url(url).options["baud"] == baud


def test_the_sketch_reads_each_i2c_byte_in_its_own_statement():
    import re

    code = re.sub(r"//.*|/\*.*?\*/", "", SKETCH, flags=re.S)
    for statement in code.split(";"):
        assert statement.count("Wire.read()") <= 1, statement.strip()
