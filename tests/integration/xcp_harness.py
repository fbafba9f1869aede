"""A stand-in node hosting the XCP slave on a real python-can bus, for tests with pyxcp as the
master (until the slave lives in the controller and ECU nodes).

The harness runs the loop a node runs: between ticks it serves the XCP request frames that
arrived (so calibration writes are applied at a tick boundary, on the loop's thread); at each
tick it advances its variables, samples event channel 0 and sends the DAQ frames. Ticks run
only when the test asks for them (:meth:`XcpHarness.run_ticks`), at a fixed period, and every
tick is recorded (time, values) so a test can compare the master's samples with the node's own
values one by one.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from dataclasses import dataclass, field

import can

from bench.contract.dbc import load_database
from bench.contract.params import PARAMS
from bench.runtime.bus import BusConfig, open_bus
from bench.runtime.xcp_can import XcpCanConfig, XcpOnCan
from bench.runtime.xcp_memory import (
    MEASUREMENT_BASE,
    Calibration,
    DataType,
    Measurement,
    MemoryMap,
    param_address,
)
from bench.runtime.xcp_slave import EventChannel, SlaveConfig, XcpSlave

GROUP = "239.192.77.1"
REQUEST_ID = 0x7E0
RESPONSE_ID = 0x7E1
TICK_PERIOD_S = 0.002
SIGNALS = 10
CALIBRATED = ("skyhook.deadband_mps", "minimax.lead_s", "hybrid.alpha")
STATE_NAMES = {0: "HARD", 1: "SOFT", 2: "TRANSITION", 3: "FAILSAFE"}


def signal_address(i: int) -> int:
    return MEASUREMENT_BASE + 4 * i


STATE_ADDRESS = MEASUREMENT_BASE + 4 * SIGNALS
TICK_ADDRESS = MEASUREMENT_BASE + 4 * SIGNALS + 4
GAIN_ECHO_ADDRESS = MEASUREMENT_BASE + 4 * SIGNALS + 8


@dataclass
class Sample:
    tick: int
    t_ns: int
    values: tuple[float, ...]
    state: int


@dataclass
class Applied:
    tick: int
    name: str
    value: float


@dataclass
class HarnessState:
    params: dict[str, float] = field(
        default_factory=lambda: {name: PARAMS[name].default for name in CALIBRATED}
    )
    tick: int = 0
    signals: list[float] = field(default_factory=lambda: [0.0] * SIGNALS)
    state: int = 0
    applied: list[Applied] = field(default_factory=list)
    trace: list[Sample] = field(default_factory=list)


def signal_value(i: int, tick: int, gain: float) -> float:
    """A different deterministic waveform per signal (values change every tick)."""
    return gain * math.sin(0.01 * (i + 1) * tick) + 0.25 * i


class XcpHarness(threading.Thread):
    """The slave on udp_multicast (hop limit 0, a test-private port), in its own thread."""

    def __init__(self, port: int, *, fd: bool = False) -> None:
        super().__init__(name="xcp-harness", daemon=True)
        self.port = port
        self.fd = fd
        self.s = HarnessState()
        db = load_database()
        objects: list[Calibration | Measurement] = []
        for name in CALIBRATED:
            objects.append(
                Calibration.from_param(
                    PARAMS[name],
                    param_address(db.param_ids[name]),
                    read=lambda n=name: self.s.params[n],
                    write=lambda v, n=name: self._apply(n, v),
                )
            )
        for i in range(SIGNALS):
            objects.append(
                Measurement(
                    f"sig{i}",
                    signal_address(i),
                    DataType.FLOAT32,
                    read=lambda i=i: self.s.signals[i],
                    description=f"test signal {i}",
                    unit="m/s",
                )
            )
        objects.append(
            Measurement(
                "damper_state",
                STATE_ADDRESS,
                DataType.UINT8,
                read=lambda: self.s.state,
                description="damper state",
                states=STATE_NAMES,
            )
        )
        objects.append(Measurement("tick", TICK_ADDRESS, DataType.UINT32, read=lambda: self.s.tick))
        objects.append(
            Measurement(
                "deadband_in_use",
                GAIN_ECHO_ADDRESS,
                DataType.FLOAT32,
                read=lambda: self.s.params["skyhook.deadband_mps"],
                description="the dead band the loop used at its last tick",
                unit="m/s",
            )
        )
        self.memory = MemoryMap("HARNESS", objects)
        self.slave = XcpSlave(
            self.memory,
            [
                EventChannel(0, "tick 2 ms", cycle_ns=2_000_000, short_name="tick"),
                EventChannel(1, "sporadic", cycle_ns=0),
            ],
            a2l_name="suspension_harness",
            text="suspension-hil-bench XCP test harness",
            config=SlaveConfig.can(fd=fd),
        )
        self.xcp = XcpOnCan(self.slave, XcpCanConfig(REQUEST_ID, RESPONSE_ID, fd=fd))
        self.bus: can.BusABC = open_bus(
            BusConfig("udp_multicast", GROUP, {"port": port, "hop_limit": 0, "fd": True})
        )
        self._halt = threading.Event()
        self._jobs: queue.Queue[tuple[int, threading.Event]] = queue.Queue()
        self._ready = threading.Event()
        self.frames_sent = 0
        self.errors: list[BaseException] = []
        self._t0_ns = time.monotonic_ns()

    def _apply(self, name: str, value: float) -> None:
        self.s.params[name] = value
        self.s.applied.append(Applied(self.s.tick, name, value))

    # -- the loop ---------------------------------------------------------------------------

    def run(self) -> None:
        try:
            self._ready.set()
            while not self._halt.is_set():
                try:
                    count, done = self._jobs.get_nowait()
                except queue.Empty:
                    self._serve(0.01)
                    continue
                self._ticks(count)
                done.set()
        except BaseException as exc:  # surfaces in the test
            self.errors.append(exc)
            raise

    def _serve(self, timeout_s: float) -> None:
        """Answer the XCP requests that arrive within timeout_s (between ticks)."""
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            msg = self.bus.recv(max(0.0, left))
            if msg is not None and self.xcp.is_request(msg):
                response = self.xcp.on_request(msg)
                if response is not None:
                    self.bus.send(response)
            if left <= 0:
                return

    def _ticks(self, count: int) -> None:
        next_t = time.monotonic()
        for _ in range(count):
            self._serve(max(0.0, next_t - time.monotonic()))
            s = self.s
            s.tick += 1
            gain = 1.0 + s.params["hybrid.alpha"]
            s.signals = [signal_value(i, s.tick, gain) for i in range(SIGNALS)]
            s.state = s.tick % 4
            t_ns = time.monotonic_ns() - self._t0_ns
            for frame in self.xcp.event(0, t_ns):
                self.bus.send(frame)
                self.frames_sent += 1
            s.trace.append(Sample(s.tick, t_ns, tuple(s.signals), s.state))
            next_t += TICK_PERIOD_S

    # -- control from the test --------------------------------------------------------------

    def start_and_wait(self) -> XcpHarness:
        self.start()
        self._ready.wait(5.0)
        return self

    def run_ticks(self, count: int, timeout_s: float = 30.0) -> None:
        done = threading.Event()
        self._jobs.put((count, done))
        if not done.wait(timeout_s):
            raise TimeoutError(f"harness did not run {count} ticks in {timeout_s} s")

    def close(self) -> None:
        self._halt.set()
        self.join(5.0)
        self.bus.shutdown()
