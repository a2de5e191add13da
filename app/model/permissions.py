"""Turn "permission denied" on a serial port or hidraw node into exact advice (Qt-free).

A technician plugging a board in for the first time on Linux usually cannot open it: serial
nodes (``/dev/ttyUSB0``, ``/dev/ttyACM0``) belong to the ``dialout`` group (``uucp`` on Arch)
and hidraw nodes to ``root`` only. pyserial then says "[Errno 13] Permission denied" and
hidapi says "open failed", neither of which tells them what to do. This module looks at the
node itself (its group and mode via :func:`os.stat`, the USB vendor/product from sysfs, the
user's groups from the group database and from this process) and says which of the fixes
applies: join the group, log in again, or install AccelCal's udev rule, with the commands.

Public entry point (the device layer calls it when opening a port fails)::

    explain_permission_error(path: str, exc: OSError) -> str

It never raises: whatever it cannot find out it leaves out of the advice. The facts and the
advice are separate (:func:`inspect_node` and :func:`advice_for`) so the advice can be tested
for every situation without real device nodes.
"""

from __future__ import annotations

import errno as _errno
import grp
import os
import pwd
import stat
import sys
from dataclasses import dataclass
from pathlib import Path

RULES_NAME = "70-accelcal.rules"
"""Installed name of the udev rules. It must sort after ``50-udev-default.rules`` (which sets
the distribution's group and mode) and before ``73-seat-late.rules`` (which turns the
``uaccess`` tag into an ACL for the logged-in user): a ``99-`` name would silently lose
``uaccess``."""

RULES_DIR = "/etc/udev/rules.d"

USB_VENDORS: dict[str, str] = {
    "0403": "FTDI USB serial",
    "10c4": "Silicon Labs CP210x USB serial",
    "1a86": "WCH CH340/CH341 USB serial",
    "067b": "Prolific PL2303 USB serial",
    "2341": "Arduino",
    "2a03": "Arduino (arduino.org)",
    "1b4f": "SparkFun",
    "239a": "Adafruit",
    "16c0": "Teensy (PJRC / Van Ooijen)",
    "303a": "Espressif ESP32",
    "2e8a": "Raspberry Pi RP2040",
    "0483": "STMicroelectronics (STM32 / ST-LINK VCP)",
    "1915": "Nordic Semiconductor nRF",
    "1366": "SEGGER J-Link VCP",
}
"""USB vendor ids the udev rules cover (lower-case hex), with a name to show the user."""

SERIAL_GROUPS = ("dialout", "uucp")  # Debian/Ubuntu/Fedora, then Arch
HID_GROUP = "plugdev"


@dataclass(frozen=True)
class NodeFacts:
    """What we could find out about a device node; ``None`` where unknown."""

    path: str
    node: str  # symlinks (e.g. /dev/serial/by-id/...) resolved
    exists: bool
    kind: str  # "serial", "hidraw" or "other"
    mode: int | None = None
    group: str | None = None  # the node's group name
    user: str | None = None
    user_groups_db: frozenset[str] = frozenset()  # as /etc/group says (needs a new login)
    user_groups_now: frozenset[str] = frozenset()  # what this process actually holds
    existing_groups: frozenset[str] = frozenset()  # which of dialout/uucp/plugdev exist here
    usb_vid: str | None = None
    usb_pid: str | None = None
    usb_product: str | None = None
    rules_file: str | None = None  # our rules file, if this install ships one
    rules_installed: bool = False
    platform: str = "linux"


def node_kind(node: str) -> str:
    """``"hidraw"`` for /dev/hidrawN, ``"serial"`` for tty nodes, else ``"other"``."""
    name = os.path.basename(node)
    if name.startswith("hidraw"):
        return "hidraw"
    if name.startswith(("tty", "rfcomm", "cu.")):
        return "serial"
    return "other"


def _read(path: Path) -> str | None:
    try:
        return path.read_text(encoding="ascii", errors="replace").strip()
    except OSError:
        return None


