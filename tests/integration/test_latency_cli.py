"""`bench latency`, `bench busload`, the nodes' real-time options and scripts/bench_rt.py as a
user runs them: functional checks only (no timing asserts), one-line errors with exit code 2."""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
from pathlib import Path

import can
import pytest

ROOT = Path(__file__).resolve().parents[2]


def run(*argv: str, timeout_s: float = 180.0) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    return subprocess.run(
        [sys.executable, *argv], capture_output=True, text=True, cwd=ROOT, timeout=timeout_s,
        env=env,
    )  # fmt: skip


def bus_args() -> list[str]:
    port = random.Random().randrange(40000, 60000)
    return ["--interface", "udp_multicast", "--channel", "239.192.77.1",
            "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip


def test_latency_prints_both_loops_their_ratio_and_writes_json(tmp_path: Path) -> None:
    out = tmp_path / "lat.json"
    result = run("-m", "bench", "latency", "--duration", "1", "--json", str(out))
    assert result.returncode == 0, result.stderr
    text = result.stdout
    for label in ("floor (empty loop", "plant loop (1000 Hz", "ratio plant / floor", "cyclictest"):
        assert label in text, text
    data = json.loads(out.read_text())
    assert data["floor"]["count"] == data["plant"]["count"] > 0
    assert set(data["ratio"]) == {"p50", "p99", "max"}
    assert data["rt"].startswith("SCHED_")


def test_latency_with_real_time_options_never_fails(tmp_path: Path) -> None:
    result = run("-m", "bench", "latency", "--duration", "0.4", "--rate", "500", "--no-cyclictest",
                 "--rt-priority", "5", "--gc-freeze", "--mlock", "--spin-us", "20")  # fmt: skip
    assert result.returncode == 0, result.stderr  # refused settings are warnings, not errors
    assert "500 Hz" in result.stdout


@pytest.mark.parametrize(
    "argv",
    [
        ["latency", "--duration", "0"],
        ["latency", "--rate", "x"],
        ["latency", "--rt-priority", "100"],
        ["latency", "--cpu", "2-1"],
        ["latency", "--rate", "300", "--duration", "0.1", "--no-cyclictest"],  # not a step grid
        ["busload", "--log", "missing.log"],
        ["busload", "--log", "a.log", "--duration", "1"],
        ["busload", "--bitrate", "-5"],
        ["busload", "--skip", "-1"],
    ],
)
def test_bad_arguments_give_one_line_and_exit_2(argv: list[str]) -> None:
    result = run("-m", "bench", *argv)
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0], result.stderr


@pytest.mark.parametrize("node", ["rt_plant", "ecu_sim", "controller"])
def test_nodes_refuse_bad_real_time_options_in_one_line(node: str) -> None:
    result = run("-m", node, "--rt-priority", "0", *bus_args())
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0
    assert "--rt-priority" in result.stderr


def test_busload_from_the_dbc() -> None:
    result = run("-m", "bench", "busload", "--bitrate", "1000000")
    assert result.returncode == 0, result.stderr
    assert "SENS_ACCEL" in result.stdout
    assert "bus load, default profile: 19.0% nominal, 23.0% worst case" in result.stdout


def test_busload_from_a_log_and_a_live_bus(tmp_path: Path) -> None:
    log = tmp_path / "cap.asc"
    with can.Logger(str(log)) as logger:
        for k in range(50):
            logger.on_message_received(
                can.Message(
                    timestamp=100 + k * 0.002,
                    arbitration_id=0x120,
                    is_extended_id=False,
                    data=bytes(6),
                )
            )
        logger.on_message_received(can.Message(timestamp=100.05, is_error_frame=True))
    out = tmp_path / "load.json"
    result = run("-m", "bench", "busload", "--log", str(log), "--json", str(out))
    assert result.returncode == 0, result.stderr
    assert "SENS_ACCEL" in result.stdout and "1 error frames" in result.stdout
    data = json.loads(out.read_text())
    assert data["error_frames"] == 1 and data["messages"][0]["count"] == 50
    # An empty bus: no frames, exit 0. The live load of a running bench against `bench dbc` is
    # tests/e2e/test_readme_claims_busload.py.
    live = run("-m", "bench", "busload", "--duration", "0.3", *bus_args())
    assert live.returncode == 0, live.stderr
    assert "0 frames" in live.stdout


@pytest.mark.e2e
def test_bench_rt_quick_writes_valid_json(tmp_path: Path) -> None:
    out = tmp_path / "rt.json"
    result = run("scripts/bench_rt.py", "--quick", "--json", str(out), timeout_s=600)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    data = json.loads(out.read_text())
    assert set(data["profiles"]) == {"default", "1khz"}
    for profile in data["profiles"].values():
        assert {"latency", "turnaround_status_ms", "turnaround_bus_ms", "busload", "rig"} <= set(
            profile
        )
        assert set(profile["busload"]) == {"500000", "1000000"}
    assert data["profiles"]["1khz"]["command_cycle_ms"] == 1.0
    assert "CPU per node" in result.stdout
    for profile in data["profiles"].values():  # measured, not missing ("-" in the table)
        assert set(profile["rig"]["cpu_s_per_s"]) == {"PLANT", "ECU", "CTRL"}, profile["rig"]
