"""pyxcp as the XCP master against the bench's slave over a real python-can bus.

The slave runs in a stand-in node (xcp_harness.py, its own thread with its own bus) on
udp_multicast with hop limit 0 and a port private to the test; pyxcp opens its own bus from a
pyxcp configuration file, the one the README will show. One test runs the master as a separate
process through pyxcp's own command line (``-c CONFIG``), as a user would.

Shown: CONNECT and GET_ID; reading a characteristic, writing it and the node's setter applying
it between two ticks; an out-of-range write refused with ERR_OUT_OF_RANGE; a DAQ list of ten
float32 signals and a uint8 state on the 2 ms event channel matching the node's own values
sample for sample, with the node's timestamps (classic CAN and CAN FD); bad requests answered
with their XCP error codes while the slave keeps answering.
"""

from __future__ import annotations

import random
import struct
import subprocess
import sys
import textwrap
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from pyxcp.config import PyXCP, reset_application, set_application
from pyxcp.daq_stim import DaqList, DaqOnlinePolicy
from pyxcp.master import Master
from pyxcp.types import Command, XcpResponseError, XcpTimeoutError
from xcp_harness import (
    CALIBRATED,
    GAIN_ECHO_ADDRESS,
    GROUP,
    REQUEST_ID,
    RESPONSE_ID,
    SIGNALS,
    STATE_ADDRESS,
    XcpHarness,
    signal_address,
)

from bench.contract.dbc import load_database
from bench.runtime.bus import BusConfig, open_bus
from bench.runtime.xcp_memory import float32, param_address

pytestmark = pytest.mark.xcp

DB = load_database()
DEADBAND = param_address(DB.param_ids["skyhook.deadband_mps"])
LEAD = param_address(DB.param_ids["minimax.lead_s"])


def pyxcp_config(port: int, fd: bool = False) -> str:
    """A pyxcp configuration for the harness' slave (README: the same, with the node's ids).

    can_id_master is what the master sends on (the slave's request id), can_id_slave what it
    listens to (the slave's response id), as pyxcp 0.29.20's CAN transport does it; older
    releases transmitted on can_id_slave (pyxcp issues 98 and 130) and configs written for
    them have the two swapped. No per-DAQ-list ids (daq_identifier): DAQ comes on
    can_id_slave."""
    return textwrap.dedent(
        f"""\
        c = get_config()  # noqa: F821
        c.Transport.layer = "CAN"
        c.Transport.timeout = 1.0
        c.Transport.Can.interface = "udp_multicast"
        c.Transport.Can.channel = "{GROUP}"
        c.Transport.Can.can_id_master = 0x{REQUEST_ID:X}
        c.Transport.Can.can_id_slave = 0x{RESPONSE_ID:X}
        c.Transport.Can.fd = {fd}
        c.Transport.Can.max_dlc_required = False
        c.Transport.Can.daq_identifier = []
        c.Transport.Can.pid_off = False
        c.Transport.Can.Udp_Multicast.port = {port}
        c.Transport.Can.Udp_Multicast.hop_limit = 0
        c.General.disable_error_handling = True
        """
    )


@pytest.fixture
def port() -> int:
    return random.Random().randrange(40000, 60000)


@pytest.fixture(params=[False, True], ids=["classic", "fd"])
def fd(request: pytest.FixtureRequest) -> bool:
    return bool(request.param)


@pytest.fixture
def harness(port: int, fd: bool) -> Iterator[XcpHarness]:
    h = XcpHarness(port, fd=fd).start_and_wait()
    yield h
    h.close()
    assert not h.errors


@pytest.fixture
def app(tmp_path: Path, port: int, fd: bool) -> Iterator[PyXCP]:
    config = tmp_path / "pyxcp_conf.py"
    config.write_text(pyxcp_config(port, fd))
    application = PyXCP()
    application.config_file = str(config)
    application.start()
    set_application(application)  # DaqProcessor reads it
    yield application
    reset_application()


