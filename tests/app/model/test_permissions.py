"""app.model.permissions: a refused serial port or hidraw node gets exact Linux advice, not a bare errno."""

from __future__ import annotations

import errno
import os
import re
import stat
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from app.model import permissions
from app.model.permissions import (
    NodeFacts,
    advice_for,
    explain_permission_error,
    inspect_node,
    usb_ids_from_sysfs,
)

PROJECT = Path(__file__).resolve().parents[3]
RULES = PROJECT / "packaging" / "udev" / permissions.RULES_NAME

EACCES = PermissionError(errno.EACCES, "Permission denied")

SERIAL = NodeFacts(
    path="/dev/ttyUSB0", node="/dev/ttyUSB0", exists=True, kind="serial",
    mode=stat.S_IFCHR | 0o660, group="dialout", user="alice",
    user_groups_db=frozenset({"alice"}), user_groups_now=frozenset({"alice"}),
    existing_groups=frozenset({"dialout", "plugdev"}),
    usb_vid="1a86", usb_pid="7523", usb_product=None, rules_file=None, platform="linux",
)
HIDRAW = replace(SERIAL, path="/dev/hidraw3", node="/dev/hidraw3", kind="hidraw",
                 mode=stat.S_IFCHR | 0o600, group="root", usb_vid="16c0", usb_pid="0486")


def test_serial_user_outside_dialout_is_told_to_join_it_with_the_exact_command():
    text = advice_for(SERIAL, EACCES)
    assert "sudo usermod -aG dialout alice" in text
    assert "log out and log in again" in text
    assert "WCH CH340/CH341 USB serial, USB 1a86:7523" in text
    assert "crw-rw----" in text


def test_serial_advice_also_offers_the_udev_rule_with_reload_commands():
    text = advice_for(SERIAL, EACCES)
    assert "/etc/udev/rules.d/70-accelcal.rules" in text
    assert "sudo udevadm control --reload-rules" in text
    assert "sudo udevadm trigger" in text
    assert "unplug the board" in text


def test_without_a_shipped_rules_file_the_rule_for_this_exact_device_is_given():
    text = advice_for(SERIAL, EACCES)
    assert ('echo \'SUBSYSTEM=="tty", ATTRS{idVendor}=="1a86", ATTRS{idProduct}=="7523", '
            'MODE="0660", TAG+="uaccess"\' | sudo tee -a /etc/udev/rules.d/70-accelcal.rules') in text


def test_with_a_shipped_rules_file_its_path_is_installed():
    text = advice_for(replace(SERIAL, rules_file="/opt/accelcal/udev/70-accelcal.rules"), EACCES)
    assert "sudo install -m 0644 /opt/accelcal/udev/70-accelcal.rules /etc/udev/rules.d/70-accelcal.rules" in text
    assert "sudo tee" not in text


def test_arch_linux_serial_group_uucp_is_detected_from_the_node():
    facts = replace(SERIAL, group="uucp", existing_groups=frozenset({"uucp"}))
    text = advice_for(facts, EACCES)
    assert "sudo usermod -aG uucp alice" in text
    assert "dialout" not in text


def test_user_added_to_the_group_but_not_yet_logged_in_again_is_told_to_log_in_again():
    facts = replace(SERIAL, user_groups_db=frozenset({"alice", "dialout"}))
    text = advice_for(facts, EACCES)
    assert "log out and log in again" in text
    assert "newgrp dialout" in text
    assert "usermod" not in text


def test_root_only_hidraw_node_needs_the_udev_rule_with_plugdev_and_uaccess():
    text = advice_for(HIDRAW, EACCES)
    assert "crw-------" in text
    assert "/etc/udev/rules.d/70-accelcal.rules" in text
    assert ('KERNEL=="hidraw*", SUBSYSTEM=="hidraw", ATTRS{idVendor}=="16c0", ATTRS{idProduct}=="0486", '
            'MODE="0660", GROUP="plugdev", TAG+="uaccess"') in text
    assert "sudo usermod -aG plugdev alice" in text  # for ssh users
    assert "dialout" not in text


