"""Device errors that tell the user what to do (permissions, missing devices, bad URLs)."""

from __future__ import annotations

from calib_engine.support.errors import InputError


class DeviceError(Exception):
    """A device could not be opened or read.

    ``reason`` is one line naming the device; ``advice`` says exactly what to do about it
    (e.g. which group to join, which udev rule to install, which option to pass).
    """

    def __init__(self, reason: str, advice: str = ""):
        super().__init__(reason)
        self.reason = reason
        self.advice = advice

    def __str__(self) -> str:
        return f"{self.reason}\n  what to do: {self.advice}" if self.advice else self.reason


class DeviceURLError(InputError):
    """A device URL or one of its options could not be understood (names the part at fault)."""


class ConnectionLost(DeviceError):
    """The device went away while open (unplugged, port closed by the other side)."""