def usb_ids_from_sysfs(node: str, sysfs: str = "/sys") -> tuple[str | None, str | None, str | None]:
    """(vid, pid, product) of the USB device behind ``/dev/<name>``, walking up sysfs.

    ``/sys/class/tty/ttyUSB0/device`` (or ``/sys/class/hidraw/hidraw0/device``) points into
    the USB tree; the first ancestor with ``idVendor`` is the USB device.
    """
    name = os.path.basename(node)
    kind = node_kind(node)
    cls = "hidraw" if kind == "hidraw" else "tty"
    dev = Path(sysfs) / "class" / cls / name / "device"
    try:
        here = dev.resolve(strict=True)
    except (OSError, RuntimeError):
        return None, None, None
    root = Path(sysfs).resolve()
    while here != root and here != here.parent:
        vid = _read(here / "idVendor")
        if vid:
            return vid.lower(), (_read(here / "idProduct") or "").lower() or None, _read(here / "product")
        here = here.parent
    return None, None, None


def find_rules_file() -> str | None:
    """Path of the udev rules this install ships: the frozen bundle, the source tree, or a
    system-wide share directory; ``None`` for a plain wheel install."""
    candidates: list[Path] = []
    bundle = getattr(sys, "_MEIPASS", None)
    if bundle:
        candidates.append(Path(bundle) / "udev" / RULES_NAME)
    candidates.append(Path(__file__).resolve().parents[2] / "packaging" / "udev" / RULES_NAME)
    candidates += [Path(p) / "accelcal" / "udev" / RULES_NAME for p in ("/usr/local/share", "/usr/share")]
    for c in candidates:
        if c.is_file():
            return str(c)
    return None


def _user_groups(user: str | None) -> frozenset[str]:
    if not user:
        return frozenset()
    try:
        gid = pwd.getpwnam(user).pw_gid
        return frozenset(_group_name(g) or str(g) for g in os.getgrouplist(user, gid))
    except (KeyError, OSError):
        return frozenset()


def _group_name(gid: int) -> str | None:
    try:
        return grp.getgrgid(gid).gr_name
    except KeyError:
        return None


def _current_user() -> str | None:
    try:
        return pwd.getpwuid(os.getuid()).pw_name
    except KeyError:
        return os.environ.get("USER")


def inspect_node(path: str | bytes, sysfs: str = "/sys") -> NodeFacts:
    """Gather the facts about ``path`` (a device node or a symlink to one) and this user."""
    if isinstance(path, bytes):  # hidapi's hidraw backend gives b"/dev/hidraw3"
        path = path.decode("utf-8", "replace")
    node = os.path.realpath(path)
    kind = node_kind(node)
    user = _current_user()
    groups_now = frozenset(n for n in (_group_name(g) for g in os.getgroups()) if n)
    existing = frozenset(g for g in (*SERIAL_GROUPS, HID_GROUP) if _group_exists(g))
    mode = group = None
    exists = False
    try:
        st = os.stat(node)
        exists = True
        mode = st.st_mode
        group = _group_name(st.st_gid) or str(st.st_gid)
    except OSError:
        pass
    vid, pid, product = usb_ids_from_sysfs(node, sysfs) if exists else (None, None, None)
    return NodeFacts(
        path=path, node=node, exists=exists, kind=kind, mode=mode, group=group, user=user,
        user_groups_db=_user_groups(user), user_groups_now=groups_now, existing_groups=existing,
        usb_vid=vid, usb_pid=pid, usb_product=product, rules_file=find_rules_file(),
        rules_installed=os.path.isfile(os.path.join(RULES_DIR, RULES_NAME)),
        platform=sys.platform,
    )


def _group_exists(name: str) -> bool:
    try:
        grp.getgrnam(name)
        return True
    except KeyError:
        return False


