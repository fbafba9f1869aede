"""scripts/setup_vcan.sh: run for real on this machine (no CAN in the kernel: the VM message),
and with a fake `ip` and `modprobe` first on PATH for the idempotent, create and error paths."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[3] / "scripts" / "setup_vcan.sh"
BASH = shutil.which("bash") or "/bin/bash"

EXIT_USAGE, EXIT_NO_IP, EXIT_NOT_ROOT, EXIT_NO_VCAN, EXIT_NO_CAN, EXIT_IP_FAILED = 2, 3, 4, 5, 6, 7


def _af_can_works() -> bool:
    if not hasattr(socket, "AF_CAN"):
        return False
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except OSError:
        return False
    return True


HOST_HAS_CAN = _af_can_works() or Path("/proc/net/can").exists()

# A fake `ip` keeping its links as files in $FAKE_STATE: link-NAME holds the link's flags,
# mtu-NAME its MTU (72 when absent; a new vcan gets the kernel's 16; like a vcan, the MTU cannot
# change while the link is up).
FAKE_IP = r"""#!/bin/sh
state="$FAKE_STATE"
echo "ip $*" >> "$state/calls"
case "$*" in
  "-details link show dev "*)
    name="$5"
    if [ -f "$state/link-$name" ]; then
      mtu=72
      [ -f "$state/mtu-$name" ] && mtu="$(cat "$state/mtu-$name")"
      echo "7: $name: <$(cat "$state/link-$name")> mtu $mtu qdisc noqueue state UNKNOWN"
      if [ -f "$state/not-can" ]; then
        echo "    link/ether 02:00:00:00:00:01 brd ff:ff:ff:ff:ff:ff"
      else
        echo "    link/can  promiscuity 0 minmtu 0 maxmtu 0"
        echo "    vcan numtxqueues 1 numrxqueues 1"
      fi
      exit 0
    fi
    echo "Device \"$name\" does not exist." >&2
    exit 1 ;;
  "link add dev "*" type vcan")
    if [ -f "$state/no-vcan-type" ]; then
      echo "Error: Unknown device type." >&2
      exit 2
    fi
    echo "NOARP" > "$state/link-$4"
    echo 16 > "$state/mtu-$4" ;;
  "link set up "*)
    echo "NOARP,UP,LOWER_UP" > "$state/link-$4" ;;
  "link set down "*)
    echo "NOARP" > "$state/link-$4" ;;
  "link set "*" mtu "*)
    case "$(cat "$state/link-$3")" in
      *UP*) echo "RTNETLINK answers: Device or resource busy" >&2; exit 2 ;;
    esac
    echo "$5" > "$state/mtu-$3" ;;
  *)
    echo "fake ip: unexpected arguments: $*" >&2
    exit 9 ;;
esac
"""

FAKE_MODPROBE = r"""#!/bin/sh
echo "modprobe $*" >> "$FAKE_STATE/calls"
if [ -f "$FAKE_STATE/modprobe-fails-$1" ]; then
  echo "modprobe: FATAL: Module $1 not found in directory /lib/modules/fake" >&2
  exit 1
