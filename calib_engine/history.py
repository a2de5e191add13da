"""Device history: every calibration of a device, by date; drift between them; the one in force.

Storage: a folder per device holding one versioned calibration JSON per calibration,
``<root>/<device slug>/<created, UTC, YYYYmmddTHHMMSSZ>-<content hash>.json``. Chosen over SQLite
because (1) each entry *is* the calibration file every other tool reads (exporters, ``apply``,
imucal-style "closest calibration" lookups) with nothing to export; (2) a technician can browse,
copy, archive, diff or commit it to git, and a board's folder can be filed with the board;
(3) every write is a write-then-rename of a new file, so concurrent batch workers or a crash can
never corrupt earlier entries (SQLite is unsafe on the network shares production benches often
use); (4) the volume is tens of calibrations per device, so listing a folder is instant. The
content hash in the name makes adding the same calibration twice a no-op.

Root: ``root`` argument, else ``$ACCELCAL_HISTORY``, else ``$XDG_DATA_HOME/accelcal/history``
(``~/.local/share/accelcal/history`` when XDG_DATA_HOME is unset).

Drift between consecutive calibrations is the change of the symmetric-gauge parameters; with
both covariances, each change is also given in sigma units, z_i = d_i / sqrt(s1_i^2 + s2_i^2),
with the Mahalanobis distance d^T (C1 + C2)^-1 d and its chi-square (9 dof) p-value: a small p
says the sensor changed by more than the two calibrations' uncertainty explains.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .calibration import Calibration, CalibrationFileError
from .exporters.identity import device_id, file_slug, with_provenance
from .exporters.units import convert
from .models import PARAM_NAMES
from .paths import user_path


def default_root() -> Path:
    return user_path("data", "history", "ACCELCAL_HISTORY")


def parse_date(text: str | _dt.datetime | _dt.date, end_of_day: bool = True) -> _dt.datetime:
    """An aware UTC datetime from ISO 8601 text; a bare date means the end of that day (UTC)."""
    if isinstance(text, _dt.datetime):
        d = text
    elif isinstance(text, _dt.date):
        d = _dt.datetime.combine(text, _dt.time.max if end_of_day else _dt.time.min)
    else:
        s = str(text).strip()
        if s.endswith("Z"):
            s = s[:-1] + "+00:00"
        try:
            d = _dt.datetime.fromisoformat(s)
        except ValueError:
            raise ValueError(f"{text!r} is not an ISO 8601 date or date-time (e.g. 2026-03-01 or 2026-03-01T14:00)") from None
        if len(s) == 10 and end_of_day:
            d = _dt.datetime.combine(d.date(), _dt.time.max)
    if d.tzinfo is None:
        d = d.replace(tzinfo=_dt.timezone.utc)
    return d.astimezone(_dt.timezone.utc)


@dataclass(frozen=True)
class Entry:
    device: str
    created: _dt.datetime
    path: Path
    passed: bool

    def load(self) -> Calibration:
        return Calibration.load(self.path)


@dataclass
class Drift:
    """Change from calibration ``before`` to ``after`` (symmetric gauge, ``before``'s units)."""

    before: Entry
    after: Entry
    days: float
    delta: dict[str, float]
    z: dict[str, float] | None  # delta in sigma units, None without covariances
    mahalanobis: float | None
    p_value: float | None
    units: tuple[str, str]

    @property
    def max_abs_z(self) -> float | None:
        return None if self.z is None else max(abs(v) for v in self.z.values())


class History:
    def __init__(self, root: str | os.PathLike | None = None):
        self.root = Path(root) if root is not None else default_root()

    def folder(self, device: str) -> Path:
        return self.root / file_slug(device)

    def add(self, cal: Calibration, device: str | None = None) -> Path:
        """Store ``cal`` under its device id (or ``device``); returns the file. Idempotent."""
        cal = with_provenance(Calibration.from_dict(cal.to_dict()), device=device)
        dev = device_id(cal)
        text = cal.to_json()
        created = parse_date(cal.created, end_of_day=False)
        digest = hashlib.sha256(text.encode("utf-8")).hexdigest()[:10]
        path = self.folder(dev) / f"{created.strftime('%Y%m%dT%H%M%SZ')}-{digest}.json"
        if not path.exists():
            cal.save(path)
        return path

    def devices(self) -> list[str]:
        if not self.root.is_dir():
            return []
        out = []
        for folder in sorted(p for p in self.root.iterdir() if p.is_dir()):
            files = sorted(folder.glob("*.json"))
            if files:
                try:
                    out.append(device_id(Calibration.load(files[-1])))
                except CalibrationFileError:
                    out.append(folder.name)
        return out

    def entries(self, device: str) -> list[Entry]:
        """The device's calibrations, oldest first. Unreadable files are skipped with a note."""
        folder = self.folder(device)
        if not folder.is_dir():
            return []
        out = []
        for path in folder.glob("*.json"):
            cal = Calibration.load(path)
            out.append(Entry(device_id(cal), parse_date(cal.created, end_of_day=False), path, cal.passed))
        return sorted(out, key=lambda e: (e.created, e.path.name))

    def in_force(self, device: str, at: str | _dt.datetime | _dt.date | None = None, passed_only: bool = True) -> Entry | None:
        """The latest calibration made at or before ``at`` (default now); by default only passed ones."""
        when = parse_date(at) if at is not None else _dt.datetime.now(_dt.timezone.utc)
        cands = [e for e in self.entries(device) if e.created <= when and (e.passed or not passed_only)]
        return cands[-1] if cands else None

    def drift(self, device: str) -> list[Drift]:
        """Drift between each pair of consecutive calibrations of the device."""
        entries = self.entries(device)
        return [drift_between(a, b) for a, b in zip(entries, entries[1:])]


def drift_between(before: Entry, after: Entry) -> Drift:
    from scipy.stats import chi2

    c1, c2 = before.load(), after.load()
    if (c2.input_units, c2.output_units) != (c1.input_units, c1.output_units):
        c2 = convert(c2, input_units=c1.input_units, output_units=c1.output_units)
    d = c2.theta() - c1.theta()
    z = maha = p = None
    if c1.covariance is not None and c2.covariance is not None and c1.covariance.shape == c2.covariance.shape == (9, 9):
        cov = c1.covariance + c2.covariance
        sd = np.sqrt(np.clip(np.diag(cov), 0, None))
        z = {n: float(v / s) if s > 0 else float("inf") for n, v, s in zip(PARAM_NAMES, d, sd)}
        maha = float(d @ np.linalg.pinv(cov) @ d)
        p = float(chi2.sf(maha, df=9))
    return Drift(
        before=before, after=after, days=(after.created - before.created).total_seconds() / 86400.0,
        delta=dict(zip(PARAM_NAMES, map(float, d))), z=z, mahalanobis=maha, p_value=p,
        units=(c1.input_units, c1.output_units),
    )
