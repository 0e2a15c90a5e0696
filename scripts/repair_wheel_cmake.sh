#!/usr/bin/env bash
# Rewrite the ROS wheels' cmake files that point at the wheel builder's Python
# (/opt/python/cp311-cp311/..., /opt/python/cp312-cp312/...: one per CPython the wheels are built for)
# to this venv's Python and numpy include dirs. Idempotent.
# usage: repair_wheel_cmake.sh VENV
set -euo pipefail
VENV="$1"
PYINC="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
NPINC="$("$VENV/bin/python" -c 'import numpy; print(numpy.get_include())')"
BUILDER='/opt/python/cp3[0-9]*-cp3[0-9]*'
mapfile -t broken < <(grep -rl '/opt/python/cp3[0-9]*-cp3' "$VENV/share" --include='*.cmake' 2>/dev/null || true)
if [ "${#broken[@]}" -eq 0 ]; then
  echo "setup: skip: wheel cmake files already point at this venv"
  exit 0
fi
echo "setup: repairing ${#broken[@]} wheel cmake files -> $PYINC, $NPINC"
sed -i "s#$BUILDER/include/python3\.[0-9]*#$PYINC#g; s#$BUILDER/lib/python3\.[0-9]*/site-packages/numpy/_core/include#$NPINC#g" "${broken[@]}"
if grep -qs '/opt/python/cp3[0-9]*-cp3' "${broken[@]}"; then
  echo "setup: ERROR: wheel cmake repair left paths to the wheel builder's /opt/python (unexpected wheel layout): $(grep -ls '/opt/python/cp3[0-9]*-cp3' "${broken[@]}" | head -3)" >&2
  exit 1
fi
