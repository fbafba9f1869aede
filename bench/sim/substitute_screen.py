"""The controller node's plausibility check of sensor frames in SIL: a SUBSTITUTE fault writes a
value the node may drop (bench.contract.plausibility: range, and rate against the frame
before), and then the sample is lost as the node loses it. Shared by the quarter car's link
(bench.sim.events.FaultedLink) and the full car's (bench.sim.full_car_link).

The check runs on sample time (period index times the sensor period), as the node runs it. It
sees only the frames a SIL hands it while a fault acts; before judging a substituted frame
after a period it did not see, it is seeded with the genuine values one period earlier (genuine
samples always pass), so the rate check compares the substitute with the sample before.
"""

from __future__ import annotations

from bench.contract.dbc import BenchDatabase
from bench.contract.plausibility import PlausibilityCheck

__all__ = ["SubstituteScreen"]


class SubstituteScreen:
    """One PlausibilityCheck per sensor frame (``messages``: the frame names)."""

    __slots__ = ("_checks", "_period_s")

    def __init__(self, db: BenchDatabase, messages: list[str], sensor_period_s: float) -> None:
        self._period_s = sensor_period_s
        self._checks = {m: PlausibilityCheck(db, m, sensor_period_s) for m in messages}

    def passes(
        self,
        period: int,
        message: str,
        genuine: dict[str, float],
        values: dict[str, float],
    ) -> bool:
        """Whether the controller takes a frame of ``message`` carrying ``values`` (its signals
        by name, one substituted) in ``period``; ``genuine``: the same signals unfaulted."""
        check = self._checks[message]
        t_s = period * self._period_s
        if check.last_time_s < t_s - 1.5 * self._period_s:
            check.check(genuine, t_s - self._period_s)
        return check.check(values, t_s)
