"""Who is on the bus already: the status heartbeats heard within a window. A node refuses to
start beside another instance of itself, and `bench up` beside a running bench, because two
plants or two controllers on one bus fight over the same frame ids."""

from __future__ import annotations

import time
from collections.abc import Iterable

import can

from bench.contract import signals
from bench.contract.codec import FrameCodec
from bench.contract.dbc import BenchDatabase
from bench.runtime.receive import Receiver

LISTEN_STATUS_CYCLES = 3.5
"""How long to listen, in status cycle times (100 ms in the DBC): long enough to hear at
least three heartbeats of every node that is up."""


def listen_window_s(db: BenchDatabase) -> float:
    """The listening window in s: LISTEN_STATUS_CYCLES of the nodes' status cycle time."""
    return LISTEN_STATUS_CYCLES * db.cycle_time_s(signals.PLANT_STATUS)


def heard_status(
    bus: can.BusABC,
    db: BenchDatabase,
    nodes: Iterable[str],
    window_s: float,
    *,
    until_all: bool = False,
) -> dict[str, tuple[int, dict[str, float]]]:
    """Nodes (PLANT, ECU, CTRL, BENCH) whose status heartbeat arrived within window_s, with
    the number of such frames and the last one decoded (NodeState and Flags are in every
    page). Only frames with a valid CRC count: garbage on a status id is not a node.
    until_all: return as soon as every node was heard once (`bench status`)."""
    codecs = {}
    for node in nodes:
        codec = FrameCodec(db, signals.STATUS_MESSAGE_OF_NODE[node])
        codecs[codec.frame_id] = (node, codec)
    wanted = {node for node, _codec in codecs.values()}
    receiver = Receiver(bus, "presence check")
    heard: dict[str, tuple[int, dict[str, float]]] = {}
    end = time.monotonic() + window_s
    while (left := end - time.monotonic()) > 0:
        msg = receiver.recv(left)
        if msg is None or msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
            continue
        entry = codecs.get(msg.arbitration_id)
        if entry is None or msg.dlc != entry[1].dlc or not entry[1].crc_ok(msg):
            continue
        values = entry[1].decode(msg)
        if values is None:
            continue
        count = heard.get(entry[0], (0, values))[0]
        heard[entry[0]] = (count + 1, values)
        if until_all and wanted <= heard.keys():
            break
    return heard


def heard_heartbeats(
    bus: can.BusABC, db: BenchDatabase, nodes: Iterable[str], window_s: float
) -> dict[str, int]:
    """Nodes (PLANT, ECU, CTRL, BENCH) whose status heartbeat arrived within window_s, with
    the number of such frames (see heard_status)."""
    return {node: count for node, (count, _) in heard_status(bus, db, nodes, window_s).items()}
