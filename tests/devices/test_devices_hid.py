"""HID: the layout decoder on whole reports, the transport against a fake hidapi, and the real module."""

import struct

import numpy as np
import pytest

from devices.parsers import HidLayout, HidReportParser
from devices.stream import SampleStream
from tests.fakes.hid import FakeHid
from devices.transports import HidTransport


def accelcal_report(acc, temp_c=25.0, ts=0):
    """64-byte input report as hidapi returns it: report id 1, then the frame payload, zero padded."""
    return HidLayout().encode(acc, temp_c, ts, length=64)


def ds4_report(acc, gyro=(0, 0, 0)):
    """A DualShock 4 USB input report (id 1, sticks, buttons, ..., gyro at 13, accel at 19), 64 bytes."""
    r = bytearray(64)
    r[0] = 0x01
    r[1:5] = bytes([0x80, 0x80, 0x80, 0x80])  # sticks centred
    r[5] = 0x08  # d-pad released
    struct.pack_into("<hhh", r, 13, *gyro)
    struct.pack_into("<hhh", r, 19, *acc)
    return bytes(r)


def test_the_default_layout_reads_report_id_axes_temperature_and_timestamp():
    p = HidReportParser()
    got = p.feed(accelcal_report([100, -200, 16384], 24.5, 123456))
    np.testing.assert_array_equal(got.acc, [[100, -200, 16384]])
    assert got.temp[0] == pytest.approx(24.5)
    assert got.device_t[0] == pytest.approx(0.123456)
    assert p.units == "counts"


def test_a_layout_string_describes_another_vendors_report():
    lay = HidLayout.parse("id:3,ax:2,ay:4,az:6,be")
    report = bytes([3, 0]) + struct.pack(">hhh", 1, 2, 3)
    got = HidReportParser(lay).feed(report)
    np.testing.assert_array_equal(got.acc, [[1, 2, 3]])


def test_the_ds4_preset_reads_the_accelerometer_not_the_gyro():
    got = HidReportParser("ds4", lsb_per_g=8192).feed(ds4_report((234, 8040, 1294), gyro=(-16, -7, -18)))
    np.testing.assert_array_equal(got.acc, [[234, 8040, 1294]])


def test_several_samples_per_report():
    lay = HidLayout.parse("id:none,ax:0,ay:2,az:4,count:2,stride:6")
    report = struct.pack("<hhhhhh", 1, 2, 3, 4, 5, 6)
    np.testing.assert_array_equal(HidReportParser(lay).feed(report).acc, [[1, 2, 3], [4, 5, 6]])


def test_wrong_report_ids_and_short_reports_are_counted_and_skipped():
    p = HidReportParser()
    assert len(p.feed(bytes([2]) + bytes(12))) == 0
    assert len(p.feed(bytes([1, 0, 0]))) == 0
    assert p.rejects["wrong report id"] == 1 and p.rejects["report too short"] == 1


@pytest.mark.parametrize("bad", ["ax", "ax:one", "colour:3", "count:2,ax:1,ay:3,az:5"])
def test_a_bad_layout_string_names_the_token(bad):
    with pytest.raises(ValueError):
        HidLayout.parse(bad)


def fake_board(n=50):
    fake = FakeHid()
    dev = fake.add(0x1209, 0xA5CA, serial_number="SN1")
    acc = np.column_stack([np.arange(n), -np.arange(n), np.full(n, 16384)])
    fake.load(dev, [accelcal_report(a, 25.0, 1000 * i) for i, a in enumerate(acc)])
    return fake, dev, acc


def test_the_transport_reads_reports_with_a_positive_timeout_and_writes_output_reports():
    fake, dev, _ = fake_board(2)
    tr = HidTransport(0x1209, 0xA5CA, "SN1", hid_module=fake)
    tr.open()
    assert len(tr.read(0.05)) == 64
    assert tr.write(b"\x00\x01") == 2
    tr.read(0.05)
    assert tr.read(0.01) == b""  # nothing left: the timeout returns empty
    tr.close()
    assert dev.writes == [b"\x00\x01"]
    assert all(ms > 0 for ms in dev.timeouts)


def test_an_hid_url_streams_every_report_through_the_fake():
    fake, dev, acc = fake_board(50)
    with SampleStream("hid://1209:a5ca/SN1", hid_module=fake) as s:
        sub = s.subscribe()
        got = []
        for _ in range(100):
            b = sub.pull(timeout=0.05)
            got.extend(b.acc.tolist())
            if len(got) >= 50:
                break
    np.testing.assert_array_equal(got, acc)
    np.testing.assert_allclose(np.diff(s.latest(50).t), 1e-3)


def test_a_missing_hid_device_is_a_clear_error():
    from devices.errors import DeviceError

    with pytest.raises(DeviceError, match="not connected"):
        HidTransport(0x1234, 0x5678, hid_module=FakeHid()).open()


def test_an_unplugged_hid_device_is_reported_and_comes_back():
    fake, dev, acc = fake_board(5)
    s = SampleStream("hid://1209:a5ca", hid_module=fake, reconnect_interval=0.02).start()
    sub = s.subscribe()
    import time

    deadline = time.monotonic() + 3
    while sub.pending() < 5 and time.monotonic() < deadline:
        time.sleep(0.01)
    dev.unplugged = True
    while s.stats().disconnects == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    dev.unplugged = False
    fake.load(dev, [accelcal_report([7, 7, 7], 25.0, 99000)])
    while s.stats().reconnects == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    while sub.pending() < 6 and time.monotonic() < deadline:
        time.sleep(0.01)
    s.stop()
    kinds = [e.kind for e in s.poll_events()]
    assert "disconnected" in kinds and kinds.count("connected") == 2
    assert len(sub.pull()) == 6


def test_the_real_hid_module_imports_and_enumerates():
    import hid

    from devices.discovery import list_hid_devices

    assert isinstance(hid.enumerate(), list)
    assert isinstance(list_hid_devices(), list)
