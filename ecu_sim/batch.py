"""The damper drive unit of :mod:`ecu_sim.driver`, vectorised over B independent lanes.

For batch SIL runs (parameter sweeps, Monte Carlo). A tick either brings a frame to every lane
(:meth:`BatchEcu.step` with duties) or to none (``step(None)``: the ticks between commands of
the lockstep schedule); frames always pass E2E, so there are no invalid frames. Duty map (both
modes), dead time, exact first-order lag, the start-up fail-safe, the out-of-range duty rule
(keep the previous target; persistent range errors time out to fail-safe), the command timeout
and the recovery after ``recover_good_cmds`` good commands follow EcuDriver exactly, through
the same kernels (:meth:`EcuParams.target_of_duty`, :func:`ecu_sim.driver.lag_step`,
:func:`ecu_sim.driver.silent_tick`), so lane b equals ``EcuDriver.step_current_a`` fed with the
same duties (or None), to the last bit. Not modelled per lane: the fault bits other than the
timeout count, the current-deviation check and DamperState.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from bench.contract.errors import ConfigError, check_batch_size
from ecu_sim.driver import EcuParams, lag_step, silent_tick

__all__ = ["BatchEcu"]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


class BatchEcu:
    """B damper drive units with shared parameters, stepped together once per tick."""

    __slots__ = (
        "_alpha",
        "_delay",
        "_failsafe",
        "_head",
        "_params",
        "_since_good",
        "_streak",
        "_target_a",
        "_timeout_latched",
        "batch_size",
        "current_a",
        "timeouts",
    )

    def __init__(self, params: EcuParams | None = None, batch_size: int = 1) -> None:
        """Build ``batch_size`` lanes in the start state (FAILSAFE, 0 A)."""
        check_batch_size(batch_size)
        self._params = params if params is not None else EcuParams()
        self.batch_size = batch_size
        self._alpha = self._params.alpha
        self.reset()

    @property
    def params(self) -> EcuParams:
        """Parameters shared by all lanes."""
        return self._params

    def reset(self) -> None:
        """All lanes back to the start state: FAILSAFE, 0 A, empty delay line."""
        b = self.batch_size
        self.current_a: FloatArray = np.zeros(b)
        self._target_a: FloatArray = np.zeros(b)
        # Ring of dead_time_ticks + 1 rows; row _head holds the oldest entry.
        self._delay: FloatArray = np.zeros((self._params.dead_time_ticks + 1, b))
        self._head = 0
        self._failsafe = np.ones(b, dtype=bool)
        self._timeout_latched = np.zeros(b, dtype=bool)
        self._since_good = np.zeros(b, dtype=np.int64)
        self._streak = np.zeros(b, dtype=np.int64)
        self.timeouts = np.zeros(b, dtype=np.int64)

    @property
    def target_current_a(self) -> FloatArray:
        """Commanded target current per lane (A), before dead time and lag."""
        return self._target_a

    @property
    def in_failsafe(self) -> BoolArray:
        """Per lane: True while the lane holds the fail-safe 0 A target."""
        return self._failsafe

    def step(self, duty_pct: npt.ArrayLike | None) -> FloatArray:
        """Advance all lanes one tick and return the valve currents (A, shape (B,)) at its end.

        ``duty_pct``: the duties (%, shape (B,)) of the frames of this tick, or None for a tick
        without any frame (EcuDriver.step_current_a(None)). The returned array is the lanes'
        current from now on (a new one each tick): read it, do not write to it.
        """
        if duty_pct is None:
            self._silent()
        else:
            self._command(duty_pct)
        # Dead time: overwrite the oldest row with the new target, then read the oldest
        # remaining row, written dead_time_ticks ticks ago (the new target itself when 0).
        self._delay[self._head] = self._target_a
        self._head = (self._head + 1) % self._delay.shape[0]
        self.current_a = lag_step(self.current_a, self._delay[self._head], self._alpha)
        return self.current_a

    def _silent(self) -> None:
        """The bookkeeping of a tick without a frame on any lane."""
        since, timed_out, fires = silent_tick(
            self._since_good, self._params.cmd_timeout_ticks, self._timeout_latched
        )
        self._since_good = since
        if timed_out.any():
            self._time_out(timed_out, fires)

    def _command(self, duty_pct: npt.ArrayLike) -> None:
        """The bookkeeping of a tick with a frame on every lane."""
        p = self._params
        duty = np.asarray(duty_pct, dtype=np.float64)
        if duty.shape != (self.batch_size,):
            raise ConfigError(f"duty_pct must have shape ({self.batch_size},), got {duty.shape}")
        with np.errstate(invalid="ignore"):
            good = (duty >= 0.0) & (duty <= 100.0)  # False for NaN
            mapped = p.target_of_duty(duty)
        # As EcuDriver: a good frame resets the silence count and grows the streak (which
        # leaves fail-safe at recover_good_cmds); a range error counts as silence and breaks
        # the streak.
        silent = ~good
        since, timed_out, fires = silent_tick(
            self._since_good, p.cmd_timeout_ticks, self._timeout_latched
        )
        self._since_good = np.where(good, 0, since)
        self._streak = np.where(good, self._streak + 1, 0)
        leave = self._failsafe & good & (self._streak >= p.recover_good_cmds)
        self._failsafe = self._failsafe & ~leave
        self._timeout_latched = self._timeout_latched & ~leave
        self._target_a = np.where(good & ~self._failsafe, mapped, self._target_a)
        self._time_out(timed_out & silent, fires & silent)

    def _time_out(self, timed_out: BoolArray, fires: BoolArray) -> None:
        """Lanes in timeout restart their streak; where it fires they fail safe (0 A)."""
        self._streak = np.where(timed_out, 0, self._streak)
        self.timeouts += fires & ~self._failsafe
        self._failsafe = self._failsafe | fires
        self._timeout_latched = self._timeout_latched | fires
        self._target_a = np.where(fires, 0.0, self._target_a)
