"""Discovery: serial ports and HID devices, with a guess of which look like accelerometer boards.

``list_serial_ports()`` uses ``serial.tools.list_ports`` (USB VID:PID, serial number,
description, manufacturer where the OS gives them); ``list_hid_devices()`` uses
``hid.enumerate()`` (injectable). Each entry carries a ``guess`` ("likely", "possible",
"unlikely") and the reason, from the USB vendor (Arduino, Espressif, Teensy, RP2040, STM32,
USB-serial bridges common on sensor boards), words in the product name (IMU, accel, motion,
sensor), and for HID the usage page (0x20 = HID sensors, usage 0x73 = 3D accelerometer;
game pads often carry a motion sensor).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from serial.tools import list_ports

BOARD_VENDORS = {
    0x2341: "Arduino", 0x2A03: "Arduino", 0x239A: "Adafruit", 0x1B4F: "SparkFun", 0x16C0: "Teensy (PJRC)",
    0x303A: "Espressif", 0x2E8A: "Raspberry Pi RP2040", 0x0483: "STMicroelectronics", 0x1915: "Nordic",
    0x1209: "pid.codes open hardware", 0x2886: "Seeed", 0x1366: "SEGGER J-Link",
}
BRIDGE_VENDORS = {0x0403: "FTDI", 0x10C4: "Silicon Labs CP210x", 0x1A86: "WCH CH340", 0x067B: "Prolific PL2303"}
MOTION_WORDS = ("imu", "accel", "motion", "sensor", "mpu", "lsm", "bmi", "adxl", "icm", "gyro", "ahrs", "mems")
HID_SENSOR_PAGE = 0x20
HID_ACCEL_3D = 0x73


@dataclass
class FoundDevice:
    """One port or HID device as listed by ``accelcal devices``; ``url`` opens it."""

    kind: str  # "serial" or "hid"
    url: str
    path: str
    vid: int | None = None
    pid: int | None = None
    serial_number: str | None = None
    description: str = ""
    manufacturer: str = ""
    guess: str = "unlikely"
    reason: str = ""

    @property
    def ids(self) -> str:
        return f"{self.vid:04x}:{self.pid:04x}" if self.vid is not None and self.pid is not None else "-"

    def to_dict(self) -> dict:
        d = asdict(self)
        d["ids"] = self.ids
        return d


def _words_guess(text: str) -> str | None:
    low = text.lower()
    for w in MOTION_WORDS:
        if w in low:
            return w
    return None


def guess_serial(vid: int | None, description: str, manufacturer: str, device: str) -> tuple[str, str]:
    """("likely" | "possible" | "unlikely", why) for a serial port."""
    word = _words_guess(f"{description} {manufacturer}")
    if word:
        return "likely", f"its name mentions {word!r}"
    if vid in BOARD_VENDORS:
        return "likely", f"a {BOARD_VENDORS[vid]} board"
    if vid in BRIDGE_VENDORS:
        return "possible", f"a {BRIDGE_VENDORS[vid]} USB-serial bridge, common on sensor boards"
    if vid is not None:
        return "possible", "a USB serial device"
    if "ttyACM" in device or "ttyUSB" in device:
        return "possible", "a USB serial port"
    return "unlikely", "not a USB device (built-in or virtual port)"


def guess_hid(info: dict) -> tuple[str, str]:
    """("likely" | "possible" | "unlikely", why) for one ``hid.enumerate()`` entry."""
    page, usage = info.get("usage_page") or 0, info.get("usage") or 0
    name = f"{info.get('product_string') or ''} {info.get('manufacturer_string') or ''}"
    if page == HID_SENSOR_PAGE:
        return "likely", "an HID sensor" + (" (3D accelerometer)" if usage == HID_ACCEL_3D else "")
    word = _words_guess(name)
    if word:
        return "likely", f"its name mentions {word!r}"
    if info.get("vendor_id") in BOARD_VENDORS:
        return "possible", f"a {BOARD_VENDORS[info['vendor_id']]} board"
    if page == 0x01 and usage in (0x04, 0x05, 0x08):
        return "possible", "a game controller (many carry a motion sensor)"
    if page == 0x01 and usage in (0x02, 0x06, 0x80):
        return "unlikely", "a mouse, keyboard or system control"
    if page >= 0xFF00:
        return "possible", "a vendor-defined HID interface"
    return "unlikely", "not a sensor HID usage"


def list_serial_ports(comports=list_ports.comports) -> list[FoundDevice]:
    out = []
    for p in comports():
        desc = p.description if p.description and p.description != "n/a" else ""
        manu = p.manufacturer or ""
        guess, why = guess_serial(p.vid, f"{desc} {p.product or ''}", manu, p.device)
        out.append(FoundDevice("serial", f"serial://{p.device}", p.device, p.vid, p.pid, p.serial_number,
                               desc, manu, guess, why))
    return out


def list_hid_devices(hid_module=None) -> list[FoundDevice]:
    if hid_module is None:
        import hid as hid_module  # type: ignore[import-not-found]
    out = []
    seen = set()
    for info in hid_module.enumerate():
        vid, pid, sn = info.get("vendor_id"), info.get("product_id"), info.get("serial_number") or None
        path = info.get("path")
        path_s = path.decode("utf-8", "replace") if isinstance(path, (bytes, bytearray)) else str(path)
        key = (vid, pid, sn, info.get("interface_number"), path_s)
        if key in seen:
            continue
        seen.add(key)
        guess, why = guess_hid(info)
        url = f"hid://{vid:04x}:{pid:04x}" + (f"/{sn}" if sn else "")
        out.append(FoundDevice("hid", url, path_s, vid, pid, sn, info.get("product_string") or "",
                               info.get("manufacturer_string") or "", guess, why))
    return out


def list_devices(hid_module=None, comports=list_ports.comports) -> list[FoundDevice]:
    """Serial ports then HID devices, likely accelerometer boards first within each."""
    order = {"likely": 0, "possible": 1, "unlikely": 2}
    serial_devs = sorted(list_serial_ports(comports), key=lambda d: (order[d.guess], d.path))
    try:
        hid_devs = sorted(list_hid_devices(hid_module), key=lambda d: (order[d.guess], d.path))
    except (ImportError, OSError):
        hid_devs = []
    return serial_devs + hid_devs
