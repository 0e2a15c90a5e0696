#!/usr/bin/env bash
# Run COMMAND where it sees a running `make sim`: in its private network namespace (scripts/localnet.sh),
# on its ROS_DOMAIN_ID, with the loopback-only Fast DDS profile (scripts/env.sh). Nothing leaves the
# machine: inside that namespace there is only loopback.
#
#   scripts/attach.sh [--run DIR] COMMAND...
#   scripts/attach.sh python -c 'import rclpy; ...'      # or ros2 topic echo /wmm/tracking_error, rviz2, ...
#
# Default: the most recent running `make sim` under runs/ (its runs/<stamp>/attach.json, written when
# it starts); --run DIR picks that run folder. Exit 3 (and one sentence) when no such sim is running.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
usage() { echo "usage: scripts/attach.sh [--run DIR] COMMAND..." >&2; exit 2; }
RUN=()
case "${1:-}" in
  --run) [ $# -ge 2 ] || usage; RUN=(--run "$2"); shift 2;;
  --run=*) RUN=(--run "${1#--run=}"); shift;;
  -h|--help) sed -n '2,9p' "$0" | sed 's/^# \{0,1\}//'; exit 0;;
esac
[ $# -gt 0 ] || usage
source "$ROOT/scripts/env.sh"
exports="$(python -m wmm_sim.attach --runs-dir "${WMM_RUNS_DIR:-$ROOT/runs}" "${RUN[@]}")" || exit $?
eval "$exports"
if [ "$WMM_ATTACH_NETNS" != 1 ]; then
  exec "$@"                      # that sim runs without a namespace of its own (localnet fallback)
fi
ns="/proc/$WMM_ATTACH_PID/ns/net"
if nsenter --net="$ns" -- true 2>/dev/null; then
  exec nsenter --net="$ns" -- "$@"
fi
# an unprivileged sim (localnet.sh used --map-root-user): its namespace belongs to its user namespace
if nsenter --target "$WMM_ATTACH_PID" --user --net --preserve-credentials -- true 2>/dev/null; then
  exec nsenter --target "$WMM_ATTACH_PID" --user --net --preserve-credentials -- "$@"
fi
echo "attach: cannot enter the network namespace of the make sim in ${WMM_ATTACH_RUN} (pid $WMM_ATTACH_PID): nsenter was refused" >&2
exit 1
