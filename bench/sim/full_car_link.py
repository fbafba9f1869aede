"""The full car's loop frames under faults in its SIL: the sensor frames of one sample from the
plant to the controller, and DAMPER_CMD4 from the controller to the four-channel ECU, as the
controller node and the ECU node receive them while a BENCH_FAULT acts on them
(bench.sim.events.FULL_CAR_SIL_FAULT_TARGETS).

Sensor frames (the profile's: the FD profile's SENS_CAR, the classic one's SENS_BODY and
SENS_FL .. SENS_RR), the controller node's rules (controller.full_car_node, controller.node):

* DROP, CORRUPT_CRC, FREEZE_COUNTER: the frame is lost to the controller (it fails E2E, or a
  frozen counter repeats); a sample is whole only when every frame of it arrived, so the
  controller does not step and sends nothing this period.
* SUBSTITUTE <signal>: the signal reads ``amount`` as the injector writes it into the raw field
  (BenchDatabase.raw_quantizer); the controller's plausibility check may drop the frame
  (bench.sim.substitute_screen), and then the sample is lost as above.
* The deadline (bench.sim.sensor_deadline): when a frame has been lost for 10 sensor periods
  (20 ms on the FD profile) the controller is DEGRADED and sends the safe command (0 %, hard,
  on all four) every period until a whole sample arrives again.

DAMPER_CMD4 (every command the controller sends, the safe ones too):

* DROP: no frame this period; every channel ticks without a command (its timeout runs).
* CORRUPT_CRC, FREEZE_COUNTER: the frame fails the E2E check, an invalid command on every
  channel (the node's rule, ecu_sim.full_car_node).
* SUBSTITUTE PwmDuty<corner>: that channel's duty reads ``amount`` as the injector writes it
  (up to 102.3 % in a 10-bit field of 0.1 %); the frame passes E2E, and each channel judges
  its own duty (out of range: a range fault on that channel alone).
* DELAY: the frame comes ``amount`` ms later, in whole sensor periods, in order behind the
  commands still in flight (bench.sim.delay_line).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from bench.contract.dbc import BenchDatabase
from bench.contract.errors import ConfigError
from bench.contract.frame_group import FrameGroup
from bench.contract.signals import DAMPER_CMD4, FULL_CAR_DUTY_SIGNALS, FULL_CAR_SENSOR_SIGNALS
from bench.sim.command_faults import command_faults
from bench.sim.delay_line import DelayLine
from bench.sim.events import SilFault
from bench.sim.sensor_deadline import SensorDeadline
from bench.sim.substitute_screen import SubstituteScreen

__all__ = ["FullCarLink", "check_full_car_faults"]

SAFE_DUTIES = [0.0, 0.0, 0.0, 0.0]
"""The controller node's safe command while DEGRADED: 0 % (0 A, hard) on all four."""


def _sensor_frames(db: BenchDatabase) -> dict[str, tuple[int, ...]]:
    """The profile's sensor frames: name -> the positions of its signals in a sample
    (FULL_CAR_SENSOR_SIGNALS order)."""
    group = FrameGroup(db, FULL_CAR_SENSOR_SIGNALS, key="Counter")
    frames: dict[str, tuple[int, ...]] = {}
    for codec in group.codecs:
        carried = {s.name for s in codec.message.signals}
        frames[codec.name] = tuple(
            i for i, name in enumerate(FULL_CAR_SENSOR_SIGNALS) if name in carried
        )
    return frames


def check_full_car_faults(db: BenchDatabase, faults: Sequence[SilFault]) -> None:
    """ConfigError in one line for a full-car fault this profile cannot carry: a sensor frame
    it does not have, or a SUBSTITUTE of a signal that frame does not carry."""
    frames = _sensor_frames(db)
    for f in faults:
        if f.message == DAMPER_CMD4:
            continue
        positions = frames.get(f.message)
        if positions is None:
            raise ConfigError(
                f"{f.message} is not a sensor frame of this profile (its sensor frames: "
                f"{', '.join(frames)})"
            )
        names = [FULL_CAR_SENSOR_SIGNALS[i] for i in positions]
        if f.kind == "SUBSTITUTE" and f.signal not in names:
            raise ConfigError(
                f"SUBSTITUTE on {f.message} needs one of its signals ({', '.join(names)}), "
                f"got {f.signal!r}"
            )


