#!/usr/bin/env bash
# Set up a virtual SocketCAN interface for the bench: scripts/setup_vcan.sh [NAME] (default vcan0).
#
# NAME gets the CAN FD MTU (72), so it carries the full car's FD frames (dbc/full_car_fd.dbc) as
# well as classic ones. Idempotent: when NAME already exists, is up and has MTU 72 it says so and
# exits 0; when it exists but is down it gets MTU 72 and is brought up; when it is up with a
# classic MTU (16) it is taken down for the MTU change (a vcan refuses it while up) and brought
# up again; otherwise it runs `modprobe vcan`, `ip link add dev NAME type vcan`,
# `ip link set NAME mtu 72` and `ip link set up NAME`. Every failure is one line on stderr with
# its own exit code:
#   0  NAME is up (already, or now)
#   2  usage: bad NAME or too many arguments
#   3  the `ip` command is missing (Debian/Ubuntu: apt-get install iproute2)
#   4  not root (run it with sudo)
#   5  the kernel has CAN but no vcan module (modprobe vcan failed)
#   6  the kernel has no CAN at all (no /proc/net/can, no AF_CAN socket): run the bench inside
#      the throwaway VM of scripts/vcan_vm.sh, which has vcan0
#   7  an `ip` command failed, or NAME exists but is not a CAN device
#
# Environment, for the tests only (tests/unit/scripts/test_setup_vcan.py):
#   SETUP_VCAN_ASSUME_UID    use this user id instead of the real one in the root check
#   SETUP_VCAN_PROC_NET_CAN  path tested instead of /proc/net/can (CAN present when it exists)
set -u

readonly EXIT_USAGE=2 EXIT_NO_IP=3 EXIT_NOT_ROOT=4 EXIT_NO_VCAN=5 EXIT_NO_CAN=6 EXIT_IP_FAILED=7
readonly FD_MTU=72 # CANFD_MTU: struct canfd_frame (a classic vcan has 16, struct can_frame)

