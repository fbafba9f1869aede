"""What every node process shares: the bus, the DBC codecs, the status heartbeat, the
bench-control frames (strategy and parameter changes, acknowledged in the status), the E2E
receive checks, the fault injection on the own transmit path, counters.

The status heartbeat (PLANT_STATUS, ECU_STATUS, CTRL_STATUS; BENCH_STATUS for `bench up`) is
multiplexed: one frame per cycle time (DBC: 100 ms), pages in turn:
  0 NodeState, Flags, StepCount, Overruns;
  1 LatenessMax, LatenessP99 (us, over the last status window), RxErrors;
  2 AckCounter, AckResult, Strategy, AckParamId (also sent at once after a bench-control frame);
  3 TurnaroundP50/P99/Max (ms; the plant's closed-loop turnaround, the others' hop time);
  5 E2E receive check of one received cyclic message (one page per message, in turn):
    E2EFrameId, E2EState, E2ECrcErrors, E2EWrongSequence, E2ERepeated, E2ETimeouts;
  6 fault injection: FaultAckCounter/Kind/FrameId of the last BENCH_FAULT applied (also sent at
    once after it), FaultActiveFrames, RxUnknown (frames of ids this node does not read);
  4 ParamId, ParamValue: only as the answer to a BENCH_CTRL GET_PARAM.
NodeState and Flags are in every page: Flags bit 0 lockstep, bit 1 an input missed its
deadline, bit 2 a fault is injected on the own transmit path, bit 3 an input frame failed E2E
since the last status frame.

Receiving never raises: every frame goes through `NodeBase.dispatch`, which counts it
(``rx_frames``), error frames (``rx_error_frames``), ids nobody here reads (``rx_unknown``) and
every bad frame (``rx_bad``, never reset; ``rx_errors``, page 1, reset by RESET_STATS).

Parameter changes, from BENCH_CTRL or from XCP, go through `NodeBase.change_param`: the range
of bench.contract.params (as IEEE singles), then the node's apply_param (the core's own rules);
each is logged ("parameter X set to Y by SOURCE") and counted by source in the exit report.

XCP (`NodeBase.attach_xcp`, bench.runtime.xcp_node): request frames on the node's request id
are answered in `dispatch`, i.e. between two ticks on the node's own thread, so a calibration
write takes effect at a tick boundary; responses and DAQ go out through `send` (so injected
faults apply to them too). The node calls `xcp_event` at the point of its tick an event
channel stands for; while no DAQ list runs that costs one test of ``xcp_daq``.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

import can

from bench.contract import signals
from bench.contract.codec import FrameCodec
from bench.contract.dbc import BenchDatabase
from bench.contract.e2e import E2EChecker, E2EState
from bench.contract.errors import ConfigError
from bench.contract.faults import FaultKind
from bench.contract.params import param_spec
from bench.contract.protocol import CYCLIC_PAGES, Ack, Command, Flag, Page, param_owner
from bench.contract.signals import NodeState
from bench.runtime.clock import FixedRateLoop, LatenessStats, MonotonicClock
from bench.runtime.receive import Receiver
from bench.runtime.tx_faults import TxFaults
from bench.runtime.xcp_can import XcpCanConfig, XcpOnCan
from bench.runtime.xcp_node import SlaveSpec, build_slave

LOG = logging.getLogger(__name__)

MAX_CATCH_UP_TICKS = 20
"""catch_up policy of the fixed-rate nodes: up to 20 missed ticks (20 ms at 1 kHz) run back to
back; a longer stall, or a machine too slow for the rate (a software-emulated VM), drops the
rest and the loop's time stretches."""

MAX_DRAIN_FRAMES = 256
"""Frames a node dispatches at most in one go before it serves its loop again (deadlines,
heartbeat, duration, stop). The bench's own traffic is about 5 frames per 1 ms tick; without a
bound, frames arriving faster than a loaded node dispatches them kept it in its receive loop
for good (an external controller ran 12 minutes past its --duration and ignored SIGTERM)."""