fi
"""


def _write_tool(folder: Path, name: str, text: str) -> None:
    path = folder / name
    path.write_text(text)
    path.chmod(0o755)


@pytest.fixture
def fake(tmp_path: Path) -> Path:
    """A folder with fake ip/modprobe (bin/) and their state; returns the state folder."""
    bin_dir = tmp_path / "bin"
    state = tmp_path / "state"
    bin_dir.mkdir()
    state.mkdir()
    _write_tool(bin_dir, "ip", FAKE_IP)
    _write_tool(bin_dir, "modprobe", FAKE_MODPROBE)
    (state / "calls").write_text("")
    (state / "proc_net_can").write_text("")  # "the kernel has CAN" unless a test removes it
    return state


def _run(
    *args: str,
    state: Path | None = None,
    uid: int | None = 0,
    can_present: bool = True,
    path: str | None = None,
) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("SETUP_VCAN_")}
    if state is not None:
        env["FAKE_STATE"] = str(state)
        env["PATH"] = f"{state.parent / 'bin'}{os.pathsep}{env.get('PATH', '')}"
        env["SETUP_VCAN_PROC_NET_CAN"] = str(
            state / ("proc_net_can" if can_present else "no_such_file")
        )
    if uid is not None and state is not None:
        env["SETUP_VCAN_ASSUME_UID"] = str(uid)
    if path is not None:
        env["PATH"] = path
    return subprocess.run(
        [BASH, str(SCRIPT), *args], env=env, capture_output=True, text=True, timeout=30
    )


def _calls(state: Path) -> list[str]:
    return (state / "calls").read_text().splitlines()


def _one_error_line(result: subprocess.CompletedProcess[str]) -> str:
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("setup_vcan: error: ")
    return lines[0]


@pytest.mark.skipif(HOST_HAS_CAN, reason="this kernel has CAN; the no-CAN path cannot happen")
def test_real_run_on_a_kernel_without_can_points_to_the_vm() -> None:
    # `ip` is a test dependency (.ci/run installs iproute2), not a reason to skip: without it
    # the script stops at its ip check and the no-CAN path this test is about never runs.
    assert shutil.which("ip") is not None, (
        "the ip command (Debian: iproute2) is a test dependency; .ci/run installs it"
    )
    result = _run()
    assert result.returncode == EXIT_NO_CAN, result.stderr
    line = _one_error_line(result)
    assert "no CAN support" in line
    assert os.uname().release in line
    assert "run the bench inside a throwaway VM that has vcan0" in line
    assert "scripts/vcan_vm.sh" in line
    assert "Traceback" not in result.stderr


def test_creates_the_link_and_is_idempotent(fake: Path) -> None:
    result = _run(state=fake)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "setup_vcan: vcan0 created and up (MTU 72, CAN FD)"
    calls = _calls(fake)
    assert "modprobe vcan" in calls
    assert calls[-3:] == [
        "ip link add dev vcan0 type vcan",
        "ip link set vcan0 mtu 72",  # the CAN FD MTU, before the link is up
        "ip link set up vcan0",
    ]
    assert (fake / "mtu-vcan0").read_text().strip() == "72"

    (fake / "calls").write_text("")
    again = _run(state=fake)
    assert again.returncode == 0, again.stderr
    assert "vcan0 exists and is up" in again.stdout
    assert _calls(fake) == ["ip -details link show dev vcan0"]


def test_custom_name(fake: Path) -> None:
    result = _run("vcan7", state=fake)
    assert result.returncode == 0, result.stderr
    assert "ip link add dev vcan7 type vcan" in _calls(fake)
    assert (fake / "link-vcan7").exists()


def test_an_up_link_needs_no_root(fake: Path) -> None:
    (fake / "link-vcan0").write_text("NOARP,UP,LOWER_UP")
    result = _run(state=fake, uid=1000, can_present=False)
    assert result.returncode == 0, result.stderr
    assert "exists and is up" in result.stdout


def test_a_down_link_is_brought_up(fake: Path) -> None:
    (fake / "link-vcan0").write_text("NOARP")
    result = _run(state=fake)
    assert result.returncode == 0, result.stderr
    assert "was down" in result.stdout
    calls = _calls(fake)
    assert calls[-2:] == ["ip link set vcan0 mtu 72", "ip link set up vcan0"]
    assert not any(c.startswith("ip link add") for c in calls)


def test_an_up_link_with_the_classic_mtu_gets_the_fd_mtu(fake: Path) -> None:
    (fake / "link-vcan0").write_text("NOARP,UP,LOWER_UP")
    (fake / "mtu-vcan0").write_text("16")
    result = _run(state=fake)
    assert result.returncode == 0, result.stderr
    assert "was up with MTU 16 (classic CAN only)" in result.stdout
    assert _calls(fake)[1:] == [
        "ip link set down vcan0",
        "ip link set vcan0 mtu 72",
        "ip link set up vcan0",
    ]
    assert (fake / "mtu-vcan0").read_text().strip() == "72"


def test_the_classic_mtu_without_root_suggests_sudo(fake: Path) -> None:
    (fake / "link-vcan0").write_text("NOARP,UP,LOWER_UP")
    (fake / "mtu-vcan0").write_text("16")
    result = _run(state=fake, uid=1000)
    assert result.returncode == EXIT_NOT_ROOT
    line = _one_error_line(result)
    assert "MTU 16" in line and "sudo" in line
    assert _calls(fake) == ["ip -details link show dev vcan0"]


def test_not_root_suggests_sudo(fake: Path) -> None:
    result = _run(state=fake, uid=1000)
    assert result.returncode == EXIT_NOT_ROOT
    assert "sudo" in _one_error_line(result)
    assert not any(c.startswith(("ip link add", "modprobe")) for c in _calls(fake))


def test_can_module_is_loaded_when_proc_net_can_is_missing(fake: Path) -> None:
    if _af_can_works():
        pytest.skip("AF_CAN works here, the modprobe can path is not taken")
    result = _run(state=fake, can_present=False)
    assert result.returncode == 0, result.stderr
    assert _calls(fake)[1] == "modprobe can"


def test_missing_vcan_module_names_the_kernel(fake: Path) -> None:
    (fake / "modprobe-fails-vcan").write_text("")
    (fake / "no-vcan-type").write_text("")
    result = _run(state=fake)
    assert result.returncode == EXIT_NO_VCAN
    line = _one_error_line(result)
    assert "modprobe vcan failed" in line
    assert os.uname().release in line


def test_built_in_vcan_works_without_the_module(fake: Path) -> None:
    (fake / "modprobe-fails-vcan").write_text("")
    result = _run(state=fake)
    assert result.returncode == 0, result.stderr
    assert "created and up" in result.stdout


def test_no_can_when_modprobe_can_fails(fake: Path) -> None:
    if _af_can_works():
        pytest.skip("AF_CAN works here")
    (fake / "modprobe-fails-can").write_text("")
    result = _run(state=fake, can_present=False)
    assert result.returncode == EXIT_NO_CAN
    line = _one_error_line(result)
    assert "modprobe can: modprobe: FATAL" in line
    assert "scripts/vcan_vm.sh" in line


def test_missing_ip_names_iproute2(fake: Path) -> None:
    # PATH with the fake modprobe and a python, but no ip
    only = fake.parent / "no-ip"
    only.mkdir()
    shutil.copy(fake.parent / "bin" / "modprobe", only / "modprobe")
    (only / "python3").symlink_to(sys.executable)
    result = _run(state=fake, path=str(only))
    assert result.returncode == EXIT_NO_IP
    assert "iproute2" in _one_error_line(result)


def test_existing_non_can_device_is_refused(fake: Path) -> None:
    (fake / "link-eth9").write_text("BROADCAST,MULTICAST,UP,LOWER_UP")
    (fake / "not-can").write_text("")
    result = _run("eth9", state=fake)
    assert result.returncode == EXIT_IP_FAILED
    assert "not a CAN device" in _one_error_line(result)


@pytest.mark.parametrize("args", [("bad name",), ("a" * 16,), ("vcan0", "vcan1")])
def test_bad_arguments(args: tuple[str, ...], fake: Path) -> None:
    result = _run(*args, state=fake)
    assert result.returncode == EXIT_USAGE
    _one_error_line(result)
    assert _calls(fake) == []
