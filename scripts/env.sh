# Source this file (bash) for a shell with the WMM workspace: `source scripts/env.sh`.
# It never changes the network: DDS is confined to this machine (loopback + shared memory) unless
# WMM_DDS_LOCAL=0 is set, and ROS_DOMAIN_ID is left as the caller set it (tests and `make sim`
# allocate a free one per run). WMM_PYTHON picks the workspace of that CPython (`make setup` with the
# same WMM_PYTHON builds it); unset, the default CPython's (.venv, ros2_ws/install).
_wmm_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_wmm_sfx=
if [ -n "${WMM_PYTHON:-}" ]; then
  source "$_wmm_root/scripts/pythons.sh"
  _wmm_def="$(_wmm_mode_default_python "$(_wmm_mode)" || true)"
  _wmm_sfx="$(_wmm_suffix "$(_wmm_py_version "$(_wmm_resolve "$WMM_PYTHON")")" "$(_wmm_py_version "${_wmm_def:-$WMM_PYTHON}")")"
  unset _wmm_def
fi
_wmm_venv="${WMM_VENV:-$_wmm_root/.venv$_wmm_sfx}"
if [ "$(cat "$_wmm_venv/.wmm-mode" 2>/dev/null)" = system ]; then
  [ -n "${ROS_DISTRO:-}" ] || { set +u; source /opt/ros/jazzy/setup.bash; }
else
  case ":${AMENT_PREFIX_PATH:-}:" in *":$_wmm_venv:"*) ;; *) export AMENT_PREFIX_PATH="$_wmm_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}";; esac
  case ":${CMAKE_PREFIX_PATH:-}:" in *":$_wmm_venv:"*) ;; *) export CMAKE_PREFIX_PATH="$_wmm_venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}";; esac
fi
export PATH="$_wmm_venv/bin:$PATH"
# colcon's setup scripts reference unset variables; source them without nounset.
case "$-" in *u*) _wmm_u=1; set +u;; *) _wmm_u=;; esac
source "$_wmm_root/ros2_ws/install$_wmm_sfx/setup.bash"
[ -n "$_wmm_u" ] && set -u
if [ "${WMM_DDS_LOCAL:-1}" = 1 ]; then
  export FASTRTPS_DEFAULT_PROFILES_FILE="$_wmm_root/wmm_control/config/fastdds_localhost.xml"
  export FASTDDS_DEFAULT_PROFILES_FILE="$FASTRTPS_DEFAULT_PROFILES_FILE"
  export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
  export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
fi
export WMM_ROOT="$_wmm_root"
export WMM_WS_INSTALL="$_wmm_root/ros2_ws/install$_wmm_sfx"   # the colcon install of this shell's CPython
unset _wmm_root _wmm_venv _wmm_u _wmm_sfx
