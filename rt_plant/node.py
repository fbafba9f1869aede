"""The plant node: the quarter car at a fixed step on the bus (the dSPACE AutoBox role).

Every step: drain the bus (latest DAMPER_STATE, bench control), publish SENS_ACCEL and
SENS_LOAD_TRAVEL every sensor period (the DBC cycle time) with one sample counter, step the
plant with the latest damper current. The turnaround (page 3 of PLANT_STATUS) is the time from
publishing a sample to receiving the DAMPER_STATE that echoes its counter.

Receive check (real time): DAMPER_STATE goes through its E2E check (bench.contract.e2e); only OK
frames are applied (a REPEATED one is no new data, CRC_ERROR and WRONG_SEQUENCE are counted and
dropped), and of those only plausible ones (_plausible_state: currents in range, an echo of a
recent sample; the others counted as implausible). Deadline: when no DAMPER_STATE has been
applied for RX_TIMEOUT_CYCLES = 10 of its cycle times (20 ms, checked every plant step; a
dropped one does not count), the plant flags it (NodeState DEGRADED, Flags bit 1,
page 5 E2EState TIMEOUT) and applies fail-safe damping, 0 A = hard, from that step on; the next
OK DAMPER_STATE ends it (RUN, its current applied at once).

Lockstep: publish the sample, wait for the DAMPER_STATE that answers it (re-sending the sample
every resend_s if it does not come), apply its current for the sensor period, repeat: the run is
the same as `bench sil`'s, sample for sample, at whatever speed the bus allows. There is no
deadline in lockstep, and a REPEATED state (the answer to a re-sent sample) is used.

--trace FILE writes the true plant outputs of every step as CSV (full float precision);
--publish-truth sends them at each sample as PLANT_TRUTH frames, so a bus recording carries them.

An FMU as the plant (--fmu FILE.fmu [--fmu-map MAP.toml]; rt_plant.fmu_plant.FmuPlant): the
node steps the FMU at its fixed step instead of the built-in quarter car; everything around
the plant (road, sensors, DBC quantization, E2E, deadlines, lockstep, trace, truth) is the
same. When the FMU makes its own road (map road.source = "fmu"), --road does not apply and a
road.* parameter is refused (bad-value acknowledgement).

Fail-safe of an FMU plant: when doStep fails (or an output is not finite: FmuStepError) the
node goes to NodeState FAILSAFE for the rest of the run. It stops stepping the FMU and stops
sending SENS_ACCEL, SENS_LOAD_TRAVEL and PLANT_TRUTH (so the controller goes DEGRADED after its
20 ms deadline and commands hard damping; the ECU follows), keeps its status heartbeat (every
page says FAILSAFE) and its time running, logs one line with the FMU's reason and puts that
reason in its summary and exit report (failsafe_reason, failsafe_since_s), which `bench up`
shows. In lockstep there is no time without the plant: the lockstep run ends at the failure.
"""

from __future__ import annotations

import argparse
import logging
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any, TextIO

import can

from bench.contract import signals
from bench.contract.codec import FrameCodec
from bench.contract.dbc import BenchDatabase
from bench.contract.e2e import E2EState
from bench.contract.errors import ConfigError
from bench.contract.plausibility import PlausibilityCheck
from bench.contract.protocol import Page
from bench.contract.schedule import steps_per_period
from bench.contract.signals import NodeState
from bench.runtime.node import NodeBase
from rt_plant.fmu_errors import FmuStepError
from rt_plant.fmu_plant import FmuOwnRoad, FmuPlant
from rt_plant.model import QuarterCar, QuarterCarParams
from rt_plant.road import Road, make_road
from rt_plant.sensors import SensorBank, sensor_profile

LOG = logging.getLogger(__name__)

DEFAULT_ROAD = "sine:amp=0.01,freq=1.3"

TRACE_HEADER = (
    "step,time_s,road_m,body_accel_mps2,wheel_accel_mps2,wheel_load_n,spring_travel_m,"
    "current_a,lifted_off\n"
)
LOCKSTEP_RESEND_S = 0.25
PUBLISHED_ECHOES = 4
"""How many of its latest samples a DAMPER_STATE may echo (the turnaround is 1-2 samples)."""


