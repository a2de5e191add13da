"""The layers stay apart: the engine is pure, devices never touch Qt, the CLI starts without Qt."""

import subprocess
import sys
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]


def test_import_contracts_hold():
    lint = Path(sys.executable).with_name("lint-imports")
    proc = subprocess.run([str(lint), "--no-cache"], cwd=PROJECT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "7 kept, 0 broken" in proc.stdout


def test_the_command_line_imports_neither_qt_nor_pyqtgraph():
    code = ("import sys, app.cli.commands; app.cli.commands.build_parser(); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('PySide6', 'pyqtgraph')))")
    out = subprocess.run([sys.executable, "-c", code], cwd=PROJECT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_packaging_folder_never_shadows_the_packaging_distribution():
    assert not (PROJECT / "packaging" / "__init__.py").exists()
