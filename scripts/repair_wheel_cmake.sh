#!/usr/bin/env bash
# Rewrite the ROS wheels' cmake files that point at the wheel builder's Python
# (/opt/python/cp311-cp311/...) to this venv's Python and numpy include dirs. Idempotent.
# usage: repair_wheel_cmake.sh VENV
set -euo pipefail
VENV="$1"
PYINC="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
NPINC="$("$VENV/bin/python" -c 'import numpy; print(numpy.get_include())')"
mapfile -t broken < <(grep -rl '/opt/python/cp311-cp311' "$VENV/share" --include='*.cmake' 2>/dev/null || true)
if [ "${#broken[@]}" -eq 0 ]; then
  echo "setup: skip: wheel cmake files already point at this venv"
  exit 0
fi
echo "setup: repairing ${#broken[@]} wheel cmake files -> $PYINC, $NPINC"
sed -i "s#/opt/python/cp311-cp311/include/python3.11#$PYINC#g; s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#$NPINC#g" "${broken[@]}"
if grep -qs '/opt/python/cp311-cp311' "${broken[@]}"; then
  echo "setup: ERROR: wheel cmake repair left paths to /opt/python/cp311-cp311 (unexpected wheel layout): $(grep -ls '/opt/python/cp311-cp311' "${broken[@]}" | head -3)" >&2
  exit 1
fi