def is_permission_problem(facts: NodeFacts, exc: OSError) -> bool:
    """EACCES/EPERM, or an errno-less failure (hidapi's "open failed") on a node this
    process may not read and write."""
    if exc.errno in (_errno.EACCES, _errno.EPERM):
        return True
    if exc.errno is None and facts.exists:
        return not os.access(facts.node, os.R_OK | os.W_OK)
    return False


def rule_line(facts: NodeFacts) -> str:
    """A udev rule for exactly this device (by USB vendor/product when known)."""
    ids = ""
    if facts.usb_vid:
        ids = f'ATTRS{{idVendor}}=="{facts.usb_vid}", '
        if facts.usb_pid:
            ids += f'ATTRS{{idProduct}}=="{facts.usb_pid}", '
    if facts.kind == "hidraw":
        return f'KERNEL=="hidraw*", SUBSYSTEM=="hidraw", {ids}MODE="0660", GROUP="{HID_GROUP}", TAG+="uaccess"'
    return f'SUBSYSTEM=="tty", {ids}MODE="0660", TAG+="uaccess"'


def _describe(facts: NodeFacts) -> str:
    what = facts.path if facts.node == facts.path else f"{facts.path} (-> {facts.node})"
    if facts.usb_vid:
        name = facts.usb_product or USB_VENDORS.get(facts.usb_vid, "USB device")
        what += f" [{name}, USB {facts.usb_vid}:{facts.usb_pid or '????'}]"
    return what


def _udev_steps(facts: NodeFacts) -> list[str]:
    target = f"{RULES_DIR}/{RULES_NAME}"
    if facts.rules_file:
        install = [f"    sudo install -m 0644 {facts.rules_file} {target}"]
    else:
        install = [f"    echo '{rule_line(facts)}' | sudo tee -a {target}"]
    return install + [
        "    sudo udevadm control --reload-rules",
        "    sudo udevadm trigger",
        "  then unplug the board and plug it in again.",
    ]


def _preferred_serial_group(facts: NodeFacts) -> str:
    for g in SERIAL_GROUPS:
        if g in facts.existing_groups:
            return g
    return SERIAL_GROUPS[0]


