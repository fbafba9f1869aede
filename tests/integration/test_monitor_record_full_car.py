"""`bench monitor` and `bench record` with the full car's CAN FD frames (dbc/full_car_fd.dbc) on
a udp_multicast bus of this host: decoded by name, recorded as FD frames that cantools decodes,
and a classic-only bus refused for the FD profile."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import can

from bench.contract import signals
from bench.contract.dbc import FULL_CAR_DBC_PATHS, load_database
from bench.contract.frame_group import FrameGroup
from tests.integration.test_monitor_record import GROUP, REPO, TIMEOUT_S, _bench, _bus_args, _env
from tests.integration.test_monitor_record import _port as free_port

FD_DBC = FULL_CAR_DBC_PATHS["fd"]
DB = load_database(FD_DBC)
SENSORS = {name: 0.01 * (i + 1) for i, name in enumerate(signals.FULL_CAR_SENSOR_SIGNALS)}


def _frames(counter: int) -> list[can.Message]:
    sensors = FrameGroup(DB, signals.FULL_CAR_SENSOR_SIGNALS, key="Counter")
    states = FrameGroup(DB, signals.FULL_CAR_STATE_SIGNALS, key="EchoSensorCounter")
    state = {"EchoCmdCounter": counter, "EchoSensorCounter": counter}
    for c in signals.FULL_CAR_CORNERS:
        state.update({f"Current{c}": 1.6, f"TargetCurrent{c}": 1.6, f"DamperState{c}": 1})
        state.update({f"{name}{c}": 0 for name in signals.FULL_CAR_CHANNEL_SIGNALS[2:]})
    return [*sensors.encode(SENSORS, counter), *states.encode(state)]


def run_while_sending(cmd: list[str], port: int) -> subprocess.CompletedProcess[str]:
    """Run cmd to its end while a thread sends the full car's FD frames every millisecond."""
    stop = threading.Event()

    def send() -> None:
        bus = can.Bus(interface="udp_multicast", channel=GROUP, port=port, hop_limit=0)
        try:
            i = 0
            while not stop.is_set():
                for msg in _frames(i % 16):
                    bus.send(msg)
                    time.sleep(0.001)
                i += 1
        finally:
            bus.shutdown()

    sender = threading.Thread(target=send, daemon=True)
    sender.start()
    try:
        return subprocess.run(
            cmd, cwd=REPO, env=_env(), capture_output=True, text=True, timeout=TIMEOUT_S
        )
    finally:
        stop.set()
        sender.join(timeout=10)


def test_monitor_decodes_the_full_cars_fd_frames() -> None:
    port = free_port()
    result = run_while_sending(
        _bench("monitor", "--dbc", str(FD_DBC), "--count", "10", *_bus_args(port)), port
    )
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert len(lines) == 10
    sens = [line for line in lines if " SENS_CAR " in line]
    state = [line for line in lines if " DAMPER_STATE4 " in line]
    assert sens and state, lines
    assert "BodyAccelFL=0.010[m/s^2]" in sens[0] and "SpringTravelRR=0.11000[m]" in sens[0]
    assert "CurrentRL=1.600[A]" in state[0] and "DamperStateRR=SOFT" in state[0]
    assert "undecodable" not in result.stdout


def test_record_keeps_the_fd_frames_and_cantools_decodes_them(tmp_path: Path) -> None:
    port = free_port()
    path = tmp_path / "full.log"
    result = run_while_sending(
        _bench("record", "-o", str(path), "--count", "12", *_bus_args(port)), port
    )
    assert result.returncode == 0, result.stderr
    recorded = list(can.LogReader(path))
    assert len(recorded) == 12
    assert all(m.is_fd and m.bitrate_switch for m in recorded)
    assert {len(m.data) for m in recorded} == {32, 20}  # SENS_CAR, DAMPER_STATE4
    with path.open() as log:
        decoded = subprocess.run(
            [sys.executable, "-m", "cantools", "decode", "--single-line", str(FD_DBC)],
            stdin=log, capture_output=True, text=True, timeout=TIMEOUT_S, cwd=REPO,
        )  # fmt: skip
    assert decoded.returncode == 0, decoded.stderr
    assert "SENS_CAR(" in decoded.stdout and "BodyAccelRL: 0.03 m/s^2" in decoded.stdout
    assert "DAMPER_STATE4(" in decoded.stdout and "DamperStateRR: SOFT" in decoded.stdout


def test_monitor_refuses_a_classic_only_bus_for_the_fd_profile() -> None:
    port = free_port()
    result = subprocess.run(
        _bench("monitor", "--dbc", str(FD_DBC), "--count", "1", *_bus_args(port), "fd=False"),
        cwd=REPO, env=_env(), capture_output=True, text=True, timeout=TIMEOUT_S,
    )  # fmt: skip
    assert result.returncode == 2
    errors = [line for line in result.stderr.splitlines() if "error" in line]
    assert len(errors) == 1 and "classic CAN only" in errors[0], result.stderr
    assert "Traceback" not in result.stderr
