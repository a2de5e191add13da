"""`accelcal devices` guesses, and the device benchmark's table (a short run; the numbers are its output)."""

from types import SimpleNamespace

import pytest

from devices.discovery import guess_hid, list_devices, list_hid_devices, list_serial_ports
from tests.fakes.hid import FakeHid


def port(device, vid=None, pid=None, desc="n/a", manu=None, sn=None, product=None):
    return SimpleNamespace(device=device, vid=vid, pid=pid, description=desc, manufacturer=manu,
                           serial_number=sn, product=product)


def test_serial_ports_list_ids_serial_numbers_and_a_board_guess():
    ports = [port("/dev/ttyS0"), port("/dev/ttyACM0", 0x2341, 0x0043, "Arduino Uno", "Arduino", "7523"),
             port("/dev/ttyUSB0", 0x1A86, 0x7523, "USB Serial")]
    found = {d.path: d for d in list_serial_ports(lambda: ports)}
    assert found["/dev/ttyACM0"].guess == "likely" and found["/dev/ttyACM0"].ids == "2341:0043"
    assert found["/dev/ttyACM0"].serial_number == "7523" and found["/dev/ttyACM0"].url == "serial:///dev/ttyACM0"
    assert found["/dev/ttyUSB0"].guess == "possible" and "CH340" in found["/dev/ttyUSB0"].reason
    assert found["/dev/ttyS0"].guess == "unlikely"


def test_hid_sensors_are_likely_and_keyboards_unlikely():
    assert guess_hid({"usage_page": 0x20, "usage": 0x73})[0] == "likely"
    assert guess_hid({"usage_page": 0x01, "usage": 0x06})[0] == "unlikely"
    assert guess_hid({"usage_page": 0x01, "usage": 0x05})[0] == "possible"


def test_hid_devices_come_with_a_url_that_opens_them():
    fake = FakeHid()
    fake.add(0x1209, 0xA5CA, serial_number="SN9", product_string="IMU board")
    (d,) = list_hid_devices(fake)
    assert d.url == "hid://1209:a5ca/SN9" and d.guess == "likely"


def test_likely_boards_are_listed_first():
    ports = [port("/dev/ttyS0"), port("/dev/ttyACM0", 0x2341, 0x43, "Arduino")]
    found = list_devices(FakeHid(), lambda: ports)
    assert [d.path for d in found] == ["/dev/ttyACM0", "/dev/ttyS0"]


def test_the_devices_command_prints_a_table(capsys):
    from app.cli.commands import main

    assert main(["devices", "--all"]) == 0
    assert "kind" in capsys.readouterr().out


@pytest.mark.slow
def test_the_benchmark_prints_its_table(capsys):
    from app.bench.devices import main

    code = main(["--samples", "20000", "--duration", "1", "--wire", "binary"])
    out = capsys.readouterr().out
    assert "parse csv" in out and "parse binary" in out and "e2e pty" in out
    assert code in (0, 1)  # 1 only when a throughput target or zero drops was missed on this machine
    row = [ln for ln in out.splitlines() if ln.startswith("binary ")][0].split()
    # the drop count is the benchmark's to judge (its exit status), not a timed test's: a loaded
    # machine can lag a 1 s run; that nothing is lost over a pty is test_devices_tty_end_to_end's
    assert row[5].isdigit() and int(row[3]) > 0
