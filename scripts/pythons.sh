# Which CPython a workspace is for, and where its venv and colcon workspace live. Sourced (bash) by
# setup.sh, env.sh and run_tests.sh; defines only _wmm_* functions and WMM_TESTED_PYTHONS.
#
# The tested CPythons, newest first: the pinned ROS 2 Jazzy wheels exist for both, 3.12 is the robot
# PC's (Ubuntu 24.04's ROS 2 Jazzy).
WMM_TESTED_PYTHONS="3.12 3.11"

# _wmm_py_query PY: "X.Y EXECUTABLE" if PY is a CPython that runs, else nothing (status 1). A pyenv
# shim of a version that is not selected fails here, so it is never taken for that version.
_wmm_py_query() {
  "$1" -c 'import sys, platform
assert platform.python_implementation() == "CPython"
print("%d.%d" % sys.version_info[:2], sys.executable)' 2>/dev/null
}

# _wmm_is_tested X.Y: status 0 if X.Y is one of WMM_TESTED_PYTHONS.
_wmm_is_tested() { case " $WMM_TESTED_PYTHONS " in *" $1 "*) return 0;; esac; return 1; }

# _wmm_py_version PY: "X.Y" of CPython PY if it runs, else nothing (status 1).
_wmm_py_version() { local q; q="$(_wmm_py_query "$1")" || return 1; echo "${q%% *}"; }

# _wmm_find_python X.Y: the executable of a CPython X.Y: pythonX.Y on PATH, else the newest pyenv
# build of X.Y (installed pyenv versions are not on PATH unless selected). Bash only: no tools needed.
_wmm_find_python() {
  local v="$1" c q r p i n cands=() patch=()
  c="$(command -v "python$v" 2>/dev/null)" && cands+=("$c") && patch+=(999999)
  for r in "${PYENV_ROOT:-}" "$(pyenv root 2>/dev/null)" "${HOME:-/nonexistent}/.pyenv"; do
    [ -n "$r" ] || continue
    for c in "$r"/versions/"$v".*/bin/"python$v"; do
      [[ "$c" =~ /versions/[0-9]+\.[0-9]+\.([0-9]+)[^/]*/bin/ ]] && p="${BASH_REMATCH[1]}" || p=0
      cands+=("$c"); patch+=("$p")
    done
  done
  n="${#cands[@]}"
  while [ "$n" -gt 0 ]; do           # the candidate of the highest patch release first
    p=-1; i=-1
    for r in "${!cands[@]}"; do [ "${patch[$r]}" -gt "$p" ] && p="${patch[$r]}" && i="$r"; done
    c="${cands[$i]}"; unset "cands[$i]" "patch[$i]"; n=$((n - 1))
    [ -x "$c" ] || continue
    q="$(_wmm_py_query "$c")" || continue
    [ "${q%% *}" = "$v" ] && { echo "${q#* }"; return 0; }
  done
  return 1
}

# _wmm_resolve PY: the executable of PY (a path or a command name, as WMM_PYTHON gives it); a name
# pythonX.Y that does not run as such (a pyenv shim of an unselected version) is found as
# _wmm_find_python X.Y finds it. PY itself (status 1) if neither works.
_wmm_resolve() {
  local q
  if q="$(_wmm_py_query "$1")"; then echo "${q#* }"; return 0; fi
  if [[ "$1" =~ ^python(3\.[0-9]+)$ ]] && _wmm_find_python "${BASH_REMATCH[1]}"; then return 0; fi
  echo "$1"; return 1
}

# _wmm_default_python: the CPython `make setup` uses when WMM_PYTHON is not set: the system's
# python3 when it is a tested one (the robot PC's 3.12, this machine's 3.11), else the newest tested
# CPython found. Nothing (status 1) if there is none.
# _wmm_system_python3: the first python3 on PATH that is not a virtual environment's (inside a sourced
# env.sh or a test run, PATH starts with the venv of the CPython under test, which is not the system's).
_wmm_system_python3() {
  local d IFS=:
  for d in $PATH; do
    [ -x "$d/python3" ] || continue
    [ -f "$d/../pyvenv.cfg" ] && continue
    echo "$d/python3"; return 0
  done
  return 1
}

_wmm_default_python() {
  local q v p
  if p="$(_wmm_system_python3)" && q="$(_wmm_py_query "$p")" && _wmm_is_tested "${q%% *}"; then
    echo "${q#* }"; return 0
  fi
  for v in $WMM_TESTED_PYTHONS; do _wmm_find_python "$v" && return 0; done
  return 1
}

# _wmm_test_pythons: one line per tested CPython found on this machine, "X.Y EXECUTABLE", newest first.
_wmm_test_pythons() {
  local v p
  for v in $WMM_TESTED_PYTHONS; do p="$(_wmm_find_python "$v")" && echo "$v $p"; done
  return 0
}

# _wmm_suffix X.Y DEFAULT_X.Y: the suffix of the venv and colcon directories of CPython X.Y: none for
# the default CPython (.venv, ros2_ws/install), "-pyX.Y" for any other (.venv-py3.12,
# ros2_ws/install-py3.12), so each CPython has its own venv and workspace beside the default one.
_wmm_suffix() { [ "$1" = "$2" ] || echo "-py$1"; }

# _wmm_mode: "system" where a ROS 2 Jazzy install is there (the robot PC) unless WMM_FORCE_WHEELS is
# set, else "wheels" (scripts/setup.sh).
_wmm_mode() {
  if [ -z "${WMM_FORCE_WHEELS:-}" ] && { [ "${ROS_DISTRO:-}" = jazzy ] || [ -f /opt/ros/jazzy/setup.bash ]; }; then
    echo system
  else
    echo wheels
  fi
}

# _wmm_mode_default_python MODE: the default CPython of that mode: ROS's python3 in system mode.
_wmm_mode_default_python() {
  if [ "$1" = system ]; then command -v python3; else _wmm_default_python; fi
}
