#!/usr/bin/env bash
# Run a command inside a throwaway Linux VM that has vcan0 up: scripts/vcan_vm.sh [OPTIONS] CMD [ARGS...]
#
# For kernels without SocketCAN (most containers, WSL2, this project's CI machines). The VM is
# qemu with software emulation (TCG; KVM guests hang on these machines), Debian's own kernel
# and a busybox initramfs. The host's root filesystem is shared read-write over 9p and the
# command runs chrooted into it, in the same working directory, so this checkout, its .venv and
# the host's Python are used unchanged. The guest has no network at all (-nic none); inside it,
# vcan0 is up with the CAN FD MTU (72), so FD frames pass too. The script returns CMD's exit
# status (the guest writes it to a file on the shared root, the host reads it). CMD's stdout
# and stderr come out on this script's stdout and stderr; boot and command times are printed
# on stderr.
#
# Options:
#   --timeout S   kill the VM after S seconds (default $BENCH_VCAN_VM_TIMEOUT or 900)
#   -q, --quiet   no timing and progress lines on stderr
#   -h, --help    this text
#
# Environment:
#   BENCH_VCAN_VM_CACHE    cache folder for the kernel, modules and initramfs
#                          (default ~/.cache/bench-vcan-vm)
#   BENCH_VCAN_VM_TIMEOUT  default time limit, s (900)
#   BENCH_VCAN_VM_MEM_MB   guest memory, MB (2048)
#   BENCH_VCAN_VM_SMP      guest CPUs (2)
#   BENCH_VCAN_VM_ENV      names of extra variables to pass into the guest (space separated);
#                          PATH, HOME, CI, PYTHONPATH, VIRTUAL_ENV, LANG, LC_ALL, TERM, TZ,
#                          PYTHONUNBUFFERED, PYTHONDONTWRITEBYTECODE and BENCH_* are always passed
#                          when set. Inside the guest BENCH_VCAN_VM=1.
#
# Missing tools come from Debian packages (as root: apt-get install qemu-system-x86
# busybox-static cpio can-utils); the kernel is `apt-get download linux-image-VERSION-amd64`,
# VERSION resolved from `apt-cache depends linux-image-amd64`, unpacked once into the cache.
#
# Exit status: CMD's, or one of these with a one-line error on stderr:
#   64  usage: no command, bad option
#   65  a tool or the kernel is missing and this user cannot install it (not root)
#   66  apt-get could not install a needed package (or qemu is still missing after it)
#   67  no kernel package: cannot resolve, download or unpack linux-image-*-amd64
#   68  cannot build the initramfs (a kernel module is missing, cpio failed)
#   69  the guest did not report a status (boot failed, guest crashed)
#   70  the time limit was reached: the VM was killed
#   71  interrupted (SIGINT or SIGTERM): the VM was stopped
set -euo pipefail

readonly EXIT_USAGE=64 EXIT_NOT_ROOT=65 EXIT_INSTALL=66 EXIT_NO_KERNEL=67 EXIT_INITRD=68
readonly EXIT_NO_STATUS=69 EXIT_TIMEOUT=70 EXIT_INTERRUPTED=71

prog="vcan_vm"
quiet=0
timeout_s="${BENCH_VCAN_VM_TIMEOUT:-900}"
cache="${BENCH_VCAN_VM_CACHE:-${HOME:-/root}/.cache/bench-vcan-vm}"
mem_mb="${BENCH_VCAN_VM_MEM_MB:-2048}"
p9_cache="${BENCH_VCAN_VM_9P_CACHE-,cache=loose}"
smp="${BENCH_VCAN_VM_SMP:-2}"
# Modules the guest needs; their dependencies are resolved from the .ko files and loaded first.
readonly WANTED_MODULES="virtio_pci 9pnet_virtio 9p can can_raw can_dev vcan"

fail() {
  local code="$1"
  shift
  printf '%s: error: %s\n' "$prog" "$*" >&2
  exit "$code"
}
note() { [ "$quiet" = 1 ] || printf '%s: %s\n' "$prog" "$*" >&2; }
usage() { sed -n '2,/^set -euo/p' "${BASH_SOURCE[0]}" | sed '$d' | sed 's/^# \{0,1\}//'; }

while [ "$#" -gt 0 ]; do
  case "$1" in
    --timeout)
      [ "$#" -ge 2 ] || fail "$EXIT_USAGE" "--timeout needs a number of seconds"
      timeout_s="$2"
      shift 2
      ;;
    --timeout=*)
      timeout_s="${1#--timeout=}"
      shift
      ;;
    -q | --quiet)
      quiet=1
      shift
      ;;
    -h | --help)
      usage
      exit 0
      ;;
    --)
      shift
      break
      ;;
    -*) fail "$EXIT_USAGE" "unknown option $1 (see $0 --help)" ;;
    *) break ;;
  esac
