"""Smoke-test an installed or frozen AccelCal: the commands a technician runs first.

    python packaging/smoke_test.py --bin dist/accelcal          # the PyInstaller bundle
    python packaging/smoke_test.py --bin /path/to/venv/bin      # a pip-installed wheel

``--bin`` is the folder holding the ``accelcal`` and ``accelcal-gui`` executables. This script
runs under the *source* environment (it makes the simulated session with
``calib_engine.sim.simulate`` and ``calib_engine.sessions.reader``), but every check runs the
executables in ``--bin`` in a fresh process, offscreen, from a scratch directory, and prints a
table of what passed and how long each took. Exit status 0 when every check passed, 1 when one
failed; a check whose piece of the project does not exist yet is reported as SKIP with the
reason (and fails too with ``--strict``).

tests/test_packaging.py loads this file for its checks, so the frozen bundle and the wheel are
held to the same standard.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Result:
    name: str
    status: str  # "PASS", "FAIL", "SKIP"
    seconds: float
    detail: str


@dataclass
class Run:
    returncode: int
    stdout: str
    stderr: str
    seconds: float


def offscreen_env() -> dict[str, str]:
    """The environment the checks run in: Qt offscreen, no source tree on the path."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["QT_QPA_PLATFORM"] = "offscreen"
    env.setdefault("PYQTGRAPH_QT_LIB", "PySide6")
    return env


def run(cmd: list[str], cwd: Path, timeout: float = 120.0) -> Run:
    """Run ``cmd`` in ``cwd`` offscreen; time it from start to exit."""
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=cwd, env=offscreen_env(), capture_output=True, text=True,
                       timeout=timeout, stdin=subprocess.DEVNULL)
    return Run(p.returncode, p.stdout, p.stderr, time.perf_counter() - t0)


def simulated_session(path: Path, seed: int = 7) -> Path | str:
    """Write a simulated hand-turned recording to ``path``; return the path, or the reason
    (a string) when the simulator or the session writer is not in the source tree yet."""
    sys.path.insert(0, str(ROOT))
    try:
        from calib_engine.sim.simulate import simulate_recording  # type: ignore[import-not-found]
        from calib_engine.sessions.writer import write_session  # type: ignore[import-not-found]
    except ImportError as e:
        return f"cannot make a simulated recording yet ({e})"
    finally:
        sys.path.remove(str(ROOT))
    kwargs = {"seed": seed} if "seed" in inspect.signature(simulate_recording).parameters else {}
    made = simulate_recording(**kwargs)  # (Recording, SimulationTruth)
    write_session(path, made[0] if isinstance(made, tuple) else made)
    return path


def has_subcommand(accelcal: Path, words: list[str], option: str | None, cwd: Path) -> str | None:
    """None when ``accelcal WORDS --help`` works (and mentions ``option``), else the reason."""
    r = run([str(accelcal), *words, "--help"], cwd)
    if r.returncode != 0:
        return f"`accelcal {' '.join(words)}` does not exist in this build yet"
    if option and option not in r.stdout:
        return f"`accelcal {' '.join(words)}` has no {option} option yet"
    return None


def check_version(bindir: Path, cwd: Path) -> Result:
    r = run([str(bindir / "accelcal"), "--version"], cwd)
    ok = r.returncode == 0 and r.stdout.startswith("accelcal ") and "unknown" not in r.stdout
    return Result("accelcal --version", "PASS" if ok else "FAIL", r.seconds,
                  (r.stdout.strip() or r.stderr.strip())[-300:])


def check_calibrate(bindir: Path, cwd: Path) -> Result:
    accelcal = bindir / "accelcal"
    missing = has_subcommand(accelcal, ["calibrate"], None, cwd)
    session = cwd / "sim_session.csv"
    made = simulated_session(session) if missing is None else missing
    if isinstance(made, str):
        return Result("accelcal calibrate SIM", "SKIP", 0.0, made)
    out = cwd / "cal.json"
    r = run([str(accelcal), "calibrate", str(session), "--out", str(out)], cwd)
    detail = (r.stderr.strip() or r.stdout.strip())[-300:]
    if r.returncode != 0 or not out.is_file():
        return Result("accelcal calibrate SIM", "FAIL", r.seconds, f"exit {r.returncode}: {detail}")
    cal = json.loads(out.read_text())
    shape_ok = len(cal.get("matrix", [])) == 3 and len(cal.get("offset", [])) == 3
    ok = cal.get("format") == "accelcal.calibration" and shape_ok and cal.get("quality", {}).get("pass") is True
    return Result("accelcal calibrate SIM", "PASS" if ok else "FAIL", r.seconds,
                  f"{cal.get('quality', {}).get('poses')} poses, rms {cal.get('quality', {}).get('rms_residual')}"
                  if ok else f"unexpected calibration file: {json.dumps(cal)[:300]}")


def check_gui_self_check(bindir: Path, cwd: Path, exe: str = "accelcal") -> Result:
    name = f"{exe} {'gui ' if exe == 'accelcal' else ''}--self-check"
    missing = has_subcommand(bindir / "accelcal", ["gui"], "--self-check", cwd)
    if missing:
        return Result(name, "SKIP", 0.0, missing)
    cmd = [str(bindir / exe), *(["gui"] if exe == "accelcal" else []), "--self-check"]
    r = run(cmd, cwd)
    return Result(name, "PASS" if r.returncode == 0 else "FAIL", r.seconds,
                  (r.stdout.strip() or r.stderr.strip())[-300:] or f"exit {r.returncode}")


def check_devices(bindir: Path, cwd: Path) -> Result:
    """`accelcal devices` lists ports and HID devices: pyserial's port listers and hidapi load."""
    missing = has_subcommand(bindir / "accelcal", ["devices"], None, cwd)
    if missing:
        return Result("accelcal devices", "SKIP", 0.0, missing)
    r = run([str(bindir / "accelcal"), "devices"], cwd)
    return Result("accelcal devices", "PASS" if r.returncode == 0 else "FAIL", r.seconds,
                  (r.stdout.strip() or r.stderr.strip())[-300:] or f"exit {r.returncode}")


def all_checks(bindir: Path) -> list[Result]:
    with tempfile.TemporaryDirectory(prefix="accelcal-smoke-") as tmp:
        cwd = Path(tmp)
        return [check_version(bindir, cwd), check_calibrate(bindir, cwd), check_devices(bindir, cwd),
                check_gui_self_check(bindir, cwd, "accelcal"), check_gui_self_check(bindir, cwd, "accelcal-gui")]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Smoke-test an installed or frozen AccelCal.")
    p.add_argument("--bin", type=Path, required=True, help="folder with the accelcal and accelcal-gui executables")
    p.add_argument("--strict", action="store_true", help="a SKIP (piece not there yet) fails too")
    args = p.parse_args(argv)
    for exe in ("accelcal", "accelcal-gui"):
        if not (args.bin / exe).is_file():
            print(f"smoke_test: {args.bin / exe} does not exist", file=sys.stderr)
            return 1
    results = all_checks(args.bin.resolve())
    width = max(len(r.name) for r in results)
    print(f"{'check':<{width}}  result  seconds  detail")
    for r in results:
        print(f"{r.name:<{width}}  {r.status:<6}  {r.seconds:7.2f}  {r.detail.splitlines()[-1] if r.detail else ''}")
    bad = [r for r in results if r.status == "FAIL" or (args.strict and r.status == "SKIP")]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