def status_ok(x: Master) -> None:
    """The slave still answers."""
    assert x.getStatus().sessionStatus is not None


def error_code(exc: pytest.ExceptionInfo[XcpResponseError]) -> str:
    return str(exc.value.get_error_code())


@pytest.mark.parametrize("fd", [False], ids=["classic"])
def test_connect_get_id_and_daq_info(harness: XcpHarness, app: PyXCP) -> None:
    with Master(app.transport.layer, config=app) as x:
        connected = x.connect()
        assert connected.maxCto == 8 and connected.resource.daq and connected.resource.calpag
        assert x.identifier(1) == "suspension_harness"  # the A2L's name
        assert x.identifier(5) == harness.memory.epk
        info = x.getDaqInfo()
        assert info["valid"] == {"processor": True, "resolution": True, "events": True}
        assert [c["name"] for c in info["channels"]] == ["tick 2 ms", "sporadic"]
        assert info["resolution"]["timestampMode"]["size"] == "S4"
        x.disconnect()


@pytest.mark.parametrize("fd", [False], ids=["classic"])
def test_write_a_characteristic_and_the_node_applies_it(harness: XcpHarness, app: PyXCP) -> None:
    with Master(app.transport.layer, config=app) as x:
        x.connect()
        assert struct.unpack("<f", x.shortUpload(4, DEADBAND)) == (0.0,)
        harness.run_ticks(3)
        x.setMta(DEADBAND)
        x.download(struct.pack("<f", 0.05))
        (applied,) = harness.s.applied
        assert (applied.name, applied.value, applied.tick) == (
            "skyhook.deadband_mps",
            float32(0.05),
            3,  # applied between tick 3 and tick 4, on the loop's thread
        )
        assert struct.unpack("<f", x.shortUpload(4, DEADBAND)) == (float32(0.05),)
        harness.run_ticks(1)  # the next tick uses it
        assert struct.unpack("<f", x.shortUpload(4, GAIN_ECHO_ADDRESS)) == (float32(0.05),)
        x.disconnect()


@pytest.mark.parametrize("fd", [False], ids=["classic"])
def test_an_out_of_range_write_is_refused(harness: XcpHarness, app: PyXCP) -> None:
    with Master(app.transport.layer, config=app) as x:
        x.connect()
        for address, value in ((DEADBAND, 1.5), (DEADBAND, -0.1), (LEAD, 0.2)):
            x.setMta(address)
            with pytest.raises(XcpResponseError) as exc:
                x.download(struct.pack("<f", value))
            assert error_code(exc) == "ERR_OUT_OF_RANGE"
        assert harness.s.applied == []
        assert harness.s.params == {name: harness.s.params[name] for name in CALIBRATED}
        x.setMta(LEAD)
        x.download(struct.pack("<f", 0.1))  # the upper limit itself, as a float32
        assert harness.s.params["minimax.lead_s"] == float32(0.1)
        x.disconnect()


class Collector(DaqOnlinePolicy):  # type: ignore[misc]
    def __init__(self, daq_lists: list[DaqList]) -> None:
        super().__init__(daq_lists)
        self.rows: list[tuple[int, int, int, list[float]]] = []

    def initialize(self) -> None:
        pass

    def finalize(self) -> None:
        pass

    def on_daq_list(self, daq_list: int, ts0: int, ts1: int, payload: list[float]) -> None:
        self.rows.append((daq_list, ts0, ts1, list(payload)))


