"""XCP on real SocketCAN: pyxcp with the README's configuration for vcan0 (on a socketcan
bus opened the bench's way, as the README's measure.py does) against the controller of a
`bench up` on the slow profile (loop messages every 10 ms, so the control step and its DAQ
event come every 10 ms): connect, GET_ID, a characteristic read and written (the skyhook dead
band), a DAQ list of the body-velocity estimate and the step count on the control-step event;
the frames are on vcan0 (candump) and the write is in the controller's log."""

from __future__ import annotations

import itertools
import re
import struct
import time
import traceback
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from pyxcp.config import PyXCP, reset_application, set_application
from pyxcp.daq_stim import DaqList, DaqOnlinePolicy
from pyxcp.master import Master

from bench.contract.dbc import load_database
from bench.runtime.bus import BusConfig, open_bus
from bench.runtime.xcp_memory import float32, param_address
from controller.xcp_map import VARIABLES
from tests.socketcan.conftest import CHANNEL, ROOT, Run, bench_run, read_candump

pytestmark = pytest.mark.socketcan
DB = load_database()
DEADBAND = param_address(DB.param_ids["skyhook.deadband_mps"])
VELOCITY = next(v.address for v in VARIABLES if v.name == "body_velocity_mps")
STEPS = next(v.address for v in VARIABLES if v.name == "step_count")
DAQ_S = 4.0
XCP_RUN_S = 40.0
"""The bench runs this long after its heartbeats: Python in the emulated guest is slow."""


def vcan0_config(folder: Path) -> Path:
    """The README's pyxcp configuration with the vcan0 changes it names: interface
    socketcan, channel vcan0, no Udp_Multicast lines; a longer timeout for the guest."""
    text = (ROOT / "README.md").read_text()
    m = re.search(r"```python\n(# pyxcp_conf.py\n.*?)```", text, re.S)
    assert m, "README has no pyxcp_conf.py block"
    lines = [line for line in m.group(1).splitlines() if "Udp_Multicast" not in line]
    out = "\n".join(lines) + "\n"
    out = re.sub(r'Can\.interface = "[^"]*"', 'Can.interface = "socketcan"', out)
    out = re.sub(r'Can\.channel = "[^"]*"', f'Can.channel = "{CHANNEL}"', out)
    out = re.sub(r"Transport\.timeout = [\d.]+", "Transport.timeout = 10.0", out)
    path = folder / "pyxcp_conf.py"
    path.write_text(out)
    return path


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


def xcp_session(run: Run, _procs: list[Any]) -> None:
    """The master's session while the bench runs; results (or the error) in run.extras."""
    app = PyXCP()
    app.config_file = str(vcan0_config(run.folder))
    app.start()
    set_application(app)
    policy = Rows([DaqList("vcan", 0, False, True, [("v", VELOCITY, 0, "F32"),
                                                    ("n", STEPS, 0, "U32")])])  # fmt: skip
    # As the README's measure.py: a bus opened the bench's way (4 MB receive buffer), since
    # the kernel's default one overflows while the emulated guest stalls a reader.
    bus = open_bus(BusConfig("socketcan", CHANNEL))
    try:
        with Master(
            app.transport.layer, config=app, policy=policy, transport_layer_interface=bus
        ) as x:
            x.connect()
            run.extras["a2l_name"] = x.identifier(1)
            run.extras["deadband_before"] = struct.unpack("<f", x.shortUpload(4, DEADBAND))[0]
            x.setMta(DEADBAND)
            x.download(struct.pack("<f", 0.5))
            run.extras["deadband_after"] = struct.unpack("<f", x.shortUpload(4, DEADBAND))[0]
            policy.setup()
            policy.start()
            time.sleep(DAQ_S)
            policy.stop()
            time.sleep(0.5)
            x.disconnect()
    except Exception:  # reported by the tests, with the bench's own outcome
        run.extras["xcp_error"] = traceback.format_exc()
    finally:
        run.extras["rows"] = list(policy.rows)
        reset_application()
        bus.shutdown()


@pytest.fixture(scope="module")
def xcp_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Run]:
    folder = tmp_path_factory.mktemp("xcp_run")
    yield bench_run(folder, ["--duration", f"{XCP_RUN_S:g}"], "rec.log", during=xcp_session)


def test_pyxcp_on_vcan0_reads_writes_and_measures(xcp_run: Run) -> None:
    run = xcp_run
    assert "xcp_error" not in run.extras, run.extras.get("xcp_error")
    assert run.bench is not None and run.bench.returncode == 0, run.bench_log
    assert run.extras["a2l_name"] == "suspension_ctrl"
    assert run.extras["deadband_before"] == 0.0
    assert run.extras["deadband_after"] == float32(0.5)
    rows: list[tuple[int, list[float]]] = run.extras["rows"]  # type: ignore[assignment]
    # Every control step fires the DAQ event and sends a DAMPER_CMD, so the capture says how
    # many steps the controller made while the list ran; the emulated guest runs them at 11-100
    # a second (44 in 4 s in one CI run), so a fixed count would judge the emulator, not XCP.
    assert len(rows) >= DAQ_S * 5, len(rows)  # it ran at all, at 5 steps a second or more
    steps = [int(p[1]) for _, p in rows]
    assert steps == sorted(set(steps)), "DAQ samples out of order or repeated"
    gaps = sum(b - a - 1 for a, b in itertools.pairwise(steps))
    assert gaps <= len(steps) // 10, f"{gaps} control steps not measured of {len(steps)}"
    assert any(p[0] != 0.0 for _, p in rows)  # the sine road moves the body
    ctrl_log = (run.folder / "logs" / "ctrl.log").read_text()
    assert "CTRL: parameter skyhook.deadband_mps set to 0.5 by XCP" in ctrl_log
    frames = read_candump(run.capture)
    requests = [f for f in frames if f.arbitration_id == DB.message("XCP_CTRL_REQUEST").frame_id]
    responses = [f for f in frames if f.arbitration_id == DB.message("XCP_CTRL_RESPONSE").frame_id]
    assert requests and requests[0].data[:1] == b"\xff"  # CONNECT first
    assert len(responses) >= len(requests) + len(rows)  # every request answered, plus DAQ
    # DAQ packets start with their ODT number (PID below 0xFC); the control steps in their span
    daq = [f for f in responses if f.data[0] < 0xFC]
    # The list runs until the master stops it (START_STOP_SYNCH, mode 0: 0xDD 0x00): every
    # control step whose DAMPER_CMD is on the bus before that request has its DAQ packet (sent
    # right after the command), so no command lies between the last DAQ packet and the stop
    # (one allowed for the order of two frames of one step). Judged against the stop request,
    # not the span of the packets: the guest's first step after the start can come late.
    stops = [f for f in requests if f.data[:2] == b"\xdd\x00"]
    assert stops, "no START_STOP_SYNCH stop request on vcan0"
    cmd_id = DB.message("DAMPER_CMD").frame_id
    unmeasured = [f for f in frames if f.arbitration_id == cmd_id
                  and daq[-1].timestamp < f.timestamp < stops[-1].timestamp]  # fmt: skip
    assert len(unmeasured) <= 1, f"the DAQ list stopped early: {len(unmeasured)} steps unmeasured"
    stepped = [f for f in frames if f.arbitration_id == cmd_id
               and daq[0].timestamp <= f.timestamp <= daq[-1].timestamp]  # fmt: skip
    assert len(daq) >= 0.9 * len(stepped), f"{len(daq)} DAQ packets for {len(stepped)} steps"
