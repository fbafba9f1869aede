"""What a full-car SIL run is: its configuration (:class:`FullCarSilConfig`), the bus signals
its values cross (:data:`FULL_CAR_BUS_SIGNALS`) and the cores' parameters it implies. Shared by
the scalar loop (:mod:`bench.sim.full_car_loop`) and the batch (:mod:`bench.sim.full_car_batch`).

The lockstep schedule is the quarter car's (:mod:`bench.sim.config`), per sensor period k:
sample the fifteen sensors at t_k (bus quantization) -> the four corner laws -> four duties
(quantized) -> the four-channel ECU's first tick of the period with them, its currents
quantized -> the plant's steps over the period with those currents.

Bus quantization and sensor period come from a full-car DBC (dbc/full_car_fd.dbc by default,
or dbc/full_car_classic.dbc): every value that crosses the bus is quantized with its DBC signal,
named in one table, :data:`FULL_CAR_BUS_SIGNALS` (value -> signal; the message is whichever of
the profile's frames carries it), and the sensor period is the cycle time of the frame that
carries BodyAccelFL (2 ms in the FD profile, 4 ms in the classic one). Both profiles have the
quarter car's scales and ranges.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from bench.contract.dbc import BenchDatabase
from bench.contract.errors import ConfigError
from bench.contract.quantize import Quantizer
from bench.sim.config import Schedule, SilConfig, controller_params
from controller.core import ControllerParams
from controller.full_car import FULL_CAR_STRATEGIES, FullCarControllerParams
from ecu_sim.driver import EcuParams
from ecu_sim.four_channel import channel_params
from rt_plant.full_car import CORNERS, FullCarParams
from rt_plant.full_car_sensors import BODY_SENSOR_CORNERS, FULL_CAR_SENSOR_CHANNELS

__all__ = [
    "CURRENT_SIGNALS",
    "DUTY_SIGNALS",
    "FULL_CAR_BUS_SIGNALS",
    "SENSOR_PERIOD_SIGNAL",
    "FullCarQuantizers",
    "FullCarSilConfig",
    "bus_signal",
    "check_strategy",
    "full_car_controller_params",
    "full_car_quantizers",
]

DUTY_SIGNALS = tuple(f"duty_{c.lower()}" for c in CORNERS)
CURRENT_SIGNALS = tuple(f"current_{c.lower()}" for c in CORNERS)


def _dbc_name(channel: str) -> str:
    """body_accel_fl -> BodyAccelFL: a channel's signal in the full-car DBCs."""
    kind, corner = channel.rsplit("_", 1)
    return "".join(part.capitalize() for part in kind.split("_")) + corner.upper()


FULL_CAR_BUS_SIGNALS: dict[str, str] = {
    **{name: _dbc_name(name) for name in FULL_CAR_SENSOR_CHANNELS},
    **{name: f"PwmDuty{c}" for name, c in zip(DUTY_SIGNALS, CORNERS, strict=True)},
    **{name: f"Current{c}" for name, c in zip(CURRENT_SIGNALS, CORNERS, strict=True)},
}
"""Every value of the full car's loop that crosses the bus -> its signal in a full-car DBC
(signals.FULL_CAR_SIGNALS; the message from BenchDatabase.signal_message)."""
SENSOR_PERIOD_SIGNAL = "BodyAccelFL"
"""The signal whose frame's cycle time is the loop's sensor period."""


def bus_signal(db: BenchDatabase, name: str) -> tuple[str, str]:
    """(message, signal) of a value of FULL_CAR_BUS_SIGNALS in a full-car DBC."""
    signal = FULL_CAR_BUS_SIGNALS[name]
    return db.signal_message(signal), signal