class PlantNode(NodeBase):
    """QuarterCar (or an FMU: ``plant``) + road + sensors behind the bus."""

    NAME = "PLANT"
    trace_header = TRACE_HEADER
    """The first line of --trace."""

    def __init__(
        self,
        db: BenchDatabase,
        bus: can.BusABC,
        road: Road,
        sensors: str = "realistic",
        seed: int = 1,
        step_s: float = 0.001,
        lockstep: bool = False,
        overrun: str = "skip",
        spin_ns: int = 0,
        trace: TextIO | None = None,
        publish_truth: bool = False,
        plant: FmuPlant | None = None,
    ) -> None:
        super().__init__(db, bus, lockstep)
        self.step_s = step_s
        self.road = self.init_vehicle(road, sensors, seed, publish_truth, plant)
        self.current_a = self.no_current()
        self.damper_state = 0
        self.sample_counter = 0
        self._sent_ns = [0] * 16
        self._last_echo: int | None = None
        self._rx_echo: int | None = None
        """The echo of the last DAMPER_STATE received in range (acted on or not)."""
        self._answered: int | None = None
        self.trace = trace
        self.overrun_policy = overrun
        self.loop = self.make_fixed_rate_loop(step_s, overrun, spin_ns, "plant")
        for state_id in self.state_frame_ids:
            self.handlers[state_id] = self._on_damper_state
        self._state_checks = [self.checkers[i] for i in self.state_frame_ids]
        self._state_check = self._state_checks[0]
        """The (first) state frame's check: the quarter car's only one."""
        self._published: deque[int] = deque(maxlen=PUBLISHED_ECHOES)
        """The sample counters published last: a DAMPER_STATE may echo one of them."""
        self._start_ns: int | None = None
        self.failsafe_damping = False
        """True while the plant applies 0 A because DAMPER_STATE missed its deadline."""
        self.failsafe_entries = 0
        self.failsafe_reason: str | None = None
        """Why the plant is in FAILSAFE (its FMU failed), or None."""
        self.failsafe_since_s: float | None = None
        """Plant time (s) of the step that failed."""
        if trace is not None:
            trace.write(self.trace_header)

    # -- the vehicle (the full car's node overrides these) ----------------------------------

    def init_vehicle(
        self, road: Road, sensors: str, seed: int, publish_truth: bool, plant: FmuPlant | None
    ) -> Road:
        """The quarter car (or the FMU), its sensors and frames; returns the road."""
        db, step_s = self.db, self.step_s
        self.plant: QuarterCar | FmuPlant
        if plant is None:
            self.plant = QuarterCar(QuarterCarParams(), step_s)
            self.plant.precompute()
        else:
            if plant.step_s != step_s:
                raise ConfigError(
                    f"the FMU plant steps {plant.step_s * 1e3:g} ms, the node {step_s * 1e3:g} ms"
                )
            self.plant = plant
            if plant.makes_own_road:
                road = FmuOwnRoad(plant.name)
        sensor_period_s = db.cycle_time_s(signals.SENS_ACCEL)
        self.div = steps_per_period(sensor_period_s, step_s, "sensor period")
        self.sensors = SensorBank(sensor_profile(sensors), sensor_period_s, seed)
        self.accel = FrameCodec(db, signals.SENS_ACCEL)
        self.load_travel = FrameCodec(db, signals.SENS_LOAD_TRAVEL)
        self.state_codec = FrameCodec(db, signals.DAMPER_STATE)
        self.state_frame_ids: tuple[int, ...] = (self.state_codec.frame_id,)
        self._state_plausibility = PlausibilityCheck(db, signals.DAMPER_STATE)
        self.truth = FrameCodec(db, signals.PLANT_TRUTH) if publish_truth else None
        return road

    def no_current(self) -> Any:
        """The valve current of fail-safe damping (0 A, hard) and of the start."""
        return 0.0

    # -- receive --------------------------------------------------------------------------

    def check_deadline(self, now_ns: int) -> None:
        """Real time: fail-safe damping (0 A, hard) while DAMPER_STATE misses its deadline."""
        if self._start_ns is None:
            self._start_ns = now_ns
        if self.failsafe_reason is not None:
            return  # the plant no longer steps: no current to protect
        late = [check.poll(now_ns, self._start_ns) for check in self._state_checks]
        if any(late):
            if not self.failsafe_damping:
                self.failsafe_damping = True
                self.failsafe_entries += 1
                self.stale_input = True
                self.state = NodeState.DEGRADED
            self.current_a = self.no_current()

    def _plausible_state(self, values: dict[str, float], now_ns: int) -> bool:
        """A DAMPER_STATE the plant may act on: its currents within the DBC's plausibility
        limits, and an echo that names one of the samples this plant published last, or that
        the state before it had too (an ECU holding its last command, as in fail-safe), or
        the first state of the run. A foreign frame that passed E2E by chance (1 in 1365)
        thus passes these too only rarely; late states (the delay fault) do not pass, except
        when they are late by a whole counter period (16 samples, 32 ms at 2 ms: the 4-bit
        echo then names the newest sample again; only the gap at the onset of such a delay
        trips the deadline)."""
        if not self._state_plausibility.check(values, now_ns * 1e-9):
            return False
        return self.plausible_echo(int(values["EchoSensorCounter"]))

    def plausible_echo(self, echo: int) -> bool:
        """An echo that names one of the samples published last, or the one before it
        named too, or the first of the run (see _plausible_state)."""
        held = echo == self._rx_echo
        self._rx_echo = echo
        return self._last_echo is None or held or echo in self._published

    def usable_state(self, msg: can.Message, now_ns: int) -> bool:
        """A state frame passes E2E (OK; REPEATED too in lockstep, the answer to a re-sent
        sample); a failed one is counted by check_e2e."""
        state = self.check_e2e(msg, now_ns)
        return state is E2EState.OK or (state is E2EState.REPEATED and self.lockstep)

    def refuse_state(self, msg: can.Message, implausible: bool) -> None:
        """A state frame that passed E2E but is dropped: counted, and it does not meet the
        deadline."""
        if implausible:
            self.implausible += 1
        else:
            self.count_bad()
        self.checkers[msg.arbitration_id].refuse()

    def _on_damper_state(self, msg: can.Message, now_ns: int) -> None:
        if not self.usable_state(msg, now_ns):
            return
        values = self.state_codec.decode(msg)
        if values is None:
            self.refuse_state(msg, implausible=False)
            return
        if not self._plausible_state(values, now_ns):
            self.refuse_state(msg, implausible=True)
            return
        self.current_a = values["Current"]
        self.damper_state = int(values["DamperState"])
        self.accept_state(int(values["EchoSensorCounter"]), now_ns)

    def accept_state(self, echo: int, now_ns: int) -> None:
        """A state applied: fail-safe damping ends; its echo's turnaround is measured once."""
        if self.failsafe_damping:
            self.failsafe_damping = False
            self.stale_input = False
            if self.failsafe_reason is None:
                self.state = NodeState.RUN
        if echo != self._last_echo:
            self._last_echo = echo
            self._answered = echo
            sent_ns = self._sent_ns[echo]
            if sent_ns:  # an echo of a sample this run published, measured once
                self.hop.record(now_ns - sent_ns)
                self._sent_ns[echo] = 0

    def apply_param(self, name: str, value: float) -> None:
        self.road = self.road.with_param(name, value, at_s=self.step_count * self.step_s)

    def get_param(self, name: str) -> float:
        return self.road.param(name)

    # -- one step -------------------------------------------------------------------------

    def publish_sample(self, now_ns: int) -> None:
        """Sample the sensors at the present step and send both sensor frames."""
        t_s = (2 * self.step_count) * (self.step_s * 0.5)
        z0, v0 = self.road.sample(t_s)
        out = self.plant.outputs(self.current_a, z0, v0)
        s = self.sensors.measure(
            out.body_accel_mps2, out.wheel_accel_mps2, out.wheel_load_n, out.spring_travel_m
        )
        counter = self.sample_counter
        self.sample_counter = (counter + 1) % 16
        self._published.append(counter)
        self._sent_ns[counter] = now_ns
        self._last_sample = (counter, s)
        self._send_sample(counter, s)
        if self.truth is not None:
            self.send(
                self.truth.encode(
                    {
                        "LiftedOff": int(out.lifted_off),
                        "BodyAccel": out.body_accel_mps2,
                        "WheelLoad": out.wheel_load_n,
                        "SpringTravel": out.spring_travel_m,
                    },
                    counter,
                )
            )

    def _send_sample(self, counter: int, s: signals.SensorSample) -> None:
        self.send(
            self.accel.encode(
                {"BodyAccel": s.body_accel_mps2, "WheelAccel": s.wheel_accel_mps2}, counter
            )
        )
        self.send(
            self.load_travel.encode(
                {"WheelLoad": s.wheel_load_n, "SpringTravel": s.spring_travel_m}, counter
            )
        )

    def advance(self) -> None:
        """One plant step with the latest current (and a trace line)."""
        n = self.step_count
        half_s = self.step_s * 0.5
        t_s = (2 * n) * half_s  # the same time grid as bench.sim.loop, bit for bit
        road = self.road
        z0, v0 = road.sample(t_s)
        zm, vm = road.sample((2 * n + 1) * half_s)
        if self.trace is not None:
            out = self.plant.outputs(self.current_a, z0, v0)
            self.trace.write(
                f"{n},{t_s!r},{z0!r},{out.body_accel_mps2!r},{out.wheel_accel_mps2!r},"
                f"{out.wheel_load_n!r},{out.spring_travel_m!r},{self.current_a!r},"
                f"{int(out.lifted_off)}\n"
            )
        self.plant.step(self.current_a, zm, vm, z0, v0)
        self.step_count = n + 1

    # -- fail-safe of an FMU plant ---------------------------------------------------------

    def enter_failsafe(self, error: FmuStepError) -> None:
        """The FMU failed: FAILSAFE for the rest of the run (module docstring), one log line,
        the reason kept for the summary and the exit report, the state page sent at once."""
        if self.failsafe_reason is not None:
            return
        self.failsafe_reason = str(error)
        self.failsafe_since_s = error.time_s
        self.state = NodeState.FAILSAFE
        LOG.error("%s: FAILSAFE: %s; stopped stepping and sending sensor frames", self.NAME, error)
        self.send_status(page=Page.STATE)

    def totals(self) -> dict[str, object]:
        totals = super().totals()
        totals["failsafe_reason"] = self.failsafe_reason
        totals["failsafe_since_s"] = self.failsafe_since_s
        return totals

    def summary(self) -> str:
        text = super().summary()
        if self.failsafe_reason is not None:
            text += f"; FAILSAFE since t = {self.failsafe_since_s:.3f} s: {self.failsafe_reason}"
        return text

    def close(self) -> None:
        """Free the plant's FMU instance (nothing to do for the built-in plant)."""
        if isinstance(self.plant, FmuPlant):
            self.plant.close()

    # -- loops ----------------------------------------------------------------------------

    def run(self, stop: threading.Event, duration_s: float | None) -> None:
        """Run until stop is set or the simulated time reaches duration_s."""
        self.state = NodeState.WAIT_LOCKSTEP if self.lockstep else NodeState.RUN
        try:
            self.run_stepped(
                stop, duration_s, self.step_s, self.loop, self._tick, self._run_lockstep
            )
        finally:
            if self.trace is not None:
                self.trace.flush()

    def _tick(self, now_ns: int) -> None:
        if self.failsafe_reason is not None:
            self.step_count += 1  # time runs on; the plant stands still and says nothing
            return
        try:
            if self.step_count % self.div == 0:
                self.publish_sample(now_ns)
            self.advance()
        except FmuStepError as exc:
            self.enter_failsafe(exc)
            self.step_count += 1

    def _run_lockstep(self, stop: threading.Event, max_steps: int | None) -> None:
        """Publish, wait for the answer, step one sensor period; repeat."""
        try:
            self._lockstep(stop, max_steps)
        except FmuStepError as exc:
            self.enter_failsafe(exc)  # and the lockstep run ends: no time without the plant

    def _lockstep(self, stop: threading.Event, max_steps: int | None) -> None:
        clock = self.clock
        while not stop.is_set() and (max_steps is None or self.step_count < max_steps):
            now_ns = clock.now_ns()
            self.publish_sample(now_ns)
            counter = self._last_sample[0]
            resend_at = time.monotonic() + LOCKSTEP_RESEND_S
            while self._answered != counter:
                if stop.is_set():
                    return
                msg = self.receive(0.05)
                now_ns = clock.now_ns()
                if msg is not None:
                    self.dispatch(msg, now_ns)
                self.service_faults()
                if time.monotonic() >= resend_at:
                    self._send_sample(counter, self._last_sample[1])
                    resend_at = time.monotonic() + LOCKSTEP_RESEND_S
                self.maybe_send_status(now_ns)
            for _ in range(self.div):
                self.advance()
            self.maybe_send_status(now_ns)


