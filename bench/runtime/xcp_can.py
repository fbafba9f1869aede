"""XCP on CAN for one node: the slave engine's packets as python-can frames.

A node owns one :class:`XcpOnCan`. Frames on the request id (CAN_ID_MASTER: master -> slave)
go to :meth:`XcpOnCan.on_request`, which returns the response frame (or None); the node's tick
calls :meth:`XcpOnCan.event` and sends the DAQ frames it returns. Every slave -> master packet
travels on the response id (CAN_ID_SLAVE): responses, errors and DAQ alike (XCP on CAN's
default; no per-list DAQ ids, so GET_DAQ_ID/SET_DAQ_ID are not offered).

Frames carry exactly the packet (DLC = packet length) unless ``max_dlc_required`` pads them to
8; on an FD transport a packet longer than 8 bytes is padded to the next FD length and every
frame is sent as an FD frame with bit-rate switch.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import can

from bench.contract import signals
from bench.contract.dbc import BenchDatabase
from bench.contract.errors import DbcError
from bench.contract.xcp import can_payload_length
from bench.runtime.xcp_slave import SlaveConfig, XcpSlave


@dataclass(frozen=True, slots=True)
class XcpCanConfig:
    """The CAN side of one slave. ``request_id`` is pyxcp's ``can_id_master`` (the master
    sends on it), ``response_id`` its ``can_id_slave``."""

    request_id: int
    response_id: int
    extended_id: bool = False
    fd: bool = False
    max_dlc_required: bool = False
    padding: int = 0x00

    def __post_init__(self) -> None:
        limit = 0x1FFFFFFF if self.extended_id else 0x7FF
        for name in ("request_id", "response_id"):
            value = getattr(self, name)
            if not 0 <= value <= limit:
                raise ValueError(f"XCP {name} 0x{value:X} does not fit the identifier")
        if self.request_id == self.response_id:
            raise ValueError("XCP request and response need two CAN ids")
        if not 0 <= self.padding <= 0xFF:
            raise ValueError("padding is one byte")

    @classmethod
    def from_dbc(cls, db: BenchDatabase, node: str) -> XcpCanConfig:
        """The CAN side of a node's slave as the DBC gives it: the ids of its request and
        response messages (bench.contract.signals.XCP_MESSAGES_OF_NODE), 29-bit when the DBC
        says so, CAN FD when the response message is an FD frame (VFrameFormat; its length is
        then the slave's MAX_CTO/MAX_DTO, see :func:`slave_config_from_dbc`). DbcError when
        the DBC lacks them or they cannot carry XCP."""
        request_name, response_name = _messages_of(node)
        request, response = db.message(request_name), db.message(response_name)
        for m in (request, response):
            limit = 64 if m.is_fd else 8
            if not 8 <= m.length <= limit:
                raise DbcError(
                    f"{db.path}: {m.name} is {m.length} bytes; an XCP message is 8 bytes "
                    "(classic) or up to 64 (CAN FD)"
                )
        if request.is_extended_frame != response.is_extended_frame:
            raise DbcError(f"{db.path}: {request.name} and {response.name} differ in id format")
        try:
            return cls(
                request.frame_id,
                response.frame_id,
                extended_id=bool(response.is_extended_frame),
                fd=bool(response.is_fd),
            )
        except ValueError as exc:
            raise DbcError(f"{db.path}: XCP of {node}: {exc}") from None


def _messages_of(node: str) -> tuple[str, str]:
    try:
        return signals.XCP_MESSAGES_OF_NODE[node]
    except KeyError:
        raise DbcError(
            f"{node} has no XCP slave; nodes with one: {', '.join(signals.XCP_MESSAGES_OF_NODE)}"
        ) from None


def slave_config_from_dbc(db: BenchDatabase, node: str) -> SlaveConfig:
    """The slave's packet limits from its DBC messages: MAX_CTO = the request message's length,
    MAX_DTO = the response message's (8 on classic CAN, up to 64 on CAN FD)."""
    request_name, response_name = _messages_of(node)
    return SlaveConfig(
        max_cto=min(db.message(request_name).length, db.message(response_name).length),
        max_dto=db.message(response_name).length,
    )


class XcpOnCan:
    """A slave engine behind two CAN ids."""

    def __init__(self, slave: XcpSlave, config: XcpCanConfig) -> None:
        limit = 64 if config.fd else 8
        if slave.config.max_cto > limit or slave.config.max_dto > limit:
            raise ValueError(
                f"MAX_CTO {slave.config.max_cto} / MAX_DTO {slave.config.max_dto} do not fit "
                f"{'CAN FD' if config.fd else 'classic CAN'} frames ({limit} bytes)"
            )
        self.slave = slave
        self.config = config
        self.frames_in = 0
        self.frames_out = 0

    def totals(self) -> dict[str, object]:
        """The slave's counters for an exit report."""
        s = self.slave
        return {
            "request_id": self.config.request_id,
            "response_id": self.config.response_id,
            "frames_in": self.frames_in,
            "frames_out": self.frames_out,
            "requests": s.requests,
            "errors": s.errors,
            "dtos": s.dtos,
            "daq_errors": s.daq_errors,
            "connected": s.connected,
        }

    def describe(self) -> str:
        """One line for a node's summary."""
        s = self.slave
        return f"requests {s.requests} (errors {s.errors}), DAQ packets {s.dtos}" + (
            f", DAQ samples failed {s.daq_errors}" if s.daq_errors else ""
        )

    def is_request(self, msg: can.Message) -> bool:
        """True for a data frame on the request id."""
        return (
            msg.arbitration_id == self.config.request_id
            and msg.is_extended_id == self.config.extended_id
            and not msg.is_remote_frame
            and not msg.is_error_frame
        )

    def on_request(self, msg: can.Message) -> can.Message | None:
        """The response frame to a request frame, or None (no response due)."""
        self.frames_in += 1
        response = self.slave.handle(bytes(msg.data))
        return None if response is None else self.frame(response)

    def event(self, channel: int, timestamp_ns: int) -> list[can.Message]:
        """The DAQ frames of one occurrence of an event channel (see XcpSlave.event)."""
        packets: Sequence[bytes] = self.slave.event(channel, timestamp_ns)
        if not packets:
            return []
        return [self.frame(p) for p in packets]

    def frame(self, packet: bytes) -> can.Message:
        """One slave -> master packet as a CAN frame on the response id."""
        cfg = self.config
        length = can_payload_length(len(packet), fd=cfg.fd, max_dlc_required=cfg.max_dlc_required)
        if length > len(packet):
            packet = packet + bytes((cfg.padding,)) * (length - len(packet))
        self.frames_out += 1
        return can.Message(
            arbitration_id=cfg.response_id,
            is_extended_id=cfg.extended_id,
            data=packet,
            is_fd=cfg.fd,
            bitrate_switch=cfg.fd,
        )