@dataclass(frozen=True)
class FullCarSilConfig:
    """One full-car SIL scenario; times in s. ``road`` is a wheel-road spec
    (:func:`rt_plant.road_wheels.make_wheel_roads`); ``ecu`` one EcuParams for all four
    channels or four; ``controller`` the base of every corner's law (the corners' static loads
    and the geometry come from ``vehicle``); ``modal_gains`` of the modal skyhook."""

    road: str = "iso:class=C,speed=20,seed=1"
    duration_s: float = 10.0
    settle_s: float = 3.0
    plant_step_s: float = 0.001
    ecu_tick_s: float = 0.001
    sensor_period_s: float | None = None
    sensors: str = "realistic"
    seed: int = 1
    quantize: bool = True
    ideal_state: bool = False
    vehicle: FullCarParams = field(default_factory=FullCarParams)
    ecu: EcuParams | tuple[EcuParams, ...] = field(default_factory=EcuParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    modal_gains: tuple[float, float, float] = (1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        self.timing()  # the checks of the quarter car's configuration
        channel_params(self.ecu)

    def timing(self) -> SilConfig:
        """The run settings the quarter car's schedule helpers take (its own road and plant
        fields are not used)."""
        return SilConfig(
            duration_s=self.duration_s,
            settle_s=self.settle_s,
            plant_step_s=self.plant_step_s,
            ecu_tick_s=self.ecu_tick_s,
            sensor_period_s=self.sensor_period_s,
            sensors=self.sensors,
            seed=self.seed,
            quantize=self.quantize,
            ideal_state=self.ideal_state,
            controller=self.controller,
        )

    def schedule(self, db: BenchDatabase) -> Schedule:
        """The lockstep's step counts (sensor period from a full-car DBC unless given: the
        cycle time of the frame that carries SENSOR_PERIOD_SIGNAL)."""
        db.require_vehicle("full")
        timing = self.timing()
        if timing.sensor_period_s is None:
            period_s = db.cycle_time_s(db.signal_message(SENSOR_PERIOD_SIGNAL))
            timing = replace(timing, sensor_period_s=period_s)
        return Schedule.of(timing, db)

    def ecu_channels(self) -> tuple[EcuParams, ...]:
        """The four channels' parameters at the run's tick."""
        return tuple(replace(p, tick_s=self.ecu_tick_s) for p in channel_params(self.ecu))


def full_car_controller_params(
    config: FullCarSilConfig, schedule: Schedule, strategy: str | tuple[str, ...]
) -> FullCarControllerParams:
    """The controller of a run: one strategy for all corners or four, the run's period and
    ideal-state mode, the vehicle's geometry and static loads as its calibration."""
    check_strategy(strategy)
    names = (strategy,) * 4 if isinstance(strategy, str) else tuple(strategy)
    base = controller_params(config.timing(), schedule, "skyhook")
    vehicle = config.vehicle
    return FullCarControllerParams(
        base=base,
        strategy=names[0],
        corner_strategies=names if len(set(names)) > 1 else None,
        corner_positions_m=vehicle.positions_m,
        sensor_corners=BODY_SENSOR_CORNERS,
        static_loads_n=vehicle.static_wheel_loads_n,
        modal_gains=config.modal_gains,
        body_mass_kg=vehicle.mass_kg,
        pitch_inertia_kg_m2=vehicle.pitch_inertia_kg_m2,
        roll_inertia_kg_m2=vehicle.roll_inertia_kg_m2,
    )


@dataclass(frozen=True)
class FullCarQuantizers:
    """The bus quantization of the loop: sensors (15, channel order), duties and currents (4)."""

    sensors: tuple[Quantizer, ...]
    duties: tuple[Quantizer, ...]
    currents: tuple[Quantizer, ...]


def full_car_quantizers(db: BenchDatabase) -> FullCarQuantizers:
    """The quantizers of FULL_CAR_BUS_SIGNALS from the DBC."""

    def of(names: tuple[str, ...]) -> tuple[Quantizer, ...]:
        return tuple(db.quantizer(*bus_signal(db, n)) for n in names)

    return FullCarQuantizers(of(FULL_CAR_SENSOR_CHANNELS), of(DUTY_SIGNALS), of(CURRENT_SIGNALS))


def check_strategy(strategy: Any) -> None:
    """ConfigError unless a strategy name (or four, one per corner) of FULL_CAR_STRATEGIES."""
    names = (strategy,) if isinstance(strategy, str) else tuple(strategy)
    if len(names) not in (1, 4):
        raise ConfigError(f"one strategy or four (FL, FR, RL, RR), got {len(names)}")
    for name in names:
        if name not in FULL_CAR_STRATEGIES:
            raise ConfigError(
                f"unknown strategy {name!r}; choose from {', '.join(FULL_CAR_STRATEGIES)}"
            )
