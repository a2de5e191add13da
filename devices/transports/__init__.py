"""Transports: serial (pyserial), USB HID (hidapi), the simulated board, and session replay."""

from .base import Transport
from .hid_device import HidTransport
from .replay import ReplayTransport
from .serial_port import SerialTransport
from .simulated import SimTransport, SimulatedBoard

__all__ = ["HidTransport", "ReplayTransport", "SerialTransport", "SimTransport", "SimulatedBoard", "Transport"]
