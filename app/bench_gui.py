"""``accelcal bench gui``: the window under a 1 kHz simulated board, measured.

Prints a table: frame rate, GUI-thread CPU, sample-to-screen latency (from the moment the
simulated board produced a sample to the end of the frame that drew it), dropped samples
(every sample the board produced must reach the session file and the plot ring, in order),
and memory. ``--speed`` compresses time (``--speed 60 --duration 60`` is one simulated hour at
1 kHz in one minute: the memory line then answers "after a 1-hour session").
Runs offscreen by default; under ``xvfb-run`` it measures the 3D sphere too.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

import numpy as np


def _rss_mb() -> float:
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="accelcal bench gui", description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0, help="wall-clock seconds to run (default 30; 300 = 5 min)")
    ap.add_argument("--rate", type=float, default=1000.0, help="simulated sample rate in Hz (default 1000)")
    ap.add_argument("--speed", type=float, default=1.0, help="time compression of the simulated board (default 1)")
    ap.add_argument("--no-gl", action="store_true", help="use the 2D map even where OpenGL works")
    ap.add_argument("--3d", dest="sphere_3d", action="store_true",
                    help="show the 3D sphere even on software OpenGL (llvmpipe under Xvfb)")
    args = ap.parse_args(argv)
    if not args.speed > 0 or args.speed == float("inf"):
        ap.error(f"--speed must be a positive number, got {args.speed:g}")

    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6 import QtCore

    from app.gui.app import application
    from app.gui.backend import Backend
    from app.gui.main_window import default_window
    from app.gui.settings import Settings
    from calib_engine.session_io import read_session

    app = application()
    with tempfile.TemporaryDirectory(prefix="accelcal-bench-") as tmp:
        settings = Settings(QtCore.QSettings(os.path.join(tmp, "s.ini"), QtCore.QSettings.IniFormat))
        window = default_window(Backend(sessions_dir=Path(tmp)), settings, allow_gl=not args.no_gl,
                                gl_mode="always" if args.sphere_3d else "auto")
        window.resize(1280, 800)
        window.show()
        app.processEvents()
        rss0 = _rss_mb()
        # the device layer's simulated board (text frames through its parser and reader thread,
        # as a real board), time-compressed by --speed
        url = f"sim://?seed=3&rate={args.rate:g}&tour=1" + (f"&speed={args.speed:g}" if args.speed != 1 else "")
        if not window.connect_device(url, {"units": "g"}):
            print("could not connect to the simulated board")
            return 1
        c = window.controller
        stream = c.connection.stream
        lat: list[float] = []

        def on_frame() -> None:  # connected after the window's own slot: runs when the frame is drawn
            t_last = window.plot.last_drawn_t
            if not np.isfinite(t_last):
                return
            # t is board time anchored at the stream clock when the first sample arrived
            # (devices.timing): sped up, board time runs `speed` times faster than that clock
            anchor = stream.stream._stamper._dev_anchor
            h0 = anchor[1] if anchor is not None else 0.0
            lat.append(stream.stream.clock() - (h0 + (t_last - h0) / args.speed))

        c.frame.connect(on_frame)
        cpu0, wall0 = time.thread_time(), time.monotonic()
        frames0 = window.plot.frames_drawn
        while time.monotonic() - wall0 < args.duration:
            app.processEvents(QtCore.QEventLoop.AllEvents, 20)
            time.sleep(0.002)
        wall = time.monotonic() - wall0
        cpu = time.thread_time() - cpu0
        frames = window.plot.frames_drawn - frames0
        rss1 = _rss_mb()
        acq = c.connection.acquisition
        session = c.connection.session_path
        rows, _ = c.ring.latest()
        c.disconnect_device()
        rec = read_session(session)
        produced = stream.stream.transport.board.sent  # every sample the board sent, parsed or not
        rejected = stream.stats()["rejected"]
        dt = np.diff(rec.t)  # the board's own timestamps: a missing sample is a gap in t
        gaps = int(np.sum(np.round(dt * args.rate) - 1)) if len(dt) else 0
        window.close()
        app.processEvents()

    lat_ms = np.array(lat) * 1000 if lat else np.array([np.nan])
    sim_s = produced / args.rate
    table = [
        ("simulated input", f"{args.rate:g} Hz x{args.speed:g} for {wall:.0f} s ({sim_s:.0f} s of data)"),
        ("coverage view", window.coverage.view_description),
        ("frame rate", f"{frames / wall:.1f} fps"),
        ("GUI-thread CPU", f"{100 * cpu / wall:.1f} % of one core"),
        ("sample-to-screen latency", f"p50 {np.nanpercentile(lat_ms, 50):.0f} ms, p95 {np.nanpercentile(lat_ms, 95):.0f} ms, "
                                     f"max {np.nanmax(lat_ms):.0f} ms"),
        ("samples produced / processed", f"{produced:,} / {acq.stats.samples:,}"),
        ("samples in session file", f"{len(rec):,}"),
        ("dropped samples", f"{produced - len(rec) + gaps:,} (gaps in t: {gaps}, lines rejected: {rejected})"),
        ("rests found", f"{len(c.poses)}"),
        ("memory (RSS)", f"{rss0:.0f} MB after start, {rss1:.0f} MB at the end (+{rss1 - rss0:.0f} MB "
                         f"over {sim_s / 3600:.2f} h of data)"),
    ]
    w = max(len(k) for k, _ in table)
    print(f"{'metric':<{w}}  value")
    print(f"{'-' * w}  {'-' * 40}")
    for k, v in table:
        print(f"{k:<{w}}  {v}")
    return 0 if produced == len(rec) and gaps == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
