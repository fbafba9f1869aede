"""Timed events of a SIL run (the scenario runner's schedule) and how the loop applies them.

A strategy change (:class:`StrategyChange`), a runtime parameter change (:class:`ParamChange`,
DBC ParamId names: controller, ECU and road parameters) or a fault on a frame of the loop
(:class:`SilFault`) takes effect at the start of the first sensor period k with k T_s >= at_s,
before that period's sample, as a BENCH_CTRL or BENCH_FAULT frame that arrived in the period
before would on the bus. Road parameter changes re-sample the road from that period on, with
the road's own ``with_param(name, value, at_s)`` as the plant node applies them (a sine keeps
its phase continuous).

:class:`Timeline` tells the loop at which periods something happens and applies the events to
the controller and the ECU there; :class:`FaultedLink` carries a period's sample and command
over the loop's frames while faults are active or delayed commands are in flight.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from bench.contract import signals
from bench.contract.dbc import BenchDatabase
from bench.contract.errors import ConfigError
from bench.contract.signals import SensorSample
from bench.sim.command_faults import command_faults
from bench.sim.config import SENSOR_SIGNALS, Schedule
from bench.sim.delay_line import DelayLine
from bench.sim.sensor_deadline import SensorDeadline
from bench.sim.substitute_screen import SubstituteScreen
from controller.core import PARAM_NAMES as CONTROLLER_PARAM_NAMES
from controller.full_car import FULL_CAR_STRATEGIES
from ecu_sim.driver import RUNTIME_PARAM_NAMES as ECU_PARAM_NAMES
from rt_plant.road import PARAM_AMPLITUDE, PARAM_FREQUENCY


def _check_time(at_s: float) -> None:
    if not (at_s >= 0 and math.isfinite(at_s)):
        raise ConfigError(f"event time must be >= 0 s and finite, got {at_s!r}")


@dataclass(frozen=True)
class StrategyChange:
    """Select the controller strategy ``strategy`` at ``at_s`` (s): a law of the quarter car's
    or of the full car's (FULL_CAR_STRATEGIES: the quarter car's and skyhook_modal); each SIL
    checks that its controller has it before the run."""

    at_s: float
    strategy: str

    def __post_init__(self) -> None:
        _check_time(self.at_s)
        if self.strategy not in FULL_CAR_STRATEGIES:
            raise ConfigError(
                f"unknown strategy {self.strategy!r}; choose from {', '.join(FULL_CAR_STRATEGIES)}"
            )


class Controls(Protocol):
    """What a timeline changes on a controller (the quarter car's core, the full car's
    controller)."""

    def set_strategy(self, name: str) -> None: ...

    def set_param(self, name: str, value: float) -> None: ...


class EcuControls(Protocol):
    """What a timeline changes on an ECU (one driver, the four-channel unit: every channel)."""

    def set_param(self, name: str, value: float) -> None: ...


ROAD_PARAM_NAMES = (PARAM_AMPLITUDE, PARAM_FREQUENCY)
SIL_PARAM_NAMES: tuple[str, ...] = (*CONTROLLER_PARAM_NAMES, *ROAD_PARAM_NAMES, *ECU_PARAM_NAMES)
"""Runtime parameters a SIL event can change (the DBC's BENCH_CTRL.ParamId names)."""


@dataclass(frozen=True)
class ParamChange:
    """Set runtime parameter ``name`` (a DBC ParamId name) to ``value`` (its unit) at ``at_s``."""

    at_s: float
    name: str
    value: float

    def __post_init__(self) -> None:
        _check_time(self.at_s)
        if self.name not in SIL_PARAM_NAMES:
            raise ConfigError(
                f"unknown parameter {self.name!r}; choose from {', '.join(SIL_PARAM_NAMES)}"
            )
        if not math.isfinite(self.value):
            raise ConfigError(f"value of {self.name} must be finite, got {self.value!r}")


SIL_FAULT_TARGETS: dict[str, tuple[str, ...]] = {
    signals.DAMPER_CMD: ("DROP", "DELAY", "CORRUPT_CRC", "FREEZE_COUNTER"),
    signals.SENS_ACCEL: ("DROP", "CORRUPT_CRC", "FREEZE_COUNTER", "SUBSTITUTE"),
    signals.SENS_LOAD_TRAVEL: ("DROP", "CORRUPT_CRC", "FREEZE_COUNTER", "SUBSTITUTE"),
}
"""Fault kinds (DBC BENCH_FAULT.FaultKind names) the SIL applies, per frame of the loop."""

FULL_CAR_SIL_FAULT_TARGETS: dict[str, tuple[str, ...]] = {
    signals.DAMPER_CMD4: ("DROP", "DELAY", "CORRUPT_CRC", "FREEZE_COUNTER", "SUBSTITUTE"),
    **dict.fromkeys(
        signals.FULL_CAR_SENSOR_FRAMES, ("DROP", "CORRUPT_CRC", "FREEZE_COUNTER", "SUBSTITUTE")
    ),
}
"""Fault kinds the full car's SIL applies: on its command frame (both profiles carry it) and on
the sensor frames of the profile it runs (FD: SENS_CAR; classic: SENS_BODY, SENS_FL ..
SENS_RR); the full car's status, state and truth frames take faults on the rig only (bench run
--live)."""

_SAMPLE_FIELD = {name: i for i, (_, name) in enumerate(SENSOR_SIGNALS)}
SENSOR_MESSAGES = tuple(dict.fromkeys(frame for frame, _ in SENSOR_SIGNALS))
"""Sensor signal name -> its position in SensorSample."""


def _frame_signals(message: str) -> tuple[str, ...]:
    return tuple(name for frame, name in SENSOR_SIGNALS if frame == message)


@dataclass(frozen=True)
class FrameFault:
    """A fault on one frame from ``at_s`` for ``duration_s`` (s; None: to the end): the fields
    of a scenario's faults, in SIL (SilFault) and on the rig only
    (bench.scenario.format.RigFault); ``amount`` and ``signal`` as SilFault's."""

    at_s: float
    message: str
    kind: str
    duration_s: float | None = None
    amount: float = 0.0
    signal: str = ""


@dataclass(frozen=True)
class SilFault(FrameFault):
    """A fault on one frame of the loop from ``at_s`` for ``duration_s`` (s; None: to the end).

    DROP: the frame is lost. CORRUPT_CRC, FREEZE_COUNTER: it fails the receiver's E2E check
    (the ECU counts an invalid command; the controller discards a sensor frame, so it sends no
    command for that sample). DELAY (DAMPER_CMD, DAMPER_CMD4): ``amount`` ms, rounded to whole
    sensor periods. SUBSTITUTE (sensor frames, and one duty of DAMPER_CMD4): ``signal`` reads
    ``amount`` (its unit). DAMPER_CMD4 and the full car's sensor frames are the full car's
    (FULL_CAR_SIL_FAULT_TARGETS), the others the quarter car's (SIL_FAULT_TARGETS).
    """

    def __post_init__(self) -> None:
        _check_time(self.at_s)
        kinds = SIL_FAULT_TARGETS.get(self.message) or FULL_CAR_SIL_FAULT_TARGETS.get(self.message)
        if kinds is None:
            raise ConfigError(
                f"SIL faults apply to {', '.join(SIL_FAULT_TARGETS)} (the quarter car) and "
                f"{', '.join(FULL_CAR_SIL_FAULT_TARGETS)} (the full car), not {self.message!r}"
            )
        if self.kind not in kinds:
            raise ConfigError(
                f"fault kind {self.kind!r} on {self.message} is not modelled in SIL "
                f"(choose from {', '.join(kinds)})"
            )
        if self.duration_s is not None and not self.duration_s > 0:
            raise ConfigError(f"fault duration must be > 0 s, got {self.duration_s!r}")
        if not math.isfinite(self.amount):
            raise ConfigError(f"fault amount must be finite, got {self.amount!r}")
        if self.kind == "DELAY" and self.amount < 0:
            raise ConfigError(f"DELAY needs an amount >= 0 ms, got {self.amount!r}")
        if self.message == signals.DAMPER_CMD4:
            names = signals.FULL_CAR_DUTY_SIGNALS
        elif self.full_car:  # the frame's own signals are checked against the run's profile
            names = signals.FULL_CAR_SENSOR_SIGNALS
        else:
            names = _frame_signals(self.message)
        if self.kind == "SUBSTITUTE" and self.signal not in names:
            raise ConfigError(
                f"SUBSTITUTE on {self.message} needs signal "
                f"{' or '.join(names)}, got {self.signal!r}"
            )

    @property
    def full_car(self) -> bool:
        """Whether the fault is on the full car's frame (else on the quarter car's)."""
        return self.message in FULL_CAR_SIL_FAULT_TARGETS


SilEvent = StrategyChange | ParamChange | SilFault


class Timeline:
    """The events of one run on its schedule, in time order (ties in the given order)."""

    def __init__(self, events: Sequence[SilEvent], schedule: Schedule) -> None:
        self.events: tuple[SilEvent, ...] = tuple(sorted(events, key=lambda e: e.at_s))
        self._schedule = schedule
        self._when = [schedule.period_of(e.at_s) for e in self.events]
        self._next = 0
        self._faults: list[tuple[int, int, SilFault]] = []  # (first period, end period, fault)

    def road_changes(self) -> list[tuple[int, ParamChange]]:
        """(index on the half-step time grid, change) of every road parameter change: the grid
        point of the start of the period the change applies to."""
        points = 2 * self._schedule.div
        return [
            (k * points, e)
            for k, e in zip(self._when, self.events, strict=True)
            if isinstance(e, ParamChange) and e.name in ROAD_PARAM_NAMES
        ]

    def next_period(self, after: int = -1) -> int:
        """The first period after ``after`` at which an event applies or a fault ends
        (n_periods when nothing is left)."""
        candidates = [end for _, end, _ in self._faults if end > after]
        if self._next < len(self.events):
            candidates.append(self._when[self._next])
        return min(candidates, default=self._schedule.n_periods)

    def apply(self, period: int, ctrl: Controls, ecu: EcuControls) -> tuple[SilFault, ...]:
        """Apply the events due at ``period`` to the controller and the ECU (road changes are
        in the road's time grid already); the faults active in this period."""
        while self._next < len(self.events) and self._when[self._next] <= period:
            event = self.events[self._next]
            self._next += 1
            if isinstance(event, StrategyChange):
                ctrl.set_strategy(event.strategy)
            elif isinstance(event, ParamChange):
                if event.name in ECU_PARAM_NAMES:
                    ecu.set_param(event.name, event.value)
                elif event.name not in ROAD_PARAM_NAMES:
                    ctrl.set_param(event.name, event.value)
            else:
                end = self._schedule.n_periods
                if event.duration_s is not None:
                    end = self._schedule.period_of(event.at_s + event.duration_s)
                self._faults.append((period, end, event))
        return tuple(f for first, end, f in self._faults if first <= period < end)


class FaultedLink:
    """The loop's frames of one period under faults: the sample from the plant to the
    controller (lost, or a signal substituted) and the command from the controller to the ECU
    (lost, failing E2E, or delayed by whole sensor periods, in order). A sample lost for the
    controller's deadline (bench.sim.sensor_deadline: 10 sensor periods, 20 ms) makes it send
    the safe command (0 %, hard) every period until a whole sample comes, as the node does."""

    def __init__(self, sensor_period_s: float, db: BenchDatabase | None = None) -> None:
        self._period_s = sensor_period_s
        self._delayed: DelayLine[float] = DelayLine()
        self._deadline = SensorDeadline(SENSOR_MESSAGES)
        # The controller node's plausibility check, so that a substituted value the node would
        # drop is dropped here too (none without a DBC).
        self._screen = (
            SubstituteScreen(db, list(SENSOR_MESSAGES), sensor_period_s) if db is not None else None
        )

    def _plausible_substitute(
        self, period: int, message: str, genuine: SensorSample, values: list[float]
    ) -> bool:
        """Whether the controller would take a frame of ``message`` carrying ``values``
        (substituted) in this period."""
        if self._screen is None:
            return True
        names = _frame_signals(message)
        return self._screen.passes(
            period,
            message,
            {n: genuine[_SAMPLE_FIELD[n]] for n in names},
            {n: values[_SAMPLE_FIELD[n]] for n in names},
        )

    @property
    def active(self) -> bool:
        """True while delayed commands are in flight or the controller is DEGRADED (the loop
        hands such periods to :meth:`command` even without a fault)."""
        return self._delayed.busy or self._deadline.degraded

    def command(
        self,
        period: int,
        sample: SensorSample,
        faults: Sequence[SilFault],
        control: Callable[[SensorSample], float],
    ) -> tuple[float | None, bool]:
        """(duty or None, E2E-valid) that reaches the ECU in this period; ``control`` turns a
        sample into the (quantized) duty the controller sends."""
        lost: set[str] = set()
        cmd = command_faults(faults, signals.DAMPER_CMD, self._period_s)
        for f in faults:
            if f.message == signals.DAMPER_CMD:
                continue
            if f.kind == "SUBSTITUTE":
                values = list(sample)
                values[_SAMPLE_FIELD[f.signal]] = f.amount
                if not self._plausible_substitute(period, f.message, sample, values):
                    lost.add(f.message)
                sample = SensorSample(*values)
            else:  # DROP, CORRUPT_CRC, FREEZE_COUNTER of a sensor frame: the controller waits
                lost.add(f.message)
        if self._deadline.sample_whole(period, lost):
            duty = control(sample)  # the controller steps whenever it has a sample
        elif self._deadline.degraded:
            duty = 0.0  # the safe command
        else:
            return self._delayed.arrivals(period), cmd.valid
        if cmd.lost:
            return None, cmd.valid
        return self._delayed.send(period, duty, cmd.delay_periods), cmd.valid
