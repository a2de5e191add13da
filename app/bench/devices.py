"""Device-layer benchmark: parser throughput on one core, and end to end over a real pty.

``accelcal bench devices [--duration 60] [--rate 1000] [--wire binary|text|both] [--samples N]``

Rows:
- parse csv / plotter / motioncal: text lines fed in 4 KiB chunks to a configured parser
  (target >= 200k samples/s for csv);
- parse binary: AccelCal frames fed in 64 KiB chunks (target >= 1M samples/s);
- e2e pty: the simulated board in a separate process (``multiprocessing``, its own core)
  writing to a pseudo-terminal in real time, a ``SampleStream`` on the slave reading,
  parsing and buffering, a consumer pulling at 30 Hz; reports samples sent/received, drops
  (sent - received, and gaps in the device timestamps), and the CPU used by the reading
  process (percent of one core) and by the simulator process.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import resource
import time

import numpy as np

from devices.parsers import BinaryParser, CsvParser, MotionCalParser, PlotterParser, encode_frames


def _feed(parser, data: bytes, chunk: int) -> tuple[int, float]:
    t0 = time.perf_counter()
    n = 0
    for i in range(0, len(data), chunk):
        n += len(parser.feed(data[i : i + chunk]))
    n += len(parser.finish())
    return n, time.perf_counter() - t0


def text_data(n: int, kind: str, rng: np.random.Generator) -> bytes:
    acc = rng.normal(0, 0.6, (n, 3))
    t = np.arange(n) * 1e-3
    if kind == "csv":
        body = ("%.6f,%.6f,%.6f,%.6f,%.2f\n" * n) % tuple(
            np.column_stack([t, acc, 25 + rng.normal(0, 0.1, n)]).ravel().tolist())
        return b"t,ax,ay,az,temp\n" + body.encode()
    if kind == "plotter":
        body = ("ax:%.5f ay:%.5f az:%.5f\n" * n) % tuple(acc.ravel().tolist())
        return body.encode()
    raw = np.rint(acc * 8192).astype(int)
    rows = np.column_stack([raw, np.zeros((n, 6), int)])
    return (("Raw:" + ",".join(["%d"] * 9) + "\n") * n % tuple(rows.ravel().tolist())).encode()


def bench_parsers(n_text: int, n_binary: int) -> list[tuple[str, int, float, str]]:
    rng = np.random.default_rng(0)
    rows = []
    for kind, parser, target in (("csv", CsvParser(), 200e3), ("plotter", PlotterParser(), None),
                                 ("motioncal", MotionCalParser(), None)):
        m = n_text if kind == "csv" else max(1, n_text // 4)
        data = text_data(m, kind, rng)
        got, dt = _feed(parser, data, 4096)
        assert got == m, f"{kind}: decoded {got} of {m}"
        rows.append((f"parse {kind}", got, got / dt, f">= {target / 1e3:.0f}k/s" if target else "-"))
    acc = rng.integers(-20000, 20000, (n_binary, 3))
    data = encode_frames(acc, 25 + rng.normal(0, 0.1, n_binary), np.arange(n_binary) * 1000)
    parser = BinaryParser()
    got, dt = _feed(parser, data, 65536)
    assert got == n_binary, f"binary: decoded {got} of {n_binary}"
    rows.append(("parse binary", got, got / dt, ">= 1000k/s"))
    return rows


def bench_pty(duration: float, rate: float, wire: str) -> dict:
    """The simulator in another process on a pty, read by a SampleStream here."""
    from devices.stream import SampleStream
    from devices.virtual_port import serve_pty

    child0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    proc = ctx.Process(target=serve_pty, args=({"rate": rate, "wire": wire, "seed": 7}, q, None, duration), daemon=True)
    proc.start()
    path = q.get(timeout=30)
    stream = SampleStream(path, format=wire if wire == "binary" else "csv", reconnect=False).start()
    sub = stream.subscribe("bench")
    batches = []
    cpu0 = time.process_time()
    wall0 = time.monotonic()
    done = None
    while done is None:
        b = sub.pull(timeout=1 / 30)
        if len(b):
            batches.append(b)
        try:
            msg = q.get_nowait()
            if isinstance(msg, tuple) and msg[0] == "done":
                done = msg[1]
        except Exception:  # noqa: BLE001 - queue.Empty
            pass
        if time.monotonic() - wall0 > duration + 30:
            break
    time.sleep(0.2)
    b = sub.pull()
    if len(b):
        batches.append(b)
    wall = time.monotonic() - wall0
    cpu = time.process_time() - cpu0
    stream.stop()
    proc.join(5)
    child = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = np.concatenate([x.t for x in batches]) if batches else np.empty(0)
    received = len(t)
    gaps = int((np.diff(t) > 1.5 / rate).sum()) if received > 1 else 0
    st = stream.stats()
    return {"wire": wire, "rate": rate, "duration": wall, "sent": done, "received": received,
            "drops": (done - received) if done is not None else None, "gaps": gaps, "rejected": st.rejected_total,
            "cpu_reader_pct": 100 * cpu / wall, "cpu_sim_pct": 100 * (child.ru_utime + child.ru_stime - child0.ru_utime - child0.ru_stime) / wall}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="accelcal bench devices", description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="end-to-end pty run, seconds (default 60)")
    ap.add_argument("--rate", type=float, default=1000.0, help="simulated board rate, Hz (default 1000)")
    ap.add_argument("--wire", choices=("binary", "text", "both"), default="both")
    ap.add_argument("--samples", type=int, default=200_000, help="text lines per parse row (binary: 5x)")
    ap.add_argument("--no-pty", action="store_true", help="parsers only")
    args = ap.parse_args(argv)

    print(f"{'benchmark':<16} {'samples':>10} {'samples/s':>14} {'target':>12}")
    ok = True
    for name, n, rate, target in bench_parsers(args.samples, 5 * args.samples):
        print(f"{name:<16} {n:>10} {rate:>14,.0f} {target:>12}")
        if name == "parse csv" and rate < 200e3 or name == "parse binary" and rate < 1e6:
            ok = False
    if not args.no_pty:
        print()
        print(f"{'e2e pty':<10} {'rate Hz':>8} {'seconds':>8} {'sent':>8} {'received':>9} {'drops':>6} "
              f"{'gaps':>5} {'rejected':>8} {'CPU reader':>11} {'CPU sim':>8}")
        wires = ("binary", "text") if args.wire == "both" else (args.wire,)
        for w in wires:
            r = bench_pty(args.duration, args.rate, w)
            print(f"{w:<10} {r['rate']:>8.0f} {r['duration']:>8.1f} {r['sent']!s:>8} {r['received']:>9} "
                  f"{r['drops']!s:>6} {r['gaps']:>5} {r['rejected']:>8} {r['cpu_reader_pct']:>10.1f}% "
                  f"{r['cpu_sim_pct']:>7.1f}%")
            if r["drops"] != 0 or r["gaps"] != 0:
                ok = False
    return 0 if ok else 1