RX_TIMEOUT_CYCLES = 10
"""Receive deadline of a cyclic input in its DBC cycle times (20 ms at 2 ms), unless a node
says otherwise (the ECU uses its command timeout)."""
_BAD_STATES = (E2EState.CRC_ERROR, E2EState.WRONG_SEQUENCE)
BENCH_CTRL_SOURCE = "BENCH_CTRL"
"""How a parameter change by a BENCH_CTRL frame (bench set, params load) is named."""


class NodeBase:
    """Status heartbeat, bench-control handling and counters of one node on one bus."""

    NAME = "NODE"

    def __init__(self, db: BenchDatabase, bus: can.BusABC, lockstep: bool = False) -> None:
        self.db = db
        self.bus = bus
        self.lockstep = lockstep
        self.state = NodeState.INIT
        self.step_count = 0
        self.rx_errors = 0
        self.tx_errors = 0
        self.lateness = LatenessStats()
        self.hop = LatenessStats()
        """Per-node hop or turnaround time in ns (page 3)."""
        self.overruns = 0
        self.ack_counter = 0
        self.ack_result = Ack.NONE
        self.ack_param_id = 0
        self.strategy_id = 0
        self.stale_input = False
        self._status = FrameCodec(db, signals.STATUS_MESSAGE_OF_NODE[self.NAME])
        self._status_period_ns = round(
            db.cycle_time_s(signals.STATUS_MESSAGE_OF_NODE[self.NAME]) * 1e9
        )
        self._next_status_ns: int | None = None
        self._page = 0
        self._bench_ctrl = FrameCodec(db, signals.BENCH_CTRL)
        self._param_names = {v: k for k, v in db.param_ids.items()}
        self._strategy_names = {v: k for k, v in db.strategy_ids.items()}
        self._query_id = 0
        self._query_value = 0.0
        self.rx_frames = 0
        self.rx_unknown = 0
        self.rx_error_frames = 0
        self.rx_bad = 0
        """Every bad frame since start (never reset): E2E failures, bad control frames."""
        self.implausible = 0
        """Frames that passed E2E but failed the plausibility check of their values (dropped)."""
        self.receiver = Receiver(bus, self.NAME, on_bad=self.count_bad)
        """Every read of the bus goes through it: what the interface cannot deliver is counted."""
        self._e2e_error_window = False
        own = {m.frame_id for m in db.db.messages if self.NAME in (m.senders or [])}
        self.own_frame_ids = own
        self.tx_faults = TxFaults(db, own, seed=sum(map(ord, self.NAME)))
        self.fault_ack = (0, 0, 0)
        """(Counter, FaultKind, FaultFrameId) of the last BENCH_FAULT applied (page 6)."""
        self.checkers: dict[int, E2EChecker] = {}
        for name in db.received_cyclic(self.NAME):
            codec = FrameCodec(db, name)
            self.checkers[codec.frame_id] = E2EChecker(
                name,
                codec.frame_id,
                codec.data_id,
                codec.dlc,
                round(RX_TIMEOUT_CYCLES * db.cycle_time_s(name) * 1e9),
            )
        self._e2e_pages = list(self.checkers.values())
        self._page_order = [*CYCLIC_PAGES, *([Page.E2E] * len(self._e2e_pages)), Page.FAULT]
        self._e2e_page = 0
        self._bench_fault = FrameCodec(db, signals.BENCH_FAULT)
        self.handlers: dict[int, Callable[[can.Message, int], object]] = {
            self._bench_ctrl.frame_id: self._on_bench_ctrl,
            self._bench_fault.frame_id: self._on_bench_fault,
        }
        """Frame id -> receive handler; nodes add theirs. Every other id counts as unknown."""
        self.param_changes: dict[str, int] = {}
        """Parameter changes applied, by source (BENCH_CTRL, XCP)."""
        self.xcp: XcpOnCan | None = None
        """The node's XCP slave on CAN (attach_xcp), or None."""
        self.xcp_daq = False
        """True while a DAQ list runs (updated after every XCP request)."""

    # -- sending --------------------------------------------------------------------------

    def send(self, msg: can.Message) -> None:
        """Send a frame through the injected faults of its id; a failed send is counted
        (tx_errors), never raised."""
        if self.tx_faults.frames:
            for out in self.tx_faults.apply(msg):
                self._send_raw(out)
            return
        self._send_raw(msg)

    def _send_raw(self, msg: can.Message) -> None:
        try:
            self.bus.send(msg)
        except can.CanError:
            self.tx_errors += 1

    def drain(self, now_ns: int) -> None:
        """Take the frames waiting on the bus and dispatch them (fixed-rate nodes, at the start
        of each tick): all of them, up to MAX_DRAIN_FRAMES; the rest wait for the next tick, so
        a flood faster than the node can dispatch delays its frames but never stops its loop
        (its deadlines, heartbeat, duration and stop request)."""
        recv = self.receiver.recv
        dispatch = self.dispatch
        for _ in range(MAX_DRAIN_FRAMES):
            msg = recv(0.0)
            if msg is None:
                return
            dispatch(msg, now_ns)

    def receive(self, timeout_s: float) -> can.Message | None:
        """The next frame within timeout_s, bad reads skipped and counted (rx_bad, page 1)."""
        return self.receiver.recv(timeout_s)

    def check_deadline(self, now_ns: int) -> None:
        """Apply the receive deadlines at now_ns (fixed-rate nodes)."""
        raise NotImplementedError

    def make_fixed_rate_loop(
        self, period_s: float, overrun: str, spin_ns: int, name: str
    ) -> FixedRateLoop:
        """The clock and loop of a fixed-rate node; its lateness feeds the status pages."""
        self.clock = MonotonicClock(spin_ns=spin_ns)
        loop = FixedRateLoop(
            round(period_s * 1e9),
            self.clock,
            overrun,  # type: ignore[arg-type]
            name=name,
            max_catch_up_ticks=MAX_CATCH_UP_TICKS,
        )
        self.lateness = loop.stats
        return loop

    def run_stepped(
        self,
        stop: threading.Event,
        duration_s: float | None,
        step_s: float,
        loop: FixedRateLoop,
        tick: Callable[[int], None],
        run_lockstep: Callable[[threading.Event, int | None], None],
    ) -> None:
        """The run of a fixed-rate node: lockstep (run_lockstep) or real time (tick on the
        loop) until stopped or duration_s of steps of step_s; then STOPPING and a last status
        page."""
        max_steps = None if duration_s is None else round(duration_s / step_s)
        try:
            if self.lockstep:
                run_lockstep(stop, max_steps)
            else:
                self.run_fixed_rate(loop, stop, max_steps, tick)
        finally:
            self.state = NodeState.STOPPING
            self.send_status(page=Page.STATE)

    def run_fixed_rate(
        self,
        loop: FixedRateLoop,
        stop: threading.Event,
        max_steps: int | None,
        tick: Callable[[int], None],
    ) -> None:
        """The real-time loop of a fixed-rate node (plant, ECU): per tick drain the bus, check
        the receive deadlines, run tick(now_ns), then the injected faults and the status."""
        while max_steps is None or self.step_count < max_steps:
            info = loop.wait_next(stop)
            if info is None:
                return
            now_ns = info.actual_ns
            self.drain(now_ns)
            self.check_deadline(now_ns)
            tick(now_ns)
            self.overruns = loop.overruns
            self.service_faults(now_ns)
            self.maybe_send_status(now_ns)

    def service_faults(self, now_ns: int | None = None) -> None:
        """Send the frames held by a delay or jitter fault whose time has come."""
        if self.tx_faults.held:
            for out in self.tx_faults.due(now_ns):
                self._send_raw(out)

    # -- XCP ------------------------------------------------------------------------------

    def attach_xcp(self, spec: SlaveSpec) -> XcpOnCan:
        """Host an XCP slave: the memory map of ``spec`` bound to this node, on the request
        and response ids of the node's DBC messages."""
        xcp = XcpOnCan(build_slave(self.db, spec, self), XcpCanConfig.from_dbc(self.db, self.NAME))
        self.xcp = xcp
        self.handlers[xcp.config.request_id] = self._on_xcp_request
        return xcp

    def _on_xcp_request(self, msg: can.Message, _now_ns: int) -> None:
        xcp = self.xcp
        if xcp is None:
            return
        if not xcp.is_request(msg):  # a remote or error frame on the request id
            self.count_bad()
            return
        response = xcp.on_request(msg)
        self.xcp_daq = xcp.slave.daq_running
        if response is not None:
            self.send(response)

    def xcp_event(self, channel: int, now_ns: int) -> None:
        """One occurrence of an XCP event channel: the DAQ frames of the lists running on it,
        sent now. Callers test ``xcp_daq`` first (the whole cost while nothing is measured)."""
        xcp = self.xcp
        if xcp is None:
            return
        send = self.send
        for frame in xcp.event(channel, now_ns):
            send(frame)

    # -- receiving ------------------------------------------------------------------------

    def dispatch(self, msg: can.Message, now_ns: int) -> object:
        """Route one received frame to its handler (never raises); returns what it returns."""
        self.rx_frames += 1
        if msg.is_error_frame:
            self.rx_error_frames += 1
            self.count_bad()
            return None
        handler = self.handlers.get(msg.arbitration_id)
        if handler is None or msg.is_extended_id:
            self.rx_unknown += 1
            return None
        return handler(msg, now_ns)

    def count_bad(self) -> None:
        """Count one bad received frame (page 1 RxErrors, Flags bit 3, rx_bad)."""
        self.rx_errors += 1
        self.rx_bad += 1
        self._e2e_error_window = True

    def check_e2e(self, msg: can.Message, now_ns: int) -> E2EState:
        """E2E check of a received cyclic frame by its message's checker; bad ones counted."""
        state = self.checkers[msg.arbitration_id].check(
            msg.data, now_ns, dlc=msg.dlc, is_remote=msg.is_remote_frame
        )
        if state in _BAD_STATES:
            self.count_bad()
        return state

    def _on_bench_ctrl(self, msg: can.Message, _now_ns: int) -> None:
        self.handle_bench_ctrl(msg)

    def _on_bench_fault(self, msg: can.Message, _now_ns: int) -> None:
        self.handle_bench_fault(msg)

    def handle_bench_fault(self, msg: can.Message) -> None:
        """Apply a BENCH_FAULT to the own transmit path when it names an own frame; markers
        (kill, pause, flood) and other nodes' frames are ignored; a bad frame is counted."""
        values = self._bench_fault.decode(msg)
        if values is None or not self._bench_fault.crc_ok(msg):
            self.count_bad()
            return
        kind = int(values["FaultKind"])
        if kind > FaultKind.SUBSTITUTE:
            return
        frame_id = int(values["FaultFrameId"])
        if self.tx_faults.set_fault(
            kind, frame_id, int(values["FaultSignal"]), float(values["FaultAmount"])
        ):
            self.fault_ack = (int(values["Counter"]), kind, frame_id)
            self.send_status(page=Page.FAULT)
            LOG.info(
                "%s: fault %s on 0x%03X (signal %d, amount %g)",
                self.NAME,
                FaultKind(kind).name,
                frame_id,
                int(values["FaultSignal"]),
                float(values["FaultAmount"]),
            )

    def status_values(self, page: int) -> dict[str, float]:
        """Signals of one status page."""
        flags = (
            (Flag.LOCKSTEP if self.lockstep else 0)
            | (Flag.STALE_INPUT if self.stale_input else 0)
            | (Flag.FAULT_INJECTED if self.tx_faults.frames else 0)
            | (Flag.E2E_ERROR if self._e2e_error_window else 0)
        )
        values: dict[str, float] = {"Page": page, "NodeState": int(self.state), "Flags": flags}
        if page == Page.STATE:
            values.update(
                StepCount=self.step_count % (1 << 24), Overruns=min(self.overruns, (1 << 16) - 1)
            )
        elif page == Page.TIMING:
            values.update(
                LatenessMax=self.lateness.take_interval_max_ns() / 1e3,
                LatenessP99=self.lateness.percentile_ns(99.0) / 1e3,
                RxErrors=min(self.rx_errors, 255),
            )
        elif page == Page.ACK:
            values.update(
                AckCounter=self.ack_counter,
                AckResult=self.ack_result,
                Strategy=self.strategy_id,
                AckParamId=self.ack_param_id,
            )
        elif page == Page.PARAM:
            values.update(ParamId=self._query_id, ParamValue=self._query_value)
        elif page == Page.E2E:
            if not self._e2e_pages:
                values.update(E2EFrameId=0, E2EState=0)
                return values
            c = self._e2e_pages[self._e2e_page % len(self._e2e_pages)]
            self._e2e_page += 1
            values.update(
                E2EFrameId=c.frame_id,
                E2EState=int(c.state),
                E2ECrcErrors=(c.crc_errors + c.length_errors) % 256,
                E2EWrongSequence=c.wrong_sequence % 256,
                E2ERepeated=c.repeated % 64,
                E2ETimeouts=c.timeouts % 16,
            )
        elif page == Page.FAULT:
            counter, kind, frame_id = self.fault_ack
            values.update(
                FaultAckCounter=counter,
                FaultAckKind=kind,
                FaultAckFrameId=frame_id,
                FaultActiveFrames=min(len(self.tx_faults.frames), 31),
                RxUnknown=self.rx_unknown % 65536,
            )
        else:
            hop = self.hop
            values.update(
                TurnaroundP50=hop.percentile_ns(50.0) / 1e6,
                TurnaroundP99=hop.percentile_ns(99.0) / 1e6,
                TurnaroundMax=hop.max_ns / 1e6,
            )
        return values

    def send_status(self, page: int | None = None) -> None:
        """Send one status page (the next in turn when page is None)."""
        if page is None:
            page = self._page_order[self._page % len(self._page_order)]
            self._page = (self._page + 1) % len(self._page_order)
        self.send(self._status.encode(self.status_values(page)))
        self._e2e_error_window = False

    def maybe_send_status(self, now_ns: int) -> None:
        """Send the next status page when its cycle time has come (absolute grid)."""
        if self._next_status_ns is None:
            self._next_status_ns = now_ns
        if now_ns >= self._next_status_ns:
            self.send_status()
            self._next_status_ns += self._status_period_ns
            if self._next_status_ns <= now_ns:  # after a stall: realign, do not burst
                self._next_status_ns = now_ns + self._status_period_ns

    def time_to_status_ns(self, now_ns: int) -> int:
        """ns until the next status frame is due (0 when due)."""
        if self._next_status_ns is None:
            return 0
        return max(0, self._next_status_ns - now_ns)

    # -- bench control --------------------------------------------------------------------

    def handle_bench_ctrl(self, msg: can.Message) -> None:
        """Apply a BENCH_CTRL frame addressed to this node and acknowledge it in page 2."""
        values = self._bench_ctrl.decode(msg)
        if values is None or not self._bench_ctrl.crc_ok(msg):
            self.count_bad()
            return
        command = int(values["Command"])
        counter = int(values["Counter"])
        if command == Command.RESET_STATS:
            self.reset_stats()
            self._ack(counter, Ack.OK, 0)
            return
        if command == Command.SET_STRATEGY:
            if self.NAME != "CTRL":
                return
            name = self._strategy_names.get(int(values["Strategy"]))
            result = Ack.BAD_VALUE
            if name is not None:
                try:
                    self.apply_strategy(name)
                    result = Ack.OK
                except ConfigError as exc:
                    LOG.warning("%s: strategy %s refused: %s", self.NAME, name, exc)
            self._ack(counter, result, 0)
        elif command == Command.SET_PARAM:
            param_id = int(values["ParamId"])
            name = self._param_names.get(param_id)
            if name is None:
                if self.NAME == "CTRL":  # someone must answer an unknown id
                    self._ack(counter, Ack.UNKNOWN_PARAM, param_id)
                return
            if param_owner(name) != self.NAME:
                return
            try:
                self.change_param(name, float(values["ParamValue"]), BENCH_CTRL_SOURCE)
                result = Ack.OK
            except ConfigError as exc:
                LOG.warning("%s: parameter %s refused: %s", self.NAME, name, exc)
                result = Ack.BAD_VALUE
            self._ack(counter, result, param_id)
        elif command == Command.GET_PARAM:
            param_id = int(values["QueryParamId"])
            name = self._param_names.get(param_id)
            if name is None or param_owner(name) != self.NAME:
                return
            try:
                value = float(self.get_param(name))
            except ConfigError:
                value = float("nan")  # this node's model has no such parameter now
            self._query_id, self._query_value = param_id, value
            self.send_status(page=Page.PARAM)
        else:
            self.count_bad()

    def _ack(self, counter: int, result: Ack, param_id: int) -> None:
        self.ack_counter, self.ack_result, self.ack_param_id = counter, result, param_id
        self.send_status(page=Page.ACK)

    def change_param(self, name: str, value: float, source: str) -> float:
        """Apply a runtime parameter from ``source`` (BENCH_CTRL, XCP): the table's range
        first, the value taken as an IEEE single as it travelled (the check the tools make
        before sending), then the owning core's own rules in apply_param. Logged and counted;
        ConfigError (nothing changed) for a bad value. Returns the value applied."""
        value = param_spec(name).check(value, float32=True)
        self.apply_param(name, value)
        self.param_changes[source] = self.param_changes.get(source, 0) + 1
        LOG.info("%s: parameter %s set to %g by %s", self.NAME, name, value, source)
        return value

    def apply_strategy(self, name: str) -> None:
        """Change the control strategy (controller only)."""
        raise ConfigError(f"{self.NAME} has no strategy")

    def apply_param(self, name: str, value: float) -> None:
        """Apply a runtime parameter this node owns; ConfigError for a bad value."""
        raise ConfigError(f"{self.NAME} has no parameter {name}")

    def get_param(self, name: str) -> float:
        """The present value of a runtime parameter this node owns."""
        raise ConfigError(f"{self.NAME} has no parameter {name}")

    def reset_stats(self) -> None:
        """RESET_STATS: clear lateness, hop and error counters."""
        self.lateness.reset()
        self.hop.reset()
        self.overruns = 0
        self.rx_errors = 0

    def close(self) -> None:
        """Release what the node holds besides the bus (run_node calls it at exit)."""

    def totals(self) -> dict[str, object]:
        """Every counter in full at exit (the status fields wrap or saturate): what `bench up`
        shows in its summary (node_cli --exit-report)."""
        snapshot = self.lateness.snapshot()
        return {
            "node": self.NAME,
            "state": self.state.name,
            "steps": self.step_count,
            "overruns": self.overruns,
            "lateness_max_us": snapshot["max_ns"] / 1e3,
            "lateness_p99_us": snapshot["p99_ns"] / 1e3,
            "turnaround_p50_ms": self.hop.percentile_ns(50.0) / 1e6,
            "turnaround_p99_ms": self.hop.percentile_ns(99.0) / 1e6,
            "rx_frames": self.rx_frames,
            "rx_errors": self.rx_bad,
            "rx_undecodable": self.receiver.bad,
            "rx_unknown": self.rx_unknown,
            "rx_implausible": self.implausible,
            "tx_errors": self.tx_errors,
            "e2e": {c.name: c.counts() for c in self.checkers.values()},
            "injected": {
                "dropped": self.tx_faults.dropped,
                "corrupted": self.tx_faults.corrupted,
                "delayed": self.tx_faults.delayed,
            },
            "param_changes": dict(self.param_changes),
            "xcp": None if self.xcp is None else self.xcp.totals(),
        }

    def summary(self) -> str:
        """One line at exit (with the E2E counters of every received cyclic message)."""
        e2e = "; ".join(
            f"{c.name} ok {c.ok} lost {c.lost} repeated {c.repeated} wrong-seq "
            f"{c.wrong_sequence} crc {c.crc_errors} length {c.length_errors} "
            f"timeouts {c.timeouts}"
            for c in self.checkers.values()
        )
        changes = ", ".join(f"{n} by {s}" for s, n in sorted(self.param_changes.items()))
        return (
            f"{self.NAME}: {self.step_count} steps, {self.overruns} overruns, "
            f"lateness {self.lateness.summary()}, rx errors {self.rx_errors}, "
            f"tx errors {self.tx_errors}, rx unknown {self.rx_unknown}, implausible "
            f"{self.implausible}"
            + (f", injected: dropped {self.tx_faults.dropped} corrupted "
               f"{self.tx_faults.corrupted} delayed {self.tx_faults.delayed}"
               if self.tx_faults.dropped or self.tx_faults.corrupted or self.tx_faults.delayed
               else "")
            + (f"; E2E {e2e}" if e2e else "")
            + (f"; parameters changed {changes}" if changes else "")
            + (f"; XCP {self.xcp.describe()}" if self.xcp is not None and self.xcp.frames_in
               else "")
        )  # fmt: skip
