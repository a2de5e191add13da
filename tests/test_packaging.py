"""Packaging: the wheel a technician pip-installs holds the right files and its commands work.

Builds the wheel from a copy of the source tree, installs it with --no-deps into a fresh venv
that borrows the project's already-installed dependencies (a .pth line, so the test is fast and
needs no network for them), then runs the installed ``accelcal`` and ``accelcal-gui`` the way
a user would, offscreen, through the same checks packaging/build.sh runs on the frozen bundle.
"""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

PROJECT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def _load_smoke_test():
    spec = importlib.util.spec_from_file_location("accelcal_smoke_test", PROJECT / "packaging" / "smoke_test.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


smoke = _load_smoke_test()


def _can_build_without_isolation() -> bool:
    """The running interpreter has what pyproject's [build-system] asks for (setuptools>=77, wheel)."""
    try:
        import setuptools
        from packaging.version import Version
    except ImportError:
        return False
    return Version(setuptools.__version__) >= Version("77") and importlib.util.find_spec("wheel") is not None


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel, built from a copy of the source tree (tests included, as in a checkout)."""
    work = tmp_path_factory.mktemp("wheel")
    src = work / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build", "dist")
    for name in ("app", "calib_engine", "devices", "tests"):
        shutil.copytree(PROJECT / name, src / name, ignore=ignore, symlinks=True)
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        if (PROJECT / name).is_file():
            shutil.copy2(PROJECT / name, src / name)
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "-v", "-w", str(work / "out"), str(src)]
    if _can_build_without_isolation():
        cmd.insert(4, "--no-build-isolation")
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    (work / "build.log").write_text(p.stdout + p.stderr)  # -v: the build backend's own warnings
    assert p.returncode == 0, f"building the wheel failed:\n{p.stdout}\n{p.stderr}"
    (built,) = (work / "out").glob("accelcal-*.whl")
    return built


@pytest.fixture(scope="module")
def wheel_names(wheel) -> list[str]:
    with zipfile.ZipFile(wheel) as z:
        return z.namelist()


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory) -> Path:
    """bin/ of a fresh venv with only the wheel installed; deps come from the project's venv."""
    env_dir = tmp_path_factory.mktemp("venv") / "v"
    venv.EnvBuilder(with_pip=False, symlinks=True).create(env_dir)
    py = env_dir / "bin" / "python"
    site = Path(subprocess.check_output([str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                                        text=True).strip())
    # A plain path line: the dependencies become importable, but the project venv's own .pth
    # files (the editable install's finder) are not run, so only the wheel provides accelcal.
    deps = dict.fromkeys([sysconfig.get_path("purelib"), sysconfig.get_path("platlib")])
    (site / "zz_accelcal_test_deps.pth").write_text("".join(f"{d}\n" for d in deps))
    p = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--no-index",
                        "-q", str(wheel)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, f"installing the wheel failed:\n{p.stdout}\n{p.stderr}"
    return env_dir / "bin"


def test_wheel_holds_the_three_packages_and_nothing_else_at_the_top(wheel_names):
    tops = {n.split("/")[0] for n in wheel_names}
    assert {"app", "calib_engine", "devices"} <= tops
    assert tops - {"app", "calib_engine", "devices"} == {f for f in tops if f.endswith(".dist-info")}


def test_the_build_gives_no_licence_deprecation_warning(wheel):
    log = (wheel.parent.parent / "build.log").read_text()
    warned = [line for line in log.splitlines() if "project.license" in line or "License classifiers" in line]
    assert not warned, "the build backend warns about the licence metadata:\n" + "\n".join(warned)


def test_wheel_metadata_states_the_licence_as_an_spdx_expression(wheel):
    with zipfile.ZipFile(wheel) as z:
        (meta,) = [n for n in z.namelist() if n.endswith(".dist-info/METADATA")]
        text = z.read(meta).decode()
    assert "License-Expression: MIT" in text.splitlines()


def test_wheel_contains_no_tests_and_no_real_data(wheel_names):
    assert not [n for n in wheel_names if n.startswith("tests/") or "/tests/" in n]
    assert not [n for n in wheel_names if "realdata" in n or "conftest" in n]


def test_wheel_contains_the_example_firmware(wheel_names):
    firmware = PROJECT / "devices" / "firmware"
    files = sorted(p.relative_to(PROJECT).as_posix() for p in firmware.rglob("*")
                   if p.is_file() and "__pycache__" not in p.parts)
    assert any(f.endswith((".ino", ".c")) for f in files), f"no example firmware source in devices/firmware/: {files}"
    missing = [f for f in files if f not in wheel_names]
    assert not missing, f"firmware files missing from the wheel (check [tool.setuptools.package-data]): {missing}"


def test_wheel_declares_both_commands(wheel_names, wheel):
    with zipfile.ZipFile(wheel) as z:
        (ep,) = [n for n in wheel_names if n.endswith(".dist-info/entry_points.txt")]
        text = z.read(ep).decode()
    assert re.search(r"\[console_scripts\]\s*\naccelcal = app\.cli\.commands:main", text)
    assert re.search(r"\[gui_scripts\]\s*\naccelcal-gui = app\.cli\.commands:gui_main", text)


def test_packaging_folder_never_shadows_pypis_packaging():
    assert not (PROJECT / "packaging" / "__init__.py").exists()


def test_installed_commands_run_from_the_installed_package_not_the_source_tree(installed, tmp_path):
    out = subprocess.run([str(installed / "python"), "-c", "import app, calib_engine, devices; print(app.__file__)"],
                         cwd=tmp_path, env=smoke.offscreen_env(), capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert Path(out.stdout.strip()).is_relative_to(installed.parent)
    assert (installed / "accelcal").is_file() and (installed / "accelcal-gui").is_file()


def test_installed_accelcal_version(installed, tmp_path):
    r = smoke.check_version(installed, tmp_path)
    assert r.status == "PASS", r.detail
    assert r.detail == f"accelcal {_project_version()}"


def test_installed_accelcal_calibrates_a_simulated_recording(installed, tmp_path):
    r = smoke.check_calibrate(installed, tmp_path)
    if r.status == "SKIP":
        pytest.skip(r.detail)
    assert r.status == "PASS", r.detail


@pytest.mark.parametrize("exe", ["accelcal", "accelcal-gui"])
def test_installed_gui_passes_its_offscreen_self_check(installed, tmp_path, exe):
    r = smoke.check_gui_self_check(installed, tmp_path, exe)
    if r.status == "SKIP":
        pytest.skip(r.detail)
    assert r.status == "PASS", r.detail


def _project_version() -> str:
    from app.version import __version__  # the one place it is written (pyproject.toml reads it)

    return __version__


def test_installed_accelcal_lists_devices(installed, tmp_path):
    r = smoke.check_devices(installed, tmp_path)
    if r.status == "SKIP":
        pytest.skip(r.detail)
    assert r.status == "PASS", r.detail


def test_desktop_entry_starts_the_installed_gui_command_with_the_shipped_icon():
    entry = dict(line.split("=", 1) for line in (PROJECT / "packaging" / "accelcal.desktop").read_text().splitlines()
                 if "=" in line)
    import tomllib

    gui_scripts = tomllib.loads((PROJECT / "pyproject.toml").read_text())["project"]["gui-scripts"]
    assert entry["Type"] == "Application" and entry["Terminal"] == "false"
    assert entry["Exec"].split()[0] in gui_scripts
    assert (PROJECT / "packaging" / "icons" / f"{entry['Icon']}.svg").is_file()
    assert (PROJECT / "packaging" / "icons" / f"{entry['Icon']}.png").is_file()


def test_png_icon_is_a_256_pixel_square():
    head = (PROJECT / "packaging" / "icons" / "accelcal.png").read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    assert int.from_bytes(head[16:20], "big") == int.from_bytes(head[20:24], "big") == 256