class FullCarLink:
    """The loop's frames period by period while faults act, delayed commands are in flight or
    the controller is DEGRADED (:attr:`active`); between such periods every frame arrives."""

    def __init__(self, db: BenchDatabase, sensor_period_s: float, quantize: bool) -> None:
        self._period_s = sensor_period_s
        self._frames = _sensor_frames(db)
        self._screen = SubstituteScreen(db, list(self._frames), sensor_period_s)
        self._raw: dict[str, Callable[[float], float]] | None = None
        if quantize:
            self._raw = {
                name: db.raw_quantizer(db.signal_message(name), name).function()
                for name in (*FULL_CAR_SENSOR_SIGNALS, *FULL_CAR_DUTY_SIGNALS)
            }
        self._deadline = SensorDeadline(self._frames)
        self._delayed: DelayLine[list[float]] = DelayLine()

    @property
    def degraded(self) -> bool:
        """True while the controller sends safe commands (a sensor frame past its deadline)."""
        return self._deadline.degraded

    @property
    def active(self) -> bool:
        """True while delayed commands are in flight or the controller is DEGRADED."""
        return self._delayed.busy or self._deadline.degraded

    def _written(self, name: str, amount: float) -> float:
        return self._raw[name](amount) if self._raw is not None else amount

    def sample(
        self, period: int, measured: list[float], faults: Sequence[SilFault]
    ) -> list[float] | None:
        """The sample the controller steps on in ``period`` (substituted signals written in),
        or None when a frame of it is lost; keeps each frame's deadline."""
        lost: set[str] = set()
        sample = measured
        for f in faults:
            if f.message == DAMPER_CMD4:
                continue
            if f.kind != "SUBSTITUTE":
                lost.add(f.message)
                continue
            i = FULL_CAR_SENSOR_SIGNALS.index(f.signal)
            values = list(sample)
            values[i] = self._written(f.signal, f.amount)
            positions = self._frames[f.message]
            genuine = {FULL_CAR_SENSOR_SIGNALS[j]: measured[j] for j in positions}
            taken = {FULL_CAR_SENSOR_SIGNALS[j]: values[j] for j in positions}
            if not self._screen.passes(period, f.message, genuine, taken):
                lost.add(f.message)
            sample = values
        return sample if self._deadline.sample_whole(period, lost) else None

    def command(
        self, period: int, duties: list[float] | None, faults: Sequence[SilFault]
    ) -> tuple[list[float] | None, bool]:
        """(the four duties or None, E2E-valid) that reach the ECU in this period, for the
        duties the controller sent in it (None: it sent nothing)."""
        cmd = command_faults(faults, DAMPER_CMD4, self._period_s)
        if duties is None:
            return self._delayed.arrivals(period), cmd.valid
        if cmd.lost:
            return None, True
        for f in cmd.substitutes:
            duties = list(duties)
            duties[FULL_CAR_DUTY_SIGNALS.index(f.signal)] = self._written(f.signal, f.amount)
        return self._delayed.send(period, duties, cmd.delay_periods), cmd.valid

    def period(
        self,
        period: int,
        measured: list[float],
        faults: Sequence[SilFault],
        control: Callable[[list[float]], list[float]],
    ) -> tuple[list[float] | None, bool]:
        """One period: the sample through the sensor frames, ``control`` (the controller's
        step and the duty quantization) when it is whole, else the safe command while
        DEGRADED, then the command through DAMPER_CMD4."""
        sample = self.sample(period, measured, faults)
        if sample is not None:
            duties: list[float] | None = control(sample)
        else:
            duties = list(SAFE_DUTIES) if self.degraded else None
        return self.command(period, duties, faults)
