"""The controller node: computes on every sensor sample and sends the PWM command.

A sample is complete when SENS_ACCEL and SENS_LOAD_TRAVEL with the same counter have arrived;
the controller then steps its core and sends DAMPER_CMD echoing that counter. WHEEL_LOAD_REQUEST
sets MiniMax's external request (0 = none; it lapses after 10 of its cycle times without a
frame). Its status page 1 reports the hop time (second sensor frame in -> command out) as its
lateness, page 2 the active strategy. This is the node a user points at a real interface:
`python -m controller --interface socketcan --channel can0`.

Receive check and reaction (real time): each sensor frame goes through its E2E check
(bench.contract.e2e); only OK frames form samples (REPEATED is no new data; CRC_ERROR and
WRONG_SEQUENCE are counted and dropped). Deadline: when either sensor frame has had no OK frame for
RX_TIMEOUT_CYCLES = 10 sensor cycles (20 ms), the controller flags it (NodeState DEGRADED,
Flags bit 1, page 5 E2EState TIMEOUT) and commands its safe setting, PwmDuty 0 % (hard), at
once and then every DAMPER_CMD cycle, so the ECU holds hard rather than timing out; the next
complete OK sample ends it (RUN; the core resumes from its state). WHEEL_LOAD_REQUEST has its
own check; its deadline only lapses the request.

Lockstep: a repeated sample (same counter, same values) is answered with the last command, not
computed again, so the plant's re-sends keep the run deterministic; there is no deadline.

XCP (controller/xcp_map.py): the node hosts a slave on XCP_CTRL_REQUEST/XCP_CTRL_RESPONSE. Its
event channel 0 is the control step: after a step has sent its DAMPER_CMD (and recorded its hop
time) the DAQ lists on the channel are sampled and sent, so measuring never delays a command.

--trace FILE writes every control step as CSV (full float precision): its step number (the
XCP measurement step_count), the sample's counter and values, the estimates and the duty.
"""

from __future__ import annotations

import argparse
import threading
import time
from dataclasses import replace
from typing import Any, TextIO

import can

from bench.contract import signals
from bench.contract.codec import FrameCodec
from bench.contract.dbc import BenchDatabase
from bench.contract.e2e import E2EChecker, E2EState, SampleIndex
from bench.contract.errors import ConfigError
from bench.contract.plausibility import PlausibilityCheck
from bench.contract.protocol import Page
from bench.contract.signals import NodeState, SensorSample
from bench.runtime.clock import MonotonicClock
from bench.runtime.node import MAX_DRAIN_FRAMES, NodeBase
from bench.runtime.xcp_node import SlaveSpec
from controller import xcp_map
from controller.core import PARAM_FIELDS, ControllerCore, ControllerParams

REQUEST_LAPSE_CYCLES = 10
TRACE_HEADER = (
    "step,counter,rx_ns,body_accel_mps2,wheel_accel_mps2,wheel_load_n,spring_travel_m,"
    "body_velocity_mps,relative_velocity_mps,wheel_velocity_mps,wheel_load_lead_n,"
    "wheel_load_request,duty_pct,active_law\n"
)
TRACE_FLUSH_S = 0.1
"""The trace is flushed this often while the node runs (and at exit), so a reader sees it."""


