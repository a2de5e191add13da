"""What the window remembers between runs (QSettings): per-device options, folders, geometry.

Per-device settings are keyed by the device URL without its query (``serial:///dev/ttyUSB0``,
``hid://2341:8036``, ``sim://``), so a board keeps its baud, format and units wherever they
were typed. Tests pass their own QSettings file so they never touch the user's.
"""

from __future__ import annotations

from urllib.parse import urlsplit

from PySide6 import QtCore

ORGANISATION = "AccelCal"
APPLICATION = "AccelCal"


def device_key(url: str) -> str:
    """The part of a device URL that names the device (scheme, host, path), made key-safe."""
    parts = urlsplit(url.strip())
    base = f"{parts.scheme or 'serial'}:{parts.netloc}{parts.path}" if parts.scheme else f"serial:{url.strip()}"
    return base.replace("/", "_").replace("\\", "_") or "_"


class Settings:
    """Typed access to the application's QSettings."""

    def __init__(self, qsettings: QtCore.QSettings | None = None):
        self.q = qsettings or QtCore.QSettings(ORGANISATION, APPLICATION)

    def device_options(self, url: str) -> dict:
        self.q.beginGroup(f"devices/{device_key(url)}")
        try:
            return {k: self.q.value(k) for k in self.q.childKeys()}
        finally:
            self.q.endGroup()

    def set_device_options(self, url: str, options: dict) -> None:
        self.q.beginGroup(f"devices/{device_key(url)}")
        try:
            for k, v in options.items():
                self.q.setValue(k, v)
        finally:
            self.q.endGroup()
        self.q.setValue("last_url", url)

    def board_id(self, url: str) -> str:
        """The board id last used on this port ("" when none): the port is where, this is who."""
        return str(self.q.value(f"boards/{device_key(url)}", "") or "")

    def set_board_id(self, url: str, board_id: str) -> None:
        self.q.setValue(f"boards/{device_key(url)}", board_id)

    def recent_urls(self) -> list[str]:
        """Device URLs typed and connected before, newest first."""
        v = self.q.value("recent_urls", [])
        v = [v] if isinstance(v, str) else list(v or [])
        return [str(u) for u in v if u]

    def add_recent_url(self, url: str, keep: int = 10) -> None:
        urls = [url] + [u for u in self.recent_urls() if u != url]
        self.q.setValue("recent_urls", urls[:keep])

    def dark(self) -> str:
        """'system', 'dark' or 'light'."""
        v = str(self.q.value("view/palette", "system") or "system")
        return v if v in ("system", "dark", "light") else "system"

    def set_dark(self, mode: str) -> None:
        self.q.setValue("view/palette", mode)

    def last_url(self) -> str:
        return str(self.q.value("last_url", "") or "")

    def folder(self, purpose: str, default: str = "") -> str:
        return str(self.q.value(f"folders/{purpose}", default) or default)

    def set_folder(self, purpose: str, folder: str) -> None:
        self.q.setValue(f"folders/{purpose}", folder)

    def sync(self) -> None:
        self.q.sync()
