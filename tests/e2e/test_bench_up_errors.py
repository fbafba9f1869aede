"""Bad input to `bench up` and the nodes: one line, exit code 2, no traceback; and the
external-controller path (`--without controller` plus `python -m controller`)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import can
import pytest

from bench.contract.dbc import load_database
from tests.e2e.conftest import ROOT, one_line_error, run_bench, start_bench

pytestmark = pytest.mark.e2e


@pytest.mark.no_timing
@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--strategy", "flyhook"], "unknown strategy 'flyhook'"),
        (["--without", "brakes"], "--without 'brakes'"),
        (["--road", "sine:freq=-1"], "freq"),
        (["--duration", "0"], "out of range (0, 86400] s"),
        (["--interface", "socketcan", "--channel", "vcan0"], "cannot open CAN bus socketcan vcan0"),
    ],
)
def test_bench_up_bad_arguments(args: list[str], needle: str, tmp_path: Path) -> None:
    one_line_error(run_bench(["up", "--log-dir", str(tmp_path), *args], timeout_s=60), needle)


def test_a_node_that_does_not_come_up_is_named(tmp_path: Path, bus_args: list[str]) -> None:
    result = run_bench(
        ["up", "--duration", "5", "--plant-arg=--step-us=0", "--log-dir", str(tmp_path), *bus_args]
    )
    one_line_error(result, "node PLANT did not come up (exit 2)")
    assert "--step-us must be > 0" in result.stderr


@pytest.mark.no_timing
@pytest.mark.parametrize(
    ("module", "args", "needle"),
    [
        ("controller", ["--strategy", "flyhook"], "unknown strategy 'flyhook'"),
        ("rt_plant", ["--road", "iso:class=Z"], "Z"),
        ("ecu_sim", ["--lag-ms", "-3"], "lag"),
        ("rt_plant", ["--interface", "socketcan", "--channel", "can0", "--allow-real-bus"],
         "cannot open CAN bus"),
        ("rt_plant", ["--interface", "socketcan", "--channel", "can0"], "refuses to transmit"),
        ("controller", ["--dbc", "/nonexistent.dbc"], "no such DBC file"),
    ],
)  # fmt: skip
def test_node_bad_arguments(module: str, args: list[str], needle: str, bus_args: list[str]) -> None:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    has_bus = "--interface" in args
    result = subprocess.run(
        [sys.executable, "-m", module, *([] if has_bus else bus_args), *args, "--duration", "1"],
        capture_output=True, text=True, timeout=60, env=env, cwd=ROOT,
    )  # fmt: skip
    one_line_error(result, needle)


def test_external_controller_closes_the_loop(tmp_path: Path, bus_args: list[str]) -> None:
    """The path to a real interface: the bench without its controller, the controller alone."""
    log = tmp_path / "run.log"
    bench = start_bench(
        ["up", "--duration", "6", "--quiet", "--without", "controller", "--record", str(log),
         "--log-dir", str(tmp_path), *bus_args],
        tmp_path / "up.out",
    )  # fmt: skip
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    ctrl = subprocess.Popen(
        [sys.executable, "-m", "controller", *bus_args, "--strategy", "skyhook",
         "--duration", "60"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, cwd=ROOT,
    )  # fmt: skip
    try:
        assert bench.wait(timeout=60) == 0, (tmp_path / "up.out").read_text()
    finally:
        ctrl.terminate()
        ctrl.wait(timeout=30)
    summary = (tmp_path / "up.out").read_text()
    assert re.search(r"CTRL\s+left out", summary)
    db = load_database()
    frames = [
        m
        for m in can.LogReader(str(log))
        if m.arbitration_id == db.message("DAMPER_STATE").frame_id
    ]
    # The closed loop from 2 s in until the plant stops (its last sensor frame): after that the
    # ECU's command timeout rightly ends in FAILSAFE, later the more loaded the machine is.
    sensor_end = max(
        m.timestamp for m in can.LogReader(str(log))
        if m.arbitration_id == db.message("SENS_ACCEL").frame_id
    )  # fmt: skip
    t_from, t_to = frames[0].timestamp + 2.0, sensor_end - 0.1
    late = [
        str(db.db.decode_message(m.arbitration_id, m.data)["DamperState"])
        for m in frames
        if t_from <= m.timestamp <= t_to
    ]
    assert len(late) > 1000, len(late)
    assert "HARD" in late and "SOFT" in late and "FAILSAFE" not in late


def test_nodes_do_not_outlive_a_killed_bench_up(tmp_path: Path, bus_args: list[str]) -> None:
    """SIGKILL of bench up (no chance to stop its children): the nodes end by themselves."""
    import signal
    import time

    out = tmp_path / "up.out"
    bench = start_bench(
        ["up", "--duration", "60", "--quiet", "--log-dir", str(tmp_path), *bus_args], out
    )
    pids: list[int] = []
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(pids) < 3:
        time.sleep(0.2)
        pids = [int(p) for p in re.findall(r"\(pid (\d+)\)", out.read_text())]
    assert len(pids) == 3, out.read_text()
    time.sleep(1.0)
    bench.send_signal(signal.SIGKILL)
    bench.wait(timeout=10)
    deadline = time.monotonic() + 10
    alive = pids
    while time.monotonic() < deadline and alive:
        time.sleep(0.1)
        alive = [p for p in pids if Path(f"/proc/{p}").exists() and not _zombie(p)]
    assert not alive, f"nodes still running after bench up was killed: {alive}"


def _zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"
    except OSError:
        return False
