"""``accelcal bench startup``: what starting the command line costs, beside ``import numpy``.

``accelcal bench startup [--repeat R] [--realdata DIR] [--top N]`` runs, as separate processes
(the interpreter this runs in, with ``-m app``), R times each:

- ``python -c "import numpy"``: the baseline, measured in the same run because absolute times
  drift on a shared machine; then the same with one BLAS thread, as ``accelcal`` runs it
  (calib_engine/support/blas_threads.py: OpenBLAS's per-core threads cost CPU at import and nothing
  else here);
- ``accelcal --version`` and ``accelcal --help`` (target: --version <= 0.1 s);
- the README's ``accelcal calibrate realdata/imu_tk/xsens_acc.mat ...`` (target: <= 0.27 s CPU,
  whole process: imu_tk's calibrateAcc on the same file) when the real data are present;
- unless ``--no-gui``: ``accelcal gui --demo`` (``ACCELCAL_FIRST_PAINT=exit``, app/gui/first_paint.py):
  seconds from process start to the first paint, the first live sample on screen and an
  interactive window (issue 24: both of the last two under 1.5 s at low load), beside the
  first paint of an empty Qt main window (the floor: Python, PySide6 and a window), on the
  display this runs on (``xvfb-run`` for the OpenGL sphere), else offscreen; then when the
  plots that wait for pyqtgraph were built, and the longest pause of the window until then;

and prints CPU (user + system of the child) and wall seconds, the best of R, with the ratio to
the baseline. Bytecode is cached (in a temporary ``PYTHONPYCACHEPREFIX``, after one warm-up run
of each command) as it is for an installed package, even where ``PYTHONDONTWRITEBYTECODE`` is
set: without it every run compiles our sources again (``--no-pyc`` measures that). Then ``python -X importtime`` of the calibrate command (of ``--version`` without
the real data) names the heaviest imports: the N costliest that the command itself pulls in
(cumulative, best of R), and the costliest single modules (self time).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from calib_engine.support.blas_threads import BLAS_THREAD_VARIABLES, user_environment

_PROJECT = Path(__file__).resolve().parents[2]  # the source tree (app/bench/startup.py is two below it)
_DEFAULT_REALDATA = _PROJECT.parent / "shared" / "realdata"
CALIBRATE_ARGS = ["--units", "counts", "--gravity", "9.81744", "--output-units", "m/s^2",
                  "--nominal-offset", "32768", "--model", "upper-triangular"]
TARGETS = {"accelcal --version": 0.1, "accelcal calibrate xsens_acc.mat": 0.27}
GUI_TARGETS = {"first live sample": 1.5, "interactive": 1.5}
_GUI_TIME = re.compile(r"^(first paint|first live sample|interactive|plots built|longest pause): ([0-9.]+) s"
                       r"(?: after process start)?$", re.M)
# the floor of a window's first paint: the interpreter, PySide6, one empty main window
_EMPTY_WINDOW = """
import os, sys
from PySide6 import QtWidgets
from app.gui.first_paint import process_age_s
app = QtWidgets.QApplication(sys.argv[:1])
w = QtWidgets.QMainWindow(); w.resize(1280, 800)
class Probe(QtWidgets.QWidget):
    def paintEvent(self, ev):
        print(f"first paint: {process_age_s():.3f} s after process start", file=sys.stderr, flush=True)
        app.quit()
w.setCentralWidget(Probe()); w.show(); app.exec()
"""
# What every interpreter imports before running anything (the baseline pays for them too).
_STARTUP = {"site", "encodings", "_frozen_importlib_external", "zipimport", "codecs", "io", "abc", "_io",
            "marshal", "posix", "_signal", "time", "_codecs", "_abc", "_thread", "_warnings", "_weakref",
            "_imp", "winreg", "encodings.utf_8", "encodings.latin_1", "_distutils_hack"}
_LINE = re.compile(r"^import time:\s+(\d+) \|\s+(\d+) \|( *)(\S+)\s*$")


_PYC: dict[str, str] = {}  # PYTHONPYCACHEPREFIX for the children (empty: as the environment says)


def _env(extra: dict | None = None) -> dict:
    """The child's environment: the user's (without the BLAS thread limit ``accelcal`` set for
    itself), this source tree first on the path, as the tests run it, the bytecode cache chosen
    in ``main``, and ``extra``."""
    path = os.environ.get("PYTHONPATH", "")
    env = user_environment()
    env["PYTHONPATH"] = str(_PROJECT) + (os.pathsep + path if path else "")
    env.update(extra or {})
    if _PYC:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env.update(_PYC)
    return env


def run_timed(cmd: list[str], extra_env: dict | None = None,
              timeout: float | None = None) -> tuple[float, float, subprocess.CompletedProcess]:
    """(CPU s of the child, wall s, result) of one run of ``cmd``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    w0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=_env(extra_env), cwd=_PROJECT, timeout=timeout)
    wall = time.perf_counter() - w0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall, proc


