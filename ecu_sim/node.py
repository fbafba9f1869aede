"""The ECU node: the damper drive unit on the bus.

Real time: the driver runs at its own fixed tick (1 ms); each tick takes the newest DAMPER_CMD
received since the last one, steps the driver, and every DAMPER_STATE cycle time publishes
current, state, fault bits and the counters it answers.

Receive check and reaction: every DAMPER_CMD goes through its E2E check (bench.contract.e2e). An OK
frame is a command; a REPEATED one is no new data (a tick without command); CRC_ERROR (also a wrong
length) and WRONG_SEQUENCE are invalid commands (FaultCmdInvalid; they restart the recovery
count). Commands that stop, stay invalid or out of range put the driver into fail-safe (0 A
target, hard; NodeState FAILSAFE, FaultCmdTimeout) on the cmd_timeout_ticks-th tick without a
good command: 20 ticks = 10 DAMPER_CMD cycles with the defaults, i.e. at the latest on the 11th
DAMPER_STATE after the last good command. It leaves fail-safe on the 5th good command in a row
(recover_good_cmds). The page 5 E2EState shows TIMEOUT after the same command timeout.

Lockstep: each new DAMPER_CMD runs the driver's first tick of the period with it, publishes the
DAMPER_STATE at once, then runs the remaining ticks of the period without a command (the
schedule of bench.sim.loop). A repeated command (same counters) only re-sends the last state;
one REPEATED by its counter but with another echo is a new command (a foreign frame that passed
E2E took the counter first: the ECU stepped once with it, and now answers the controller).

XCP (ecu_sim/xcp_map.py): the node hosts a slave on XCP_ECU_REQUEST/XCP_ECU_RESPONSE, answered
between ticks; its event channel 0 is each DAMPER_STATE publication (not a lockstep re-send),
sampled right after the frame went out.
"""

from __future__ import annotations

import argparse
import threading
from typing import Any

import can

from bench.contract import signals
from bench.contract.codec import FrameCodec
from bench.contract.dbc import BenchDatabase
from bench.contract.e2e import E2EState
from bench.contract.schedule import steps_per_period
from bench.contract.signals import EcuFault, NodeState
from bench.runtime.node import NodeBase
from bench.runtime.xcp_node import SlaveSpec
from ecu_sim import xcp_map
from ecu_sim.driver import EcuDriver, EcuParams

FAULT_SIGNALS = {
    EcuFault.CMD_TIMEOUT: "FaultCmdTimeout",
    EcuFault.CMD_INVALID: "FaultCmdInvalid",
    EcuFault.DUTY_RANGE: "FaultDutyRange",
    EcuFault.CURRENT_DEVIATION: "FaultCurrentDeviation",
}


