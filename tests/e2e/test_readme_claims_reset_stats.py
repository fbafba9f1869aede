"""README, "The DBC": BENCH_CTRL carries RESET_STATS; bench/runtime/node.py and
scripts/bench_xcp.py say what it does: every node clears its overruns, its lateness and
turnaround (hop) statistics and its RxErrors, and acknowledges in status page 2.

A running `bench up`; first the counters are made to move: 20 BENCH_CTRL frames with a bad CRC
(every node counts them in RxErrors) and `bench fault pause:plant+0.3s` (the plant's overruns
jump by the 300 missed ticks, and the sample it sent before the pause is answered while it is
stopped, so its turnaround max is about 300 ms). Then one RESET_STATS frame from this process,
as another tool on the bus would send it. Without a reset these counters only grow (the
16-bit Overruns cannot wrap in a 10 s run), so any fall after the acknowledgement is the
reset; what is left after it is what came afterwards."""

from __future__ import annotations

import random
import time

import can
import pytest

from bench.contract import signals
from bench.contract.codec import FrameCodec
from bench.contract.protocol import Ack, Command, Page
from tests.e2e.claims import DB, Recording, running_bench
from tests.e2e.conftest import run_bench

pytestmark = pytest.mark.e2e
NODES = ("PLANT", "ECU", "CTRL")
RESET_COUNTER = 9
BAD_FRAMES = 20


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Recording, float, dict[str, float]]:
    tmp = tmp_path_factory.mktemp("reset")
    port = random.Random().randrange(40000, 60000)
    bus_args = ["--interface", "udp_multicast", "--channel", "239.192.77.1",
                "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip
    log = tmp / "run.log"
    acks: dict[str, float] = {}
    with running_bench(["--record", str(log)], bus_args, tmp):
        bus = can.Bus(interface="udp_multicast", channel="239.192.77.1", port=port, hop_limit=0)
        try:
            ctrl = FrameCodec(DB, signals.BENCH_CTRL)
            time.sleep(2.0)
            for k in range(BAD_FRAMES):
                bad = ctrl.encode({"Command": int(Command.RESET_STATS)}, counter=k % 16)
                bad.data[0] ^= 0xFF  # the CRC byte: every node must refuse and count it
                bus.send(bad)
                time.sleep(0.005)
            paused = run_bench(["fault", "pause:plant+0.3s", *bus_args], timeout_s=60)
            assert paused.returncode == 0, paused.stderr
            time.sleep(2.0)  # the status pages carry the counters
            sent_at = time.time()
            bus.send(ctrl.encode({"Command": int(Command.RESET_STATS)}, counter=RESET_COUNTER))
            status = {DB.message(signals.STATUS_MESSAGE_OF_NODE[n]).frame_id: n for n in NODES}
            end = time.monotonic() + 3.0
            while len(acks) < len(NODES) and time.monotonic() < end:
                msg = bus.recv(0.1)
                if msg is None or msg.arbitration_id not in status:
                    continue
                values = DB.db.decode_message(msg.arbitration_id, msg.data, decode_choices=False)
                if int(values["Page"]) == Page.ACK and values["AckCounter"] == RESET_COUNTER:
                    acks.setdefault(status[msg.arbitration_id], time.time())
            time.sleep(4.0)
        finally:
            bus.shutdown()
    return Recording(log), sent_at, acks


def test_every_node_acknowledges_reset_stats(run: tuple[Recording, float, dict]) -> None:
    rec, sent_at, acks = run
    assert set(acks) == set(NODES), acks
    for node in NODES:
        pages = [f for f in rec.status(node, Page.ACK, sent_at, sent_at + 3.0)
                 if int(f.values["AckCounter"]) == RESET_COUNTER]  # fmt: skip
        assert pages and int(pages[0].values["AckResult"]) == Ack.OK, node
    resets = [f for f in rec.of("BENCH_CTRL", sent_at - 0.1, sent_at + 1.0)
              if int(f.values.get("Command", -1)) == Command.RESET_STATS]  # fmt: skip
    assert len(resets) == 1  # on the recording, once


@pytest.mark.parametrize("node", NODES)
def test_rx_errors_are_cleared(run: tuple[Recording, float, dict], node: str) -> None:
    rec, sent_at, acks = run
    before = rec.status(node, Page.TIMING, sent_at - 1.5, sent_at)
    after = rec.status(node, Page.TIMING, acks[node] + 0.01, acks[node] + 3.5)
    assert before and after, node
    assert int(before[-1].values["RxErrors"]) >= BAD_FRAMES, before[-1].values
    assert all(int(f.values["RxErrors"]) == 0 for f in after), [f.values for f in after]


def test_plant_overruns_are_cleared(run: tuple[Recording, float, dict]) -> None:
    rec, sent_at, acks = run
    t_ack = acks["PLANT"]
    before = rec.status("PLANT", Page.STATE, sent_at - 1.5, sent_at)
    after = rec.status("PLANT", Page.STATE, t_ack + 0.01, t_ack + 3.5)
    assert before and after
    overruns_before = int(before[-1].values["Overruns"])
    assert overruns_before >= 250, overruns_before  # the 0.3 s pause: about 300 missed ticks
    # Grown since the reset only: below what it was. Without a reset the counter only grows,
    # so a fall is the reset and no tolerance is needed (measured, first page 0 after the
    # acknowledgement, 6 runs on the loaded host: 2560 -> 101, 10152 -> 82, 6167 -> 462,
    # 2944 -> 117, 4825 -> 194, 10715 -> 189; reset_stats made a no-op: 3184 -> more, fails).
    assert int(after[0].values["Overruns"]) < overruns_before, (overruns_before, after[0].values)
    # (TurnaroundMax is not judged here: whether the 0.3 s pause shows in it depends on a
    # sample being in flight at the SIGSTOP. On the loaded host it read 303-336 ms before the
    # reset; on a quiet one 12 ms, as after it: nothing to tell a reset by.)
