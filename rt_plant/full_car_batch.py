"""The full car vectorized over B vehicles: the equations and Taylor degree of
:mod:`rt_plant.full_car_zoh`, stepped as the *action* of the exact step on the states of all B
lanes at once, so that no per-vehicle matrix is ever formed (B vehicles have B new damper
tuples every sensor period; forming B matrices of 14 x 23 would cost d products of 14 x 14 per
vehicle and period).

One step, per lane: x' = x + h phi_1(X)(X x + f) with X = A(k, mode) h and f = B u h, and
phi_1 the same degree-(d - 1) Taylor polynomial as the scalar plant's, evaluated by Horner:
r = w; r = w + X r / n for n = d .. 2; x' = x + r, w = X x + f. Each application of X is

* one product of a constant (18, 14) matrix with the (14, B) states: the matrix without
  dampers and with every tire in contact (14 rows) and each damper's relative velocity c_i
  (4 rows), scaled by 1 / n;
* the dampers: the lanes' k_B,i (Ns/m) times c_i r, then one product of a constant (7, 4)
  matrix (the dampers' directions) added to the rate rows;
* only while some lane has a tire lifted off: a (4, 14) product for what those tires no
  longer pull (t_i r: h c_W / m_W at z_Wi, h k_W / m_W at v_Wi), times 1.0 on the lifted
  lanes, added to the wheels' rate rows.

So a step is d products of (18, 14) by (14, B) and d of (7, 4) by (4, B) plus elementwise
work, all of it shared by the lanes. The scalar plant evaluates the same polynomial as a matrix
(Horner in X, then one product), so the two agree to rounding, not bit for bit (measured in
tests/unit/rt_plant/test_full_car.py). The damper maps are the scalar plant's own, on arrays;
the outputs are :func:`rt_plant.full_car.full_car_outputs`'s formulas as products over the
four corners (:mod:`rt_plant.full_car_batch_outputs`), to rounding too.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from bench.contract.errors import ConfigError
from rt_plant.full_car import (
    N_DOF,
    N_STATES,
    FullCarConstants,
    FullCarOutputs,
    FullCarParams,
)
from rt_plant.full_car_batch_outputs import BatchOutputKernel
from rt_plant.full_car_zoh import zoh_parts
from rt_plant.model import check_step, damper_map

__all__ = ["BatchFullCar"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]


class BatchFullCar:
    """B full cars with shared parameters, stepped at once.

    ``state`` has shape (14, B) (rows as the scalar plant's ``x``). Per-corner inputs are
    arrays of shape (4, B) (rows FL, FR, RL, RR; a shape (4, 1) road broadcasts to every lane).
    Units as in :mod:`rt_plant.full_car`.
    """

    __slots__ = (
        "_big",
        "_columns",
        "_constants",
        "_damping",
        "_forcing",
        "_lift",
        "_lift_gain",
        "_lifted",
        "_next",
        "_operators",
        "_r",
        "_static",
        "_tire_c",
        "_tire_gain_v",
        "_tire_gain_z",
        "_tire_k",
        "_tmp",
        "_w",
        "batch_size",
        "dampers",
        "degree",
        "output_kernel",
        "params",
        "state",
        "step_s",
    )

    def __init__(
        self,
        batch_size: int,
        params: FullCarParams | None = None,
        step_s: float = 0.001,
        current_resolution_a: float = 0.001,
    ) -> None:
        if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
            raise ConfigError(f"batch_size must be an integer >= 1, got {batch_size!r}")
        check_step(step_s)
        self.params = params or FullCarParams()
        self.step_s = step_s
        self.batch_size = batch_size
        parts = zoh_parts(self.params, step_s)
        self.degree = parts.degree
        self.dampers = tuple(damper_map(c, current_resolution_a) for c in self.params.corners)
        self._constants = FullCarConstants.of(self.params)
        self.output_kernel = BatchOutputKernel(self._constants)
        rows = np.vstack((parts.base[0], parts.c_rows[:4]))  # (18, 14)
        # Per application (the first unscaled, then n = d .. 2 scaled by 1 / n): the matrix
        # without dampers and with every tire in contact, the dampers' relative velocities
        # (18 rows), and the lifted tires' rows (4).
        scales = [1.0] + [1.0 / n for n in range(self.degree, 1, -1)]
        self._operators = [
            (np.ascontiguousarray(rows * s), np.ascontiguousarray(parts.c_rows[4:] * s))
            for s in scales
        ]
        self._columns = np.ascontiguousarray(parts.b_columns[:, :4])  # (7, 4)
        self._tire_gain_z = parts.tire_gain_z.reshape(4, 1)
        self._tire_gain_v = parts.tire_gain_v.reshape(4, 1)
        self._lift_gain = parts.lift_gain.reshape(4, 1)
        c = self._constants
        self._static = np.array(c.static_wheel_load_n).reshape(4, 1)
        self._tire_c = np.array(c.tire_stiffness_n_per_m).reshape(4, 1)
        self._tire_k = np.array(c.tire_damping_ns_per_m).reshape(4, 1)
        b = batch_size
        self.state: FloatArray = np.zeros((N_STATES, b))
        self._next: FloatArray = np.zeros((N_STATES, b))
        self._big = np.empty((N_STATES + 4, b))
        self._r = np.empty((N_STATES, b))
        self._w = np.empty((N_STATES, b))
        self._tmp = np.empty((N_DOF, b))
        self._lift = np.empty((4, b))
        self._damping = np.zeros((4, b))
        self._lifted = np.zeros((4, b))
        self._forcing = np.zeros((N_STATES, b))

    @property
    def constants(self) -> FullCarConstants:
        """The output kernel's constants of these cars."""
        return self._constants

    def reset(self) -> None:
        """All vehicles back to static equilibrium."""
        self.state[:] = 0.0

    def damping_ns_per_m(self, currents_a: npt.ArrayLike) -> FloatArray:
        """k_B (Ns/m) per corner and lane, (4, B), for valve currents (A) (4, B): each
        corner's damper map (DamperMap.damping_at), as the scalar plant."""
        currents = np.asarray(currents_a, dtype=np.float64)
        if len(currents) == 4 and all(d is self.dampers[0] for d in self.dampers):
            return self.dampers[0].damping_at(currents)  # one map for the four (shared)
        return np.stack([d.damping_at(currents[i]) for i, d in enumerate(self.dampers)])

    def lifted(self, z0_m: FloatArray, v0_mps: FloatArray) -> npt.NDArray[np.bool_]:
        """(4, B): tire i's force would be negative now (lift-off), from the road (4, B)."""
        x = self.state
        force = z0_m - x[3:7]
        force *= self._tire_c
        force += self._static
        damping = v0_mps - x[N_DOF + 3 : N_DOF + 7]
        damping *= self._tire_k
        force += damping
        off: npt.NDArray[np.bool_] = force < 0.0
        return off

    def set_dampers(self, damping_ns_per_m: FloatArray) -> None:
        """The k_B (Ns/m, (4, B)) of the next steps (held over a sensor period)."""
        self._damping[:] = damping_ns_per_m

    def step(
        self,
        z0_mid_m: FloatArray,
        v0_mid_mps: FloatArray,
        lifted: npt.NDArray[np.bool_],
    ) -> None:
        """Advance every lane one step with the dampers of :meth:`set_dampers`, the tire modes
        ``lifted`` (4, B) (decided at the step start, :meth:`lifted`) and the road at mid-step
        (4, B). ``state`` becomes a new buffer (the caller may keep the old one)."""
        f = self._forcing
        any_lifted = bool(lifted.any())
        road = z0_mid_m * self._tire_gain_z
        road += v0_mid_mps * self._tire_gain_v
        if any_lifted:  # a lifted tire carries nothing: -F_static instead of the road
            road = np.where(lifted, self._lift_gain, road)
            np.copyto(self._lifted, lifted)
        f[N_DOF + 3 :] = road
        self._propagate(any_lifted)

    def _apply(self, op: FloatArray, tires: FloatArray, v: FloatArray, lifted: bool) -> None:
        """self._big[:14] = X v scaled as ``op`` (one of self._operators)."""
        big, tmp = self._big, self._tmp
        dampers, rates = big[N_STATES:], big[N_DOF:N_STATES]
        np.matmul(op, v, out=big)  # X v without dampers, all tires in contact; c_i v
        dampers *= self._damping
        np.matmul(self._columns, dampers, out=tmp)
        rates += tmp
        if lifted:  # what the lifted tires no longer pull
            lift = self._lift
            np.matmul(tires, v, out=lift)
            lift *= self._lifted
            rates[3:] += lift

    def _propagate(self, lifted: bool) -> None:
        x, out, r, w = self.state, self._next, self._r, self._w
        xv = self._big[:N_STATES]
        ops = self._operators
        self._apply(*ops[0], x, lifted)
        np.add(xv, self._forcing, out=w)
        r[:] = w
        for op, tires in ops[1:]:
            self._apply(op, tires, r, lifted)
            np.add(xv, w, out=r)
        np.add(x, r, out=out)
        self._next = x
        self.state = out

    def outputs(
        self,
        damping_ns_per_m: FloatArray,
        z0_m: FloatArray,
        v0_mps: FloatArray,
    ) -> FullCarOutputs:
        """The outputs per lane now (arrays of shape (B,), :class:`BatchOutputKernel`), for
        k_B (4, B) and the road (4, B or 1)."""
        return self.output_kernel(self.state, damping_ns_per_m, z0_m, v0_mps)