def test_hidapi_open_failed_without_errno_on_an_accessible_node_is_not_called_a_permission_problem(tmp_path):
    node = tmp_path / "hidraw0"
    node.write_bytes(b"")
    facts = replace(HIDRAW, path=str(node), node=str(node))
    assert advice_for(facts, OSError("open failed")) == f"Cannot open {node} [Teensy (PJRC / Van Ooijen), USB 16c0:0486]: open failed."


def test_installed_rule_that_did_not_apply_asks_for_this_devices_line():
    text = advice_for(replace(HIDRAW, rules_installed=True), EACCES)
    assert "is installed but did not apply" in text
    assert 'ATTRS{idVendor}=="16c0"' in text


def test_missing_node_says_it_is_unplugged_and_how_to_list_devices():
    facts = replace(SERIAL, exists=False, mode=None, group=None, usb_vid=None, usb_pid=None)
    text = advice_for(facts, FileNotFoundError(errno.ENOENT, "No such file or directory"))
    assert "does not exist" in text
    assert "accelcal devices" in text


def test_busy_port_names_brltty_modemmanager_and_fuser():
    text = advice_for(SERIAL, OSError(errno.EBUSY, "Device or resource busy"))
    assert "sudo fuser -v /dev/ttyUSB0" in text
    assert "brltty" in text and "ModemManager" in text


def test_macos_and_windows_get_their_own_advice():
    assert "/dev/cu.*" in advice_for(replace(SERIAL, platform="darwin"), EACCES)
    assert "another program holds it" in advice_for(replace(SERIAL, platform="win32"), EACCES)


def test_usb_ids_are_read_from_the_first_sysfs_ancestor_with_idvendor(tmp_path):
    usb = tmp_path / "devices" / "pci0000:00" / "usb1" / "1-2"
    tty = usb / "1-2:1.0" / "ttyUSB0"
    tty.mkdir(parents=True)
    (usb / "idVendor").write_text("1A86\n")
    (usb / "idProduct").write_text("7523\n")
    (usb / "product").write_text("USB Serial\n")
    link = tmp_path / "class" / "tty" / "ttyUSB0"
    link.mkdir(parents=True)
    (link / "device").symlink_to(tty)
    assert usb_ids_from_sysfs("/dev/ttyUSB0", sysfs=str(tmp_path)) == ("1a86", "7523", "USB Serial")
    assert usb_ids_from_sysfs("/dev/ttyUSB1", sysfs=str(tmp_path)) == (None, None, None)


def test_inspect_node_reads_group_and_mode_from_the_node_through_symlinks(tmp_path):
    node = tmp_path / "ttyUSB7"
    node.write_bytes(b"")
    node.chmod(0o640)
    link = tmp_path / "by-id"
    link.symlink_to(node)
    facts = inspect_node(str(link), sysfs=str(tmp_path / "nosys"))
    assert facts.node == str(node)
    assert facts.kind == "serial"
    assert stat.S_IMODE(facts.mode) == 0o640
    assert facts.group == __import__("grp").getgrgid(os.stat(node).st_gid).gr_name


def test_explain_permission_error_accepts_hidapis_bytes_paths_and_never_raises():
    text = explain_permission_error(b"/dev/hidraw-does-not-exist", OSError("open failed"))  # type: ignore[arg-type]
    assert text.startswith("Cannot open /dev/hidraw-does-not-exist")


@pytest.mark.skipif(os.geteuid() != 0 or not sys.platform.startswith("linux"),
                    reason="needs root to make a dialout-owned node and drop to another user")
