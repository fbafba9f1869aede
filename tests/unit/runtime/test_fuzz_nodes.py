"""The nodes' frame handlers under random frames: 100,000 per node (any id, the node's own
included; DLC 0-8; random payloads; remote and error frames; wrong DLC for known ids; frames
with a valid CRC and counter mixed in), fed straight into `NodeBase.dispatch`.

What this covers, and only this: the dispatch by id, each handler's E2E check, decoding and
plausibility screen, and the counters. No frame may raise; every frame of a message the node
reads is accounted for by its E2E check (OK + repeated + wrong sequence + CRC + length errors),
every other frame is counted as unknown or as an error frame (checked against an independent
count), some frames of every checked message pass E2E and reach the node's value path, and the
node's state stays consistent (valid NodeState, finite and in-range currents and plant states).

What it does not cover: the receive path in front of dispatch (`bus.recv`, the node's drain,
the transport's unpacking of datagrams, python-can's own checks). Frames here are well-formed
`can.Message` objects that never crossed a transport; malformed datagrams and undeliverable
frames on the real transport are tests/e2e/test_hostile_bus.py's subject (three node processes
on udp_multicast under 24,000 hostile items)."""

from __future__ import annotations

import math
import random
import uuid

import can
import numpy as np

from bench.contract import signals
from bench.contract.codec import FrameCodec
from bench.contract.dbc import load_database
from bench.contract.e2e import protect
from bench.contract.signals import NodeState
from controller.node import ControllerNode
from ecu_sim.node import EcuNode
from rt_plant.node import PlantNode
from rt_plant.road import make_road

DB = load_database()
FRAMES = 100_000
KNOWN_IDS = [m.frame_id for m in DB.db.messages]


def random_frame(rng: random.Random, ids: list[int]) -> can.Message:
    """One random frame: a known id most of the time, sometimes valid CRC and counter."""
    roll = rng.random()
    if roll < 0.02:
        return can.Message(is_error_frame=True, arbitration_id=rng.randrange(0x800), dlc=0)
    fid = rng.choice(ids) if rng.random() < 0.8 else rng.randrange(0x800)
    if roll < 0.05:
        return can.Message(
            arbitration_id=fid, is_remote_frame=True, dlc=rng.randrange(9), is_extended_id=False
        )
    dlc = rng.randrange(9)
    data = bytearray(rng.randrange(256) for _ in range(dlc))
    if roll < 0.40 and fid in KNOWN_IDS:
        message = DB.db.get_message_by_frame_id(fid)
        data = bytearray(rng.randrange(256) for _ in range(message.length))
        if message.name in (signals.BENCH_CTRL, signals.BENCH_FAULT):
            data[1] &= 0x0F  # keep the command/kind field random but decodable more often
        protect(DB.e2e_data_id(message.name), data)  # a valid CRC: reaches the sequence check
    return can.Message(arbitration_id=fid, data=data, is_extended_id=False)


def virtual_bus() -> can.BusABC:
    return can.Bus(interface="virtual", channel=f"fuzz-{uuid.uuid4()}", ignore_config=True)


def feed(node, rng: random.Random, ids: list[int], step) -> None:  # type: ignore[no-untyped-def]
    now_ns = 10**9
    for i in range(FRAMES):
        msg = random_frame(rng, ids)
        node.dispatch(msg, now_ns)
        now_ns += 20_000  # 20 us per frame: deadlines pass now and then
        if i % 50 == 0:
            step(now_ns)


def check_accounting(node) -> None:  # type: ignore[no-untyped-def]
    """Every frame counted exactly once: per message, unknown or error frame."""
    consumed = set(node.handlers)
    assert node.rx_frames == FRAMES
    e2e_frames = sum(c.frames for c in node.checkers.values())
    bad_e2e = sum(c.errors for c in node.checkers.values())
    assert bad_e2e > 0 and node.rx_error_frames > 0 and node.rx_unknown > 0
    assert node.rx_bad >= bad_e2e + node.rx_error_frames
    assert set(node.checkers) <= consumed
    assert node.state in tuple(NodeState)
    # Frames of ids the node reads that are not E2E-checked: BENCH_CTRL and BENCH_FAULT.
    assert e2e_frames + node.rx_unknown + node.rx_error_frames <= FRAMES
    # Frames were seen, not only counted: each checked message got frames, and some passed
    # E2E and went on to the node's value path. Measured: 434-1,810 OK frames of about 6,500
    # per checked message in the 100,000. The generator is seeded, so these counts are fixed
    # for the code: they move when the handlers do, not by luck.
    for checker in node.checkers.values():
        assert checker.frames > 0 and checker.ok > 0, checker.counts()


