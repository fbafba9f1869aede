"""What the faults acting in one period do to the command frame in SIL: DAMPER_CMD of the
quarter car (bench.sim.events.FaultedLink) and DAMPER_CMD4 of the full car
(bench.sim.full_car_link.FullCarLink), read the same way for both.

DROP: no frame this period. CORRUPT_CRC, FREEZE_COUNTER: the frame fails the receiver's E2E
check. DELAY: ``amount`` ms, in whole sensor periods (the longest of several). SUBSTITUTE (one
duty of DAMPER_CMD4): kept for the link, which writes the value into its duty.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from bench.sim.events import SilFault

__all__ = ["CommandFaults", "command_faults"]


@dataclass(frozen=True)
class CommandFaults:
    """The command frame of one period: ``lost`` (DROP), ``valid`` (False: it fails E2E),
    ``delay_periods`` (sensor periods), ``substitutes`` (the SUBSTITUTE faults on it)."""

    lost: bool = False
    valid: bool = True
    delay_periods: int = 0
    substitutes: tuple[SilFault, ...] = ()


NO_FAULT = CommandFaults()


def command_faults(faults: Sequence[SilFault], message: str, period_s: float) -> CommandFaults:
    """The faults among ``faults`` on the command frame ``message``, sensor period
    ``period_s`` (s)."""
    on_command = [f for f in faults if f.message == message]
    if not on_command:
        return NO_FAULT
    delays = [round(f.amount / 1e3 / period_s) for f in on_command if f.kind == "DELAY"]
    return CommandFaults(
        lost=any(f.kind == "DROP" for f in on_command),
        valid=not any(f.kind in ("CORRUPT_CRC", "FREEZE_COUNTER") for f in on_command),
        delay_periods=max(delays, default=0),
        substitutes=tuple(f for f in on_command if f.kind == "SUBSTITUTE"),
    )
