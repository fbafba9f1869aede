"""The quarter car vectorized over B scenarios: the same equations, the same discrete matrices
and the same floating-point operations in the same order as :class:`rt_plant.model.QuarterCar`,
so scenario b of a batch equals a scalar plant fed the same inputs, bit for bit.

Layout, chosen for speed with numpy (every hot operation is a contiguous row operation):

* the state is ``state``, shape (4, B): rows z_B (m), z_W (m), v_B (m/s), v_W (m/s);
* the discrete matrices of every (current level, tire mode) pair are one table of shape
  (28, 2 L) (L current levels): column ``airborne * L + level``, row ``4 j + i`` holds the
  coefficient of input j (x_0..x_3, z_0, v_0, 1) in output row i. They are the scalar plant's
  own matrices (:meth:`QuarterCar.matrices`), not a second discretization;
* the coefficients in force are gathered into ``coefficients``, shape (28, B), once per
  change of level or mode (:meth:`select`), so a current held over several steps (one sensor
  period of the SIL lockstep) costs one gather, not one per step.

A step is then x_i <- ((((((c_0i x_0 + c_1i x_1) + c_2i x_2) + c_3i x_3) + c_4i z_0) + c_5i v_0)
+ c_6i), exactly the scalar left-to-right sum, evaluated for the four rows at once.

The damper map (:class:`rt_plant.model.DamperMap`) and the output equations
(:func:`rt_plant.model.plant_outputs`, :func:`rt_plant.model.tire_force_n`) are the scalar
plant's own, applied to arrays.
"""

from __future__ import annotations

import functools

import numpy as np
import numpy.typing as npt

from bench.contract.errors import check_batch_size
from rt_plant.model import (
    OutputConstants,
    QuarterCar,
    QuarterCarParams,
    check_step,
    damper_map,
    plant_outputs,
    tire_force_n,
)

__all__ = ["BatchQuarterCar", "step_table"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]

N_COEFFICIENTS = 28
"""4 outputs x (4 states + z_0 + v_0 + constant)."""


@functools.lru_cache(maxsize=8)
def step_table(
    params: QuarterCarParams, step_s: float, current_resolution_a: float
) -> tuple[FloatArray, int]:
    """The (28, 2 L) coefficient table described in the module docstring, and L.

    Built from the scalar plant's cached matrices, so both paths use identical numbers.
    Read-only; cached per process (about 80 ms to build for 1601 levels).
    """
    scalar = QuarterCar(params, step_s, current_resolution_a)
    n_levels = scalar.damper.top_level + 1
    rows = []
    for airborne in (False, True):
        for level in range(n_levels):
            ad, bd = scalar.matrices(level, airborne)
            rows.append(
                np.concatenate((np.reshape(ad, (4, 4)), np.reshape(bd, (4, 3))), axis=1)  # (i, j)
            )
    stacked = np.stack(rows)  # (2 L, 4, 7): [column, i, j]
    table = np.ascontiguousarray(stacked.transpose(2, 1, 0).reshape(N_COEFFICIENTS, -1))
    table.setflags(write=False)
    return table, n_levels


