"""pyxcp as the XCP master against the slaves in a real `bench up` (three node processes on
udp_multicast, a port private to this module), with the configuration and the scripts of the
README section "Calibration and measurement over XCP" as written (only the port is this
test's).

Shown: CONNECT and GET_ID (A2L name, EPK = the A2L's); the skyhook dead band read, written,
and the controller's share of hard commands on the bus changing with it; a DAQ list measuring
the body-velocity estimate at every control step, equal to the controller's own trace
(--trace) sample for sample; bad requests answered with their XCP error codes while the node
keeps controlling; the ECU's slave calibrated and measured; the writes in the nodes' logs and
exit reports.
"""

from __future__ import annotations

import gc
import itertools
import json
import random
import re
import signal
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import pytest
from pyxcp.config import PyXCP, reset_application, set_application
from pyxcp.daq_stim import DaqList, DaqOnlinePolicy
from pyxcp.master import Master
from pyxcp.types import Command, XcpResponseError, XcpTimeoutError

from bench.contract import signals
from bench.contract.dbc import load_database
from bench.runtime.bus import BusConfig, open_bus
from bench.runtime.xcp_memory import float32, param_address
from bench.runtime.xcp_node import build_slave
from controller import xcp_map as ctrl_map
from ecu_sim import xcp_map as ecu_map
from tests.e2e.conftest import ROOT, run_bench, start_bench, wait_until_up

pytestmark = [pytest.mark.e2e, pytest.mark.xcp]

DB = load_database()
GROUP = "239.192.77.1"
README_PORT = "43113"
DEADBAND = param_address(DB.param_ids["skyhook.deadband_mps"])
LAG = param_address(DB.param_ids["ecu.lag_tau_s"])


def var(table: tuple[Any, ...], name: str) -> int:
    return int(next(v.address for v in table if v.name == name))


def readme_block(name: str) -> str:
    """A python block of the README's XCP section, by the file name on its first line."""
    text = (ROOT / "README.md").read_text()
    m = re.search(r"```python\n(# " + re.escape(name) + r"\n.*?)```", text, re.S)
    assert m, f"README has no block {name}"
    return m.group(1)


