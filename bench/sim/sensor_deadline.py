"""The controller node's receive deadline of its sensor frames in SIL, shared by the quarter
car's link (bench.sim.events.FaultedLink) and the full car's (bench.sim.full_car_link).

A sample is whole when every sensor frame of it arrived usable (through E2E and plausibility).
When a frame has been lost for RX_TIMEOUT_CYCLES sensor periods in a row (20 ms) the node is
DEGRADED and sends the safe command (0 %, 0 A, hard) every command period, until a whole sample
arrives (controller.node.ControllerNode.check_deadline). The node polls its deadline in real
time, the SIL once a period (a loss of exactly RX_TIMEOUT_CYCLES - 1 periods may give the rig
one safe command more).
"""

from __future__ import annotations

from collections.abc import Iterable

from bench.runtime.node import RX_TIMEOUT_CYCLES

__all__ = ["SensorDeadline"]


class SensorDeadline:
    """Periods each sensor frame has been lost, and whether the controller is DEGRADED. It sees
    only the periods a link hands it; in the periods between, every frame arrived."""

    __slots__ = ("_frames", "_last_period", "_lost_for", "degraded")

    def __init__(self, frames: Iterable[str]) -> None:
        self._frames = tuple(frames)
        self._lost_for = dict.fromkeys(self._frames, 0)
        self._last_period = -2
        self.degraded = False
        """True while the controller sends safe commands (a sensor frame past its deadline)."""

    def sample_whole(self, period: int, lost: set[str]) -> bool:
        """Record the frames lost in ``period``; whether its sample is whole (then the
        controller is RUN again), else whether the deadline has passed (:attr:`degraded`)."""
        if period != self._last_period + 1:
            self._lost_for = dict.fromkeys(self._frames, 0)
        self._last_period = period
        for frame in self._frames:
            self._lost_for[frame] = self._lost_for[frame] + 1 if frame in lost else 0
        if not lost:
            self.degraded = False
            return True
        if max(self._lost_for.values()) >= RX_TIMEOUT_CYCLES:
            self.degraded = True
        return False