class ControllerNode(NodeBase):
    """ControllerCore behind the bus."""

    NAME = "CTRL"
    trace_header = TRACE_HEADER
    """The first line of --trace."""
    xcp_spec: SlaveSpec = xcp_map.SLAVE
    """The XCP slave the node hosts (its vehicle's memory map)."""

    def __init__(
        self,
        db: BenchDatabase,
        bus: can.BusABC,
        params: ControllerParams | None = None,
        lockstep: bool = False,
        trace: TextIO | None = None,
    ) -> None:
        super().__init__(db, bus, lockstep)
        self.clock = MonotonicClock()
        self._last_cmd: can.Message | None = None
        self.external_request = 0
        self._request_deadline_ns = 0
        self.samples = 0
        self.init_vehicle(params)
        self._cmd_period_ns = round(db.cycle_time_s(self.cmd.name) * 1e9)
        self._start_ns: int | None = None
        self._next_safe_ns = 0
        self.degraded = False
        """True while a sensor frame misses its deadline: safe commands (0 %, hard)."""
        self.degraded_entries = 0
        self.safe_commands = 0
        self.last_counter = 0
        self.duty_pct = 0.0
        """Duty of the last step (%), before the DBC quantization."""
        self.sample: Any = SensorSample(0.0, 0.0, 0.0, 0.0)
        """The sample of the last step."""
        self.last_hop_ns = 0
        self.trace = trace
        self._trace_flush_ns = 0
        if trace is not None:
            trace.write(self.trace_header)
        self.attach_xcp(self.xcp_spec)

    def init_vehicle(self, params: ControllerParams | None) -> None:
        """The quarter car's core, its sensor frames, command and wheel-load request."""
        db = self.db
        sample_period_s = db.cycle_time_s(signals.SENS_ACCEL)
        base = params or ControllerParams()
        self.core = ControllerCore(replace(base, sample_period_s=sample_period_s))
        self.strategy_id = db.strategy_ids[self.core.strategy]
        self.accel = FrameCodec(db, signals.SENS_ACCEL)
        self.load_travel = FrameCodec(db, signals.SENS_LOAD_TRAVEL)
        self.cmd = FrameCodec(db, signals.DAMPER_CMD)
        self.request_codec = FrameCodec(db, signals.WHEEL_LOAD_REQUEST)
        self._accel: tuple[int, float, float] | None = None
        self._load: tuple[int, float, float] | None = None
        self._last_sample: tuple[int, Any] | None = None
        self._request_lapse_ns = round(
            REQUEST_LAPSE_CYCLES * db.cycle_time_s(signals.WHEEL_LOAD_REQUEST) * 1e9
        )
        self._plausible = {
            codec.frame_id: (
                PlausibilityCheck(self.db, codec.name),
                SampleIndex(db.cycle_time_s(codec.name)),
            )
            for codec in (self.accel, self.load_travel)
        }
        self.handlers[self.accel.frame_id] = self._on_accel
        self.handlers[self.load_travel.frame_id] = self._on_load_travel
        self.handlers[self.request_codec.frame_id] = self._on_request
        self._sensor_checks: tuple[E2EChecker, ...] = (
            self.checkers[self.accel.frame_id],
            self.checkers[self.load_travel.frame_id],
        )
        self._request_check: E2EChecker | None = self.checkers[self.request_codec.frame_id]

    def apply_strategy(self, name: str) -> None:
        self.core.set_strategy(name)
        self.strategy_id = self.db.strategy_ids[name]

    def apply_param(self, name: str, value: float) -> None:
        self.core.set_param(name, value)

    def get_param(self, name: str) -> float:
        section, field_name = PARAM_FIELDS[name]
        return float(getattr(getattr(self.core.params, section), field_name))

    # -- receive --------------------------------------------------------------------------

    def on_frame(self, msg: can.Message, now_ns: int) -> None:
        """Handle one received frame (never raises)."""
        self.dispatch(msg, now_ns)

    def _usable(self, msg: can.Message, now_ns: int) -> bool:
        state = self.check_e2e(msg, now_ns)
        return state is E2EState.OK or (state is E2EState.REPEATED and self.lockstep)

    def _sensor_values(
        self, codec: FrameCodec, msg: can.Message, now_ns: int
    ) -> dict[str, float] | None:
        """The values of a usable sensor frame, else None: a bad layout is counted as a bad
        frame, implausible values (bench.contract.plausibility) in ``implausible``.

        The rate check runs on sample time (the alive counter's index times the period), not
        on receive time, so it judges a frame alike in real time, in lockstep and in SIL."""
        if not self._usable(msg, now_ns):
            return None
        values = codec.decode(msg)
        if values is None:
            self.count_bad()
            self.checkers[codec.frame_id].refuse()
            return None
        check, index = self._plausible[codec.frame_id]
        fed = index.feed(int(values["Counter"]), now_ns * 1e-9)
        sample_s = (index.index if fed is None else fed) * check.period_s
        if not check.check(values, sample_s):
            self.implausible += 1
            self.checkers[codec.frame_id].refuse()  # a dropped frame does not meet the deadline
            return None
        return values

    def _on_accel(self, msg: can.Message, now_ns: int) -> None:
        values = self._sensor_values(self.accel, msg, now_ns)
        if values is not None:
            self._accel = (int(values["Counter"]), values["BodyAccel"], values["WheelAccel"])
            self._pair(now_ns)

    def _on_load_travel(self, msg: can.Message, now_ns: int) -> None:
        values = self._sensor_values(self.load_travel, msg, now_ns)
        if values is not None:
            self._load = (int(values["Counter"]), values["WheelLoad"], values["SpringTravel"])
            self._pair(now_ns)

    def _on_request(self, msg: can.Message, now_ns: int) -> None:
        if self.check_e2e(msg, now_ns) is not E2EState.OK:
            return
        values = self.request_codec.decode(msg)
        if values is None or int(values["Request"]) not in (-1, 0, 1):
            self.count_bad()  # the 2-bit field also carries -2, which means nothing
            return
        self.external_request = int(values["Request"])
        self._request_deadline_ns = now_ns + self._request_lapse_ns

    def _pair(self, now_ns: int) -> None:
        accel, load = self._accel, self._load
        if accel is not None and load is not None and accel[0] == load[0]:
            self._accel = self._load = None
            self.sample_complete(
                accel[0], SensorSample(accel[1], accel[2], load[1], load[2]), now_ns
            )

    def sample_complete(self, counter: int, sample: Any, now_ns: int) -> None:
        """Every sensor frame of a sample arrived: RUN again after DEGRADED, and the step."""
        if self.degraded:
            self.degraded = False
            self.stale_input = False
            self.state = NodeState.RUN
        self.compute(counter, sample, now_ns)

    def check_deadline(self, now_ns: int) -> None:
        """Real time: DEGRADED and safe commands while a sensor frame misses its deadline."""
        if self._start_ns is None:
            self._start_ns = now_ns
        if self._request_check is not None:
            self._request_check.poll(now_ns)
        missing = False
        for check in self._sensor_checks:
            missing = check.poll(now_ns, self._start_ns) or missing
        if missing and not self.degraded:
            self.degraded = True
            self.degraded_entries += 1
            self.stale_input = True
            self.state = NodeState.DEGRADED
            self._next_safe_ns = now_ns
        if self.degraded and now_ns >= self._next_safe_ns:
            self.send_safe_command()
            self._next_safe_ns += self._cmd_period_ns
            if self._next_safe_ns <= now_ns:  # after a stall: realign, do not burst
                self._next_safe_ns = now_ns + self._cmd_period_ns

    def send_safe_command(self) -> None:
        """DAMPER_CMD with the safe setting: PwmDuty 0 % (0 A, hard)."""
        self.send(self.cmd.encode(self.safe_command()))
        self.safe_commands += 1

    def safe_command(self) -> dict[str, float]:
        """The signals of the safe command."""
        return {
            "EchoSensorCounter": self.last_counter,
            "PwmDuty": 0.0,
            "Strategy": self.strategy_id,
        }

    def time_to_deadline_ns(self, now_ns: int) -> int:
        """ns until check_deadline has something to do (a safe command or a deadline)."""
        if self.degraded:
            return max(0, self._next_safe_ns - now_ns)
        last = [c.last_ok_ns for c in self._sensor_checks]
        if None in last:
            ref = self._start_ns if self._start_ns is not None else now_ns
        else:
            ref = min(t for t in last if t is not None)
        return max(0, ref + self._sensor_checks[0].timeout_ns - now_ns)

    def compute(self, counter: int, sample: Any, rx_ns: int) -> None:
        """One controller step on a complete sample, and the command that answers it."""
        last = self._last_sample
        if self.lockstep and last is not None and last == (counter, sample) and self._last_cmd:
            self.send(self._last_cmd)
            return
        msg = self.cmd.encode(self.control(counter, sample, rx_ns))
        self.send(msg)
        self._last_cmd = msg
        self.last_counter = counter
        self._last_sample = (counter, sample)
        self.sample = sample
        self.samples += 1
        self.step_count += 1
        done_ns = self.clock.now_ns()
        hop_ns = done_ns - rx_ns
        self.last_hop_ns = hop_ns
        self.lateness.record(hop_ns)
        self.hop.record(hop_ns)
        # After the command: a DAQ list or the trace never delays it.
        if self.xcp_daq:
            self.xcp_event(xcp_map.EVENT_CONTROL_STEP, done_ns)
        if self.trace is not None:
            self.trace.write(self.trace_line(counter, sample, rx_ns))

    def control(self, counter: int, sample: SensorSample, rx_ns: int) -> dict[str, float]:
        """The core's step on a sample: the signals of the command that answers it."""
        if self.external_request and rx_ns > self._request_deadline_ns:
            self.external_request = 0
        duty = self.core.step(sample, None, self.external_request)
        self.duty_pct = duty
        return {"EchoSensorCounter": counter, "PwmDuty": duty, "Strategy": self.strategy_id}

    def trace_line(self, counter: int, sample: SensorSample, rx_ns: int) -> str:
        """The --trace line of the step just made."""
        core = self.core
        return (
            f"{self.step_count},{counter},{rx_ns},{sample.body_accel_mps2!r},"
            f"{sample.wheel_accel_mps2!r},{sample.wheel_load_n!r},"
            f"{sample.spring_travel_m!r},{core.body_velocity_mps!r},"
            f"{core.relative_velocity_mps!r},{core.wheel_velocity_mps!r},"
            f"{core.load_lead_n!r},{core.request!r},{self.duty_pct!r},{core.active_law_id}\n"
        )

    # -- loop -----------------------------------------------------------------------------

    def run(self, stop: threading.Event, duration_s: float | None) -> None:
        """Event-driven: wait for frames, with the status heartbeat on its own grid."""
        clock = self.clock
        end = None if duration_s is None else time.monotonic() + duration_s
        self.state = NodeState.WAIT_LOCKSTEP if self.lockstep else NodeState.RUN
        try:
            realtime = not self.lockstep
            while not stop.is_set() and (end is None or time.monotonic() < end):
                now_ns = clock.now_ns()
                if realtime:
                    self.check_deadline(now_ns)
                self.service_faults(now_ns)
                self.maybe_send_status(now_ns)
                wait_ns = min(50_000_000, self.time_to_status_ns(now_ns))
                if realtime:
                    wait_ns = min(wait_ns, self.time_to_deadline_ns(now_ns))
                held_ns = self.tx_faults.time_to_next_ns(now_ns)
                if held_ns is not None:
                    wait_ns = min(wait_ns, held_ns)
                msg = self.receive(wait_ns / 1e9)
                taken = 0
                while msg is not None:
                    self.dispatch(msg, clock.now_ns())
                    taken += 1
                    if taken == MAX_DRAIN_FRAMES:  # then the loop again, even in a flood
                        break
                    msg = self.receive(0.0)
                if self.trace is not None and now_ns >= self._trace_flush_ns:
                    self.trace.flush()
                    self._trace_flush_ns = now_ns + round(TRACE_FLUSH_S * 1e9)
        finally:
            self.state = NodeState.STOPPING
            self.send_status(page=Page.STATE)
            if self.trace is not None:
                self.trace.flush()


