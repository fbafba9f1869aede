"""Commands in flight under a DELAY fault in SIL, shared by the quarter car's link
(bench.sim.events.FaultedLink) and the full car's (bench.sim.full_car_link).

A command sent in period k with a delay of d whole sensor periods arrives in period k + d, in
order behind the commands still in flight (a frame never overtakes an earlier one, as on the
bus behind the injector's queue); when several arrive in one period the receiver takes the
newest, as an ECU that reads its command once a tick does.
"""

from __future__ import annotations

from collections import deque
from typing import Generic, TypeVar

__all__ = ["DelayLine"]

T = TypeVar("T")


class DelayLine(Generic[T]):
    """The commands in flight, as (due period, command)."""

    __slots__ = ("_queue",)

    def __init__(self) -> None:
        self._queue: deque[tuple[int, T]] = deque()

    @property
    def busy(self) -> bool:
        """True while commands are in flight."""
        return bool(self._queue)

    def send(self, period: int, command: T, delay_periods: int) -> T | None:
        """``command`` sent in ``period`` with ``delay_periods`` of delay: what arrives in this
        period (the command itself when nothing is in flight and there is no delay)."""
        if not delay_periods and not self._queue:
            return command
        self._queue.append((period + delay_periods, command))
        return self.arrivals(period)

    def arrivals(self, period: int) -> T | None:
        """The newest command due by ``period`` (None: none), taking every due one off."""
        out: T | None = None
        queue = self._queue
        while queue and queue[0][0] <= period:
            out = queue.popleft()[1]
        return out
