#!/usr/bin/env bash
# `make test`: every package's tests (unit + graph), ending with pytest's own summary line.
set -eo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
source scripts/env.sh
exec "$ROOT/scripts/localnet.sh" python -m pytest -p no:cacheprovider wmm_control/test wmm_drivers/test wmm_sim/test wmm_msgs/test tests "$@"