class EcuNode(NodeBase):
    """EcuDriver behind the bus."""

    NAME = "ECU"
    invalid_duty: Any = float("nan")
    """What the driver gets for a command that failed its E2E check."""
    duty_signal = "PwmDuty"
    """The signal duty_pct shows."""
    xcp_spec: SlaveSpec = xcp_map.SLAVE
    """The XCP slave the node hosts (its vehicle's memory map)."""

    def __init__(
        self,
        db: BenchDatabase,
        bus: can.BusABC,
        params: EcuParams | None = None,
        lockstep: bool = False,
        overrun: str = "skip",
        spin_ns: int = 0,
    ) -> None:
        super().__init__(db, bus, lockstep)
        self.init_vehicle(params or EcuParams())
        tick_s = self.driver.params.tick_s
        state_period_s = db.cycle_time_s(self.state_message)
        self.div = steps_per_period(state_period_s, tick_s, "DAMPER_STATE period")
        self.loop = self.make_fixed_rate_loop(tick_s, overrun, spin_ns, "ecu")
        self._pending: tuple[Any, bool] | None = None
        self._pending_rx_ns = 0
        self.echo_cmd = 0
        self.echo_sensor = 0
        self._last_key: tuple[int, int] | None = None
        self.handlers[self.cmd_codec.frame_id] = self.on_command
        self._cmd_check = self.checkers[self.cmd_codec.frame_id]
        self._cmd_check.timeout_ns = round(self.driver.params.cmd_timeout_s * 1e9)
        self._start_ns: int | None = None
        self.duty_pct = 0.0
        """PwmDuty of the last DAMPER_CMD that passed its E2E check (%)."""
        self.attach_xcp(self.xcp_spec)

    # -- the vehicle (the full car's node overrides these) ----------------------------------

    def init_vehicle(self, params: EcuParams) -> None:
        """The one-channel driver, DAMPER_CMD in and DAMPER_STATE out."""
        self.driver: Any = EcuDriver(params)
        self.cmd_codec = FrameCodec(self.db, signals.DAMPER_CMD)
        self.state_codec = FrameCodec(self.db, signals.DAMPER_STATE)
        self.state_message = signals.DAMPER_STATE
        """The message whose cycle time is the state's period."""

    def command_duty(self, values: dict[str, float]) -> Any:
        """The duty (%) a decoded command carries, as the driver takes it."""
        return values["PwmDuty"]

    def state_frames(self) -> list[can.Message]:
        """The frames of one state publication."""
        status = self.driver.status()
        values: dict[str, float] = {
            "EchoCmdCounter": self.echo_cmd,
            "EchoSensorCounter": self.echo_sensor,
            "Current": status.current_a,
            "TargetCurrent": status.target_current_a,
            "DamperState": int(status.state),
        }
        for bit, name in FAULT_SIGNALS.items():
            values[name] = (status.fault_bits >> bit) & 1
        return [self.state_codec.encode(values)]

    def apply_param(self, name: str, value: float) -> None:
        self.driver.set_param(name, value)
        self._cmd_check.timeout_ns = round(self.driver.params.cmd_timeout_s * 1e9)

    def get_param(self, name: str) -> float:
        return float(getattr(self.driver.params, name.removeprefix("ecu.")))

    def reset_stats(self) -> None:
        super().reset_stats()
        self.driver.reset_counters()

    # -- receive --------------------------------------------------------------------------

    def on_frame(self, msg: can.Message, now_ns: int) -> tuple[int, int] | None:
        """Handle one frame; returns the (cmd, sensor) counters of a usable DAMPER_CMD (OK, or
        REPEATED in lockstep), else None."""
        result = self.dispatch(msg, now_ns)
        return result if isinstance(result, tuple) else None

    def on_command(self, msg: can.Message, now_ns: int) -> tuple[int, int] | None:
        """A DAMPER_CMD: E2E check, then the pending command of the next driver tick."""
        state = self.check_e2e(msg, now_ns)
        if state is E2EState.REPEATED:
            if not self.lockstep:
                return None  # no new data: the tick runs without a command
        elif state is not E2EState.OK:
            if not self.lockstep:
                self._pending = (self.invalid_duty, False)
                self._pending_rx_ns = now_ns
            return None
        values = self.cmd_codec.decode(msg)
        if values is None:  # cannot happen after a good E2E check, but never trust a frame
            self.count_bad()
            return None
        key = (int(values["Counter"]), int(values["EchoSensorCounter"]))
        if state is E2EState.REPEATED and key == self._last_key:
            return key  # the controller re-sent its command for a re-sent sample
        # Lockstep, a REPEATED command with another echo: the frame that took its counter
        # first was not the controller's (a foreign frame that passed E2E); this one is the
        # command for the plant's sample. Without it the ECU answered the foreign echo for
        # ever and the lockstep run stood still.
        duty = self.command_duty(values)
        self._pending = (duty, True)
        self.duty_pct = values[self.duty_signal]
        self._pending_rx_ns = now_ns
        self.echo_cmd, self.echo_sensor = key
        self.strategy_id = int(values["Strategy"])
        return key

    # -- send -----------------------------------------------------------------------------

    def publish_state(self) -> None:
        for frame in self.state_frames():
            self.send(frame)
        self.stale_input = self.driver.in_failsafe

    def _step_driver(self, now_ns: int) -> None:
        pending = self._pending
        self._pending = None
        if pending is None:
            self.driver.step_current_a(None)
        else:
            self.driver.step_current_a(pending[0], pending[1])
            self.hop.record(self.clock.now_ns() - self._pending_rx_ns)
        self.step_count += 1
        self.state = NodeState.FAILSAFE if self.driver.in_failsafe else NodeState.RUN

    def check_deadline(self, now_ns: int) -> None:
        """Real time: the command deadline for page 5 and Flags bit 1 (the driver reacts)."""
        if self._start_ns is None:
            self._start_ns = now_ns
        self._cmd_check.poll(now_ns, self._start_ns)

    # -- loops ----------------------------------------------------------------------------

    def run(self, stop: threading.Event, duration_s: float | None) -> None:
        """Run until stop is set or duration_s of driver ticks have passed."""
        self.run_stepped(
            stop, duration_s, self.driver.params.tick_s, self.loop, self._tick, self._run_lockstep
        )

    def _tick(self, now_ns: int) -> None:
        self._step_driver(now_ns)
        if self.step_count % self.div == 0:
            self.publish_state()
            if self.xcp_daq:
                self.xcp_event(xcp_map.EVENT_STATE_PUBLISHED, self.clock.now_ns())

    def _run_lockstep(self, stop: threading.Event, max_steps: int | None) -> None:
        self.state = NodeState.WAIT_LOCKSTEP
        clock = self.clock
        while not stop.is_set() and (max_steps is None or self.step_count < max_steps):
            msg = self.receive(0.05)
            now_ns = clock.now_ns()
            self.service_faults(now_ns)
            self.maybe_send_status(now_ns)
            if msg is None:
                continue
            self.lockstep_frame(msg, now_ns)

    def lockstep_frame(self, msg: can.Message, now_ns: int) -> None:
        """Lockstep: a new command steps the driver one sensor period and answers it; the
        command of a re-sent sample (same counters) is answered again without a step."""
        key = self.on_frame(msg, now_ns)
        if key is None:
            return
        if key == self._last_key:  # the plant re-sent: answer again, do not step
            self._pending = None
            self.publish_state()
            return
        self._last_key = key
        self._step_driver(now_ns)
        self.publish_state()
        if self.xcp_daq:
            self.xcp_event(xcp_map.EVENT_STATE_PUBLISHED, self.clock.now_ns())
        for _ in range(self.div - 1):
            self._step_driver(now_ns)


