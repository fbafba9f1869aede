"""A four-channel damper drive unit, one ECU for the four dampers of a CDC system (FL, FR, RL,
RR): each channel is an :class:`ecu_sim.driver.EcuDriver` with its own parameters (lag, dead
time, command timeout and fail-safe, fault bits, counters), so every rule of the one-channel
ECU holds per channel. :class:`BatchFourChannelEcu` is the twin over B cars: the channels that
share parameters run as lanes of one :class:`ecu_sim.batch.BatchEcu`, so channel c of car b
equals the scalar unit's channel c fed the same duties, bit for bit (BatchEcu's guarantee).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from bench.contract.errors import ConfigError
from bench.contract.signals import DamperStatus
from ecu_sim.batch import BatchEcu
from ecu_sim.driver import EcuDriver, EcuParams

__all__ = ["N_CHANNELS", "BatchFourChannelEcu", "FourChannelEcu", "channel_params"]

N_CHANNELS = 4
FloatArray = npt.NDArray[np.float64]


def channel_params(params: EcuParams | Sequence[EcuParams] | None) -> tuple[EcuParams, ...]:
    """Four channels' parameters from one EcuParams (shared), four, or None (defaults)."""
    if params is None:
        return (EcuParams(),) * N_CHANNELS
    if isinstance(params, EcuParams):
        return (params,) * N_CHANNELS
    chans = tuple(params)
    if len(chans) != N_CHANNELS or not all(isinstance(p, EcuParams) for p in chans):
        raise ConfigError("a four-channel ECU needs one EcuParams or four (FL, FR, RL, RR)")
    return chans


class FourChannelEcu:
    """Four damper channels stepped together once per tick."""

    __slots__ = ("_steps", "channels")

    def __init__(self, params: EcuParams | Sequence[EcuParams] | None = None) -> None:
        self.channels = tuple(EcuDriver(p) for p in channel_params(params))
        self._steps = [c.step_current_a for c in self.channels]

    def reset(self) -> None:
        """Every channel back to its start state (FAILSAFE, 0 A)."""
        for c in self.channels:
            c.reset()

    def step_currents_a(
        self, duties_pct: Sequence[float | None] | None, valid: bool = True
    ) -> list[float]:
        """Advance every channel one tick; the four currents (A). ``duties_pct``: the duty (%)
        of each channel's newest command (None: none for that channel) or None for a tick
        without a command frame; ``valid`` False when the frame failed its E2E check."""
        s = self._steps
        if duties_pct is None:
            return [s[0](None), s[1](None), s[2](None), s[3](None)]
        d = duties_pct
        return [s[0](d[0], valid), s[1](d[1], valid), s[2](d[2], valid), s[3](d[3], valid)]

    def status(self) -> list[DamperStatus]:
        """Each channel's DAMPER_STATE content after the last tick."""
        return [c.status() for c in self.channels]

    def set_param(self, name: str, value: float, channel: int | None = None) -> None:
        """A runtime parameter (EcuDriver.set_param names) on one channel (0..3) or all."""
        targets = self.channels if channel is None else (self.channels[channel],)
        for c in targets:
            c.set_param(name, value)


class BatchFourChannelEcu:
    """B four-channel units; duties and currents are (4, B) arrays (rows FL, FR, RL, RR)."""

    def __init__(
        self, params: EcuParams | Sequence[EcuParams] | None = None, batch_size: int = 1
    ) -> None:
        chans = channel_params(params)
        self.batch_size = batch_size
        groups: dict[EcuParams, list[int]] = {}
        for i, p in enumerate(chans):
            groups.setdefault(p, []).append(i)
        self._groups = [
            (_rows(rows), BatchEcu(p, len(rows) * batch_size)) for p, rows in groups.items()
        ]
        self.current_a: FloatArray = np.zeros((N_CHANNELS, batch_size))

    def reset(self) -> None:
        """Every lane of every channel back to its start state."""
        for _, ecu in self._groups:
            ecu.reset()
        self.current_a = np.zeros((N_CHANNELS, self.batch_size))

    @property
    def timeouts(self) -> npt.NDArray[np.int64]:
        """Fail-safe entries by command timeout per channel and car, (4, B)."""
        out = np.zeros((N_CHANNELS, self.batch_size), dtype=np.int64)
        for rows, ecu in self._groups:
            out[rows] = ecu.timeouts.reshape(-1, self.batch_size)
        return out

    def step(self, duty_pct: npt.ArrayLike | None) -> FloatArray:
        """One tick for every channel of every car; the currents (A, (4, B), a new array)."""
        out = np.empty((N_CHANNELS, self.batch_size))
        duties = None if duty_pct is None else np.asarray(duty_pct, dtype=np.float64)
        for rows, ecu in self._groups:
            lane_duty = None if duties is None else duties[rows].reshape(-1)
            out[rows] = ecu.step(lane_duty).reshape(-1, self.batch_size)
        self.current_a = out
        return out


def _rows(rows: list[int]) -> slice | list[int]:
    """A group's channels as a slice when they are consecutive (a view, not a copy, of the
    duties' rows), else the list."""
    if rows == list(range(rows[0], rows[-1] + 1)):
        return slice(rows[0], rows[-1] + 1)
    return rows