def test_a_real_refused_open_as_an_unprivileged_user_gets_the_dialout_advice(tmp_path):
    import grp
    node = tmp_path / "ttyUSB9"
    node.write_bytes(b"")
    os.chown(node, 0, grp.getgrnam("dialout").gr_gid)
    node.chmod(0o660)
    tmp_path.chmod(0o755)
    child = (
        "import os, sys\n"
        "from app.model.permissions import explain_permission_error\n"  # before dropping: the stdlib may be root-only
        "os.setgroups([]); os.setgid(65534); os.setuid(65534)\n"
        "try:\n    open(sys.argv[1], 'r+b')\nexcept OSError as e:\n    print(explain_permission_error(sys.argv[1], e))\n"
    )
    out = subprocess.run([sys.executable, "-c", child, str(node)], cwd=PROJECT, capture_output=True,
                         text=True, timeout=30, env={**os.environ, "PYTHONPATH": str(PROJECT)})
    assert out.returncode == 0, out.stderr
    assert "Permission denied" in out.stdout
    assert re.search(r"sudo usermod -aG dialout \S+", out.stdout), out.stdout


def test_shipped_udev_rules_cover_exactly_the_vendors_the_advice_knows():
    text = RULES.read_text()
    tty, hid = text.split('LABEL="accelcal_hidraw"')
    vendors = set(permissions.USB_VENDORS)
    assert set(re.findall(r'ATTRS\{idVendor\}=="([0-9a-f]{4})"', tty)) == vendors
    assert set(re.findall(r'ATTRS\{idVendor\}=="([0-9a-f]{4})"', hid)) == vendors
    assert all('TAG+="uaccess"' in line for line in text.splitlines() if "idVendor" in line)
    assert all('GROUP="plugdev"' in line for line in hid.splitlines() if "idVendor" in line)


def test_rules_file_sorts_between_udev_defaults_and_seat_late_so_uaccess_applies():
    assert "50-udev-default.rules" < permissions.RULES_NAME < "73-seat-late.rules"
    assert RULES.is_file()


def test_source_tree_finds_its_own_rules_file():
    assert permissions.find_rules_file() == str(RULES)


def test_serial_node_without_group_write_needs_the_rule_not_just_the_group():
    text = advice_for(replace(SERIAL, mode=stat.S_IFCHR | 0o600), EACCES)
    assert text.index("Fix: install AccelCal's udev rule") < text.index("sudo usermod -aG dialout alice")
    assert 'SUBSYSTEM=="tty", ATTRS{idVendor}=="1a86"' in text


def test_process_already_holding_the_group_is_told_a_sandbox_blocks_it():
    facts = replace(SERIAL, user_groups_db=frozenset({"dialout"}), user_groups_now=frozenset({"dialout"}))
    text = advice_for(facts, EACCES)
    assert "sandbox" in text and "docker run --device /dev/ttyUSB0" in text
    assert "usermod" not in text


def test_frozen_bundle_points_at_the_rules_file_it_ships(tmp_path, monkeypatch):
    shipped = tmp_path / "udev" / permissions.RULES_NAME
    shipped.parent.mkdir()
    shipped.write_text(RULES.read_text())
    monkeypatch.setattr(sys, "_MEIPASS", str(tmp_path), raising=False)
    assert permissions.find_rules_file() == str(shipped)


def test_device_error_text_gives_the_fix_for_a_permission_error(tmp_path):
    from app.model.permissions import device_error_text
    from devices.errors import DeviceError

    node = tmp_path / "ttyUSB0"
    node.write_text("")
    node.chmod(0o600)
    err = DeviceError("permission denied", advice="join the group")
    err.kind, err.path, err.os_error = "permission", str(node), OSError(13, "Permission denied")
    assert device_error_text(err) != str(err)
    assert str(node) in device_error_text(err)


def test_device_error_text_keeps_other_messages():
    from app.model.permissions import device_error_text
    from devices.errors import DeviceError

    err = DeviceError("serial port /dev/ttyX does not exist", advice="check the cable")
    err.kind, err.path = "missing", "/dev/ttyX"
    assert device_error_text(err) == str(err)