def build_parser() -> argparse.ArgumentParser:
    from bench.runtime.node_cli import node_parser

    p = node_parser(
        "rt_plant",
        "Real-time plant node: the quarter car (four sensors) or, with a full-car DBC, the "
        "full car (fifteen sensors).",
    )
    p.add_argument("--road", help=f"road spec (see bench sil; default {DEFAULT_ROAD})")
    p.add_argument("--sensors", default="realistic", help="sensor profile: realistic or ideal")
    p.add_argument("--seed", type=int, default=1, help="sensor noise seed (1)")
    p.add_argument("--step-us", type=int, default=1000, help="plant step in microseconds (1000)")
    p.add_argument("--trace", help="write the true outputs of every step to this CSV file")
    p.add_argument(
        "--publish-truth",
        action="store_true",
        help="also send PLANT_TRUTH (true outputs at each sample) for recordings and reports",
    )
    p.add_argument(
        "--fmu",
        type=Path,
        metavar="FILE.fmu",
        help="step this FMI co-simulation FMU as the plant instead of the built-in quarter car",
    )
    p.add_argument(
        "--fmu-map",
        type=Path,
        metavar="MAP.toml",
        help="which FMU variables take the current and road and fill the sensors (default: "
        "the map the FMU carries, resources/bench-map.toml)",
    )
    return p


