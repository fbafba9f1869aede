#!/usr/bin/env bash
# The socketcan test tier (CI runs it after the host tests): scripts/test_socketcan.sh [PYTEST ARGS]
#
# Runs `python -m pytest -m socketcan tests/socketcan` on a real SocketCAN bus: natively where
# vcan0 works (set up by scripts/setup_vcan.sh when the kernel has CAN and this is root),
# otherwise inside one throwaway VM of scripts/vcan_vm.sh. It fails (never skips) when it
# cannot run: pytest's exit status, or scripts/vcan_vm.sh's (64-71, see its header).
# Environment: BENCH_SOCKETCAN_VM=1 forces the VM; BENCH_SOCKETCAN_TIMEOUT (s, default 900)
# limits the VM run.
set -euo pipefail
# shellcheck source=scripts/_venv.sh
source "$(dirname "${BASH_SOURCE[0]}")/_venv.sh" # creates .venv if needed, cd to the checkout

t0="$(date +%s.%N)"
report() {
  local rc=$?
  awk -v a="$t0" -v b="$(date +%s.%N)" -v rc="$rc" -v mode="${mode:-?}" \
    'BEGIN { printf "test_socketcan: tier total %.1f s (%s), exit %d\n", b - a, mode, rc }' >&2
}
trap report EXIT
# A SIGTERM or Ctrl-C waits for the VM script to stop its VM, and the report gives its status.
trap 'exit 143' TERM
trap 'exit 130' INT

vcan0_works() {
  python - <<'PY' >/dev/null 2>&1
import socket
s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
s.bind(("vcan0",))
PY
}

pytest_cmd=(python -m pytest -m socketcan tests/socketcan -p no:cacheprovider "$@")
mode="native"
if [ "${BENCH_SOCKETCAN_VM:-0}" != 1 ] && ! vcan0_works && [ "$EUID" = 0 ]; then
  scripts/setup_vcan.sh vcan0 >/dev/null 2>&1 || true # exit 6 (no CAN): the VM below
fi
if [ "${BENCH_SOCKETCAN_VM:-0}" != 1 ] && vcan0_works; then
  echo "test_socketcan: vcan0 works here: running the tier natively" >&2
  "${pytest_cmd[@]}"
else
  mode="VM"
  echo "test_socketcan: no usable vcan0 in this kernel: running the tier inside scripts/vcan_vm.sh" >&2
  scripts/vcan_vm.sh --timeout "${BENCH_SOCKETCAN_TIMEOUT:-900}" "${pytest_cmd[@]}"
fi