done
[ "$#" -ge 1 ] || fail "$EXIT_USAGE" "usage: $0 [--timeout S] [--quiet] CMD [ARGS...]"
[[ "$timeout_s" =~ ^[1-9][0-9]*$ ]] ||
  fail "$EXIT_USAGE" "--timeout must be a whole number of seconds > 0, got '$timeout_s'"
[[ "$mem_mb" =~ ^[0-9]+$ && "$smp" =~ ^[0-9]+$ ]] ||
  fail "$EXIT_USAGE" "BENCH_VCAN_VM_MEM_MB and BENCH_VCAN_VM_SMP must be whole numbers"
case "$cache" in
  /*) ;;
  *) cache="$PWD/$cache" ;;
esac
[[ "$cache" =~ ^[A-Za-z0-9_./+-]+$ ]] ||
  fail "$EXIT_USAGE" "cache folder '$cache' must not contain spaces or special characters"

now_s() { date +%s.%N; }
elapsed() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", b - a }'; }
t_begin="$(now_s)"

# --- host tools -------------------------------------------------------------------------------

apt_updated=0
apt_install() {
  if [ "$EUID" != 0 ]; then
    fail "$EXIT_NOT_ROOT" "missing $* and not root: sudo apt-get install $* (or run this as root)"
  fi
  note "installing $* (apt-get)"
  export DEBIAN_FRONTEND=noninteractive
  if apt-get install -y -qq --no-install-recommends "$@" >/dev/null 2>&1; then
    return 0
  fi
  apt-get update -qq >/dev/null 2>&1 || true
  apt_updated=1
  local out
  if ! out="$(apt-get install -y -qq --no-install-recommends "$@" 2>&1)"; then
    fail "$EXIT_INSTALL" "apt-get install $* failed: $(printf '%s' "$out" | grep -m1 '^E:' || true)"
  fi
}

busybox_static() {
  local bb
  if [ "$(dpkg-query -W -f='${Status}' busybox-static 2>/dev/null)" = "install ok installed" ]; then
    printf '/bin/busybox'
    return 0
  fi
  for bb in /bin/busybox /usr/bin/busybox; do
    # A static binary has no .interp section (a dynamic busybox would not run in the initramfs).
    if [ -x "$bb" ] && ! grep -qa '[.]interp' "$bb"; then
      printf '%s' "$bb"
      return 0
    fi
  done
  return 1
}

missing=()
command -v qemu-system-x86_64 >/dev/null 2>&1 || missing+=(qemu-system-x86)
busybox_static >/dev/null || missing+=(busybox-static)
command -v cpio >/dev/null 2>&1 || missing+=(cpio)
command -v candump >/dev/null 2>&1 || missing+=(can-utils)
if [ "${#missing[@]}" -gt 0 ]; then
  apt_install "${missing[@]}"
fi
command -v qemu-system-x86_64 >/dev/null 2>&1 ||
  fail "$EXIT_INSTALL" "qemu-system-x86_64 is missing after installing qemu-system-x86"
busybox="$(busybox_static)" || fail "$EXIT_INSTALL" "no static busybox after installing busybox-static"

# --- kernel -----------------------------------------------------------------------------------

mkdir -p "$cache"
exec 9>"$cache/.lock"
if command -v flock >/dev/null 2>&1; then
  flock 9 # one build at a time; the VMs themselves run in parallel
fi

resolve_kernel_package() {
  apt-cache depends linux-image-amd64 2>/dev/null |
    awk '$1 == "Depends:" && $2 ~ /^linux-image-[0-9][0-9a-z.+-]*-amd64$/ { print $2; exit }'
}

kpkg="$(resolve_kernel_package || true)"
if [ -z "$kpkg" ] && [ "$EUID" = 0 ] && [ "$apt_updated" = 0 ]; then
  apt-get update -qq >/dev/null 2>&1 || true
  kpkg="$(resolve_kernel_package || true)"
fi
if [ -z "$kpkg" ]; then
  # Offline: fall back to a kernel unpacked earlier.
  kdir="$(find "$cache" -maxdepth 1 -type d -name 'linux-image-*-amd64' | sort -V | tail -n 1)"
  [[ -n "$kdir" && -f "$kdir/vmlinuz" ]] ||
    fail "$EXIT_NO_KERNEL" "cannot resolve the kernel package: apt-cache depends linux-image-amd64" \
      "names no linux-image-VERSION-amd64 (run apt-get update) and $cache holds none"
  kpkg="${kdir##*/}"
