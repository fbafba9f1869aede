"""The XCP numbers of bench.contract.xcp against pyxcp's own tables, and the flag bytes and
response layouts read back with pyxcp's own parsers (pyxcp.types, construct)."""

from __future__ import annotations

import pytest
import pyxcp.types as pyxcp_types

from bench.contract import xcp
from bench.contract.xcp import Cmd, Err, TimeUnit


def test_every_command_code_is_pyxcps() -> None:
    theirs = {m.name: int(m.value) for m in pyxcp_types.Command if m.value <= 0xFF}
    for cmd in Cmd:
        assert theirs[cmd.name] == cmd.value, cmd.name
    # and nothing of theirs in one byte is missing here
    assert set(theirs) <= {c.name for c in Cmd}


def test_every_error_code_is_pyxcps() -> None:
    theirs = {
        name.removeprefix("ERR_"): value
        for name, value in pyxcp_types.XcpError.encmapping.items()
        if name != "ERR_TIMEOUT"  # pyxcp's own, not on the wire
    }
    assert theirs == {e.name: e.value for e in Err}


def test_packet_identifiers_and_get_id_types() -> None:
    theirs = {str(k): v for k, v in pyxcp_types.Response.type.encmapping.items()}
    ours = {("OK" if p is xcp.Pid.RES else p.name): p.value for p in xcp.Pid}  # pyxcp says OK
    assert ours == theirs
    for kind in xcp.GetIdType:
        assert pyxcp_types.XcpGetIdType[kind.name].value == kind.value


def test_flag_bytes_decode_as_pyxcp_reads_them() -> None:
    resource = pyxcp_types.ResourceType.parse(bytes([xcp.Resource.CAL_PAG | xcp.Resource.DAQ]))
    assert resource.calpag and resource.daq and not resource.stim and not resource.pgm
    basic = pyxcp_types.CommModeBasic.parse(bytes([xcp.CommModeBasic.OPTIONAL]))
    assert basic.optional and not basic.slaveBlockMode and basic.byteOrder == "INTEL"
    assert basic.addressGranularity == "BYTE"
    status = pyxcp_types.SessionStatus.parse(bytes([xcp.SessionStatus.DAQ_RUNNING]))
    assert status.daqRunning and not status.resume and not status.storeCalRequest
    props = pyxcp_types.DaqProperties.parse(
        bytes(
            [
                xcp.DaqProperties.CONFIG_TYPE_DYNAMIC
                | xcp.DaqProperties.PRESCALER_SUPPORTED
                | xcp.DaqProperties.TIMESTAMP_SUPPORTED
            ]
        )
    )
    assert props.daqConfigType == "DYNAMIC" and props.prescalerSupported
    assert props.timestampSupported and not props.pidOffSupported and not props.overloadMsb
    mode = pyxcp_types.SetDaqListMode.parse(bytes([xcp.DaqListMode.TIMESTAMP]))
    assert mode.enable_timestamp and mode.direction == "DAQ" and mode.pid_off != 1
    stim = pyxcp_types.SetDaqListMode.parse(bytes([xcp.DaqListMode.DIRECTION_STIM]))
    assert stim.direction == "STIM"
    pid_off = pyxcp_types.SetDaqListMode.parse(bytes([xcp.DaqListMode.PID_OFF]))
    assert pid_off.pid_off == "DTO_WITHOUT_ID_FIELD"
    state = pyxcp_types.CurrentMode.parse(
        bytes([xcp.DaqListState.SELECTED | xcp.DaqListState.RUNNING | xcp.DaqListState.TIMESTAMP])
    )
    assert state.selected and state.running and state.timestamp and not state.resume
    event = pyxcp_types.DaqEventProperties.parse(
        bytes([xcp.EventProperties.DAQ | xcp.EventProperties.CONSISTENCY_EVENT])
    )
    assert event.daq and not event.stim and event.consistency == "CONSISTENCY_EVENTCHANNEL"


def test_key_byte_and_timestamp_mode() -> None:
    key = pyxcp_types.GetDaqProcessorInfoResponse.parse(
        xcp.RES_GET_DAQ_PROCESSOR_INFO.pack(0xFF, 0, 3, 2, 0, xcp.daq_key_byte())[1:],
        byteOrder="INTEL",
    ).daqKeyByte
    assert key.Identification_Field == "IDF_ABS_ODT_NUMBER"
    assert key.Address_Extension == "AE_SAME_FOR_ALL_DAQ"
    assert key.Optimisation_Type == "OM_DEFAULT"
    mode = pyxcp_types.GetDaqResolutionInfoResponse.parse(
        xcp.RES_GET_DAQ_RESOLUTION_INFO.pack(
            0xFF, 1, 7, 1, 0, xcp.timestamp_mode(4, TimeUnit.UNIT_1US), 1
        )[1:],
        byteOrder="INTEL",
    ).timestampMode
    assert (mode.size, mode.unit, mode.fixed) == ("S4", "DAQ_TIMESTAMP_UNIT_1US", False)
    for unit in TimeUnit:
        name = pyxcp_types.DaqTimestampUnit.decmapping[int(unit)]
        assert pyxcp_types.DAQ_TIMESTAMP_UNIT_TO_NS[name] == unit.ns


@pytest.mark.parametrize(
    ("cycle_ns", "code"),
    [
        (0, (0, TimeUnit.UNIT_1NS)),
        (2_000_000, (200, TimeUnit.UNIT_10US)),
        (1_000_000, (100, TimeUnit.UNIT_10US)),
        (10_000_000, (100, TimeUnit.UNIT_100US)),
        (100, (100, TimeUnit.UNIT_1NS)),
        (100_000_000_000, (100, TimeUnit.UNIT_1S)),
    ],
)
def test_event_cycle_codes(cycle_ns: int, code: tuple[int, TimeUnit]) -> None:
    assert xcp.event_cycle_code(cycle_ns) == code


def test_event_cycle_without_exact_code() -> None:
    with pytest.raises(ValueError):
        xcp.event_cycle_code(1_000_000_000_001)


@pytest.mark.parametrize(
    ("length", "fd", "max_dlc", "frame"),
    [
        (1, False, False, 1),
        (8, False, False, 8),
        (2, False, True, 8),
        (9, True, False, 12),
        (13, True, False, 16),
        (45, True, False, 48),
        (64, True, False, 64),
        (5, True, False, 5),
    ],
)
def test_can_payload_length(length: int, fd: bool, max_dlc: bool, frame: int) -> None:
    assert xcp.can_payload_length(length, fd=fd, max_dlc_required=max_dlc) == frame


@pytest.mark.parametrize(("length", "fd"), [(9, False), (65, True), (-1, False)])
def test_packets_that_fit_no_frame(length: int, fd: bool) -> None:
    with pytest.raises(ValueError):
        xcp.can_payload_length(length, fd=fd)
