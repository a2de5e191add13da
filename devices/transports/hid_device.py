"""USB HID boards through hidapi (the ``hid`` module of PyPI's ``hidapi``).

Open by VID:PID, plus the USB serial number when several identical boards are plugged in (or
by the OS path from ``hid.enumerate``). ``read`` returns one input report (byte 0 is the
report id for numbered reports) and always passes a positive timeout: hidapi's
``read(n, timeout_ms=0)`` blocks forever. The ``hid`` module is injected (``hid_module=``),
so tests use a fake that preloads real report bytes (``tests.fakes.hid.FakeHid``).
"""

from __future__ import annotations

import glob
import os

from devices.errors import ConnectionLost, DeviceError
from devices.transports.base import Transport

MAX_REPORT = 64  # full-speed USB HID reports are at most 64 bytes


def _load_hid():
    try:
        import hid  # type: ignore[import-not-found]
    except ImportError as e:  # pragma: no cover - hidapi is a dependency
        raise DeviceError("the hid module (hidapi) is not installed", "pip install hidapi") from e
    return hid


def hid_permission_advice() -> str:
    return (
        "hidraw nodes belong to root by default: install the udev rule: "
        "sudo install -m 0644 packaging/udev/70-accelcal.rules /etc/udev/rules.d/ && "
        "sudo udevadm control --reload-rules && sudo udevadm trigger, then replug the board"
    )


class HidTransport(Transport):
    """One HID device, by ``vid``/``pid`` [+ ``serial``] or by ``path``."""

    kind = "reports"
    reconnectable = True

    def __init__(self, vid: int | None = None, pid: int | None = None, serial: str | None = None,
                 path: bytes | str | None = None, hid_module=None, report_size: int = MAX_REPORT):
        super().__init__()
        if path is None and (vid is None or pid is None):
            raise ValueError("an HID device needs vid and pid, or a path")
        self.vid, self.pid, self.serial, self.path = vid, pid, serial, path
        self._hid = hid_module
        self.report_size = int(report_size)
        self._dev = None
        self.product: str | None = None
        self.manufacturer: str | None = None

    @property
    def description(self) -> str:
        if self.path is not None and self.vid is None:
            return f"hid {self.path!r}"
        s = f"hid {self.vid:04x}:{self.pid:04x}"
        if self.serial:
            s += f"/{self.serial}"
        if self.product:
            s += f" ({self.product})"
        return s

    @property
    def is_open(self) -> bool:
        return self._dev is not None

    def _module(self):
        if self._hid is None:
            self._hid = _load_hid()
        return self._hid

    def open(self) -> None:
        hid = self._module()
        dev = hid.device()
        try:
            if self.path is not None:
                p = self.path.encode() if isinstance(self.path, str) else self.path
                dev.open_path(p)
            else:
                dev.open(self.vid, self.pid, self.serial)
        except (OSError, IOError, ValueError) as e:
            raise self._open_error(e) from e
        self._dev = dev
        self.finished = False
        for attr, getter in (("product", "get_product_string"), ("manufacturer", "get_manufacturer_string")):
            try:
                setattr(self, attr, getattr(dev, getter)() or None)
            except Exception:  # noqa: BLE001 - strings are optional
                pass

    def _open_error(self, exc: Exception) -> DeviceError:
        present = False
        try:
            present = any(
                (self.path is not None and d.get("path") == self.path)
                or (d.get("vendor_id") == self.vid and d.get("product_id") == self.pid
                    and (self.serial is None or d.get("serial_number") == self.serial))
                for d in self._module().enumerate()
            )
        except Exception:  # noqa: BLE001
            pass
        unreadable = [p for p in glob.glob("/dev/hidraw*") if not os.access(p, os.R_OK | os.W_OK)]
        if present and unreadable:
            err = DeviceError(f"permission denied opening {self.description}", hid_permission_advice())
            err.kind = "permission"
        elif not present:
            err = DeviceError(f"{self.description} is not connected",
                              "check the cable and run `accelcal devices` to list HID devices and their VID:PID")
            err.kind = "missing"
        else:
            err = DeviceError(f"cannot open {self.description}: {exc}",
                              "another program may hold it; check the VID:PID and serial number")
            err.kind = "other"
        err.os_error = exc
        err.path = self.path
        return err

    def read(self, timeout: float) -> bytes:
        dev = self._dev
        if dev is None:
            raise ConnectionLost(f"{self.description} is not open")
        try:
            data = dev.read(self.report_size, max(1, int(timeout * 1000)))
        except (OSError, IOError, ValueError) as e:
            self.close()
            raise ConnectionLost(f"{self.description} lost: {e}") from e
        return bytes(data) if data else b""

    def write(self, data: bytes) -> int:
        """Write one output report (byte 0 = report id, 0 for unnumbered reports)."""
        dev = self._dev
        if dev is None:
            raise ConnectionLost(f"{self.description} is not open")
        try:
            n = dev.write(bytes(data))
        except (OSError, IOError, ValueError) as e:
            raise ConnectionLost(f"{self.description}: write failed: {e}") from e
        if n is not None and n < 0:
            raise ConnectionLost(f"{self.description}: write failed")
        return int(n if n is not None else len(data))

    def close(self) -> None:
        dev, self._dev = self._dev, None
        if dev is not None:
            try:
                dev.close()
            except Exception:  # noqa: BLE001
                pass

    def defaults(self) -> dict:
        return {"format": "hid"}

    def info(self) -> dict:
        out = {"device": self.description}
        if self.vid is not None:
            out["usb"] = f"{self.vid:04x}:{self.pid:04x}" + (f" serial {self.serial}" if self.serial else "")
        return out