def build_parser() -> argparse.ArgumentParser:
    from bench.runtime.node_cli import node_parser

    p = node_parser("controller", "Semi-active suspension controller node (skyhook, MiniMax, ...).")
    p.add_argument("--strategy", default="skyhook", help="control strategy (skyhook)")
    p.add_argument("--trace", help="write every control step (estimates, duty) to this CSV file")
    return p


def main(argv: list[str] | None = None) -> int:
    from bench.runtime.node_cli import run_node

    parser = build_parser()

    def build(args: argparse.Namespace, db: BenchDatabase, bus: can.BusABC) -> ControllerNode:
        names: tuple[str, ...] = (args.strategy,)
        if db.vehicle == "full":
            from controller.full_car_node import corner_strategies

            names = corner_strategies(args.strategy, db)
        elif args.strategy not in db.strategy_ids:
            raise ConfigError(
                f"unknown strategy {args.strategy!r}; choose from {', '.join(db.strategy_ids)}"
            )
        trace = None
        if args.trace:
            try:
                trace = open(args.trace, "w", buffering=1 << 16)  # noqa: SIM115 - closed at exit
            except OSError as exc:
                raise ConfigError(f"cannot write trace {args.trace}: {exc.strerror}") from None
        if db.vehicle == "full":
            from controller.full_car_node import FullCarControllerNode

            return FullCarControllerNode(db, bus, names, lockstep=args.lockstep, trace=trace)
        return ControllerNode(
            db, bus, ControllerParams(strategy=args.strategy), lockstep=args.lockstep, trace=trace
        )

    return run_node(parser, argv, build, emulator=False)
