"""Benches beside each other on one host: two on two udp_multicast channels (groups) of one
port run at once and never see each other's frames; a second bench on the same channel is
refused in one line (exit 2) unless --force, as is a second instance of one node."""

from __future__ import annotations

import os
import random
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest

from bench.contract.dbc import load_database

pytestmark = pytest.mark.e2e

ROOT = Path(__file__).resolve().parents[2]
DB = load_database()
STATUS_IDS = {DB.message(f"{n}_STATUS").frame_id for n in ("PLANT", "ECU", "CTRL", "BENCH")}


def _args(group: str, port: int) -> list[str]:
    return ["--interface", "udp_multicast", "--channel", group,
            "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip


def _start(args: list[str], out: Path) -> subprocess.Popen[bytes]:
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    with out.open("wb") as fh:
        return subprocess.Popen([sys.executable, "-m", *args], stdout=fh,
                                stderr=subprocess.STDOUT, env=env, cwd=str(ROOT))  # fmt: skip


def _run(args: list[str]) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True,
                          env=env, cwd=str(ROOT), timeout=120, check=False)  # fmt: skip


def _wait_up(out: Path, timeout_s: float = 60.0) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if "nodes PLANT" in out.read_text():
            time.sleep(1.5)  # heartbeats flowing
            return
        time.sleep(0.1)
    raise AssertionError(out.read_text())


def _listen_until_whole(
    groups: dict[str, str], port: int, timeout_s: float
) -> dict[str, tuple[set[int], set[int]]]:
    """Status frame ids and strategies heard on each group, until every group has all four
    heartbeats and a strategy page, or timeout_s."""
    from bench.runtime.bus import _isolate_multicast_group

    buses = {name: can.Bus(interface="udp_multicast", channel=group, port=port, hop_limit=0)
             for name, group in groups.items()}  # fmt: skip
    heard: dict[str, tuple[set[int], set[int]]] = {name: (set(), set()) for name in groups}
    ctrl_status = DB.message("CTRL_STATUS").frame_id
    try:
        for bus in buses.values():
            _isolate_multicast_group(bus)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and not all(
            ids == STATUS_IDS and strategies for ids, strategies in heard.values()
        ):
            for name, bus in buses.items():
                msg = bus.recv(0.05)
                if msg is None or msg.arbitration_id not in STATUS_IDS:
                    continue
                ids, strategies = heard[name]
                ids.add(msg.arbitration_id)
                values = DB.db.decode_message(msg.arbitration_id, msg.data, decode_choices=False)
                if msg.arbitration_id == ctrl_status and values["Page"] == 2:
                    strategies.add(int(values["Strategy"]))
    finally:
        for bus in buses.values():
            bus.shutdown()
    return heard


def test_two_benches_on_two_channels_never_see_each_others_frames(tmp_path: Path) -> None:
    port = random.Random().randrange(40000, 60000)
    a = _start(["bench", "up", "--duration", "25", "--quiet", "--log-dir", str(tmp_path / "a"),
                *_args("239.192.77.1", port)], tmp_path / "a.out")  # fmt: skip
    b = _start(["bench", "up", "--duration", "25", "--quiet", "--log-dir", str(tmp_path / "b"),
                "--strategy", "minimax", *_args("239.192.77.2", port)],
               tmp_path / "b.out")  # fmt: skip
    try:
        _wait_up(tmp_path / "a.out")
        _wait_up(tmp_path / "b.out")
        # A listener on each channel hears that bench's four heartbeats, and every strategy page
        # it hears is that bench's (A's controller runs skyhook, B's minimax). It listens until
        # both benches were heard whole, at most 30 s: the "nodes PLANT" line comes when the
        # nodes are spawned, and in clean-clone CI runs a fixed window heard B's plant too late,
        # or stopped A before its own monitor had heard a strategy page.
        heard = _listen_until_whole({"a": "239.192.77.1", "b": "239.192.77.2"}, port, 30.0)
        for name in ("a", "b"):
            assert heard[name][0] == STATUS_IDS, (name, heard)
        assert heard["a"][1] == {DB.strategy_ids["skyhook"]}
        assert heard["b"][1] == {DB.strategy_ids["minimax"]}
        time.sleep(1.0)  # each bench's own monitor hears the strategy page of the same second
    finally:
        for proc in (a, b):
            proc.send_signal(2)
        for proc in (a, b):
            proc.wait(timeout=60)
    for name, proc in (("a", a), ("b", b)):
        text = (tmp_path / f"{name}.out").read_text()
        assert proc.returncode == 0, text
        assert "no frame rejected" in text, text  # nothing of the other bench arrived
        assert "rx errors 0 " in text or "rx errors 0 (" in text, text
    assert "strategy minimax" in (tmp_path / "b.out").read_text()
    assert "strategy skyhook" in (tmp_path / "a.out").read_text()


def test_a_second_bench_or_node_on_the_same_bus_is_refused(tmp_path: Path) -> None:
    port = random.Random().randrange(40000, 60000)
    bus = _args("239.192.77.1", port)
    first = _start(["bench", "up", "--duration", "40", "--quiet", "--log-dir",
                    str(tmp_path / "first"), *bus], tmp_path / "first.out")  # fmt: skip
    try:
        _wait_up(tmp_path / "first.out")
        t0 = time.monotonic()
        second = _run(["bench", "up", "--duration", "5", "--quiet", *bus])
        assert time.monotonic() - t0 < 10
        assert second.returncode == 2, second.stdout + second.stderr
        lines = second.stderr.strip().splitlines()
        assert len(lines) == 1 and "a bench is already running on udp_multicast" in lines[0]
        assert "CTRL" in lines[0] and "--force" in lines[0]
        twin = _run(["controller", "--duration", "2", *bus])
        assert twin.returncode == 2
        assert "another CTRL is running on udp_multicast" in twin.stderr
        assert "Traceback" not in twin.stderr
        forced = _run(["controller", "--duration", "1", "--force", *bus])
        assert forced.returncode == 0, forced.stderr
    finally:
        first.send_signal(2)
        first.wait(timeout=60)
    assert first.returncode == 0, (tmp_path / "first.out").read_text()
