#!/usr/bin/env bash
# Install the real `ros2` CLI and `launch` / `launch_ros` into the venv from their source releases
# (no registry serves them), for the tests that drive the operator's commands (tests/ros2_cli/).
# Idempotent: skipped when the releases and this script are unchanged since the last install.
#
# usage: install_ros2_cli.sh VENV
# The releases are looked up in $WMM_ROS2_CLI_DIR, else ../shared/ros2-cli beside the repository.
# Nothing is installed where a `ros2` with `launch` is already there (a sourced ROS 2 Jazzy).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$(cd "$1" && pwd)"
SRC="${WMM_ROS2_CLI_DIR:-$ROOT/../shared/ros2-cli}"
STAMP="$VENV/.wmm-ros2-cli"
say() { printf 'setup: %s\n' "$*"; }

if [ "$(cat "$VENV/.wmm-mode" 2>/dev/null)" = system ] && command -v ros2 >/dev/null 2>&1 \
    && python3 -c 'import launch, launch_ros' 2>/dev/null; then
  say "skip: ros2 CLI and launch come from the sourced ROS 2"
  exit 0
fi
if [ ! -d "$SRC" ]; then
  say "skip: no ros2 CLI releases in $SRC (the tests on the real ros2 tools will be skipped)"
  exit 0
fi
SRC="$(cd "$SRC" && pwd)"
HASH="$(cat "$SRC"/*.tar.gz "${BASH_SOURCE[0]}" "$ROOT/requirements/ros2-cli.txt" | sha256sum | cut -d' ' -f1)"
if [ "$(cat "$STAMP" 2>/dev/null)" = "$HASH" ] && [ -x "$VENV/bin/ros2" ]; then
  say "skip: ros2 CLI and launch already installed"
  exit 0
fi

say "installing the ros2 CLI and launch from $SRC"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
for t in ros2cli launch launch_ros rosidl_runtime_py rcl_interfaces; do
  tar xzf "$(ls "$SRC/$t"-[0-9]*.tar.gz | head -1)" -C "$WORK"
done
PIP=("$VENV/bin/python" -m pip install --disable-pip-version-check -q)
"${PIP[@]}" -r "$ROOT/requirements/ros2-cli.txt"
# ./ paths: a bare name would be looked up on the registry
(cd "$WORK" && "${PIP[@]}" --no-deps --no-build-isolation ./rosidl_runtime_py \
  ./launch/launch ./launch/launch_xml ./launch/launch_yaml ./launch_ros/launch_ros ./launch_ros/ros2launch \
  ./ros2cli/ros2cli ./ros2cli/ros2action ./ros2cli/ros2component ./ros2cli/ros2interface \
  ./ros2cli/ros2lifecycle ./ros2cli/ros2node ./ros2cli/ros2param ./ros2cli/ros2pkg ./ros2cli/ros2run \
  ./ros2cli/ros2service ./ros2cli/ros2topic)

# composition_interfaces (launch_ros imports it): an interface package, built like wmm_msgs
(
  export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
  export CMAKE_PREFIX_PATH="$VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
  export PATH="$VENV/bin:$PATH"
  cmake -S "$WORK/rcl_interfaces/composition_interfaces" -B "$WORK/build" -DBUILD_TESTING=OFF \
    -DCMAKE_INSTALL_PREFIX="$VENV" -DPython3_EXECUTABLE="$VENV/bin/python" >"$WORK/cmake.log" 2>&1 \
    && cmake --build "$WORK/build" -j2 >>"$WORK/cmake.log" 2>&1 \
    && cmake --install "$WORK/build" >>"$WORK/cmake.log" 2>&1
) || { tail -30 "$WORK/cmake.log" >&2; echo "setup: ERROR: composition_interfaces did not build (above)" >&2; exit 1; }

"$VENV/bin/python" -c 'import launch, launch_ros, ros2cli, composition_interfaces.srv' \
  || { echo "setup: ERROR: the installed ros2 CLI / launch do not import" >&2; exit 1; }
echo "$HASH" > "$STAMP"
say "ros2 CLI and launch installed into $VENV"
