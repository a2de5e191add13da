#!/usr/bin/env bash
# Build the one-folder Linux bundle dist/accelcal/ (executables accelcal and accelcal-gui) with
# PyInstaller, then smoke-test the frozen app offscreen: --version, calibrate on a simulated
# recording, and the GUI's --self-check. Prints the bundle's size and start-up times.
#
#   packaging/build.sh                 # uses .venv/bin/python, installs PyInstaller if missing
#   PYTHON=/path/to/python packaging/build.sh
#   packaging/build.sh --no-smoke      # build only
#
# Output: dist/accelcal/ (and dist/accelcal-<version>-linux-<arch>.tar.gz); work files in
# build/pyinstaller/. Both folders are git-ignored.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
PY=${PYTHON:-$ROOT/.venv/bin/python}
SMOKE=1
for arg in "$@"; do
  case "$arg" in
    --no-smoke) SMOKE=0 ;;
    -h|--help) sed -n '2,12p' "$0"; exit 0 ;;
    *) echo "build.sh: unknown option $arg" >&2; exit 2 ;;
  esac
done

if ! "$PY" -c "import PyInstaller" 2>/dev/null; then
  echo "== installing the packaging extras (build, pyinstaller) into $("$PY" -c 'import sys; print(sys.prefix)')"
  "$PY" -m pip install -q -e "$ROOT[packaging]"
fi
# `accelcal --version` in the bundle comes from the installed distribution's metadata.
"$PY" -c "from importlib.metadata import version; version('accelcal')" 2>/dev/null || {
  echo "build.sh: accelcal is not installed in $PY's environment: run  $PY -m pip install -e ." >&2; exit 1; }

if [ ! -f packaging/icons/accelcal.png ] || [ packaging/icons/accelcal.svg -nt packaging/icons/accelcal.png ]; then
  QT_QPA_PLATFORM=offscreen "$PY" packaging/render_icon.py
fi

echo "== pyinstaller $("$PY" -m PyInstaller --version)"
start=$(date +%s)
"$PY" -m PyInstaller --noconfirm --clean --log-level WARN \
  --distpath "$ROOT/dist" --workpath "$ROOT/build/pyinstaller" packaging/accelcal.spec
echo "== built dist/accelcal in $(( $(date +%s) - start )) s"

BUNDLE=$ROOT/dist/accelcal
VERSION=$("$PY" -c "from importlib.metadata import version; print(version('accelcal'))")
ARCH=$(uname -m)
TARBALL=$ROOT/dist/accelcal-$VERSION-linux-$ARCH.tar.gz
tar -C "$ROOT/dist" -czf "$TARBALL.tmp" accelcal && mv "$TARBALL.tmp" "$TARBALL"

echo "== size"
du -sh "$BUNDLE" | sed 's/^/bundle:   /'
du -sh "$TARBALL" | sed 's/^/tarball:  /'
echo "files:    $(find "$BUNDLE" -type f | wc -l)"

if [ "$SMOKE" = 1 ]; then
  echo "== smoke test (offscreen)"
  QT_QPA_PLATFORM=offscreen "$PY" packaging/smoke_test.py --bin "$BUNDLE"
fi