fi
[[ "$kpkg" =~ ^linux-image-[0-9][0-9a-z.+-]*-amd64$ ]] ||
  fail "$EXIT_NO_KERNEL" "unexpected kernel package name '$kpkg'"
kdir="$cache/$kpkg"

# Dependencies of a module, from the .modinfo section of its .ko file (no modinfo needed).
module_depends() {
  tr '\0' '\n' <"$1" | sed -n 's/^depends=//p' | head -n 1 | tr ',' ' '
}

unpack_kernel() {
  local tmp deb release moddir name file
  tmp="$(mktemp -d "$cache/.unpack.XXXXXX")"
  note "downloading $kpkg (apt-get download)"
  if ! (cd "$tmp" && apt-get download -qq "$kpkg" >/dev/null 2>&1); then
    rm -rf "$tmp"
    fail "$EXIT_NO_KERNEL" "apt-get download $kpkg failed (no package lists? run apt-get update)"
  fi
  deb="$(find "$tmp" -maxdepth 1 -name '*.deb' | head -n 1)"
  if [ -z "$deb" ] || ! dpkg-deb -x "$deb" "$tmp/root"; then
    rm -rf "$tmp"
    fail "$EXIT_NO_KERNEL" "cannot unpack $kpkg (dpkg-deb -x)"
  fi
  release="${kpkg#linux-image-}"
  moddir="$tmp/root/lib/modules/$release"
  if [ ! -f "$tmp/root/boot/vmlinuz-$release" ] || [ ! -d "$moddir" ]; then
    rm -rf "$tmp"
    fail "$EXIT_NO_KERNEL" "$kpkg has no boot/vmlinuz-$release or lib/modules/$release"
  fi
  mkdir -p "$tmp/out/modules"
  cp "$tmp/root/boot/vmlinuz-$release" "$tmp/out/vmlinuz"
  # Keep every module of the subsystems the guest may need (small), indexed by module name.
  while IFS= read -r file; do
    name="${file##*/}"
    name="${name%.ko}"
    cp "$file" "$tmp/out/modules/${name//-/_}.ko"
  done < <(find "$moddir/kernel/drivers/virtio" "$moddir/kernel/net/9p" "$moddir/kernel/fs/9p" \
    "$moddir/kernel/fs/netfs" "$moddir/kernel/fs/fscache" "$moddir/kernel/net/can" \
    "$moddir/kernel/drivers/net/can" -name '*.ko' 2>/dev/null)
  printf '%s\n' "$release" >"$tmp/out/release"
  rm -rf "$kdir"
  mv "$tmp/out" "$kdir"
  rm -rf "$tmp"
}

if [ ! -f "$kdir/vmlinuz" ] || [ ! -f "$kdir/release" ]; then
  if [ "$EUID" != 0 ]; then
    fail "$EXIT_NOT_ROOT" "kernel $kpkg is not in $cache yet and apt-get download needs root here"
  fi
  unpack_kernel
fi

# Load order: each wanted module after its dependencies.
order=()
declare -A seen=()
add_module() {
  local name="${1//-/_}" dep
  [ -z "${seen[$name]:-}" ] || return 0
  seen[$name]=1
  [ -f "$kdir/modules/$name.ko" ] ||
    fail "$EXIT_INITRD" "kernel module $name.ko is not in $kpkg (looked in $kdir/modules)"
  for dep in $(module_depends "$kdir/modules/$name.ko"); do
    add_module "$dep"
  done
  order+=("$name")
}
for m in $WANTED_MODULES; do
  add_module "$m"
done

# --- initramfs --------------------------------------------------------------------------------

# The guest's /init (busybox sh). Run-specific values come on the kernel command line
# (vcanvm_run=..., vcanvm_tmp=...), which the kernel passes to init as environment variables.
read -r -d '' INIT_SCRIPT <<'EOF' || true
#!/bin/sh
export PATH=/bin
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
# Keep both serial ports open for the whole run (so their settings stay) and without the
# newline translation; ttyS0 carries CMD's stdout, ttyS1 its stderr (and the kernel console).
exec 3>/dev/ttyS0 4>/dev/ttyS1
stty -onlcr <&3 2>/dev/null
stty -onlcr <&4 2>/dev/null
die() {
  echo "vcan_vm guest: error: $*" >/dev/ttyS1
  sync
  poweroff -f
}
for m in $(cat /modules.order); do
  insmod "/modules/$m.ko" || die "insmod $m failed"