def best_of(cmd: list[str], repeat: int, extra_env: dict | None = None) -> tuple[float, float, int]:
    """Best CPU and best wall seconds over ``repeat`` runs, and the exit status of the last."""
    cpu = wall = float("inf")
    code = 0
    for _ in range(repeat):
        c, w, proc = run_timed(cmd, extra_env)
        cpu, wall, code = min(cpu, c), min(wall, w), proc.returncode
    return cpu, wall, code


def parse_importtime(stderr: str) -> list[tuple[str, int, int, int]]:
    """``(module, self us, cumulative us, depth)`` for every line ``-X importtime`` printed."""
    out = []
    for line in stderr.splitlines():
        m = _LINE.match(line)
        if m:
            out.append((m.group(4), int(m.group(1)), int(m.group(2)), (len(m.group(3)) - 1) // 2))
    return out


def heaviest(rows: list[tuple[str, int, int, int]], n: int) -> tuple[list[tuple[str, int]], list[tuple[str, int]]]:
    """The ``n`` costliest imports the command pulls in itself (depth 0 in the import tree,
    interpreter start-up left out; cumulative us) and the ``n`` costliest modules (self us)."""
    top = [(name, cum) for name, _, cum, depth in rows if depth == 0 and name not in _STARTUP]
    own = [(name, own) for name, own, _, _ in rows if name.split(".")[0] not in _STARTUP]
    return sorted(top, key=lambda r: -r[1])[:n], sorted(own, key=lambda r: -r[1])[:n]


def importtime(cmd: list[str], repeat: int) -> list[tuple[str, int, int, int]]:
    """``parse_importtime`` of ``cmd`` run with ``-X importtime``, best (smallest) time per module."""
    best: dict[str, tuple[str, int, int, int]] = {}
    for _ in range(repeat):
        proc = subprocess.run([cmd[0], "-X", "importtime", *cmd[1:]], capture_output=True, text=True,
                              env=_env(), cwd=_PROJECT)
        for row in parse_importtime(proc.stderr):
            old = best.get(row[0])
            best[row[0]] = row if old is None else (row[0], min(old[1], row[1]), min(old[2], row[2]), row[3])
    return list(best.values())


def gui_times(cmd: list[str], repeat: int) -> tuple[dict[str, list[float]], float, int]:
    """Seconds of each start-up event ``cmd`` prints, one per run of ``repeat`` runs (after one
    warm-up run that writes the bytecode), the least CPU seconds of a run, and how many runs
    reported their events."""
    seen_all: dict[str, list[float]] = {}
    cpu = float("inf")
    complete = 0
    with tempfile.TemporaryDirectory(prefix="accelcal-bench-gui-") as home:
        extra = {"ACCELCAL_FIRST_PAINT": "exit", "HOME": home, "XDG_CONFIG_HOME": home, "XDG_DATA_HOME": home,
                 "ACCELCAL_SESSIONS_DIR": os.path.join(home, "sessions")}
        if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
            extra["QT_QPA_PLATFORM"] = "offscreen"
        for i in range(repeat + 1):
            try:
                c, _, proc = run_timed(cmd, extra, timeout=60)
            except subprocess.TimeoutExpired:
                continue
            seen = {m.group(1): float(m.group(2)) for m in _GUI_TIME.finditer(proc.stderr)}
            if i == 0 or not seen:
                continue
            complete += 1
            cpu = min(cpu, c)
            for k, v in seen.items():
                seen_all.setdefault(k, []).append(v)
    return seen_all, cpu, complete


def gui_table(repeat: int) -> str:
    """The window's start-up rows (see the module doc): the best run of each event, which the
    target is judged on, and the median run beside it (this machine's spread is wide)."""
    py = sys.executable
    floor, floor_cpu, _ = gui_times([py, "-c", _EMPTY_WINDOW], repeat)
    demo, demo_cpu, runs = gui_times([py, "-m", "app", "gui", "--demo"], repeat)
    nan = [float("nan")]
    base = min(floor.get("first paint", nan))
    rows = [("empty Qt window: first paint", f"{base:.3f}", f"{statistics.median(floor.get('first paint', nan)):.3f}",
             "1.00", "-", "-", f"{floor_cpu:.2f}")]
    for what in ("first paint", "first live sample", "interactive", "plots built", "longest pause"):
        values = demo.get(what, nan)
        v = min(values)
        target = GUI_TARGETS.get(what)
        ratio = "-" if what == "longest pause" else f"{v / base:.2f}"  # a duration, not a moment
        rows.append((f"accelcal gui --demo: {what}", f"{v:.3f}", f"{statistics.median(values):.3f}", ratio,
                     f"<= {target:g}" if target else "-", ("yes" if v <= target else "NO") if target else "-",
                     f"{demo_cpu:.2f}" if what == "interactive" else ""))
    where = "offscreen" if not os.environ.get("DISPLAY") else f"display {os.environ['DISPLAY']}"
    return (f"window start-up ({where}), seconds after process start (the longest pause: seconds), best and median of "
            f"{repeat} ({runs} complete); "
            f"load average {os.getloadavg()[0]:.2f}\n"
            + _table(("event", "best s", "median s", "x empty window", "target s", "met", "CPU s (whole run)"), rows))


def _table(head: tuple[str, ...], rows: list[tuple[str, ...]]) -> str:
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths)), "  ".join("-" * w for w in widths)]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="accelcal bench startup", description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5, help="runs of each command (best is shown)")
    ap.add_argument("--realdata", type=Path, default=_DEFAULT_REALDATA)
    ap.add_argument("--top", type=int, default=3, help="how many of the heaviest imports to name")
    ap.add_argument("--no-pyc", action="store_true", help="keep the environment's bytecode setting")
    ap.add_argument("--no-gui", action="store_true", help="leave out the window's start-up rows")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="accelcal-pyc-") as pyc:
        if not args.no_pyc:
            _PYC["PYTHONPYCACHEPREFIX"] = pyc
        try:
            return _run(args)
        finally:
            _PYC.clear()


