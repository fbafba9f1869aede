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

from bench.contract.xcp import can_payload_length
from bench.runtime.xcp_slave import XcpSlave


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
