"""Benchmark: the record store at production scale (100k records), SQLite and PostgreSQL.

For each back end, on an empty store: (1) records/s through ``Store.add``, one transaction each,
as ``calibrate --store`` and ``batch --store`` write (validate, serialise, insert, commit);
(2) records/s through ``Store.add_many`` (500 per transaction, each validated: ``history import``);
(3) filled to ``--records`` with rows made from the same document by text substitution and
inserted with executemany (validating 100k documents would take minutes and measure the JSON
encoder, not the store; every row is still parsed and validated when it is read); (4) on the full store, "in force at a date" latency (median and 95th percentile over random
devices and dates) and the time to list one device's records; (5) the store's size. Documents
are a real calibration (simulated board, GNLS solve, 26 rests) under ``--devices`` ids, one
in ten failing its gates. PostgreSQL: ``--pg URL`` (an empty database), else a temporary server
(``pg_temp.TempPostgres``, fsync on, unix socket); without one the row says why.
Run: ``accelcal bench store [--records 100000] [--devices 1000] [--single 200] [--bulk 2000] [--queries 2000] [--pg URL]``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import random
import statistics
import tempfile
import time
from pathlib import Path
from typing import Iterator


def template() -> dict:
    """One real calibration document (simulated board, default pipeline)."""
    from calib_engine.pipeline import CalibrateOptions, calibrate_recording
    from calib_engine.sim.simulate import simulate_recording

    rec, _ = simulate_recording(seed=7, units="counts")
    return calibrate_recording(rec, CalibrateOptions()).to_dict()


BASE = _dt.datetime(2020, 1, 1, tzinfo=_dt.timezone.utc)


def documents(doc: dict, n: int, devices: int, start: int = 0) -> Iterator[dict]:
    """``n`` distinct documents: device k % devices, one every 17 minutes, every tenth failed."""
    for k in range(start, start + n):
        q = {**doc.get("quality", {}), "pass": k % 10 != 0}
        yield {**doc, "device": {"id": f"board-{k % devices:05d}", "serial": f"SN{k:08d}"},
               "created": (BASE + _dt.timedelta(minutes=17 * k)).isoformat(),
               "quality": q, "source": {"file": f"/sessions/{k}.csv", "sha256": f"{k:064x}"}}


def fill(store, doc: dict, n: int, devices: int, start: int, chunk: int = 5000) -> None:
    """Append rows ``start`` .. ``start + n`` of ``documents`` straight into the table (same columns,
    digests and supersedes chains as ``Store.add`` would give; see the module docstring)."""
    import hashlib
    import json

    from calib_engine.production.store_records import RECORD_VERSION, TABLE, epoch_us, now_iso

    texts = {}
    for passed in (True, False):
        d = {**doc, "device": {"id": "@DEV@", "serial": "@SER@"}, "created": "@CREATED@",
             "quality": {**doc.get("quality", {}), "pass": passed}, "source": {"file": "@FILE@", "sha256": "@SHA@"}}
        texts[passed] = json.dumps(d, allow_nan=False, separators=(",", ":"))
    rows_sql = store._rows(f"SELECT device, MAX(id) FROM {TABLE} WHERE passed = 1 GROUP BY device")
    last = {dev: rid for dev, rid in rows_sql}
    next_id = int(store._rows(f"SELECT COALESCE(MAX(id), 0) FROM {TABLE}")[0][0]) + 1
    cols = ("id", "record_version", "device", "serial", "station", "operator", "created", "created_us", "passed",
            "document", "digest", "session_sha256", "session_location", "stored_at", "supersedes")
    sql = store.backend.sql(f"INSERT INTO {TABLE} ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))})")
    batch = []

    def flush(conn) -> None:
        store._write(conn, lambda c: c.cursor().executemany(sql, batch))
        batch.clear()

    conn = store._connection()
    for k in range(start, start + n):
        dev, serial, passed = f"board-{k % devices:05d}", f"SN{k:08d}", k % 10 != 0
        created = BASE + _dt.timedelta(minutes=17 * k)
        sha = f"{k:064x}"
        text = (texts[passed].replace("@DEV@", dev).replace("@SER@", serial).replace("@CREATED@", created.isoformat())
                .replace("@FILE@", f"/sessions/{k}.csv").replace("@SHA@", sha))
        rid = next_id
        next_id += 1
        batch.append((rid, RECORD_VERSION, dev, serial, "bench", "bench", created.isoformat(timespec="microseconds"),
                      epoch_us(created), int(passed), text, hashlib.sha256(text.encode()).hexdigest(), sha,
                      f"/sessions/{k}.csv", now_iso(), last.get(dev) if passed else None))
        if passed:
            last[dev] = rid
        if len(batch) >= chunk:
            flush(conn)
    if batch:
        flush(conn)
    if store.backend.name == "postgresql":  # explicit ids: move the identity on past them
        conn.execute(f"SELECT setval(pg_get_serial_sequence('{TABLE}', 'id'), (SELECT MAX(id) FROM {TABLE}))")


def _size_mb(store) -> float:
    from calib_engine.production.store_sqlite import SQLiteBackend

    if isinstance(store.backend, SQLiteBackend):
        p = store.backend.path
        return sum(os.path.getsize(x) for x in (p, Path(f"{p}-wal")) if x.exists()) / 1e6
    return store._run(lambda c: c.execute("SELECT pg_database_size(current_database())").fetchone()[0]) / 1e6


def run_one(url: str, doc: dict, records: int, devices: int, single: int, bulk: int, queries: int) -> dict:
    from calib_engine.calibration.result import Calibration
    from calib_engine.production.store import open_store

    out: dict = {}
    with open_store(url) as s:
        cal = Calibration.from_dict(doc)
        t = time.perf_counter()
        for d in documents(doc, single, devices):
            cal.device, cal.created, cal.quality, cal.source = d["device"], d["created"], d["quality"], d["source"]
            s.add(cal)
        out["add"] = single / (time.perf_counter() - t)
        t = time.perf_counter()
        s.add_many(documents(doc, bulk, devices, start=single))
        out["bulk"] = bulk / (time.perf_counter() - t)
        t = time.perf_counter()
        fill(s, doc, records - single - bulk, devices, start=single + bulk)
        out["fill"] = (records - single - bulk) / (time.perf_counter() - t)
        out["count"] = s.count()
        rng = random.Random(1)
        span_min = 17 * records
        lat = []
        for _ in range(queries):
            dev = f"board-{rng.randrange(devices):05d}"
            at = BASE + _dt.timedelta(minutes=rng.uniform(0, span_min))
            t = time.perf_counter()
            s.in_force(dev, at)
            lat.append(time.perf_counter() - t)
        lat.sort()
        out["median_ms"] = 1e3 * statistics.median(lat)
        out["p95_ms"] = 1e3 * lat[int(0.95 * (len(lat) - 1))]
        t = time.perf_counter()
        out["list_n"] = len(s.entries("board-00001"))
        out["list_ms"] = 1e3 * (time.perf_counter() - t)
        out["size_mb"] = _size_mb(s)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="accelcal bench store", description=__doc__.split("\n\n")[0])
    ap.add_argument("--records", type=int, default=100_000)
    ap.add_argument("--devices", type=int, default=1000)
    ap.add_argument("--single", type=int, default=200, help="records written by Store.add, one transaction each")
    ap.add_argument("--bulk", type=int, default=2000, help="records written by Store.add_many")
    ap.add_argument("--queries", type=int, default=2000)
    ap.add_argument("--pg", help="PostgreSQL URL of an empty database (default: a temporary server)")
    args = ap.parse_args(argv)
    if args.single + args.bulk > args.records:
        ap.error("--single + --bulk must not exceed --records")
    doc = template()
    print(f"{args.records} records of {args.devices} devices; documents {len(str(doc)) // 1000} kB of JSON "
          f"({len(doc.get('poses', []))} rests); {os.cpu_count()} CPUs")
    print()
    head = (f"{'back end':12s} {'records':>8s} {'add rec/s':>10s} {'add_many rec/s':>14s} {'fill rows/s':>11s} "
            f"{'in force ms':>12s} {'p95 ms':>7s} {'list ms':>8s} {'size MB':>8s}")
    print(head + "\n" + "-" * len(head))

    def row(name: str, r: dict) -> None:
        print(f"{name:12s} {r['count']:8d} {r['add']:10.0f} {r['bulk']:14.0f} {r['fill']:11.0f} {r['median_ms']:12.2f} "
              f"{r['p95_ms']:7.2f} {r['list_ms']:8.1f} {r['size_mb']:8.0f}", flush=True)

    with tempfile.TemporaryDirectory(prefix="accelcal-bench-store-") as tmp:
        row("sqlite", run_one(f"sqlite:///{tmp}/bench.db", doc, args.records, args.devices, args.single, args.bulk, args.queries))
        if args.pg:
            row("postgresql", run_one(args.pg, doc, args.records, args.devices, args.single, args.bulk, args.queries))
        else:
            from app.bench.pg_temp import PostgresUnavailable, TempPostgres

            try:
                with TempPostgres(fsync=True) as pg:
                    row("postgresql", run_one(pg.create_database("bench"), doc, args.records, args.devices,
                                              args.single, args.bulk, args.queries))
            except PostgresUnavailable as e:
                print(f"{'postgresql':12s} not run: {e}")
    print()
    print("add: Store.add, one transaction (and fsync) per record; add_many: 500 per transaction, each validated;")
    print("fill: rows inserted directly up to the record count (module docstring);")
    print("in force: Store.in_force(device, random date) on the full store; list: entries() of one device")
    print(f"({args.records // args.devices} records, each document parsed and validated).")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
