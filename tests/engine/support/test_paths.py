"""Per-user folders: an override variable wins, else the XDG base directory, else ~/.local."""

from pathlib import Path

from calib_engine.support.paths import user_path


def test_the_override_variable_wins(monkeypatch, tmp_path):
    monkeypatch.setenv("ACCELCAL_X", str(tmp_path / "here"))
    assert user_path("data", "history", "ACCELCAL_X") == tmp_path / "here"


def test_xdg_base_directories_are_used_when_set(monkeypatch, tmp_path):
    monkeypatch.delenv("ACCELCAL_X", raising=False)
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path))
    assert user_path("state", "gui.log", "ACCELCAL_X") == tmp_path / "accelcal" / "gui.log"


def test_without_xdg_the_home_defaults_apply(monkeypatch):
    monkeypatch.delenv("ACCELCAL_X", raising=False)
    monkeypatch.delenv("XDG_DATA_HOME", raising=False)
    assert user_path("data", "sessions", "ACCELCAL_X") == Path.home() / ".local" / "share" / "accelcal" / "sessions"
