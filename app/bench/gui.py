"""``accelcal bench gui``: the window under a 1 kHz simulated board, measured.

First, unless ``--startup-runs 0``, the start-up of fresh ``accelcal gui --demo`` processes: seconds to
the first paint, the first live sample on screen and an interactive window, beside an empty Qt
window's first paint (``accelcal bench startup`` prints the same table). Then a table: frame rate, GUI-thread CPU, sample-to-screen latency (from the moment the
simulated board produced a sample to the end of the frame that drew it), dropped samples
(every sample the board produced must reach the session file, in order),
and memory. ``--speed`` compresses time (``--speed 60 --duration 60`` is one simulated hour at
1 kHz in one minute: the memory line then answers "after a 1-hour session").
Runs offscreen by default; under ``xvfb-run`` it measures the 3D sphere too.

Staying fast as the session grows: the run is measured twice, for ``--phase`` seconds at the
start (after ``--warmup``, the plot's time window filling) and again after ``--poses`` rests
(300 by default) were handed to the window through the acquisition's own queue, as the
detector hands them, while the board keeps streaming. Each time it prints, per view (the
live plot, the 2D map, the 3D sphere when it is shown), paints per second and the GUI-thread
cost of one paint, plus the window's frame rate, GUI-thread CPU and its longest frame gap.
Pass ``--3d`` under Xvfb to measure the sphere on software OpenGL, ``--size 1920x1080`` for a
full-HD window. Unless ``--no-solve``, the injected rests are solved, so every rest found in the
second phase re-solves in the background and hands its result to the GUI thread (the solve
hand-over, the result's views, the guidance): the longest frame gap then shows a stall that
the mean frame rate hides.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

TARGET_FPS = {"live plot": 30.0, "2D map": 30.0, "3D sphere": 20.0}
TARGET_WINDOW_FPS = {"2D": 25.0, "3D": 15.0}  # issue 19, on this machine's software renderer, at 300 rests
TARGET_CPU_PERCENT = 50.0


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
    ap.add_argument("--poses", type=int, default=300, help="rests handed to the window before the second "
                    "measurement (default 300; 0: measure once, as the session starts)")
    ap.add_argument("--phase", type=float, default=None,
                    help="seconds of each measurement, at the start and after --poses (default: duration / 3)")
    ap.add_argument("--warmup", type=float, default=None,
                    help="seconds before the first measurement (default: the plot's 10 s window, at most duration / 3)")
    ap.add_argument("--3d", dest="sphere_3d", action="store_true",
                    help="show the 3D sphere even on software OpenGL (llvmpipe under Xvfb)")
    ap.add_argument("--size", default="1280x800", help="window size WxH (default 1280x800; 1920x1080 for a full-HD screen)")
    ap.add_argument("--no-solve", action="store_true",
                    help="do not solve the injected rests (by default they are solved, so every rest found "
                         "afterwards re-solves in the background and the result comes back to the GUI thread, as "
                         "in a live session)")
    ap.add_argument("--startup-runs", type=int, default=3,
                    help="fresh `accelcal gui --demo` processes timed to their first live sample (0: none)")
    args = ap.parse_args(argv)
    try:
        size = tuple(int(v) for v in args.size.lower().split("x"))
        assert len(size) == 2 and min(size) > 0
    except (ValueError, AssertionError):
        ap.error(f"--size takes WxH, e.g. 1920x1080, got {args.size!r}")
    if not args.speed > 0 or args.speed == float("inf"):
        ap.error(f"--speed must be a positive number, got {args.speed:g}")
    if args.poses < 0:
        ap.error(f"--poses must be 0 or more, got {args.poses}")

    if args.startup_runs > 0:  # before this process starts Qt: the children have the machine to themselves
        from app.bench.startup import gui_table, pyc_cache

        with pyc_cache():
            print(gui_table(args.startup_runs))
        print()
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6 import QtCore

    from app.gui.app import application
    from app.model.backend import Backend
    from app.gui.main_window import default_window
    from app.gui.settings import Settings
    from calib_engine.sessions.reader import read_session

    app = application()
    from app.gui.qt import opengl_problem

    meter = PaintMeter(with_gl=not args.no_gl and opengl_problem() is None)
    with tempfile.TemporaryDirectory(prefix="accelcal-bench-") as tmp:
        settings = Settings(QtCore.QSettings(os.path.join(tmp, "s.ini"), QtCore.QSettings.IniFormat))
        window = default_window(Backend(sessions_dir=Path(tmp)), settings, allow_gl=not args.no_gl,
                                gl_mode="always" if args.sphere_3d else "auto")
        window.resize(*size)
        window.ask_on_close = False  # a measurement, not a session: closing must not wait for a dialog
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
        meter.watch(window)
        phase = args.phase if args.phase is not None else args.duration / 3
        warmup = args.warmup if args.warmup is not None else min(window.plot.window_s / args.speed, args.duration / 3)
        phases: list[dict] = []
        all_gaps: list[float] = []
        solves = [0]
        c.solved.connect(lambda _o: solves.__setitem__(0, solves[0] + 1))

        def pump(seconds: float) -> None:
            t0 = time.monotonic()
            while time.monotonic() - t0 < seconds:
                app.processEvents(QtCore.QEventLoop.AllEvents, 20)
                time.sleep(0.002)

        def measure(name: str) -> None:
            meter.reset()
            f0, t0, cpu_0 = window.plot.frames_drawn, time.monotonic(), time.thread_time()
            pump(phase)
            dt = time.monotonic() - t0
            phases.append({"name": name, "rests": len(c.poses), "wall": dt, "cpu": time.thread_time() - cpu_0,
                           "frames": window.plot.frames_drawn - f0, "views": meter.summary(dt),
                           "gap_ms": meter.longest_gap_ms(), "gap_p99_ms": meter.gap_percentile_ms(99),
                           "solves": solves[0]})
            all_gaps.append(meter.longest_gap_ms())

        cpu0, wall0 = time.thread_time(), time.monotonic()
        frames0 = window.plot.frames_drawn
        pump(warmup)
        measure("start")
        if args.poses:
            t_inject = time.monotonic()
            inject_rests(c, args.poses)
            pump(0.2)
            inject_s = time.monotonic() - t_inject
            if not args.no_solve:  # from here on every new rest re-solves, as in a live session
                window.solve()
                pump(1.0)
            solves[0] = 0
            measure(f"after {len(c.poses)} rests")
        rest_s = args.duration - (time.monotonic() - wall0)
        if rest_s > 0:
            pump(rest_s)
        wall = time.monotonic() - wall0
        cpu = time.thread_time() - cpu0
        frames = window.plot.frames_drawn - frames0
        meter.remove()
        rss1 = _rss_mb()
        acq = c.connection.acquisition
        session = c.connection.session_path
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
        ("window size", f"{size[0]}x{size[1]}"),
        ("frame rate", f"{frames / wall:.1f} fps"),
        ("longest frame gap", f"{max(all_gaps, default=float('nan')):.0f} ms (measured phases)"),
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
    print()
    print(growth_table(phases))
    if args.poses:
        print(f"({args.poses} rests handed to the window in one batch; taking them in took {inject_s:.2f} s "
              "of the GUI thread, once)")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores: on a shared machine compare the "
          "phases of one run, not runs")
    return 0 if produced == len(rec) and gaps == 0 else 1


def inject_rests(controller, n: int, seed: int = 11) -> None:
    """Hand ``n`` rests to the controller through the acquisition's pose queue (what the live
    detector does), so the window takes them by its normal path: session, coverage, guidance,
    the poses table and every view. Directions spread over the sphere (the tour's), means in g
    with a rest's noise; their times lie before the plot's window, as a long session's do."""
    from calib_engine.poses import Pose
    from calib_engine.sim.render import tour_directions

    acq = controller.connection.acquisition
    d = tour_directions(n, seed=seed)
    t_now = acq.stats.last_t if np.isfinite(acq.stats.last_t) else 0.0
    sd = 4e-3
    for i in range(n):
        t0 = t_now - 100.0 - 4.0 * (n - i)
        acq.poses.put(Pose(t_start=t0, t_end=t0 + 2.0, n=2000, mean=d[i].copy(), cov=np.eye(3) * sd * sd,
                           mean_cov=np.eye(3) * sd * sd / 2000))


class PaintMeter:
    """Paints per view: how many, and the GUI-thread time each took (wall and CPU).

    The views are pyqtgraph ``GraphicsView`` widgets (the live plot, the 2D map) and
    ``GLViewWidget`` (the 3D sphere); their paint methods are wrapped for the run. A view
    repaints only when something on it changed (the map and the sphere stay still while the
    board rests), so its paints per second can be below the frame
    rate without it being slow: the cost per paint says what it could reach.
    """

    def __init__(self, with_gl: bool):
        """Wrap the paint methods before any view is built (Qt binds overrides when it builds one)."""
        import pyqtgraph as pg

        from app.gui.trace_view import TraceView

        self.names: dict[int, str] = {}
        classes = [(pg.GraphicsView, "paintEvent"), (TraceView, "paintEvent")]  # the map; the live plot
        if with_gl:
            from pyqtgraph.opengl.GLViewWidget import GLViewMixin

            classes.append((GLViewMixin, "paintGL"))  # the sphere's scene (a GL window) paints through it
        for cls, meth in classes:
            setattr(cls, meth, self._wrap(getattr(cls, meth)))
        self.reset()

    def watch(self, window) -> None:
        self.names = {id(window.plot.plot): "live plot", id(window.coverage.map): "2D map"}
        if window.coverage.sphere is not None and window.coverage.uses_gl:
            sphere = window.coverage.sphere
            self.names[id(getattr(sphere, "scene", sphere))] = "3D sphere"  # the GL scene inside the view
        window.controller.frame.connect(lambda: self.frame_times.append(time.monotonic()))

    def _wrap(self, orig):
        meter = self

        def wrapped(view, *a, **k):
            w0, c0 = time.perf_counter(), time.thread_time()
            try:
                return orig(view, *a, **k)
            finally:
                name = meter.names.get(id(view))
                if name is not None:
                    rec = meter.paints.setdefault(name, [])
                    rec.append((time.perf_counter() - w0, time.thread_time() - c0))

        return wrapped

    def reset(self) -> None:
        self.paints: dict[str, list[tuple[float, float]]] = {}
        self.frame_times = []

    def summary(self, seconds: float) -> dict:
        out = {}
        for name in self.names.values():
            rec = np.array(self.paints.get(name, []), float).reshape(-1, 2)
            out[name] = {"fps": len(rec) / seconds, "wall_ms": 1000 * float(np.mean(rec[:, 0])) if len(rec) else np.nan,
                         "cpu_ms": 1000 * float(np.mean(rec[:, 1])) if len(rec) else np.nan}
        return out

    def longest_gap_ms(self) -> float:
        t = np.array(self.frame_times)
        return 1000 * float(np.max(np.diff(t))) if len(t) > 1 else float("nan")

    def gap_percentile_ms(self, q: float) -> float:
        t = np.array(self.frame_times)
        return 1000 * float(np.percentile(np.diff(t), q)) if len(t) > 1 else float("nan")

    def remove(self) -> None:
        """Stop counting. The wrappers stay (they then only pass through): Qt keeps calling the
        override it bound when each view was built, and putting the original back under it fails."""
        self.names = {}


def growth_table(phases: list[dict]) -> str:
    """Start against after N rests: per view paints/s and ms per paint; the window's frame rate,
    GUI-thread CPU and longest gap between frames."""
    head = f"{'phase':<18} {'view':<10} {'paints/s':>8} {'ms/paint wall':>13} {'ms/paint CPU':>12}  target"
    lines = [head, "-" * len(head)]
    for ph in phases:
        for name, v in ph["views"].items():
            lines.append(f"{ph['name']:<18} {name:<10} {v['fps']:8.1f} {v['wall_ms']:13.1f} {v['cpu_ms']:12.1f}  "
                         f">= {TARGET_FPS[name]:.0f} fps")
        target = TARGET_WINDOW_FPS["3D" if "3D sphere" in ph["views"] else "2D"]
        lines.append(f"{ph['name']:<18} {'window':<10} {ph['frames'] / ph['wall']:8.1f} {'':>13} {'':>12}  "
                     f">= {target:.0f} fps; "
                     f"GUI-thread CPU {100 * ph['cpu'] / ph['wall']:.0f} % (< {TARGET_CPU_PERCENT:.0f} %), "
                     f"longest gap {ph['gap_ms']:.0f} ms (p99 {ph['gap_p99_ms']:.0f} ms); {ph['rests']} rests, "
                     f"{ph['solves']} re-solves")
    lines.append("(the map and the sphere repaint only when the cursor, a rest or the next pose moved, so their "
                 "paints/s follow the board; the window's frames/s is the rate every view keeps up with)")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
