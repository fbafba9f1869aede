"""pyxcp as the XCP master against the full car's slaves in a real `bench up --vehicle full`
(three node processes on udp_multicast with CAN FD, a port private to this module), XCP on CAN
FD as the FD profile declares it (8-byte requests, 64-byte responses and DAQ packets).

Shown: CONNECT (MAX_CTO 8, MAX_DTO 64) and GET_ID (the full car's A2L name, EPK = the A2L's);
the skyhook dead band written through XCP reaching every corner (`bench get` reads it back,
and the four channels' commands stop switching hard); a DAQ list of twelve values per control
step (the four duties, the four corners' body-velocity estimates, the modal velocities and the
step count) in one FD frame, the duties equal to the controller's own trace sample for
sample; the ECU's slave measured per channel.
"""

from __future__ import annotations

import gc
import random
import signal
import struct
import subprocess
import textwrap
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import can
import pytest
from pyxcp.config import PyXCP, reset_application, set_application
from pyxcp.daq_stim import DaqList, DaqOnlinePolicy
from pyxcp.master import Master

from bench.contract import signals
from bench.contract.dbc import FULL_CAR_DBC_PATHS, load_database
from bench.runtime.bus import BusConfig, open_bus
from bench.runtime.xcp_memory import float32, param_address
from bench.runtime.xcp_node import build_slave
from controller import full_car_xcp_map as ctrl_map
from ecu_sim import full_car_xcp_map as ecu_map
from tests.e2e.conftest import run_bench, start_bench, wait_until_up

pytestmark = [pytest.mark.e2e, pytest.mark.xcp]

FD = str(FULL_CAR_DBC_PATHS["fd"])
DB = load_database(FD)
GROUP = "239.192.77.1"
DEADBAND = param_address(DB.param_ids["skyhook.deadband_mps"])
DAQ_NAMES = (
    *(f"duty_{c.lower()}_pct" for c in signals.FULL_CAR_CORNERS),
    *(f"body_velocity_{c.lower()}_mps" for c in signals.FULL_CAR_CORNERS),
    "modal_heave_velocity", "modal_pitch_velocity", "modal_roll_velocity",
)  # fmt: skip


def var(table: tuple, name: str) -> int:  # type: ignore[type-arg]
    return int(next(v.address for v in table if v.name == name))


def pyxcp_config(port: int, node: str) -> str:
    request = DB.message(signals.XCP_MESSAGES_OF_NODE[node][0]).frame_id
    response = DB.message(signals.XCP_MESSAGES_OF_NODE[node][1]).frame_id
    return textwrap.dedent(
        f"""\
        c = get_config()  # noqa: F821
        c.Transport.layer = "CAN"
        c.Transport.timeout = 1.0
        c.Transport.Can.interface = "udp_multicast"
        c.Transport.Can.channel = "{GROUP}"
        c.Transport.Can.can_id_master = 0x{request:X}
        c.Transport.Can.can_id_slave = 0x{response:X}
        c.Transport.Can.fd = True
        c.Transport.Can.max_dlc_required = False
        c.Transport.Can.daq_identifier = []
        c.Transport.Can.pid_off = False
        c.Transport.Can.Udp_Multicast.port = {port}
        c.Transport.Can.Udp_Multicast.hop_limit = 0
        c.General.disable_error_handling = True
        """
    )


@dataclass
class Rig:
    port: int
    folder: Path
    proc: subprocess.Popen[bytes]
    bus_args: list[str]

    def bus(self) -> can.BusABC:
        return open_bus(
            BusConfig("udp_multicast", GROUP, {"port": self.port, "hop_limit": 0, "fd": True})
        )


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    folder = tmp_path_factory.mktemp("full_car_xcp")
    port = random.Random().randrange(40000, 60000)
    bus_args = ["--interface", "udp_multicast", "--channel", GROUP,
                "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip
    proc = start_bench(
        ["up", "--vehicle", "full", "--duration", "180", "--quiet", "--road",
         "sine:amp=0.01,freq=1.3", "--log-dir", str(folder / "logs"),
         f"--ctrl-arg=--trace={folder / 'ctrl-trace.csv'}", *bus_args],
        folder / "up.out",
    )  # fmt: skip
    r = Rig(port, folder, proc, bus_args)
    try:
        wait_until_up(bus_args)
        yield r
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=60)


class Rows(DaqOnlinePolicy):  # type: ignore[misc]
    def __init__(self, daq_lists: list[DaqList]) -> None:
        super().__init__(daq_lists)
        self.rows: list[list[float]] = []

    def initialize(self) -> None:
        pass

    def finalize(self) -> None:
        pass

    def on_daq_list(self, daq_list: int, ts0: int, ts1: int, payload: list[float]) -> None:
        self.rows.append(list(payload))


@pytest.fixture
def master(rig: Rig) -> Iterator[object]:
    """make(node, daq_lists=None): a connected-ready pyxcp master for the node."""
    made: list[tuple[Master, can.BusABC]] = []

    def make(node: str = "CTRL", daq_lists: list[DaqList] | None = None) -> Master:
        config = rig.folder / f"pyxcp_{node.lower()}.py"
        config.write_text(pyxcp_config(rig.port, node))
        app = PyXCP()
        app.config_file = str(config)
        app.start()
        set_application(app)
        policy = Rows(daq_lists) if daq_lists else None
        bus = rig.bus()
        x = Master(app.transport.layer, config=app, policy=policy, transport_layer_interface=bus)
        x.rows = policy  # type: ignore[attr-defined]
        x.__enter__()
        made.append((x, bus))
        return x

    yield make
    for x, bus in made:
        x.__exit__(None, None, None)
        bus.shutdown()
    reset_application()
    made.clear()
    gc.collect()  # pyxcp's socket and python-can's bus share an fd number (test_xcp_rig.py)


