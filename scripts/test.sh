#!/usr/bin/env bash
# The test command of the README: installs what is missing into .venv, then runs lint, format
# check, type check, the import-layer contracts and the test suite. Extra arguments go to pytest.
#
# pytest runs in two stages at once: the e2e tests that judge real-time figures (each starts
# real node processes) one at a time in one process, and beside them, at nice 19 so that they
# take only the CPU time the real-time tests leave, everything else (not e2e, and the e2e tests
# marked no_timing: bad input, lockstep runs; they judge no real-time figure) spread over one
# worker per core but one (pytest-xdist; BENCH_TEST_WORKERS sets the number). The second
# stage's output comes after the first's. A stage that selects no test (exit 5, e.g. for a path
# of the other stage) is not a failure.
source "$(dirname "$0")/_venv.sh"
echo "== ruff check" && ruff check .
echo "== ruff format --check" && ruff format --check .
echo "== mypy" && mypy
echo "== lint-imports" && lint-imports --no-cache
ok() { [ "$1" -eq 0 ] || [ "$1" -eq 5 ]; }
cores="$(nproc 2>/dev/null || echo 2)"
workers="${BENCH_TEST_WORKERS:-$((cores > 1 ? cores - 1 : 1))}"
rest_log="$(mktemp)"
echo "== pytest: not e2e (or no_timing) at nice 19 on $workers worker(s), in the background"
nice -n 19 python -m pytest -n "$workers" \
  -m "(not e2e or no_timing) and not socketcan and not soak" "$@" >"$rest_log" 2>&1 &
rest_pid=$!
# (|| true: under set -e a failing command in the EXIT trap would become the script's status)
trap 'kill "$rest_pid" 2>/dev/null || true; rm -f "$rest_log"' EXIT
echo "== pytest (e2e, one at a time)"
e2e_rc=0
python -m pytest -m "e2e and not no_timing and not socketcan and not soak" "$@" || e2e_rc=$?
rest_rc=0
wait "$rest_pid" || rest_rc=$?
trap 'rm -f "$rest_log"' EXIT
echo "== pytest (not e2e, or no_timing; nice 19, $workers worker(s)): its output"
cat "$rest_log"
ok "$e2e_rc" || exit "$e2e_rc"
ok "$rest_rc" || exit "$rest_rc"