def advice_for(facts: NodeFacts, exc: OSError) -> str:
    """The message to show for ``exc`` raised while opening ``facts.path``."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    head = f"Cannot open {_describe(facts)}: {reason}."
    if facts.platform == "darwin":
        return head + ("\nOn macOS no group is needed: open the /dev/cu.* node (not /dev/tty.*), "
                       "close other programs using the port (Arduino IDE serial monitor, screen), and "
                       "for CH340/CP210x boards on macOS < 11 install the vendor's driver.")
    if facts.platform.startswith("win"):
        return head + ("\nOn Windows 'access denied' on a COM port means another program holds it "
                       "(Arduino IDE serial monitor, PuTTY, a previous AccelCal): close it, or pick the "
                       "right COMn in Device Manager > Ports.")
    if not facts.exists and exc.errno in (_errno.ENOENT, _errno.ENODEV, None):
        return head + (f"\n{facts.node} does not exist: the board is unplugged or enumerated under another "
                       "name. Run `accelcal devices` to list what is connected (or `ls /dev/ttyUSB* /dev/ttyACM* "
                       "/dev/hidraw*`), and check `sudo dmesg | tail` after plugging it in.")
    if exc.errno == _errno.EBUSY:
        return head + ("\nAnother process holds the port. Find it with `sudo fuser -v " + facts.node + "`. "
                       "On Ubuntu, brltty grabs CH340 adapters (`sudo apt remove brltty`) and ModemManager "
                       "probes new ttyACM ports (`sudo systemctl stop ModemManager`, or the udev rule, which "
                       "sets ID_MM_DEVICE_IGNORE).")
    if not is_permission_problem(facts, exc):
        return head
    return head + "\n" + "\n".join(_permission_lines(facts))


def _permission_lines(facts: NodeFacts) -> list[str]:
    mode = stat.filemode(facts.mode) if facts.mode is not None else "?"
    user = facts.user or "$USER"
    lines = [f"The node is {mode} group {facts.group or '?'}; you are {user!r}, "
             f"in groups: {', '.join(sorted(facts.user_groups_now)) or 'none'}."]
    group_rw = facts.mode is not None and (facts.mode & 0o060) == 0o060
    # The group that would grant access: the node's own, when it is a real access group.
    grant = facts.group if group_rw and facts.group not in (None, "root") else None
    if grant is None and facts.kind == "serial":
        grant = _preferred_serial_group(facts)
    elif grant is None and facts.kind == "hidraw" and HID_GROUP in facts.existing_groups:
        grant = HID_GROUP
    usable_by_group = group_rw and grant == facts.group

    if usable_by_group and grant in facts.user_groups_db and grant not in facts.user_groups_now:
        lines += [f"You are already in the {grant!r} group, but this login session started before you were "
                  "added: log out and log in again (or reboot). For one terminal only: "
                  f"`newgrp {grant}`, then start accelcal from it."]
        return lines
    if usable_by_group and grant not in facts.user_groups_db:
        lines += [f"Fix: add yourself to the {grant!r} group, then log out and log in again:",
                  f"    sudo usermod -aG {grant} {user}",
                  "Or, to give the person at the desk access at once without a new login, install "
                  f"AccelCal's udev rule ({RULES_NAME}):"]
        return lines + _udev_steps(facts)
    if usable_by_group and grant in facts.user_groups_now:
        lines += [f"This process already holds the {grant!r} group, so the node's permissions are not what "
                  "blocks it: a sandbox does (snap/flatpak/container without the device, or an SELinux/AppArmor "
                  "policy). Run accelcal outside the sandbox, or pass the device into it (e.g. "
                  "`docker run --device " + facts.node + "`)."]
        return lines
    # The node's group/mode grant nothing (typical hidraw: crw------- root), or they should
    # and still do not: only a udev rule changes the node.
    if facts.rules_installed:
        lines += [f"{RULES_DIR}/{RULES_NAME} is installed but did not apply to this device "
                  "(its vendor id may be missing from the rule, or udev was not reloaded). Add this line "
                  "to it, then reload:",
                  f"    {rule_line(facts)}"]
        return lines + _udev_steps(facts)[1:]
    lines += [f"Fix: install AccelCal's udev rule ({RULES_NAME}), which gives the logged-in user access "
              "(uaccess)" + (f" and the {grant!r} group read/write" if facts.kind == "hidraw" and grant else "")
              + ":"]
    lines += _udev_steps(facts)
    if grant and grant not in facts.user_groups_db:
        lines += [f"  For access over ssh (no local seat), also: sudo usermod -aG {grant} {user}, then log in again."]
    return lines


def explain_permission_error(path: str, exc: OSError) -> str:
    """Exact advice for ``exc`` (raised opening ``path``, a serial port or a hidraw node).

    Called by the device layer when ``serial.Serial(path)`` or ``hid.device().open_path(path)``
    fails; the returned text (several lines, no trailing newline) is meant to be shown as is,
    in the terminal or a dialog. Never raises.
    """
    try:
        return advice_for(inspect_node(path), exc)
    except Exception:  # the advice must never hide the original error
        return f"Cannot open {path}: {exc}"


def device_error_text(err: BaseException) -> str:
    """A device layer error as the user should read it: its own message, or, for a permission
    problem with a known node, the exact fix for this machine (group, udev rule, sandbox)."""
    text = str(err)
    path = getattr(err, "path", None)
    os_err = getattr(err, "os_error", None)
    if getattr(err, "kind", None) != "permission" or not path or os_err is None:
        return text
    if not isinstance(os_err, OSError) or getattr(os_err, "errno", None) is None:
        os_err = OSError(13, str(os_err))
    return explain_permission_error(str(path), os_err)