def f32(x: Master, address: int) -> float:
    return float(struct.unpack("<f", x.shortUpload(4, address))[0])


def test_connect_get_id_and_the_fd_packet_limits(rig: Rig, master) -> None:  # type: ignore[no-untyped-def]
    x = master("CTRL")
    connected = x.connect()
    assert connected.maxCto == 8 and connected.maxDto == 64
    assert x.identifier(1) == "full_car_ctrl"
    assert x.identifier(5) == build_slave(DB, ctrl_map.SLAVE).memory.epk
    assert f32(x, DEADBAND) == 0.0
    x.disconnect()


def test_daq_of_twelve_values_per_control_step_equals_the_trace(rig: Rig, master) -> None:  # type: ignore[no-untyped-def]
    measurements = [(n, var(ctrl_map.VARIABLES, n), 0, "F32") for n in DAQ_NAMES]
    measurements.append(("step_count", var(ctrl_map.VARIABLES, "step_count"), 0, "U32"))
    daq = DaqList("car", 0, False, True, measurements)
    x = master("CTRL", [daq])
    policy: Rows = x.rows
    x.connect()
    policy.setup()
    policy.start()
    time.sleep(3.0)
    policy.stop()
    time.sleep(0.2)
    x.disconnect()
    names = [name for name, _ in policy.daq_lists[0].headers]  # pyxcp's packing order
    rows = [dict(zip(names, r, strict=True)) for r in policy.rows]
    assert len(rows) > 1000, len(rows)
    steps = [int(r["step_count"]) for r in rows]
    assert steps == list(range(steps[0], steps[0] + len(steps))), "a control step was missed"
    time.sleep(0.5)  # the controller flushes its trace every 0.1 s
    trace: dict[int, list[str]] = {}
    path = rig.folder / "ctrl-trace.csv"
    with path.open() as fh:
        header = fh.readline().strip().split(",")
        for line in fh:
            fields = line.rstrip("\n").split(",")
            if len(fields) == len(header):
                trace[int(fields[0])] = fields
    assert steps[-1] in trace
    duty_cols = [header.index(f"duty_{c.lower()}_pct") for c in signals.FULL_CAR_CORNERS]
    for row, step in zip(rows, steps, strict=True):
        got = [row[n] for n in DAQ_NAMES[:4]]
        assert got == [float32(float(trace[step][col])) for col in duty_cols], step
    # The estimates move with the 1.3 Hz heave of the sine under all four wheels.
    for name in ("body_velocity_rr_mps", "modal_heave_velocity"):
        values = [r[name] for r in rows]
        assert max(values) > 0.01 and min(values) < -0.01, (name, min(values), max(values))


def test_the_dead_band_written_over_xcp_reaches_every_corner(rig: Rig, master) -> None:  # type: ignore[no-untyped-def]
    cmd = DB.message(signals.DAMPER_CMD4)

    def hard_shares(seconds: float) -> list[float]:
        bus = rig.bus()
        rows = []
        try:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                msg = bus.recv(0.1)
                if msg is not None and msg.arbitration_id == cmd.frame_id:
                    rows.append(cmd.decode(bytes(msg.data)))
        finally:
            bus.shutdown()
        assert len(rows) > 500, len(rows)
        return [
            sum(r[f"PwmDuty{c}"] == 0.0 for r in rows) / len(rows)  # type: ignore[index]
            for c in signals.FULL_CAR_CORNERS
        ]

    before = hard_shares(2.0)
    x = master("CTRL")
    x.connect()
    x.setMta(DEADBAND)
    x.download(struct.pack("<f", 1.0))  # the top of the range: skyhook stays soft inside it
    assert f32(x, DEADBAND) == 1.0
    time.sleep(0.2)
    after = hard_shares(2.0)
    got = run_bench(["get", "skyhook.deadband_mps", "--dbc", FD, *rig.bus_args])
    x.setMta(DEADBAND)
    x.download(struct.pack("<f", 0.0))
    x.disconnect()
    assert all(b > 0.2 for b in before), before  # on-off skyhook: hard a good part of the time
    assert all(a < 0.02 for a in after), after  # every corner's law took the dead band
    assert got.returncode == 0 and "skyhook.deadband_mps = 1" in got.stdout, got


def test_the_ecu_slave_measures_each_channel(rig: Rig, master) -> None:  # type: ignore[no-untyped-def]
    measurements = [
        (f"current_{c.lower()}_a", var(ecu_map.VARIABLES, f"current_{c.lower()}_a"), 0, "F32")
        for c in signals.FULL_CAR_CORNERS
    ]
    x = master("ECU", [DaqList("currents", 0, False, True, measurements)])
    policy: Rows = x.rows
    connected = x.connect()
    assert connected.maxDto == 64 and x.identifier(1) == "full_car_ecu"
    policy.setup()
    policy.start()
    time.sleep(1.5)
    policy.stop()
    time.sleep(0.2)
    x.disconnect()
    assert len(policy.rows) > 500, len(policy.rows)
    values = {round(v, 3) for r in policy.rows for v in r}  # the four currents, in any order
    assert values & {0.0, 1.6} and all(0.0 <= v <= 1.61 for v in values), sorted(values)[:10]
