"""The record store under test, on each back end: SQLite in a temporary folder, a real PostgreSQL."""

from __future__ import annotations

import pytest

BACKENDS = ("sqlite", "postgresql")


@pytest.fixture(params=BACKENDS)
def store_url(request, tmp_path) -> str:
    """A URL of an empty store: ``sqlite:////tmp/.../accelcal.db`` or a new PostgreSQL database."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'accelcal.db'}"
    return request.getfixturevalue("pg_url")


@pytest.fixture
def store(store_url):
    from calib_engine.production.store import open_store

    with open_store(store_url) as s:
        yield s