@contextlib.contextmanager
def pyc_cache():
    """Children's bytecode cached in a temporary folder for the duration (as ``main`` does)."""
    with tempfile.TemporaryDirectory(prefix="accelcal-pyc-") as pyc:
        _PYC["PYTHONPYCACHEPREFIX"] = pyc
        try:
            yield
        finally:
            _PYC.clear()


def _run(args: argparse.Namespace) -> int:
    py = sys.executable
    xsens = args.realdata / "imu_tk" / "xsens_acc.mat"
    one_thread = {name: "1" for name in BLAS_THREAD_VARIABLES}
    cases = [("python -c 'import numpy'", [py, "-c", "import numpy"], None),
             ("  the same, one BLAS thread", [py, "-c", "import numpy"], one_thread),
             ("accelcal --version", [py, "-m", "app", "--version"], None),
             ("accelcal --help", [py, "-m", "app", "--help"], None)]
    calibrate = [py, "-m", "app", "calibrate", str(xsens), *CALIBRATE_ARGS]
    if xsens.is_file():
        cases.append(("accelcal calibrate xsens_acc.mat", calibrate, None))
    rows = []
    base = None
    if _PYC:
        for _, cmd, env in cases:
            run_timed(cmd, env)  # writes the bytecode an installed package would have
    for label, cmd, env in cases:
        cpu, wall, code = best_of(cmd, args.repeat, env)
        base = base or cpu
        target = TARGETS.get(label)
        rows.append((label, f"{cpu:.3f}", f"{wall:.3f}", f"{cpu / base:.2f}",
                     f"<= {target:g}" if target else "-", ("yes" if cpu <= target else "NO") if target else "-",
                     str(code)))
    pyc = "bytecode cached" if _PYC else "bytecode as the environment says"
    print(f"start-up, best of {args.repeat} runs (CPU = user + system of the process; {pyc}; "
          "accelcal runs numpy with one BLAS thread unless told otherwise: calib_engine/support/blas_threads.py)")
    print(_table(("command", "CPU s", "wall s", "x numpy", "target s", "met", "exit"), rows))
    if not xsens.is_file():
        print(f"({xsens} absent: no calibrate row)")
    if not args.no_gui:
        print()
        print(gui_table(args.repeat))
    probe = calibrate if xsens.is_file() else [py, "-m", "app", "--version"]
    tree = importtime(probe, args.repeat)
    top, own = heaviest(tree, args.top)
    total = sum(cum for name, _, cum, depth in tree if depth == 0 and name not in _STARTUP)
    print(f"\nheaviest imports of `accelcal {' '.join(probe[3:4])}` (python -X importtime, best of "
          f"{args.repeat}; {total / 1e3:.0f} ms imported in all)")
    print(_table(("import (as the command pulls it in)", "cumulative ms", "share"),
                 [(name, f"{cum / 1e3:.1f}", f"{100 * cum / max(total, 1):.0f} %") for name, cum in top]))
    print()
    print(_table(("module (its own code)", "self ms"), [(name, f"{us / 1e3:.1f}") for name, us in own]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