prog="setup_vcan"
script_path="${BASH_SOURCE[0]}"
case "$script_path" in
  */*) script_dir="${script_path%/*}" ;;
  *) script_dir="." ;;
esac
script_dir="$(cd "$script_dir" && pwd)" # builtins only: works with a bare PATH too
vm_runner="$script_dir/vcan_vm.sh"

say() { printf '%s: %s\n' "$prog" "$*"; }
fail() {
  local code="$1"
  shift
  printf '%s: error: %s\n' "$prog" "$*" >&2
  exit "$code"
}

kernel_release() {
  local release=""
  if ! { read -r release </proc/sys/kernel/osrelease; } 2>/dev/null || [ -z "$release" ]; then
    release="$(uname -r 2>/dev/null || echo unknown)"
  fi
  printf '%s' "$release"
}

# True when the kernel can open a raw CAN socket (loads the can module on demand).
af_can_works() {
  local py
  for py in python3 python; do
    if command -v "$py" >/dev/null 2>&1; then
      "$py" -c 'import socket; socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()' \
        >/dev/null 2>&1
      return
    fi
  done
  return 1
}

# The first line of a command's stderr, for one-line messages.
first_line() { printf '%s' "${1%%$'\n'*}"; }

if [ "$#" -gt 1 ]; then
  fail "$EXIT_USAGE" "usage: $0 [NAME]  (one interface name, default vcan0)"
fi
name="${1:-vcan0}"
if [[ ! "$name" =~ ^[A-Za-z0-9_.-]{1,15}$ ]]; then
  fail "$EXIT_USAGE" "bad interface name '$name' (1-15 letters, digits, '_', '.', '-')"
fi

if ! command -v ip >/dev/null 2>&1; then
  fail "$EXIT_NO_IP" "the 'ip' command is missing: install iproute2 (apt-get install iproute2)"
fi

# Idempotent path first: needs neither root nor anything else.
link_info=""
if link_info="$(ip -details link show dev "$name" 2>/dev/null)"; then
  if [[ "$link_info" != *"link/can"* ]]; then
    fail "$EXIT_IP_FAILED" "$name exists but is not a CAN device: $(first_line "$link_info")"
  fi
  mtu=""
  if [[ "$link_info" =~ mtu\ ([0-9]+) ]]; then
    mtu="${BASH_REMATCH[1]}"
  fi
  if [[ "$link_info" =~ \<([^>]*,)?UP(,[^>]*)?\> ]]; then
    if [ "$mtu" = "$FD_MTU" ]; then
      say "$name exists and is up (MTU $FD_MTU, CAN FD), nothing to do"
      exit 0
    fi
    link_exists=2 # up, with a classic MTU
  else
    link_exists=1
  fi
else
  link_exists=0
fi

# `ip link set NAME mtu 72` (the link must be down), then up; one line on failure.
set_fd_mtu_and_up() {
  if ! ip_error="$(ip link set "$name" mtu "$FD_MTU" 2>&1)"; then
    fail "$EXIT_IP_FAILED" "ip link set $name mtu $FD_MTU failed: $(first_line "$ip_error")"
  fi
  if ! ip_error="$(ip link set up "$name" 2>&1)"; then
    fail "$EXIT_IP_FAILED" "ip link set up $name failed: $(first_line "$ip_error")"
  fi
}

# Does the kernel have CAN at all?
proc_net_can="${SETUP_VCAN_PROC_NET_CAN:-/proc/net/can}"
uid="${SETUP_VCAN_ASSUME_UID:-$EUID}"
modprobe_error=""
if [ ! -e "$proc_net_can" ] && ! af_can_works; then
  can_loaded=0
  if [ "$uid" = 0 ] && command -v modprobe >/dev/null 2>&1; then
    if modprobe_error="$(modprobe can 2>&1)"; then
      can_loaded=1
    fi
  fi
  if [ "$can_loaded" = 0 ]; then
    fail "$EXIT_NO_CAN" "kernel $(kernel_release) has no CAN support (no $proc_net_can, AF_CAN" \
      "sockets fail${modprobe_error:+, modprobe can: $(first_line "$modprobe_error")}), so no" \
      "$name is possible here: run the bench inside a throwaway VM that has vcan0: $vm_runner"
  fi
fi

if [ "$uid" != 0 ]; then
  if [ "$link_exists" = 2 ]; then
    fail "$EXIT_NOT_ROOT" "$name is up with MTU $mtu (classic CAN only); the CAN FD MTU" \
      "$FD_MTU needs root: sudo $0 $name"
  fi
  fail "$EXIT_NOT_ROOT" "creating $name needs root: sudo $0 $name"
fi

if [ "$link_exists" = 2 ]; then
  if ! ip_error="$(ip link set down "$name" 2>&1)"; then
    fail "$EXIT_IP_FAILED" "ip link set down $name failed: $(first_line "$ip_error")"
  fi
  set_fd_mtu_and_up
  say "$name was up with MTU $mtu (classic CAN only); it is up with MTU $FD_MTU (CAN FD) now"
  exit 0
fi
if [ "$link_exists" = 1 ]; then
  set_fd_mtu_and_up
  say "$name existed but was down; it is up now (MTU $FD_MTU, CAN FD)"
  exit 0
fi

modprobe_error=""
modprobe_ok=1
if ! command -v modprobe >/dev/null 2>&1; then
  modprobe_ok=0
  modprobe_error="modprobe not found (package kmod)"
elif ! modprobe_error="$(modprobe vcan 2>&1)"; then
  modprobe_ok=0
fi

# vcan may be built into the kernel, so try the link even when modprobe failed.
if ! ip_error="$(ip link add dev "$name" type vcan 2>&1)"; then
  if [ "$modprobe_ok" = 0 ]; then
    fail "$EXIT_NO_VCAN" "kernel $(kernel_release) has CAN but no vcan module:" \
      "modprobe vcan failed ($(first_line "${modprobe_error:-no message}")); install the" \
      "kernel's modules package (Ubuntu: linux-modules-extra-$(kernel_release)) or use $vm_runner"
  fi
  fail "$EXIT_IP_FAILED" "ip link add dev $name type vcan failed: $(first_line "$ip_error")"
fi
set_fd_mtu_and_up
say "$name created and up (MTU $FD_MTU, CAN FD)"
exit 0