def make_plant(
    fmu: str | Path | None, fmu_map: str | Path | None, step_s: float
) -> FmuPlant | None:
    """The FMU plant of --fmu/--fmu-map (None without --fmu); one-line ConfigErrors."""
    if fmu is None:
        if fmu_map is not None:
            raise ConfigError("--fmu-map needs --fmu")
        return None
    return FmuPlant(fmu, fmu_map, step_s)


def plant_road(road_spec: str | None, plant: FmuPlant | None) -> Road:
    """The road of the node: --road (default DEFAULT_ROAD), or the FMU's own road, in which
    case --road is refused."""
    if plant is not None and plant.makes_own_road:
        if road_spec is not None:
            raise ConfigError(
                f"--road does not apply: the FMU {plant.name} makes its own road "
                '(its map says road.source = "fmu")'
            )
        return FmuOwnRoad(plant.name)
    return make_road(road_spec or DEFAULT_ROAD)


def main(argv: list[str] | None = None) -> int:
    from bench.runtime.node_cli import run_node

    parser = build_parser()

    def build(args: argparse.Namespace, db: BenchDatabase, bus: can.BusABC) -> PlantNode:
        if args.step_us <= 0:
            raise ConfigError(f"--step-us must be > 0, got {args.step_us}")
        step_s = args.step_us / 1e6
        node_class: type[PlantNode] = PlantNode
        road: Any  # a Road, or the full car's WheelRoads
        if db.vehicle == "full":
            from rt_plant.full_car_node import FullCarPlantNode, wheel_roads

            if args.fmu is not None or args.fmu_map is not None:
                raise ConfigError("--fmu is a quarter-car plant; it does not apply to the full car")
            node_class, plant, road = FullCarPlantNode, None, wheel_roads(args.road)
        else:
            plant = make_plant(args.fmu, args.fmu_map, step_s)
            try:
                road = plant_road(args.road, plant)
            except BaseException:
                if plant is not None:
                    plant.close()
                raise
        trace = None
        if args.trace:
            try:
                trace = open(args.trace, "w", buffering=1 << 16)  # noqa: SIM115 - closed at exit
            except OSError as exc:
                if plant is not None:
                    plant.close()
                raise ConfigError(f"cannot write trace {args.trace}: {exc.strerror}") from None
        return node_class(
            db,
            bus,
            road,
            sensors=args.sensors,
            seed=args.seed,
            step_s=step_s,
            lockstep=args.lockstep,
            overrun=args.overrun,
            spin_ns=round(args.spin_us * 1e3),
            trace=trace,
            publish_truth=args.publish_truth,
            plant=plant,
        )

    return run_node(parser, argv, build, emulator=True)