done
ip link set lo up
ip link add dev vcan0 type vcan || die "ip link add dev vcan0 type vcan failed"
ip link set vcan0 mtu 72 || die "ip link set vcan0 mtu 72 (CAN FD) failed"
ip link set up vcan0 || die "ip link set up vcan0 failed"
mkdir -p /host
mount -t 9p -o trans=virtio,version=9p2000.L,msize=512000$vcanvm_cache hostroot /host ||
  die "cannot mount the host's root over 9p"
run="/host$vcanvm_run"
[ -f "$run/run.sh" ] || die "no $vcanvm_run/run.sh on the shared root"
mount -t proc proc /host/proc
mount -t sysfs sys /host/sys
mount -t devtmpfs dev /host/dev
mkdir -p /host/dev/pts /host/dev/shm
mount -t devpts devpts /host/dev/pts
mount -t tmpfs -o mode=1777 shm /host/dev/shm
[ "$vcanvm_tmp" = 1 ] && mount -t tmpfs -o mode=1777 tmp /host/tmp
cut -d' ' -f1 /proc/uptime >"$run/t_start"
chroot /host /bin/bash "$vcanvm_run/run.sh" </dev/null >/dev/ttyS0 2>/dev/ttyS1
echo "$?" >"$run/status.tmp"
cut -d' ' -f1 /proc/uptime >"$run/t_end"
mv "$run/status.tmp" "$run/status"
sync
sleep 0.3 # let the serial ports drain
umount /host/tmp 2>/dev/null
umount /host/dev/shm /host/dev/pts /host/dev /host/sys /host/proc 2>/dev/null
umount /host 2>/dev/null
poweroff -f
EOF

key="$(printf '%s\n%s\n' "$INIT_SCRIPT" "${order[*]}" | cat - "$busybox" | sha256sum | cut -c1-16)"
initrd="$kdir/initrd-$key.gz"
if [ ! -f "$initrd" ]; then
  note "building the initramfs ($initrd)"
  tmp="$(mktemp -d "$cache/.initrd.XXXXXX")"
  mkdir -p "$tmp/bin" "$tmp/modules" "$tmp/proc" "$tmp/sys" "$tmp/dev" "$tmp/host"
  cp "$busybox" "$tmp/bin/busybox"
  for applet in $("$busybox" --list); do
    [ "$applet" = busybox ] || ln -s busybox "$tmp/bin/$applet"
  done
  for m in "${order[@]}"; do
    cp "$kdir/modules/$m.ko" "$tmp/modules/"
  done
  printf '%s\n' "${order[@]}" >"$tmp/modules.order"
  printf '%s\n' "$INIT_SCRIPT" >"$tmp/init"
  chmod 755 "$tmp/init"
  if ! (cd "$tmp" && find . | cpio -o -H newc --quiet | gzip -1) >"$tmp.gz"; then
    rm -rf "$tmp" "$tmp.gz"
    fail "$EXIT_INITRD" "cpio/gzip of the initramfs failed"
  fi
  rm -rf "$tmp"
  mv "$tmp.gz" "$initrd"
fi
exec 9>&- # release the build lock

# --- the run ----------------------------------------------------------------------------------

mkdir -p "$cache/runs"
rundir="$(mktemp -d "$cache/runs/run.XXXXXX")"
[ -n "${BENCH_VCAN_VM_KEEP:-}" ] || trap 'rm -rf "$rundir"' EXIT

