"""A flood faster than a node dispatches never keeps it in its receive loop: the fixed-rate
nodes' drain takes at most MAX_DRAIN_FRAMES per tick, and the controller's event loop goes back
to its duration and stop checks after as many. The bus here never runs dry (every read returns
a frame); on a real bus that is a loaded node under a flood."""

from __future__ import annotations

import threading
import time

import can

from bench.contract.dbc import load_database
from bench.runtime.node import MAX_DRAIN_FRAMES
from controller.node import ControllerNode
from ecu_sim.node import EcuNode

DB = load_database()


class EndlessBus(can.BusABC):
    """A bus that always has one more frame (an id no node listens to) and counts reads."""

    def __init__(self) -> None:
        super().__init__(channel="endless")
        self.reads = 0

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message, bool]:
        self.reads += 1
        return can.Message(arbitration_id=0x5A5, data=bytes(8), is_extended_id=False), False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        pass


class OnceBus(EndlessBus):
    """The twin: a few frames, then nothing."""

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self.reads >= 10:
            self.reads += 1
            return None, False
        return super()._recv_internal(timeout)


def test_drain_stops_after_its_bound_on_an_endless_bus() -> None:
    bus = EndlessBus()
    node = EcuNode(DB, bus)
    node.drain(0)
    assert bus.reads == MAX_DRAIN_FRAMES
    assert node.rx_unknown == MAX_DRAIN_FRAMES
    bus.shutdown()


def test_drain_takes_every_waiting_frame_below_its_bound() -> None:
    bus = OnceBus()
    node = EcuNode(DB, bus)
    node.drain(0)
    assert bus.reads == 11  # ten frames and the empty read that ends the drain
    assert node.rx_unknown == 10
    bus.shutdown()


def test_controller_ends_at_its_duration_on_an_endless_bus() -> None:
    bus = EndlessBus()
    node = ControllerNode(DB, bus)
    stop = threading.Event()
    done = threading.Event()

    def run() -> None:
        node.run(stop, 0.3)
        done.set()

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    ended = done.wait(20.0)
    stop.set()  # lets a stuck loop go if the duration check failed
    assert ended, "the controller stayed in its receive loop past its duration"
    assert bus.reads > MAX_DRAIN_FRAMES
    bus.shutdown()


def test_controller_stops_on_request_on_an_endless_bus() -> None:
    bus = EndlessBus()
    node = ControllerNode(DB, bus)
    stop = threading.Event()
    worker = threading.Thread(target=node.run, args=(stop, None), daemon=True)
    worker.start()
    time.sleep(0.2)
    stop.set()
    worker.join(20.0)
    assert not worker.is_alive(), "the controller ignored its stop request"
    bus.shutdown()
