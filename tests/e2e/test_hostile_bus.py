"""Hostile traffic on the real transport (udp_multicast on this host): garbage datagrams,
frames python-can cannot unpack, wrong DLCs, remote and error frames, the bench's own ids with
random payloads. Every node process keeps running and exits 0, and counts what it rejected."""

from __future__ import annotations

import os
import random
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest

from bench.contract.dbc import load_database
from bench.rig.hostile import HOSTILE_KINDS, HostileTraffic

pytestmark = pytest.mark.e2e

ROOT = Path(__file__).resolve().parents[2]
DB = load_database()
GROUP = "239.192.77.1"


XCP_REQUESTS = frozenset({"XCP_CTRL_REQUEST", "XCP_ECU_REQUEST"})
"""XCP command packets carry no CRC and no counter, and the slaves have no seed and key (see
the README): a frame on a request id is a command from a calibration tool, 1 random frame in
256 is a CONNECT, and what follows writes parameters or starts DAQ lists. A sender of those is
a master controlling the bench, not traffic that must leave its figures alone."""


def _bench_frames(without: frozenset[str] = frozenset()) -> dict[int, int]:
    return {m.frame_id: m.length for m in DB.db.messages if m.name not in without}


def _start(module: str, port: int, log: Path, *extra: str) -> subprocess.Popen[bytes]:
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    argv = [
        sys.executable, "-m", module, "--interface", "udp_multicast", "--channel", GROUP,
        "--bus-kwargs", f"port={port}", "hop_limit=0", *extra,
    ]  # fmt: skip
    with log.open("wb") as fh:
        return subprocess.Popen(argv, stdout=fh, stderr=subprocess.STDOUT, env=env, cwd=str(ROOT))


def _wait_for_heartbeats(port: int, timeout_s: float = 60.0) -> None:
    bus = can.Bus(interface="udp_multicast", channel=GROUP, port=port, hop_limit=0)
    wanted = {DB.message(f"{n}_STATUS").frame_id for n in ("PLANT", "ECU", "CTRL")}
    seen: set[int] = set()
    end = time.monotonic() + timeout_s
    try:
        while seen != wanted and time.monotonic() < end:
            msg = bus.recv(0.2)
            if msg is not None and msg.arbitration_id in wanted:
                seen.add(msg.arbitration_id)
    finally:
        bus.shutdown()
    assert seen == wanted, f"heartbeats seen: {sorted(seen)}"


def test_every_node_survives_every_hostile_kind(tmp_path: Path) -> None:
    port = random.Random().randrange(40000, 60000)
    nodes = {
        "PLANT": _start("rt_plant", port, tmp_path / "plant.log"),
        "ECU": _start("ecu_sim", port, tmp_path / "ecu.log"),
        "CTRL": _start("controller", port, tmp_path / "ctrl.log"),
    }
    try:
        _wait_for_heartbeats(port)
        bus = can.Bus(interface="udp_multicast", channel=GROUP, port=port, hop_limit=0)
        try:
            stats = HostileTraffic(_bench_frames(), seed=11).send(
                bus, 24_000, rate_hz=8_000.0, multicast=(GROUP, port)
            )
        finally:
            bus.shutdown()
        assert set(stats.sent) == set(HOSTILE_KINDS)
        assert stats.total == 24_000
        time.sleep(0.5)
        for name, proc in nodes.items():
            assert proc.poll() is None, (
                f"{name} died: {(tmp_path / f'{name.lower()}.log').read_text()}"
            )
    finally:
        for proc in nodes.values():
            proc.send_signal(signal.SIGINT)
        for proc in nodes.values():
            proc.wait(timeout=30)
    for name, proc in nodes.items():
        log = (tmp_path / f"{name.lower()}.log").read_text()
        assert proc.returncode == 0, log
        assert "Traceback" not in log
        errors = int(re.search(r"rx errors (\d+)", log).group(1))  # type: ignore[union-attr]
        # Each node receives every hostile item that python-can cannot unpack (a bad read),
        # and rejects the frames of its own inputs; at least the undecodable datagrams count.
        assert errors >= 4 * 24_000 // len(HOSTILE_KINDS) * 0.9, log


def _summary_figures(stdout: str) -> dict[str, float]:
    m = re.search(
        r"a_B rms ([\d.]+) m/s2, F_z std ([\d.]+) N, min ([\d.]+) N; damper HARD (\d+)%", stdout
    )
    assert m, stdout
    return {
        "a_rms": float(m.group(1)),
        "fz_std": float(m.group(2)),
        "fz_min": float(m.group(3)),
        "hard_pct": float(m.group(4)),
    }


def _bench(args: list[str], **kwargs: object) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "bench", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, env=env, cwd=str(ROOT), **kwargs,  # type: ignore[call-overload]
    )  # fmt: skip


def test_bench_up_monitor_and_record_survive_and_the_summary_does_not_move(
    tmp_path: Path,
) -> None:
    """A lockstep run is deterministic, so a foreign frame that reached a metric (or a node)
    would show as a difference to the clean run. What can still get through: a random frame
    of a loop id passes E2E with probability (3/16) / 256, about 1 in 1365; the controller
    and the plant then also check its values (plausibility, echo), the ECU cannot check a
    duty beyond its 0-100 % range. A duty that got through changes one 2 ms period; measured
    in SIL, a whole bad sensor sample that the controller dropped moves the metrics by less
    than 0.03 %. Bound: the issue's 1 %."""
    figures = {}
    for hostile in (False, True):
        port = random.Random().randrange(40000, 60000)
        bus_args = ["--interface", "udp_multicast", "--channel", GROUP,
                    "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip
        up = _bench(["up", "--lockstep", "--duration", "6", "--quiet", "--log-dir",
                     str(tmp_path / f"logs-{hostile}"), *bus_args])  # fmt: skip
        tools = []
        if hostile:
            _wait_for_heartbeats(port)
            tools = [
                _bench(["record", "-o", str(tmp_path / "run.log"), "--duration", "4", *bus_args]),
                _bench(["monitor", "--duration", "4", *bus_args]),
            ]
            bus = can.Bus(interface="udp_multicast", channel=GROUP, port=port, hop_limit=0)
            try:
                stats = HostileTraffic(_bench_frames(without=XCP_REQUESTS), seed=5).send(
                    bus, 16_000, rate_hz=5_000.0, multicast=(GROUP, port)
                )
            finally:
                bus.shutdown()
            assert stats.total == 16_000
        out, err = up.communicate(timeout=240)
        assert up.returncode == 0, out + err
        assert "Traceback" not in err
        figures[hostile] = _summary_figures(out)
        for tool in tools:
            tool_out, tool_err = tool.communicate(timeout=60)
            assert tool.returncode == 0, tool_out + tool_err
            assert "Traceback" not in tool_err
        if hostile:
            assert re.search(r"undecodable [1-9]\d*", out), out
            assert re.search(r"rejected [1-9]\d* frames", out), out
    for key in ("a_rms", "fz_std", "fz_min"):
        assert figures[True][key] == pytest.approx(figures[False][key], rel=0.01), figures
    assert abs(figures[True]["hard_pct"] - figures[False]["hard_pct"]) <= 1.0, figures
