"""What a SIL run is: its configuration (:class:`SilConfig`), the schedule arithmetic of the
lockstep (:class:`Schedule`), the cores' parameters it implies and the bus quantization of the
values that cross the bus in the loop. Shared by the scalar loop and the batch run.

The lockstep schedule (the one `bench up --lockstep` runs over a bus), per sensor period k of
T_s = SENS_ACCEL's cycle time (2 ms by default):

  1. the plant samples its sensors at t_k = k T_s; the values cross the DBC quantization;
  2. the controller computes a PWM duty from that sample (quantized as DAMPER_CMD.PwmDuty);
  3. the ECU takes the command at its first tick of the period and reports the current of
     that tick (quantized as DAMPER_STATE.Current); it runs its remaining ticks of the period
     without a new command;
  4. the plant applies that current over [t_k, t_k + T_s), in plant steps of plant_step_s.

Times run on the plant's half-step grid t = i (h / 2), i = 0, 1, ... (step starts at even i,
mid-steps at odd i), the grid the plant node uses, so that lockstep and SIL agree bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from bench.contract import signals
from bench.contract.dbc import BenchDatabase
from bench.contract.errors import ConfigError
from bench.contract.quantize import Quantizer
from bench.contract.schedule import steps_per_period
from controller.core import ControllerParams
from ecu_sim.driver import EcuParams
from rt_plant.model import QuarterCarParams

SENSOR_SIGNALS: tuple[tuple[str, str], ...] = (
    (signals.SENS_ACCEL, "BodyAccel"),
    (signals.SENS_ACCEL, "WheelAccel"),
    (signals.SENS_LOAD_TRAVEL, "WheelLoad"),
    (signals.SENS_LOAD_TRAVEL, "SpringTravel"),
)
"""(message, signal) of the four sensors, in SensorSample order."""
DUTY_SIGNAL = (signals.DAMPER_CMD, "PwmDuty")
CURRENT_SIGNAL = (signals.DAMPER_STATE, "Current")


@dataclass(frozen=True)
class SilConfig:
    """One SIL scenario. Times in seconds."""

    road: str = "sine:amp=0.01,freq=1.3"
    duration_s: float = 10.0
    settle_s: float = 3.0
    plant_step_s: float = 0.001
    ecu_tick_s: float = 0.001
    sensor_period_s: float | None = None
    """None: SENS_ACCEL's GenMsgCycleTime from the DBC."""
    sensors: str = "realistic"
    seed: int = 1
    quantize: bool = True
    ideal_state: bool = False
    plant: QuarterCarParams = field(default_factory=QuarterCarParams)
    """The built-in plant's parameters (unused when ``fmu`` is given)."""
    ecu: EcuParams = field(default_factory=EcuParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    fmu: str | None = None
    """An FMI co-simulation FMU as the plant instead of the built-in quarter car (scalar loop
    only: rt_plant.fmu_plant.FmuPlant)."""
    fmu_map: str | None = None
    """The FMU's map file; None: the map the FMU carries."""

    def __post_init__(self) -> None:
        if not self.duration_s > 0:
            raise ConfigError(f"duration must be > 0 s, got {self.duration_s}")
        if not 0 <= self.settle_s < self.duration_s:
            raise ConfigError(f"settle time must be in [0, duration), got {self.settle_s}")
        if self.fmu_map is not None and self.fmu is None:
            raise ConfigError("an FMU map (fmu_map) needs an FMU (fmu)")


@dataclass(frozen=True)
class Schedule:
    """The step counts of a run: ``div`` plant steps of ``step_s`` and ``ecu_div`` ECU ticks
    per sensor period of ``sensor_period_s`` (s), ``n_periods`` periods, ``n_steps`` steps."""

    step_s: float
    sensor_period_s: float
    div: int
    ecu_div: int
    n_periods: int
    n_steps: int

    @classmethod
    def of(cls, config: SilConfig, db: BenchDatabase) -> Schedule:
        """The schedule of a configuration (sensor period from the DBC unless given)."""
        h = config.plant_step_s
        period_s = config.sensor_period_s or db.cycle_time_s(signals.SENS_ACCEL)
        div = steps_per_period(period_s, h, "sensor period")
        ecu_div = steps_per_period(period_s, config.ecu_tick_s, "sensor period")
        n_periods = math.ceil(round(config.duration_s / period_s, 9))
        return cls(h, period_s, div, ecu_div, n_periods, n_periods * div)

    @property
    def half_step_s(self) -> float:
        """h / 2 (s): the spacing of the time grid."""
        return self.step_s * 0.5

    def period_of(self, at_s: float) -> int:
        """The first sensor period k with k T_s >= at_s (at_s rounded to 1e-9 periods)."""
        return math.ceil(round(at_s / self.sensor_period_s, 9))

    def step_times_s(self) -> np.ndarray:
        """The start time (s) of every plant step, (2 n) (h / 2), shape (n_steps,)."""
        return np.arange(0, 2 * self.n_steps, 2, dtype=np.float64) * self.half_step_s


def controller_params(config: SilConfig, schedule: Schedule, strategy: str) -> ControllerParams:
    """The controller of a run: config.controller with the strategy, the sensor period and the
    ideal-state mode of the run."""
    return replace(
        config.controller,
        strategy=strategy,
        sample_period_s=schedule.sensor_period_s,
        ideal_state=config.ideal_state,
    )


def ecu_params(config: SilConfig, **overrides: Any) -> EcuParams:
    """The ECU of a run: config.ecu at the run's tick, with field overrides; ConfigError for an
    unknown field."""
    try:
        return replace(config.ecu, tick_s=config.ecu_tick_s, **overrides)
    except TypeError as exc:
        raise ConfigError(f"bad ECU parameter: {exc}") from None


def bus_quantizers(db: BenchDatabase) -> tuple[tuple[Quantizer, ...], Quantizer, Quantizer]:
    """The DBC quantization of what crosses the bus in the loop: the four sensors (in
    SensorSample order), the duty command and the reported current."""
    return (
        tuple(db.quantizer(message, name) for message, name in SENSOR_SIGNALS),
        db.quantizer(*DUTY_SIGNAL),
        db.quantizer(*CURRENT_SIGNAL),
    )