def test_daq_matches_the_node_sample_for_sample(harness: XcpHarness, app: PyXCP, fd: bool) -> None:
    ticks = 200
    measurements = [(f"sig{i}", signal_address(i), 0, "F32") for i in range(SIGNALS)]
    measurements.append(("damper_state", STATE_ADDRESS, 0, "U8"))
    daq = DaqList(
        name="fast",
        event_num=0,
        stim=False,
        enable_timestamps=True,
        measurements=measurements,
        priority=0,
        prescaler=1,
    )
    policy = Collector([daq])
    # pyxcp's own udp_multicast bus keeps the kernel's default receive buffer (about 200 kB)
    # and lost a third of the DAQ frames at 5,500 frames/s on a loaded 2-core host; the bench's
    # bus opener asks for 4 MB (and hears only its own multicast group).
    bus = open_bus(
        BusConfig("udp_multicast", GROUP, {"port": harness.port, "hop_limit": 0, "fd": fd})
    )
    with Master(app.transport.layer, config=app, policy=policy, transport_layer_interface=bus) as x:
        x.connect()
        policy.setup()
        policy.start()
        harness.run_ticks(ticks)
        deadline = time.monotonic() + 10.0
        while len(policy.rows) < ticks and time.monotonic() < deadline:
            time.sleep(0.05)
        policy.stop()
        x.disconnect()
    bus.shutdown()
    trace = harness.s.trace
    assert len(trace) == ticks
    assert len(policy.rows) == ticks, f"{len(policy.rows)} of {ticks} samples arrived"
    # classic: one float per frame (PID + float = 5 of 8 bytes) and the state beside the
    # timestamp; FD: everything in one 48-byte frame
    assert harness.frames_sent == ticks * (1 if fd else SIGNALS + 1)
    names = [name for name, _ in policy.daq_lists[0].headers]
    t0_us = trace[0].t_ns // 1000
    for sample, (daq_list, _, ts1, payload) in zip(trace, policy.rows, strict=True):
        assert daq_list == 0
        values = dict(zip(names, payload, strict=True))
        assert [values[f"sig{i}"] for i in range(SIGNALS)] == [float32(v) for v in sample.values]
        assert values["damper_state"] == sample.state
        # pyxcp gives the slave's timestamp relative to the first sample, in ns
        assert ts1 == (sample.t_ns // 1000 - t0_us) * 1000


@pytest.mark.parametrize("fd", [False], ids=["classic"])
def test_bad_requests_get_their_error_codes_and_the_slave_keeps_running(
    harness: XcpHarness, app: PyXCP
) -> None:
    with Master(app.transport.layer, config=app) as x:
        with pytest.raises(XcpTimeoutError):  # nothing but CONNECT before CONNECT
            x.getStatus()
        x.connect()
        cases = [
            # wrong length: SET_MTA without its address
            (lambda: x.transport.request(Command.SET_MTA, 0, 0, 0), "ERR_CMD_SYNTAX"),
            # unknown or unsupported commands
            (lambda: x.getSeed(0, 1), "ERR_CMD_UNKNOWN"),
            (lambda: x.setCalPage(0x83, 0, 1), "ERR_CMD_UNKNOWN"),
            (lambda: x.programStart(), "ERR_CMD_UNKNOWN"),
            (lambda: x.buildChecksum(4), "ERR_CMD_UNKNOWN"),
            # addresses and sizes out of range
            (lambda: x.shortUpload(4, 0x0005_0000), "ERR_ACCESS_DENIED"),
            (lambda: x.shortUpload(4, 0x0000_F000), "ERR_ACCESS_DENIED"),
            (lambda: x.shortUpload(4, DEADBAND, 1), "ERR_OUT_OF_RANGE"),  # extension 1
            (lambda: x.transport.request(Command.UPLOAD, 8), "ERR_OUT_OF_RANGE"),
            (lambda: x.getId(3), "ERR_OUT_OF_RANGE"),
            # writes: a measurement, half a parameter, an out-of-range value
            (lambda: (x.setMta(signal_address(0)), x.download(b"\0\0\0\0")), "ERR_WRITE_PROTECTED"),
            (lambda: (x.setMta(DEADBAND), x.download(b"\0\0")), "ERR_ACCESS_DENIED"),
            (
                lambda: (x.setMta(DEADBAND), x.download(struct.pack("<f", 3.0))),
                "ERR_OUT_OF_RANGE",
            ),
            # dynamic DAQ out of order
            (lambda: (x.freeDaq(), x.allocOdt(0, 1)), "ERR_SEQUENCE"),
            (lambda: (x.allocDaq(1), x.allocOdtEntry(0, 0, 1)), "ERR_SEQUENCE"),
            (lambda: (x.allocOdt(0, 1), x.allocDaq(1)), "ERR_SEQUENCE"),
            (lambda: (x.allocOdtEntry(0, 0, 1), x.allocOdt(0, 1)), "ERR_SEQUENCE"),
            (lambda: x.writeDaq(0xFF, 4, 0, signal_address(0)), "ERR_SEQUENCE"),  # no pointer
            (lambda: x.setDaqPtr(0, 1, 0), "ERR_OUT_OF_RANGE"),
            (
                lambda: (x.setDaqPtr(0, 0, 0), x.writeDaq(0xFF, 8, 0, signal_address(0))),
                "ERR_OUT_OF_RANGE",
            ),  # past the ODT entry size
            (lambda: x.writeDaq(0xFF, 4, 0, 0x0005_0000), "ERR_ACCESS_DENIED"),
            (lambda: x.startStopDaqList(1, 0), "ERR_DAQ_CONFIG"),  # entry unwritten, no event
            (lambda: x.setDaqListMode(0x10, 0, 7, 1, 0), "ERR_OUT_OF_RANGE"),  # no event 7
            (lambda: x.setDaqListMode(0x02, 0, 0, 1, 0), "ERR_OUT_OF_RANGE"),  # STIM
            (lambda: x.startStopSynch(5), "ERR_MODE_NOT_VALID"),
        ]
        for call, code in cases:
            with pytest.raises(XcpResponseError) as exc:
                call()
            assert error_code(exc) == code, code
            status_ok(x)
        assert harness.s.applied == []
        # and it still works: a full DAQ configuration after all that
        x.freeDaq()
        x.allocDaq(1)
        x.allocOdt(0, 1)
        x.allocOdtEntry(0, 0, 1)
        x.setDaqPtr(0, 0, 0)
        x.writeDaq(0xFF, 4, 0, signal_address(3))
        x.setDaqListMode(0x00, 0, 0, 1, 0)
        assert x.startStopDaqList(1, 0).firstPid == 0
        assert x.getStatus().sessionStatus.daqRunning
        mode = x.getDaqListMode(0)
        assert mode.currentMode.running and not mode.currentMode.selected
        assert (mode.currentEventChannel, mode.currentPrescaler) == (0, 1)
        x.clearDaqList(0)  # stops the list and forgets its entries
        assert not x.getStatus().sessionStatus.daqRunning
        with pytest.raises(XcpResponseError) as exc:
            x.startStopDaqList(1, 0)
        assert error_code(exc) == "ERR_DAQ_CONFIG"
        assert x.identifier(1) == "suspension_harness"
        x.disconnect()


@pytest.mark.parametrize("fd", [False], ids=["classic"])
def test_master_in_another_process_through_pyxcps_command_line(
    harness: XcpHarness, tmp_path: Path, port: int
) -> None:
    config = tmp_path / "pyxcp_conf.py"
    config.write_text(pyxcp_config(port))
    script = tmp_path / "read_deadband.py"
    script.write_text(
        textwrap.dedent(
            f"""\
            import struct
            from pyxcp.cmdline import ArgumentParser

            with ArgumentParser(description="dead band").run() as x:
                x.connect()
                print("ID", x.identifier(1))
                x.setMta(0x{DEADBAND:08X})
                x.download(struct.pack("<f", 0.125))
                print("DEADBAND", struct.unpack("<f", x.shortUpload(4, 0x{DEADBAND:08X}))[0])
                x.disconnect()
            """
        )
    )
    done = subprocess.run(
        [sys.executable, str(script), "-c", str(config)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "ID suspension_harness" in done.stdout
    assert "DEADBAND 0.125" in done.stdout
    assert harness.s.params["skyhook.deadband_mps"] == 0.125
