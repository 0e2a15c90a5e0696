#!/usr/bin/env bash
# `make test`: every package's tests (unit + graph), ending with pytest's own summary line.
# Arguments are passed to pytest; if any of them names tests (a path or path::test), only those run
# (`bash scripts/run_tests.sh wmm_control/test/test_params.py -x`), else the whole suite.
# The suite runs on one CPython: WMM_PYTHON, else the default of scripts/pythons.sh (the system's
# python3 when it is a tested one; with a system ROS 2, ROS's). WMM_TEST_PYTHONS=all (CI) runs the whole
# suite once on each tested CPython this machine has (3.12, the robot PC's, then 3.11), each in its own
# venv and workspace (`make setup` for it first), and ends with one line per CPython and a total; with
# WMM_REQUIRE_ALL_PYTHONS=1 a tested CPython missing here is an error instead of a run skipped. Named
# tests run on one CPython only.
set -eo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
SUITE=(wmm_control/test wmm_drivers/test wmm_sim/test wmm_msgs/test tests)
for a in "$@"; do
  case "$a" in -*) ;; *) [ -e "${a%%::*}" ] && SUITE=() && break;; esac
done

source scripts/pythons.sh
PYTHONS=()
if [ "${WMM_TEST_PYTHONS:-}" = all ] && [ -z "${WMM_PYTHON:-}" ] && [ "${#SUITE[@]}" -gt 0 ] \
   && [ "$(_wmm_mode)" = wheels ]; then
  mapfile -t PYTHONS < <(_wmm_test_pythons)
  if [ "${WMM_REQUIRE_ALL_PYTHONS:-}" = 1 ]; then
    for v in $WMM_TESTED_PYTHONS; do
      printf '%s\n' "${PYTHONS[@]}" | grep -q "^$v " \
        || { echo "make test: ERROR: CPython $v is not on this machine (WMM_REQUIRE_ALL_PYTHONS=1): install python$v (or a pyenv build of it)." >&2; exit 1; }
    done
  fi
fi
if [ "${#PYTHONS[@]}" -le 1 ]; then
  source scripts/env.sh
  # the sweep's optional cluster engine (never needed on the robot): its tests run against a local cluster
  python -m pip install --disable-pip-version-check -q -r requirements/sweep.txt
  exec "$ROOT/scripts/localnet.sh" python -m pytest -p no:cacheprovider "${SUITE[@]}" "$@"
fi

# One run per CPython: its set-up, then the suite; a failure of one does not stop the next.
LOGS="$(mktemp -d)"
trap 'rm -rf "$LOGS"' EXIT
rc=0; lines=(); passed=0; failed=0; skipped=0
_count() {   # _count 'WORD|WORD': the sum of the counts of those words in $summary
  local n=0 m
  while read -r m; do n=$((n + m)); done < <(grep -oE "[0-9]+ ($1)" <<< "$summary" | grep -oE '^[0-9]+')
  echo "$n"
}
for entry in "${PYTHONS[@]}"; do
  ver="${entry%% *}"; py="${entry#* }"
  echo "===== make test on CPython $ver ($py) ====="
  if ! WMM_PYTHON="$py" bash scripts/setup.sh; then
    lines+=("python $ver: setup failed"); rc=1; failed=$((failed + 1)); continue
  fi
  set +e
  WMM_PYTHON="$py" bash scripts/run_tests.sh "$@" 2>&1 | tee "$LOGS/$ver"
  r="${PIPESTATUS[0]}"
  set -e
  [ "$r" -eq 0 ] || rc=1
  # pytest's closing line: "==== 1 failed, 1090 passed, 3 skipped, 2 errors in 612.30s (0:10:12) ===="
  # (without the ='s under -q)
  summary="$(grep -E '^(=+ )?(no tests ran|[0-9]+ [a-z]+(, [0-9]+ [a-z]+)*) in [0-9.]+s( \([0-9:]+\))?( =+)?$' \
             "$LOGS/$ver" | tail -1 | sed -E 's/^=+ //; s/ =+$//' || true)"
  [ -n "$summary" ] || summary="no pytest summary"
  lines+=("python $ver: $summary (exit $r)")
  n_passed="$(_count passed)"; n_failed="$(_count 'failed|errors?')"; n_skipped="$(_count skipped)"
  passed=$((passed + n_passed)); failed=$((failed + n_failed)); skipped=$((skipped + n_skipped))
  # a run that failed with no failure counted (a crash, an interrupted session) counts as one failure
  [ "$r" -eq 0 ] || [ "$n_failed" -gt 0 ] || failed=$((failed + 1))
done
echo "===== make test: one run per tested CPython ====="
printf '%s\n' "${lines[@]}"
echo "total: $passed passed, $failed failed, $skipped skipped"
exit "$rc"
