#!/usr/bin/env bash
# The test command of the README: installs what is missing into .venv, then runs lint, format
# check, type check, the import-layer contracts and the test suite. Extra arguments go to pytest.
#
# pytest runs in two stages: first everything that is not marked e2e (and the e2e tests marked
# no_timing: bad input, lockstep runs), spread over one worker per core (pytest-xdist; these
# tests share nothing and judge no real-time figure), then the other e2e tests one at a time in
# one process, since each starts real node processes whose real-time figures the tests judge,
# measured on an otherwise idle machine. A stage that selects no test (exit 5, e.g. for a
# path of the other stage) is not a failure.
#
# --with-socketcan (first argument; .ci/run gives it): the socketcan tier
# (scripts/test_socketcan.sh, with the same pytest arguments) runs beside the serial e2e stage,
# at the SCHED_IDLE policy (chrt --idle 0): it gets only CPU time that the e2e tests leave
# idle, and a waking e2e node preempts it at once, so their real-time figures stay those of an
# otherwise idle machine. Its output is kept in a file and printed when the e2e stage is done;
# its failure fails the run. Without chrt the tier runs after the e2e stage.
with_socketcan=0
if [ "${1:-}" = "--with-socketcan" ]; then
  with_socketcan=1
  shift
fi
source "$(dirname "$0")/_venv.sh"
echo "== ruff check" && ruff check .
echo "== ruff format --check" && ruff format --check .
echo "== mypy" && mypy
echo "== lint-imports" && lint-imports --no-cache
stage() {
  local rc=0
  python -m pytest "$@" || rc=$?
  if [ "$rc" -ne 0 ] && [ "$rc" -ne 5 ]; then exit "$rc"; fi
}
tier_pid=""
tier_log=""
tier_start=0
stop_tier() { # on an early exit: end the tier's whole process group (its VM too)
  if [ -n "$tier_pid" ]; then
    kill -TERM -- "-$tier_pid" 2>/dev/null || true
    wait "$tier_pid" 2>/dev/null || true
    echo "== socketcan tier stopped (the host tests failed); its output so far:"
    cat "$tier_log"
  fi
}
start_tier_beside() {
  tier_log="$(mktemp -t socketcan-tier.XXXXXX)"
  tier_start=$(date +%s)
  echo "== socketcan tier (scripts/test_socketcan.sh) beside the e2e stage, at SCHED_IDLE;" \
    "its output follows the e2e stage"
  # setsid: its own process group, so that stop_tier reaches the VM as well.
  setsid chrt --idle 0 scripts/test_socketcan.sh "$@" >"$tier_log" 2>&1 &
  tier_pid=$!
  trap stop_tier EXIT
}
finish_tier() {
  local rc=0
  wait "$tier_pid" || rc=$?
  trap - EXIT
  tier_pid=""
  echo "== socketcan tier (beside the e2e stage): $(($(date +%s) - tier_start)) s, exit $rc"
  cat "$tier_log"
  rm -f "$tier_log"
  if [ "$rc" -ne 0 ] && [ "$rc" -ne 5 ]; then exit "$rc"; fi
}
echo "== pytest (not e2e, one worker per core)"
stage -n "${BENCH_TEST_WORKERS:-auto}" -m "(not e2e or no_timing) and not socketcan and not soak" "$@"
if [ "$with_socketcan" = 1 ] && command -v chrt >/dev/null 2>&1; then
  start_tier_beside "$@"
fi
echo "== pytest (e2e, one at a time)"
stage -m "e2e and not no_timing and not socketcan and not soak" "$@"
if [ -n "$tier_pid" ]; then
  finish_tier
elif [ "$with_socketcan" = 1 ]; then
  echo "== socketcan tier (no chrt here: after the e2e stage)"
  rc=0
  scripts/test_socketcan.sh "$@" || rc=$?
  if [ "$rc" -ne 0 ] && [ "$rc" -ne 5 ]; then exit "$rc"; fi
fi