def count_expected(rng_seed: int, ids: list[int], node) -> dict[str, int]:  # type: ignore[no-untyped-def]
    """Independent count of the frames that must fail: error frames, and for the E2E-checked
    ids remote frames, wrong lengths and wrong CRCs."""
    from bench.contract.e2e import frame_crc

    rng = random.Random(rng_seed)
    expected = {"error": 0, "length": 0, "crc": 0, "unknown": 0}
    for _ in range(FRAMES):
        msg = random_frame(rng, ids)
        if msg.is_error_frame:
            expected["error"] += 1
            continue
        if msg.arbitration_id not in node.handlers:
            expected["unknown"] += 1
            continue
        checker = node.checkers.get(msg.arbitration_id)
        if checker is None:
            continue
        if msg.is_remote_frame or msg.dlc != checker.dlc:
            expected["length"] += 1
        elif msg.data[0] != frame_crc(checker.data_id, msg.data):
            expected["crc"] += 1
    return expected


def assert_counts(node, seed: int, ids: list[int]) -> None:  # type: ignore[no-untyped-def]
    expected = count_expected(seed, ids, node)
    assert node.rx_error_frames == expected["error"]
    assert node.rx_unknown == expected["unknown"]
    assert sum(c.length_errors for c in node.checkers.values()) == expected["length"]
    assert sum(c.crc_errors for c in node.checkers.values()) == expected["crc"]


def test_fuzz_plant_dispatch() -> None:
    seed = 11
    bus = virtual_bus()
    try:
        node = PlantNode(DB, bus, make_road("sine:amp=0.01,freq=1.3"), sensors="ideal")
        node.state = NodeState.RUN

        def step(now_ns: int) -> None:
            node.check_deadline(now_ns)
            node.advance()

        feed(node, random.Random(seed), KNOWN_IDS, step)
        check_accounting(node)
        assert_counts(node, seed, KNOWN_IDS)
        assert np.all(np.isfinite(node.plant.x))
        assert 0.0 <= node.current_a <= 4.095
        assert node.failsafe_entries >= 1  # the deadline passed while only noise arrived
        assert node.implausible > 0  # E2E-valid random states reached the plausibility screen
        # ... and some passed it (measured: 1,810 OK, 1,783 implausible).
        assert node.checkers[node.state_codec.frame_id].ok > node.implausible
    finally:
        bus.shutdown()


def test_fuzz_ecu_dispatch() -> None:
    seed = 12
    bus = virtual_bus()
    try:
        node = EcuNode(DB, bus)

        def step(now_ns: int) -> None:
            node.check_deadline(now_ns)
            node._step_driver(now_ns)
            if node.step_count % 2 == 0:
                node.publish_state()

        feed(node, random.Random(seed), KNOWN_IDS, step)
        check_accounting(node)
        assert_counts(node, seed, KNOWN_IDS)
        status = node.driver.status()
        assert 0.0 <= status.current_a <= 1.6 + 1e-9
        assert math.isfinite(status.target_current_a)
        assert node.state in (NodeState.RUN, NodeState.FAILSAFE)
        assert node.driver.commands_invalid > 0
        assert node.driver.commands_ok > 0  # commands reached the driver (measured 122)
    finally:
        bus.shutdown()


def test_fuzz_controller_dispatch() -> None:
    seed = 13
    bus = virtual_bus()
    listener = can.Bus(interface="virtual", channel=bus.channel_info, ignore_config=True)
    try:
        node = ControllerNode(DB, bus)
        node.state = NodeState.RUN

        def step(now_ns: int) -> None:
            node.check_deadline(now_ns)
            node.service_faults(now_ns)

        feed(node, random.Random(seed), KNOWN_IDS, step)
        check_accounting(node)
        assert_counts(node, seed, KNOWN_IDS)
        assert node.state in (NodeState.RUN, NodeState.DEGRADED)
        assert node.strategy_id in DB.strategy_ids.values()
        assert node.implausible > 0  # E2E-valid random samples reached the plausibility screen
        assert node.samples > 0  # complete samples reached the control law (measured 21)
        # Every command it sent is a valid DAMPER_CMD with an in-range duty.
        cmd = FrameCodec(DB, signals.DAMPER_CMD)
        seen = 0
        while (msg := listener.recv(0.0)) is not None and seen < 5000:
            if msg.arbitration_id == cmd.frame_id and not node.tx_faults.frames:
                values = cmd.decode(msg)
                assert values is not None and 0.0 <= values["PwmDuty"] <= 100.0
                seen += 1
    finally:
        listener.shutdown()
        bus.shutdown()
