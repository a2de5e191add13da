"""Transports: serial (pyserial), USB HID (hidapi), the simulated board, and session replay."""

from devices.transports.base import Transport
from devices.transports.hid_device import HidTransport
from devices.transports.replay import ReplayTransport
from devices.transports.serial_port import SerialTransport
from devices.transports.simulated import SimTransport, SimulatedBoard

__all__ = ["HidTransport", "ReplayTransport", "SerialTransport", "SimTransport", "SimulatedBoard", "Transport"]
