"""Fakes at the hardware boundary, for tests and demos without a board.

``FakeHid`` stands in for the ``hid`` module (PyPI ``hidapi``): ``enumerate()`` lists the
fake devices and ``device()`` returns a :class:`FakeHidDevice` that behaves like hidapi's:
``open(vid, pid, serial)`` / ``open_path(path)`` raise ``OSError("open failed")`` for a
device that is not there, ``read(max_length, timeout_ms)`` returns one preloaded report as a
list of ints (byte 0 the report id, as hidapi gives it) or ``[]`` after the timeout,
``write(data)`` records the bytes, and ``unplug()`` makes the next read fail like a pulled
cable. Pass it as ``hid_module=`` to ``HidTransport``, ``SampleStream`` or ``list_hid_devices``.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass, field


@dataclass
class FakeHidSpec:
    vendor_id: int
    product_id: int
    serial_number: str = ""
    product_string: str = "Fake HID board"
    manufacturer_string: str = "AccelCal tests"
    usage_page: int = 0xFF00
    usage: int = 1
    interface_number: int = 0
    path: bytes = b"/dev/hidraw-fake0"
    reports: deque = field(default_factory=deque)
    writes: list = field(default_factory=list)
    unplugged: bool = False
    timeouts: list = field(default_factory=list)

    def info(self) -> dict:
        return {"path": self.path, "vendor_id": self.vendor_id, "product_id": self.product_id,
                "serial_number": self.serial_number, "release_number": 0x100,
                "manufacturer_string": self.manufacturer_string, "product_string": self.product_string,
                "usage_page": self.usage_page, "usage": self.usage, "interface_number": self.interface_number}


class FakeHidDevice:
    def __init__(self, module: "FakeHid"):
        self._module = module
        self._spec: FakeHidSpec | None = None

    def open(self, vendor_id: int = 0, product_id: int = 0, serial_number: str | None = None) -> None:
        for s in self._module.devices:
            if s.vendor_id == vendor_id and s.product_id == product_id and not s.unplugged and (
                    serial_number is None or s.serial_number == serial_number):
                self._spec = s
                return
        raise OSError("open failed")

    def open_path(self, path: bytes) -> None:
        for s in self._module.devices:
            if s.path == path and not s.unplugged:
                self._spec = s
                return
        raise OSError("open failed")

    def read(self, max_length: int, timeout_ms: int = 0) -> list[int]:
        s = self._spec
        if s is None:
            raise ValueError("not open")
        s.timeouts.append(timeout_ms)
        if s.unplugged:
            raise OSError("read error")
        if timeout_ms <= 0:
            raise AssertionError("hidapi's read(timeout_ms=0) blocks forever: pass a positive timeout")
        deadline = time.monotonic() + timeout_ms / 1000
        while True:
            with self._module.lock:
                if s.reports:
                    return list(s.reports.popleft()[:max_length])
            if time.monotonic() >= deadline:
                return []
            time.sleep(min(0.001, timeout_ms / 1000))

    def write(self, data) -> int:
        s = self._spec
        if s is None or s.unplugged:
            raise OSError("write error")
        s.writes.append(bytes(data))
        return len(data)

    def get_product_string(self) -> str:
        return self._spec.product_string if self._spec else ""

    def get_manufacturer_string(self) -> str:
        return self._spec.manufacturer_string if self._spec else ""

    def close(self) -> None:
        self._spec = None


class FakeHid:
    """A fake ``hid`` module holding some devices; ``add`` one, ``load`` reports into it."""

    def __init__(self) -> None:
        self.devices: list[FakeHidSpec] = []
        self.lock = threading.Lock()

    def add(self, vendor_id: int, product_id: int, **kw) -> FakeHidSpec:
        spec = FakeHidSpec(vendor_id, product_id, **kw)
        self.devices.append(spec)
        return spec

    def load(self, spec: FakeHidSpec, reports) -> None:
        with self.lock:
            spec.reports.extend(bytes(r) for r in reports)

    def enumerate(self, vendor_id: int = 0, product_id: int = 0) -> list[dict]:
        return [s.info() for s in self.devices if not s.unplugged
                and (not vendor_id or s.vendor_id == vendor_id) and (not product_id or s.product_id == product_id)]

    def device(self) -> FakeHidDevice:
        return FakeHidDevice(self)
