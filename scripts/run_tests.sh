#!/usr/bin/env bash
# `make test`: every package's tests (unit + graph), ending with pytest's own summary line.
# Arguments are passed to pytest; if any of them names tests (a path or path::test), only those run
# (`bash scripts/run_tests.sh wmm_control/test/test_params.py -x`), else the whole suite.
set -eo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
source scripts/env.sh
SUITE=(wmm_control/test wmm_drivers/test wmm_sim/test wmm_msgs/test tests)
for a in "$@"; do
  case "$a" in -*) ;; *) [ -e "${a%%::*}" ] && SUITE=() && break;; esac
done
exec "$ROOT/scripts/localnet.sh" python -m pytest -p no:cacheprovider "${SUITE[@]}" "$@"