class BatchQuarterCar:
    """B quarter cars with shared parameters, stepped at once.

    ``state`` has shape (4, B) (see the module docstring); ``x`` is its (B, 4) view. Inputs are
    arrays of shape (B,) or broadcastable to it (e.g. shape (1,) when all scenarios share a
    road). Units as in :mod:`rt_plant.model`.
    """

    __slots__ = (
        "_airborne",
        "_constants",
        "_index",
        "_level",
        "_n_levels",
        "_next",
        "_table",
        "_tmp",
        "batch_size",
        "coefficients",
        "damper",
        "params",
        "state",
        "step_s",
    )

    def __init__(
        self,
        batch_size: int,
        params: QuarterCarParams | None = None,
        step_s: float = 0.001,
        current_resolution_a: float = 0.001,
    ) -> None:
        check_batch_size(batch_size)
        check_step(step_s)
        self.params = params or QuarterCarParams()
        self.step_s = step_s
        self.damper = damper_map(self.params, current_resolution_a)
        self._constants = OutputConstants.of(self.params)
        self.batch_size = batch_size
        self._table, self._n_levels = step_table(self.params, step_s, current_resolution_a)
        self.state: FloatArray = np.zeros((4, batch_size))
        self._next: FloatArray = np.zeros((4, batch_size))
        self._tmp: FloatArray = np.empty((4, batch_size))
        self.coefficients: FloatArray = np.empty((N_COEFFICIENTS, batch_size))
        self._index: IntArray = np.full(batch_size, -1, dtype=np.intp)
        self._level: IntArray = np.zeros(batch_size, dtype=np.intp)
        self._airborne: BoolArray = np.zeros(batch_size, dtype=bool)

    @property
    def x(self) -> FloatArray:
        """State as (B, 4) = [z_B, z_W, v_B, v_W] per scenario (a view of ``state``)."""
        return self.state.T

    def reset(self) -> None:
        """All scenarios back to static equilibrium."""
        self.state[:] = 0.0
        self._index = np.full(self.batch_size, -1, dtype=np.intp)

    def current_level(self, current_a: npt.ArrayLike) -> IntArray:
        """Level index per scenario, as QuarterCar.current_level (DamperMap.levels)."""
        return self.damper.levels(current_a)

    def damping_ns_per_m(self, level: IntArray) -> FloatArray:
        """k_B (Ns/m) of each level (DamperMap.damping_array)."""
        return self.damper.damping_array[level]

    def tire_force_n(self, z0_m: npt.ArrayLike, v0_mps: npt.ArrayLike) -> FloatArray:
        """Unclamped contact force per scenario (N, static load included), as
        QuarterCar.tire_force_n."""
        x = self.state
        force: FloatArray = tire_force_n(self._constants, x[1], x[3], z0_m, v0_mps)
        return force

    def select(self, level: IntArray, airborne: BoolArray) -> None:
        """Load the coefficients of (current level, tire mode) per scenario, re-gathering only
        the scenarios whose pair changed since the last call (all of them when many did)."""
        index = level + self._n_levels * airborne
        changed = np.flatnonzero(index != self._index)
        self._level = level
        self._airborne = airborne.copy()
        if changed.size == 0:
            return
        if 4 * changed.size >= self.batch_size:
            np.take(self._table, index, axis=1, out=self.coefficients, mode="clip")
        else:
            self.coefficients[:, changed] = self._table[:, index[changed]]
        self._index = index

    def select_mode(self, airborne: BoolArray) -> None:
        """As :meth:`select` with the levels of the last call: only a change of tire mode
        re-gathers (the current is held over a sensor period, the mode may change)."""
        changed = np.flatnonzero(airborne != self._airborne)
        if changed.size == 0:
            return
        new = airborne[changed]
        index = self._level[changed] + self._n_levels * new
        self.coefficients[:, changed] = self._table[:, index]
        self._index[changed] = index
        self._airborne[changed] = new

    def propagate(
        self,
        z0_mid_m: npt.ArrayLike,
        v0_mid_mps: npt.ArrayLike,
        out: FloatArray | None = None,
    ) -> None:
        """Advance one step with the coefficients selected, road at mid-step.

        ``out`` (4, B), optional: where to write the new state, which then becomes ``state``
        (the caller keeps the old state buffer); it must not be the current state.
        """
        c = self.coefficients
        x = self.state
        new = self._next if out is None else out
        tmp = self._tmp
        np.multiply(c[0:4], x[0], out=new)
        np.multiply(c[4:8], x[1], out=tmp)
        np.add(new, tmp, out=new)
        np.multiply(c[8:12], x[2], out=tmp)
        np.add(new, tmp, out=new)
        np.multiply(c[12:16], x[3], out=tmp)
        np.add(new, tmp, out=new)
        np.multiply(c[16:20], z0_mid_m, out=tmp)
        np.add(new, tmp, out=new)
        np.multiply(c[20:24], v0_mid_mps, out=tmp)
        np.add(new, tmp, out=new)
        np.add(new, c[24:28], out=new)
        if out is None:
            self._next = x
        self.state = new

    def step(
        self,
        current_a: npt.ArrayLike,
        z0_mid_m: npt.ArrayLike,
        v0_mid_mps: npt.ArrayLike,
        z0_m: npt.ArrayLike,
        v0_mps: npt.ArrayLike,
    ) -> None:
        """Advance all scenarios one step (arguments as QuarterCar.step, arrays of shape (B,)):
        the mode from the road at the step start, the propagation with the road at mid-step."""
        airborne = self.tire_force_n(z0_m, v0_mps) < 0.0
        self.select(self.current_level(current_a), airborne)
        self.propagate(z0_mid_m, v0_mid_mps)

    def outputs(
        self, current_a: npt.ArrayLike, z0_m: npt.ArrayLike, v0_mps: npt.ArrayLike
    ) -> FloatArray:
        """QuarterCar.outputs per scenario for valve currents (A) and the road now (m, m/s):
        (4, B) rows body accel (m/s^2), wheel accel (m/s^2), wheel load (N), spring travel (m)."""
        k_b = self.damping_ns_per_m(self.current_level(current_a))
        return np.stack(self.outputs_with(k_b, z0_m, v0_mps)[:4])

    def outputs_with(
        self, damping_ns_per_m: FloatArray, z0_m: npt.ArrayLike, v0_mps: npt.ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, BoolArray]:
        """plant_outputs per scenario for k_B in force (Ns/m, :meth:`damping_ns_per_m`): body
        accel, wheel accel, wheel load, spring travel, relative velocity, lift-off (the fields
        of QuarterCar.outputs), arrays of shape (B,)."""
        zb, zw, vb, vw = self.state
        return plant_outputs(self._constants, zb, zw, vb, vw, damping_ns_per_m, z0_m, v0_mps)
