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
echo "== pytest (not e2e, one worker per core)"
stage -n "${BENCH_TEST_WORKERS:-auto}" -m "(not e2e or no_timing) and not socketcan and not soak" "$@"
echo "== pytest (e2e, one at a time)"
stage -m "e2e and not no_timing and not socketcan and not soak" "$@"