# /tmp becomes a tmpfs in the guest unless the command or the run folder live under it.
guest_tmp=1
case "$PWD/ $rundir/" in
  /tmp/*) guest_tmp=0 ;;
esac
case "$rundir/" in
  /tmp/*) guest_tmp=0 ;;
esac

{
  printf '# generated by %s\n' "$0"
  printf 'cd %q || exit 125\n' "$PWD"
  names="PATH HOME CI PYTHONPATH VIRTUAL_ENV LANG LC_ALL TERM TZ PYTHONUNBUFFERED"
  names="$names PYTHONDONTWRITEBYTECODE ${BENCH_VCAN_VM_ENV:-}"
  names="$names $(compgen -e | grep '^BENCH_' | tr '\n' ' ' || true)"
  for name in $names; do
    [[ "$name" =~ ^[A-Za-z_][A-Za-z0-9_]*$ ]] || continue
    [[ "$name" == BENCH_VCAN_VM* ]] && continue
    if [ -n "${!name+x}" ]; then
      printf 'export %s=%q\n' "$name" "${!name}"
    fi
  done
  printf 'export BENCH_VCAN_VM=1\n'
  # /tmp shared over 9p (the command lives under it): 9p cannot read a file that was opened and
  # then unlinked, as pytest's output capture and tempfile.TemporaryFile do (FileNotFoundError
  # once a test writes to its captured stdout). Temporary files go to the guest's tmpfs.
  [ "$guest_tmp" = 1 ] || printf 'export TMPDIR=/dev/shm\n'
  printf 'exec'
  printf ' %q' "$@"
  printf '\n'
} >"$rundir/run.sh"

# The guest writes CMD's stdout to its ttyS0 and stderr to ttyS1; qemu writes those into two
# FIFOs that cat copies to this script's stdout and stderr (so redirections of this script,
# appending or not, work as for any command). The kernel console (ttyS2) goes to a log file
# that is shown when the guest fails.
mkfifo "$rundir/out" "$rundir/err"
cat "$rundir/out" &
cat_out=$!
cat "$rundir/err" >&2 &
cat_err=$!
note "booting the VM ($kpkg, TCG, ${mem_mb} MB, ${smp} CPUs, no network; limit ${timeout_s} s)"
t_boot="$(now_s)"
# Boot time as the host sees it: until the guest writes t_start (just before CMD starts).
(
  while [ ! -f "$rundir/t_start" ] && [ -d "$rundir" ]; do sleep 0.1; done
  now_s >"$rundir/t_start_host"
) &
watcher=$!
set +e
timeout -k 5 "$timeout_s" qemu-system-x86_64 \
  -accel tcg -cpu max -m "$mem_mb" -smp "$smp" \
  -display none -no-reboot -nic none -nodefaults -monitor none \
  -chardev "file,id=out,path=$rundir/out" -serial chardev:out \
  -chardev "file,id=err,path=$rundir/err" -serial chardev:err \
  -chardev "file,id=con,path=$rundir/console.log" -serial chardev:con \
  -kernel "$kdir/vmlinuz" -initrd "$initrd" \
  -append "console=ttyS2 loglevel=4 panic=-1 vcanvm_run=$rundir vcanvm_tmp=$guest_tmp vcanvm_cache=$p9_cache" \
  -virtfs "local,path=/,mount_tag=hostroot,security_model=passthrough,id=hr,multidevs=remap" \
  </dev/null &
vm=$!
# timeout runs qemu in a process group of its own, which a Ctrl-C or a SIGTERM to this script's
# group does not reach: pass them on (timeout then ends qemu), and wait for the VM to be gone.
interrupted=""
trap 'interrupted=1; kill -TERM "$vm" 2>/dev/null' INT TERM
qemu_rc=0
wait "$vm" || qemu_rc=$?
while kill -0 "$vm" 2>/dev/null; do
  qemu_rc=0
  wait "$vm" || qemu_rc=$?
done
trap - INT TERM
wait "$cat_out" "$cat_err"
kill "$watcher" 2>/dev/null
wait "$watcher" 2>/dev/null
set -e
t_done="$(now_s)"

if [ -n "$interrupted" ]; then
  fail "$EXIT_INTERRUPTED" "interrupted (SIGINT or SIGTERM): the VM was stopped"
fi
if [ "$qemu_rc" = 124 ] || [ "$qemu_rc" = 137 ]; then
  fail "$EXIT_TIMEOUT" "time limit of ${timeout_s} s reached: the VM was killed (--timeout S)"
fi
if [ ! -f "$rundir/status" ]; then
  if [ -s "$rundir/console.log" ]; then
    printf '%s: last lines of the guest console:\n' "$prog" >&2
    tail -n 15 "$rundir/console.log" | tr -d '\r' | sed 's/^/  | /' >&2
  fi
  fail "$EXIT_NO_STATUS" "the guest did not report a status (qemu exit $qemu_rc: boot failed or" \
    "the guest crashed)"
fi
status="$(cat "$rundir/status")"
[[ "$status" =~ ^[0-9]+$ ]] || fail "$EXIT_NO_STATUS" "the guest reported a bad status '$status'"
guest_start="$(cat "$rundir/t_start" 2>/dev/null || echo 0)"
guest_end="$(cat "$rundir/t_end" 2>/dev/null || echo 0)"
host_start="$(cat "$rundir/t_start_host" 2>/dev/null || echo "$t_boot")"
note "timing: setup $(elapsed "$t_begin" "$t_boot") s, boot $(elapsed "$t_boot" "$host_start") s" \
  "(qemu start to command start; guest kernel uptime then $guest_start s), command" \
  "$(elapsed "$guest_start" "$guest_end") s, VM total $(elapsed "$t_boot" "$t_done") s;" \
  "exit status $status"
exit "$status"
