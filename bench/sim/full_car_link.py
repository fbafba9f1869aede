"""The full car's command frame under faults in its SIL: DAMPER_CMD4 of one sensor period
from the controller to the four-channel ECU, as the ECU node receives it while a
BENCH_FAULT acts on it (bench.sim.events.FULL_CAR_SIL_FAULT_TARGETS).

* DROP: no frame this period; every channel ticks without a command (its timeout runs).
* CORRUPT_CRC, FREEZE_COUNTER: the frame fails the E2E check, an invalid command on every
  channel (the node's rule, ecu_sim.full_car_node).
* SUBSTITUTE PwmDuty<corner>: that channel's duty reads ``amount`` as the injector writes it
  into the raw field (BenchDatabase.raw_quantizer: up to 102.3 % in a 10-bit field of 0.1 %);
  the frame passes E2E, and each channel judges its own duty (out of range: a range fault on
  that channel alone).
* DELAY: the frame comes ``amount`` ms later, in whole sensor periods, in order behind the
  commands still in flight (the quarter car's rule, bench.sim.events.FaultedLink).

The controller steps on every sample: the full car's sensor frames take faults on the rig
only, so a sample is never lost here.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence

from bench.contract.signals import FULL_CAR_DUTY_SIGNALS
from bench.sim.events import SilFault

__all__ = ["FullCarCommandLink"]


class FullCarCommandLink:
    """DAMPER_CMD4 period by period while faults act or delayed commands are in flight."""

    def __init__(
        self, sensor_period_s: float, quantize_duty: Sequence[Callable[[float], float]] | None
    ) -> None:
        self._period_s = sensor_period_s
        self._quantize = quantize_duty
        self._delayed: deque[tuple[int, list[float]]] = deque()  # (due period, duties)

    @property
    def busy(self) -> bool:
        """True while delayed commands are in flight."""
        return bool(self._delayed)

    def command(
        self, period: int, duties: list[float], faults: Sequence[SilFault]
    ) -> tuple[list[float] | None, bool]:
        """(the four duties or None, E2E-valid) that reach the ECU in this period, for the
        duties the controller sent in it."""
        lost = False
        valid = True
        delay_periods = 0
        for f in faults:
            if f.kind == "DROP":
                lost = True
            elif f.kind == "DELAY":
                delay_periods = max(delay_periods, round(f.amount / 1e3 / self._period_s))
            elif f.kind == "SUBSTITUTE":
                i = FULL_CAR_DUTY_SIGNALS.index(f.signal)
                duties = list(duties)
                duties[i] = self._quantize[i](f.amount) if self._quantize else f.amount
            else:  # CORRUPT_CRC, FREEZE_COUNTER
                valid = False
        if lost:
            return None, True
        delayed = self._delayed
        out: list[float] | None = duties
        if delay_periods or delayed:  # in order behind the commands still in flight
            delayed.append((period + delay_periods, duties))
            out = None
        while delayed and delayed[0][0] <= period:
            out = delayed.popleft()[1]
        return out, valid