@dataclass
class Rig:
    port: int
    folder: Path
    proc: subprocess.Popen[bytes]
    bus_args: list[str]
    config: Path

    @property
    def trace(self) -> Path:
        return self.folder / "ctrl-trace.csv"

    def stop(self) -> str:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            self.proc.wait(timeout=60)
        return (self.folder / "up.out").read_text()

    def config_for(self, node: str) -> Path:
        """The README configuration, for the controller or (ids swapped in) the ECU."""
        if node == "CTRL":
            return self.config
        path = self.folder / "pyxcp_conf_ecu.py"
        text = self.config.read_text().replace("= 0x7E0", "= 0x7E2").replace("= 0x7E1", "= 0x7E3")
        path.write_text(text)
        return path

    def bus(self) -> can.BusABC:
        return open_bus(BusConfig("udp_multicast", GROUP, {"port": self.port, "hop_limit": 0}))


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    folder = tmp_path_factory.mktemp("xcp_rig")
    port = random.Random().randrange(40000, 60000)
    bus_args = ["--interface", "udp_multicast", "--channel", GROUP,
                "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip
    config = folder / "pyxcp_conf.py"
    config.write_text(readme_block("pyxcp_conf.py").replace(README_PORT, str(port)))
    proc = start_bench(
        ["up", "--duration", "240", "--quiet", "--log-dir", str(folder / "logs"),
         f"--ctrl-arg=--trace={folder / 'ctrl-trace.csv'}", *bus_args],
        folder / "up.out",
    )  # fmt: skip
    r = Rig(port, folder, proc, bus_args, config)
    try:
        wait_until_up(bus_args)
        yield r
    finally:
        r.stop()


@pytest.fixture
def master(rig: Rig) -> Callable[..., Master]:
    """make(node, daq_lists=None): a pyxcp master from the README configuration; with DAQ
    lists, its policy (Rows) is ``x.rows`` and it runs on a bus opened the bench's way."""
    made: list[tuple[Master, can.BusABC | None]] = []

    def make(node: str = "CTRL", daq_lists: list[DaqList] | None = None) -> Master:
        app = PyXCP()
        app.config_file = str(rig.config_for(node))
        app.start()
        set_application(app)  # before the policy: pyxcp's DaqProcessor reads it
        policy = Rows(daq_lists) if daq_lists else None
        bus = rig.bus() if daq_lists else None
        x = Master(app.transport.layer, config=app, policy=policy, transport_layer_interface=bus)
        x.rows = policy  # type: ignore[attr-defined]
        x.__enter__()  # opens the transport, as `with Master(...)` does
        made.append((x, bus))
        return x

    yield make  # type: ignore[misc]
    for x, bus in made:
        x.__exit__(None, None, None)
        if bus is not None:
            bus.shutdown()
    reset_application()
    # pyxcp's transport closes its socket, and python-can's bus closes the same fd number
    # again when it is collected: collect now, before the next test opens sockets that could
    # get that number.
    made.clear()
    gc.collect()


class Rows(DaqOnlinePolicy):  # type: ignore[misc]
    def __init__(self, daq_lists: list[DaqList]) -> None:
        super().__init__(daq_lists)
        self.rows: list[tuple[int, list[float]]] = []

    def initialize(self) -> None:
        pass

    def finalize(self) -> None:
        pass

    def on_daq_list(self, daq_list: int, ts0: int, ts1: int, payload: list[float]) -> None:
        self.rows.append((ts1, list(payload)))


def measure(
    master: Callable[..., Master],
    rig: Rig,
    node: str,
    measurements: list[tuple[str, int, int, str]],
    seconds: float,
) -> list[tuple[int, list[float]]]:
    """DAQ rows of one list on the node's event channel 0 for about `seconds`."""
    x = master(node, [DaqList("test", 0, False, True, measurements)])
    policy: Rows = x.rows  # type: ignore[attr-defined]
    x.connect()
    policy.setup()
    policy.start()
    time.sleep(seconds)
    policy.stop()
    time.sleep(0.2)  # the last frames of the list
    x.disconnect()
    return policy.rows


def f32(x: Master, address: int) -> float:
    return float(struct.unpack("<f", x.shortUpload(4, address))[0])


def u32(x: Master, address: int) -> int:
    return int(struct.unpack("<I", x.shortUpload(4, address))[0])


def write_f32(x: Master, address: int, value: float) -> None:
    x.setMta(address)
    x.download(struct.pack("<f", value))


def hard_share(rig: Rig, seconds: float) -> tuple[float, int]:
    """Share of DAMPER_CMD frames with PwmDuty 0 % (hard) over `seconds`, and their count."""
    cmd = DB.message(signals.DAMPER_CMD)
    bus = rig.bus()
    duties = []
    try:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            msg = bus.recv(0.1)
            if msg is not None and msg.arbitration_id == cmd.frame_id:
                duties.append(float(cmd.decode(bytes(msg.data))["PwmDuty"]))  # type: ignore[index]
    finally:
        bus.shutdown()
    assert duties
    return sum(d == 0.0 for d in duties) / len(duties), len(duties)


def error_code(exc: pytest.ExceptionInfo[XcpResponseError]) -> str:
    return str(exc.value.get_error_code())


def test_connect_get_id_and_read_the_dead_band(rig: Rig, master: Callable[..., Master]) -> None:
    x = master("CTRL")
    connected = x.connect()
    assert connected.maxCto == 8 and connected.maxDto == 8
    assert connected.resource.daq and connected.resource.calpag
    assert x.identifier(1) == "suspension_ctrl"
    assert x.identifier(5) == build_slave(DB, ctrl_map.SLAVE).memory.epk  # = the A2L's EPK
    assert f32(x, DEADBAND) == 0.0  # the default
    info = x.getDaqInfo()
    ((channel),) = info["channels"]
    assert channel["name"] == "control step"
    x.disconnect()


def test_daq_body_velocity_at_every_control_step_equals_the_trace(
    rig: Rig, master: Callable[..., Master]
) -> None:
    rows = measure(
        master,
        rig,
        "CTRL",
        [
            ("body_velocity_mps", var(ctrl_map.VARIABLES, "body_velocity_mps"), 0, "F32"),
            ("step_count", var(ctrl_map.VARIABLES, "step_count"), 0, "U32"),
        ],
        3.0,
    )
    assert len(rows) > 1000, len(rows)
    steps = [int(payload[1]) for _, payload in rows]
    assert steps == list(range(steps[0], steps[0] + len(steps))), "a control step was missed"
    time.sleep(0.5)  # the controller flushes its trace every 0.1 s
    trace: dict[int, tuple[float, int]] = {}
    with rig.trace.open() as fh:
        header = fh.readline().strip().split(",")
        col, rx = header.index("body_velocity_mps"), header.index("rx_ns")
        for line in fh:
            fields = line.rstrip("\n").split(",")
            if len(fields) == len(header):
                trace[int(fields[0])] = (float(fields[col]), int(fields[rx]))
    assert steps[-1] in trace
    assert [payload[0] for _, payload in rows] == [float32(trace[s][0]) for s in steps]
    # DAQ timestamps are the controller's clock at each step (1 us; pyxcp gives them in ns
    # from the first sample): they follow the steps' receive times in the trace, apart by
    # the hop time of each step (command sent, then DAQ), not by a 2 ms grid (a loaded
    # machine delivers samples in bursts).
    t0, rx0 = rows[0][0], trace[steps[0]][1]
    offsets = sorted(
        abs((ts - t0) - (trace[s][1] - rx0)) for (ts, _), s in zip(rows, steps, strict=True)
    )
    assert offsets[len(offsets) // 2] < 500_000, offsets[len(offsets) // 2]
    assert (rows[-1][0] - t0) / (trace[steps[-1]][1] - rx0) == pytest.approx(1.0, abs=0.01)


def test_write_the_dead_band_and_the_controller_switches_hard_less(
    rig: Rig, master: Callable[..., Master]
) -> None:
    before, n_before = hard_share(rig, 3.0)
    x = master("CTRL")
    x.connect()
    write_f32(x, DEADBAND, 1.0)  # the top of the range: |v_body| stays below it on this road
    assert f32(x, DEADBAND) == 1.0
    time.sleep(0.2)
    after, n_after = hard_share(rig, 3.0)
    got = run_bench(["get", "skyhook.deadband_mps", *rig.bus_args])  # the BENCH_CTRL path
    write_f32(x, DEADBAND, 0.0)
    x.disconnect()
    assert n_before > 1000 and n_after > 1000
    assert before > 0.2, before  # on-off skyhook, 1.3 Hz sine: hard a good part of the time
    # Inside the dead band skyhook stays soft; what is left are the safe commands (0 %) of a
    # sensor frame late by 20 ms on a loaded machine (DEGRADED).
    assert after < 0.02, after
    assert got.returncode == 0 and "skyhook.deadband_mps = 1" in got.stdout, got


def test_bad_requests_get_their_error_codes_and_the_node_keeps_controlling(
    rig: Rig, master: Callable[..., Master]
) -> None:
    x = master("CTRL")
    with pytest.raises(XcpTimeoutError):  # before CONNECT nothing but CONNECT is answered
        x.getStatus()
    x.connect()
    steps = var(ctrl_map.VARIABLES, "step_count")
    velocity = var(ctrl_map.VARIABLES, "body_velocity_mps")
    first = u32(x, steps)

    def configure_entry() -> None:
        x.setDaqPtr(0, 0, 0)
        x.writeDaq(0xFF, 4, 0, velocity)

    # Each bad request, its error code, and its good twin (the same request made right),
    # which must then succeed: the slave answers what was wrong, not everything.
    cases: list[tuple[Callable[[], object], str, Callable[[], object]]] = [
        (lambda: x.transport.request(Command.SET_MTA, 0, 0, 0), "ERR_CMD_SYNTAX",  # too short
         lambda: x.setMta(DEADBAND)),
        (lambda: x.getSeed(0, 1), "ERR_CMD_UNKNOWN", x.getStatus),  # no seed and key
        (lambda: x.setCalPage(0x83, 0, 1), "ERR_CMD_UNKNOWN", x.getCommModeInfo),  # no pages
        (lambda: x.shortUpload(4, 0x0005_0000), "ERR_ACCESS_DENIED",  # nothing mapped there
         lambda: x.shortUpload(4, DEADBAND)),
        (lambda: x.shortUpload(4, DEADBAND, 1), "ERR_OUT_OF_RANGE",  # address extension 1
         lambda: x.shortUpload(4, DEADBAND, 0)),
        (lambda: write_f32(x, DEADBAND, 1.5), "ERR_OUT_OF_RANGE",  # outside [0, 1] m/s
         lambda: write_f32(x, DEADBAND, 0.0)),
        (lambda: write_f32(x, steps, 0.0), "ERR_WRITE_PROTECTED",  # a measurement
         lambda: x.shortUpload(4, steps)),
        (lambda: (x.freeDaq(), x.allocOdt(0, 1)), "ERR_SEQUENCE",  # ODT before DAQ
         lambda: (x.allocDaq(1), x.allocOdt(0, 1))),
        (lambda: (x.freeDaq(), x.allocDaq(1), x.allocOdtEntry(0, 0, 1)), "ERR_SEQUENCE",
         lambda: (x.allocOdt(0, 1), x.allocOdtEntry(0, 0, 1))),  # entry before ODT
        (lambda: x.setDaqListMode(0, 0, 7, 1, 0), "ERR_OUT_OF_RANGE",  # no event 7
         lambda: x.setDaqListMode(0, 0, 0, 1, 0)),  # (no timestamp: a float fits ODT 0)
        (lambda: x.startStopDaqList(2, 0), "ERR_DAQ_CONFIG",  # its entry never written
         lambda: (configure_entry(), x.startStopDaqList(2, 0))),  # selected, not started
    ]  # fmt: skip
    for bad, code, good in cases:
        with pytest.raises(XcpResponseError) as exc:
            bad()
        assert error_code(exc) == code, code
        good()
    assert f32(x, DEADBAND) == 0.0  # nothing was applied
    time.sleep(0.5)
    assert u32(x, steps) > first + 100  # still stepping at 500 Hz
    x.freeDaq()
    x.disconnect()
    share, count = hard_share(rig, 1.0)
    assert count > 300 and 0.0 < share < 1.0


def test_ecu_calibration_and_daq_at_every_damper_state(
    rig: Rig, master: Callable[..., Master]
) -> None:
    x = master("ECU")
    x.connect()
    assert x.identifier(1) == "suspension_ecu"
    assert x.identifier(5) == build_slave(DB, ecu_map.SLAVE).memory.epk
    assert f32(x, LAG) == float32(0.008)
    write_f32(x, LAG, 0.004)
    got = run_bench(["get", "ecu.lag_tau_s", *rig.bus_args])
    write_f32(x, LAG, 0.008)
    x.disconnect()
    assert got.returncode == 0 and "ecu.lag_tau_s = 0.004" in got.stdout, got
    rows = measure(
        master,
        rig,
        "ECU",
        [
            ("current_a", var(ecu_map.VARIABLES, "current_a"), 0, "F32"),
            ("step_count", var(ecu_map.VARIABLES, "step_count"), 0, "U32"),
        ],
        2.0,
    )
    assert len(rows) > 300, len(rows)  # 500 Hz nominal; a loaded host drops ECU ticks
    ticks = [int(payload[1]) for _, payload in rows]
    # one event per DAMPER_STATE: every second 1 ms driver tick (catch-up may run ticks in a
    # burst, but every publication is measured)
    assert all(b - a == 2 for a, b in itertools.pairwise(ticks)), ticks[:50]
    currents = [payload[0] for _, payload in rows]
    assert min(currents) >= 0.0 and max(currents) <= 1.7
    assert max(currents) > 0.5  # it switches soft part of the time


def test_readme_scripts_work_as_written(rig: Rig) -> None:
    for name in ("deadband.py", "measure.py"):
        (rig.folder / name).write_text(readme_block(name).replace(README_PORT, str(rig.port)))
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}
    done = subprocess.run(
        [sys.executable, "deadband.py", "-c", "pyxcp_conf.py"],
        capture_output=True, text=True, timeout=120, cwd=rig.folder, env=env,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert "slave suspension_ctrl CTRL:" in done.stdout
    assert "dead band 0.0 m/s" in done.stdout and "dead band now 0.050000" in done.stdout
    # What the user sees is the script's lines: none of pyxcp's INFO or WARNING log lines (on
    # udp_multicast it warns of the bitrate it cannot set) with the README's log level.
    assert not re.search(r"\b(INFO|WARNING)\b", done.stdout + done.stderr), done.stdout
    done = subprocess.run(
        [sys.executable, "measure.py", "-c", "pyxcp_conf.py"],
        capture_output=True, text=True, timeout=120, cwd=rig.folder, env=env,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert not re.search(r"\b(INFO|WARNING)\b", done.stdout + done.stderr), done.stdout
    m = re.search(r"^(\d+) samples; last:", done.stdout, re.M)
    assert m and int(m.group(1)) > 700, done.stdout


def test_the_writes_are_in_the_logs_and_exit_reports(
    rig: Rig, master: Callable[..., Master]
) -> None:
    """Last: stops the rig."""
    x = master("CTRL")
    x.connect()
    write_f32(x, DEADBAND, 0.0)
    x.disconnect()
    y = master("ECU")
    y.connect()
    write_f32(y, LAG, 0.008)
    y.disconnect()
    out = rig.stop()
    assert rig.proc.returncode == 0, out
    assert re.search(r"CTRL\s+exit 0", out) and re.search(r"ECU\s+exit 0", out), out
    logs = rig.folder / "logs"
    ctrl_log = (logs / "ctrl.log").read_text()
    assert "CTRL: parameter skyhook.deadband_mps set to 0 by XCP" in ctrl_log
    assert "Traceback" not in ctrl_log
    ctrl = json.loads((logs / "ctrl-totals.json").read_text())
    ecu = json.loads((logs / "ecu-totals.json").read_text())
    assert ctrl["param_changes"]["XCP"] >= 1
    assert ctrl["xcp"]["requests"] > 0 and ctrl["xcp"]["request_id"] == 0x7E0
    assert ecu["xcp"]["response_id"] == 0x7E3 and ecu["param_changes"]["XCP"] >= 1
    assert "ECU: parameter ecu.lag_tau_s set to 0.008 by XCP" in (logs / "ecu.log").read_text()