def build_parser() -> argparse.ArgumentParser:
    from bench.runtime.node_cli import node_parser

    p = node_parser("ecu_sim", "Damper ECU emulator node: PWM duty -> 0 A (hard) / 1.6 A (soft).")
    p.add_argument(
        "--mode", choices=("two_level", "proportional"), default="two_level", help="duty map"
    )
    p.add_argument("--lag-ms", type=float, default=8.0, help="current lag time constant (8)")
    p.add_argument("--dead-time-ms", type=float, default=2.0, help="dead time (2)")
    p.add_argument("--timeout-ms", type=float, default=20.0, help="command timeout (20)")
    return p


def main(argv: list[str] | None = None) -> int:
    from bench.runtime.node_cli import run_node

    parser = build_parser()

    def build(args: argparse.Namespace, db: BenchDatabase, bus: can.BusABC) -> EcuNode:
        node_class = EcuNode
        if db.vehicle == "full":
            from ecu_sim.full_car_node import FullCarEcuNode

            node_class = FullCarEcuNode
        params = EcuParams(
            mode=args.mode,
            lag_tau_s=args.lag_ms / 1e3,
            dead_time_s=args.dead_time_ms / 1e3,
            cmd_timeout_s=args.timeout_ms / 1e3,
        )
        return node_class(
            db,
            bus,
            params,
            lockstep=args.lockstep,
            overrun=args.overrun,
            spin_ns=round(args.spin_us * 1e3),
        )

    return run_node(parser, argv, build, emulator=True)
