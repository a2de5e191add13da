"""A real PostgreSQL server for the record store tests: one per test session, a database per test.

The server (``app.bench.pg_temp.TempPostgres``: initdb in a temporary folder, a
unix socket only) starts the first time a test asks for it and stops when the session ends.
Without the server binaries the tests fail in CI (``CI=true``: the store must be tested there)
and are skipped locally, with the message saying what to install.
"""

from __future__ import annotations

import itertools
import os

import pytest

from app.bench.pg_temp import PostgresUnavailable, TempPostgres

_names = itertools.count(1)


def in_ci() -> bool:
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


@pytest.fixture(scope="session")
def pg_server():
    """The session's PostgreSQL server (TempPostgres); fails in CI, skips elsewhere, when absent."""
    try:
        server = TempPostgres().start()
    except PostgresUnavailable as e:
        if in_ci():
            pytest.fail(f"CI must run the PostgreSQL store tests: {e}")
        pytest.skip(str(e))
    yield server
    server.close()


@pytest.fixture
def pg_url(pg_server) -> str:
    """The URL of a new, empty database on the session's server."""
    return pg_server.create_database(f"t{os.getpid()}_{next(_names)}")
