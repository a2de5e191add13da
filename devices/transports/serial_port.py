"""Serial ports through pyserial: device paths, COM ports and pyserial URLs (loop://, spy://,
socket://, rfc2217://).

Reads follow pyserial's ``ReaderThread`` idiom: block for ``in_waiting or 1`` bytes with a
short timeout, so one read returns whatever has arrived. A read error (USB unplugged, pty
closed) raises :class:`ConnectionLost`; the port can be reopened later (``reconnectable``):
by the same path, or, for USB adapters, by the same VID:PID and serial number under a new
name (``/dev/ttyUSB0`` coming back as ``/dev/ttyUSB1``). ``spy`` wraps the port in pyserial's
``spy://`` to dump all traffic to a file, for debugging a board's protocol.
"""

from __future__ import annotations

import errno
import grp
import os

import serial
from serial.tools import list_ports

from devices.errors import ConnectionLost, DeviceError
from devices.transports.base import Transport

RULES_HINT = "packaging/udev/70-accelcal.rules"


def permission_advice(path: str) -> str:
    """What to do on Linux when opening ``path`` is denied (the group that owns it, or udev)."""
    group = "dialout"
    try:
        group = grp.getgrgid(os.stat(os.path.realpath(path)).st_gid).gr_name
    except (OSError, KeyError):
        pass
    if group == "root":
        return (
            f"{path} belongs to root only: install the udev rule: "
            f"sudo install -m 0644 {RULES_HINT} /etc/udev/rules.d/ && sudo udevadm control --reload-rules "
            "&& sudo udevadm trigger, then unplug and replug the board."
        )
    return (
        f"add yourself to the {group!r} group that owns {path}: sudo usermod -aG {group} $USER, then log "
        f"out and in again (or run `newgrp {group}`); or install the udev rule: "
        f"sudo install -m 0644 {RULES_HINT} /etc/udev/rules.d/ && sudo udevadm control --reload-rules "
        "&& sudo udevadm trigger, then replug the board."
    )


def open_error(path: str, exc: Exception) -> DeviceError:
    """A :class:`DeviceError` with exact advice for a failure opening serial port ``path``."""
    code = getattr(exc, "errno", None)
    text = str(exc)
    if code in (errno.EACCES, errno.EPERM) or "Permission denied" in text:
        err = DeviceError(f"permission denied opening serial port {path}", permission_advice(path))
        err.kind = "permission"
    elif code in (errno.ENOENT, errno.ENODEV, errno.ENXIO) or "No such file" in text:
        err = DeviceError(
            f"serial port {path} does not exist",
            "check the cable and run `accelcal devices` to list the ports that are connected",
        )
        err.kind = "missing"
    elif code == errno.EBUSY or "busy" in text.lower() or "exclusively lock" in text:
        err = DeviceError(
            f"serial port {path} is busy",
            "another program holds it (Arduino serial monitor, screen, ModemManager, another accelcal): "
            f"close it; `fuser -v {path}` shows who",
        )
        err.kind = "busy"
    else:
        err = DeviceError(f"cannot open serial port {path}: {exc}", "check the port name and options")
        err.kind = "other"
    err.path = path
    err.os_error = exc
    return err


def usb_identity(path: str) -> tuple | None:
    """(vid, pid, serial_number) of the USB adapter behind ``path``, when the OS tells."""
    real = os.path.realpath(path)
    for p in list_ports.comports():
        if p.device in (path, real) and p.vid is not None:
            return (p.vid, p.pid, p.serial_number)
    return None


class SerialTransport(Transport):
    """A pyserial port. ``port`` is a path (``/dev/ttyACM0``, ``COM3``) or a pyserial URL."""

    kind = "bytes"
    reconnectable = True

    def __init__(
        self,
        port: str,
        baudrate: int = 115200,
        bytesize: int = 8,
        parity: str = "N",
        stopbits: float = 1,
        rtscts: bool = False,
        xonxoff: bool = False,
        dsrdtr: bool = False,
        exclusive: bool | None = None,
        write_timeout: float = 1.0,
        spy: str | None = None,
        serial_module=serial,
    ):
        super().__init__()
        self.port = port
        self.settings = dict(
            baudrate=int(baudrate), bytesize=int(bytesize), parity=parity, stopbits=stopbits,
            rtscts=bool(rtscts), xonxoff=bool(xonxoff), dsrdtr=bool(dsrdtr),
        )
        self.exclusive = exclusive
        self.write_timeout = write_timeout
        self.spy = spy
        self._serial_module = serial_module
        self._ser = None
        self._timeout: float | None = None
        self.identity: tuple | None = None  # USB (vid, pid, serial) seen at the first open
        self.opened_path: str | None = None

    @property
    def description(self) -> str:
        return f"serial {self.opened_path or self.port} @ {self.settings['baudrate']} baud"

    @property
    def is_open(self) -> bool:
        return self._ser is not None and self._ser.is_open

    def _url(self, path: str) -> str:
        if self.spy:
            return f"spy://{path}?file={self.spy}"
        return path

    def _candidates(self) -> list[str]:
        paths = [self.port]
        if self.identity is not None:
            for p in list_ports.comports():
                if (p.vid, p.pid, p.serial_number) == self.identity and p.device not in paths:
                    paths.append(p.device)
        return paths

    def open(self) -> None:
        last: DeviceError | None = None
        for path in self._candidates():
            kwargs = dict(self.settings, timeout=0.05, write_timeout=self.write_timeout)
            if self.exclusive is not None and "://" not in path:
                kwargs["exclusive"] = self.exclusive
            try:
                self._ser = self._serial_module.serial_for_url(self._url(path), **kwargs)
            except (serial.SerialException, OSError, ValueError) as e:
                last = open_error(path, e)
                continue
            self._timeout = 0.05
            self.opened_path = path
            self.finished = False
            if self.identity is None and "://" not in path:
                self.identity = usb_identity(path)
            return
        assert last is not None
        raise last

    def read(self, timeout: float) -> bytes:
        ser = self._ser
        if ser is None:
            raise ConnectionLost(f"serial port {self.port} is not open")
        try:
            if timeout != self._timeout:
                ser.timeout = timeout
                self._timeout = timeout
            return ser.read(ser.in_waiting or 1)
        except (serial.SerialException, OSError, TypeError, AttributeError) as e:
            # TypeError/AttributeError: pyserial closing the fd under a concurrent read.
            self.close()
            raise ConnectionLost(f"serial port {self.opened_path or self.port} lost: {e}") from e

    def write(self, data: bytes) -> int:
        """Write ``data`` (kept under 4 KiB per call by the caller; times out after ``write_timeout``)."""
        if self._ser is None:
            raise ConnectionLost(f"serial port {self.port} is not open")
        try:
            return int(self._ser.write(data) or 0)
        except (serial.SerialException, OSError) as e:
            raise ConnectionLost(f"serial port {self.port}: write failed: {e}") from e

    def cancel_read(self) -> None:
        ser = self._ser
        if ser is not None:
            try:
                ser.cancel_read()
            except Exception:  # noqa: BLE001 - best effort by design
                pass

    def close(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            try:
                ser.close()
            except Exception:  # noqa: BLE001 - a vanished device may fail to close cleanly
                pass

    def info(self) -> dict:
        out = {"device": self.description, "port": self.opened_path or self.port,
               "baud": str(self.settings["baudrate"])}
        if self.identity:
            vid, pid, sn = self.identity
            out["usb"] = f"{vid:04x}:{pid:04x}" + (f" serial {sn}" if sn else "")
        return out
