"""A throwaway PostgreSQL server in a temporary folder, for the store tests and benchmark.

Debian's ``postgresql`` package (``/usr/lib/postgresql/<version>/bin``; or ``$ACCELCAL_PG_BINDIR``;
or ``initdb`` on the PATH). ``initdb`` refuses to run as root, so as root the cluster is made and
run by the ``postgres`` system user (``runuser -u postgres``) in a folder owned by it. The
server listens on a unix socket in that folder only (``listen_addresses=''``): nothing is opened
on the network, and two test runs never collide on a port.
"""

from __future__ import annotations

import glob
import os
import shutil
import subprocess
import tempfile
from pathlib import Path


class PostgresUnavailable(RuntimeError):
    """No PostgreSQL server binaries here (the message says what to install)."""


def find_bindir() -> Path:
    env = os.environ.get("ACCELCAL_PG_BINDIR")
    candidates = [env] if env else []
    candidates += sorted(glob.glob("/usr/lib/postgresql/*/bin"), key=lambda p: int(p.split("/")[-2]) if p.split("/")[-2].isdigit() else 0, reverse=True)
    which = shutil.which("initdb")
    if which:
        candidates.append(str(Path(which).parent))
    for c in candidates:
        if c and (Path(c) / "initdb").is_file() and (Path(c) / "pg_ctl").is_file():
            return Path(c)
    raise PostgresUnavailable("PostgreSQL server binaries (initdb, pg_ctl) not found: install the Debian package "
                              "'postgresql' (apt-get install postgresql) or set ACCELCAL_PG_BINDIR")


class TempPostgres:
    """``with TempPostgres() as pg: pg.url("db")``; ``restart()`` stops and starts the server."""

    def __init__(self, bindir: str | os.PathLike | None = None, fsync: bool = False):
        """``fsync=False`` (tests): faster, and a crash of this throwaway server loses nothing we keep."""
        self.fsync = fsync
        self.bindir = Path(bindir) if bindir else find_bindir()
        self.root: Path | None = None
        self._as: list[str] = []

    @property
    def data(self) -> Path:
        assert self.root is not None
        return self.root / "data"

    @property
    def socket_dir(self) -> Path:
        assert self.root is not None
        return self.root / "sock"

    def _run(self, *cmd: str) -> subprocess.CompletedProcess:
        full = [*self._as, str(self.bindir / cmd[0]), *cmd[1:]]
        res = subprocess.run(full, capture_output=True, text=True, timeout=120)
        if res.returncode != 0:
            raise PostgresUnavailable(f"{' '.join(full)} failed ({res.returncode}): {(res.stderr or res.stdout).strip()}")
        return res

    def start(self) -> "TempPostgres":
        self.root = Path(tempfile.mkdtemp(prefix="accelcal-pg-"))
        self.socket_dir.mkdir()
        if os.geteuid() == 0:
            runuser = shutil.which("runuser") or shutil.which("runuser", path="/usr/sbin:/sbin")
            if not runuser:
                raise PostgresUnavailable("running as root needs runuser (util-linux) to start PostgreSQL as 'postgres'")
            shutil.chown(self.root, "postgres")
            shutil.chown(self.socket_dir, "postgres")
            self._as = [runuser, "-u", "postgres", "--"]
        self._run("initdb", "-D", str(self.data), "-A", "trust", "-U", "postgres", "--no-sync", "-E", "UTF8")
        self._pg_ctl("start")
        return self

    def _pg_ctl(self, action: str) -> None:
        opts = f"-k {self.socket_dir} -c listen_addresses='' -c fsync={'on' if self.fsync else 'off'} -c max_connections=200"
        args = ["pg_ctl", "-D", str(self.data), "-w", "-l", str(self.root / "server.log")]
        if action in ("start", "restart"):
            args += ["-o", opts]
        if action in ("stop", "restart"):
            args += ["-m", "fast"]
        self._run(*args, action)

    def stop_server(self) -> None:
        self._pg_ctl("stop")

    def start_server(self) -> None:
        self._pg_ctl("start")

    def restart(self) -> None:
        self._pg_ctl("restart")

    def url(self, database: str = "postgres") -> str:
        return f"postgresql://postgres@/{database}?host={self.socket_dir}"

    def create_database(self, name: str) -> str:
        """A new empty database; returns its URL."""
        import psycopg

        with psycopg.connect(self.url(), autocommit=True) as conn:
            conn.execute(f'CREATE DATABASE "{name}"')
        return self.url(name)

    def close(self) -> None:
        if self.root is None:
            return
        try:
            if (self.data / "postmaster.pid").exists():
                self._pg_ctl("stop")
        finally:
            shutil.rmtree(self.root, ignore_errors=True)
            self.root = None

    def __enter__(self) -> "TempPostgres":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()
