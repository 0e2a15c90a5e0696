#!/usr/bin/env bash
# `make sim ARGS=...`: wmm_sim.run_sim in the private network namespace of scripts/localnet.sh.
# With --view, first a relay on the host's 127.0.0.1:PORT (default 8765, --view-port) to a Unix socket
# that run_sim serves from inside the namespace (wmm_sim/wmm_sim/socket_relay.py): the namespace's
# loopback is its own, so without it the host's browser could not reach the Foxglove server.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# --sweep --cluster: the Dask client is an optional extra (requirements/sweep.txt), installed when asked for
case " $* " in *" --cluster "*|*" --cluster="*)
  python -m pip install --disable-pip-version-check -q -r "$ROOT/requirements/sweep.txt" \
    || { echo "make sim: --cluster needs requirements/sweep.txt, which pip could not install" >&2; exit 2; };;
esac
# --sweep is ROS-free (wmm_sim.weld_loop, no DDS, rclpy never imported): it runs on the host's network, not
# in localnet.sh's private namespace, so that --cluster reaches its scheduler
case " $* " in *" --sweep "*) exec python -m wmm_sim.run_sim "$@";; esac
view=0; port=8765; prev=
for a in "$@"; do
  case "$a" in --view) view=1;; --view-port=*) port="${a#*=}";; esac
  [ "$prev" = --view-port ] && port="$a"
  prev="$a"
done
if [ "$view" = 1 ] && [ "${WMM_LOCALNET:-1}" != 0 ] && [ "${WMM_IN_LOCALNET:-}" != 1 ] \
   && { unshare --net -- true || unshare --map-root-user --net -- true; } 2>/dev/null; then
  sock_dir="$(mktemp -d "${TMPDIR:-/tmp}/wmm-view.XXXXXX")"
  export WMM_VIEW_SOCKET="$sock_dir/view.sock"
  python -m wmm_sim.socket_relay tcp-to-unix --port "$port" --socket "$WMM_VIEW_SOCKET" &
  relay=$!
  trap 'kill "$relay" 2>/dev/null; wait "$relay" 2>/dev/null; rm -rf "$sock_dir"' EXIT
  set +e
  "$ROOT/scripts/localnet.sh" python -m wmm_sim.run_sim "$@"
  code=$?
  exit "$code"
fi
exec "$ROOT/scripts/localnet.sh" python -m wmm_sim.run_sim "$@"
