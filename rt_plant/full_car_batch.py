"""The full car vectorized over B vehicles: the equations and Taylor degree of
:mod:`rt_plant.full_car_zoh`, stepped as the *action* of the exact step on the states of all B
lanes at once, so that no per-vehicle matrix is ever formed (B vehicles have B new damper
tuples every sensor period; forming B matrices of 14 x 23 would cost d products of 14 x 14 per
vehicle and period).

One step, per lane: x' = x + h phi_1(X)(X x + f) with X = A(k, mode) h and f = B u h, and
phi_1 the same degree-(d - 1) Taylor polynomial as the scalar plant's, evaluated by Horner:
r = w; r = w + X r / n for n = d .. 2; x' = x + r, w = X x + f.

X is the matrix without dampers and with every tire in contact, A_0 h, plus rank-one terms on
the rate rows: sum_i k_B,i b_i c_i^T (c_i r is corner i's relative velocity, b_i the damper
force's direction) and, for each tire lifted off, e_i t_i^T (what that tire no longer pulls:
t_i r = h c_W / m_W z_Wi + h k_W / m_W v_Wi, added to wheel i's rate). So Horner carries each
vector as an augmented one, [r; p; q] standing for r + sum_i p_i b_i + sum_i q_i e_i: one
application of X is then one product of a constant matrix [A_0 h; C; T] [I | b | e] (scaled by
1 / n) with the (22, B) augmented vectors, after which the lanes' own coefficients scale the
factor rows (p = k_B times c r, q = 1.0 on the lifted lanes times t r). While no tire is lifted
off, the q rows are dropped: (18, 18) by (18, B). At the end one (7, 8) product expands the
factors into the rate rows.

So a step is d products of (18, 18) (or (22, 22)) by (18 or 22, B) plus elementwise work, all
of it shared by the lanes; :mod:`rt_plant.full_car_batch_kernel` runs it as one compiled loop
over blocks of lanes (the step 2x the numpy form's speed; the whole closed loop 1.4-1.6x at
B = 100 and 1.25-1.3x at B = 1000, scripts/bench_sil.py). The scalar plant
(:mod:`rt_plant.full_car_action`) evaluates the same action with the lanes' coefficients folded
into the operators' rows and every sum in a fixed order, so the two agree to rounding, not bit
for bit (measured in tests/unit/rt_plant/test_full_car.py and
tests/unit/rt_plant/test_full_car_batch_kernel.py). The damper maps are the scalar plant's
own, on arrays; the outputs are :func:`rt_plant.full_car.full_car_outputs`'s formulas as
products over the four corners (:mod:`rt_plant.full_car_batch_outputs`), to rounding too.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from bench.contract.errors import check_batch_size
from rt_plant.full_car import (
    N_DOF,
    N_STATES,
    FullCarConstants,
    FullCarOutputs,
    FullCarParams,
)
from rt_plant.full_car_action import ActionOperators
from rt_plant.full_car_batch_kernel import taylor_action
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
        "_columns",
        "_constants",
        "_damping",
        "_first",
        "_forcing",
        "_lift_gain",
        "_lifted",
        "_next",
        "_operators",
        "_static",
        "_tire_c",
        "_tire_gain_v",
        "_tire_gain_z",
        "_tire_k",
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
        check_batch_size(batch_size)
        check_step(step_s)
        self.params = params or FullCarParams()
        self.step_s = step_s
        self.batch_size = batch_size
        parts = zoh_parts(self.params, step_s)
        self.degree = parts.degree
        self.dampers = tuple(damper_map(c, current_resolution_a) for c in self.params.corners)
        self._constants = FullCarConstants.of(self.params)
        self.output_kernel = BatchOutputKernel(self._constants)
        ops = ActionOperators(parts)  # the kernel takes the top-left (18, 18) while in contact
        self._first, self._operators, self._columns = ops.first, ops.operators, ops.columns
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

    def _propagate(self, lifted: bool) -> None:
        taylor_action(
            self.state, self._next, self._forcing, self._damping, self._lifted, lifted,
            self._first, self._operators, self._columns,
        )  # fmt: skip
        self.state, self._next = self._next, self.state

    def outputs(
        self,
        damping_ns_per_m: FloatArray,
        z0_m: FloatArray,
        v0_mps: FloatArray,
    ) -> FullCarOutputs:
        """The outputs per lane now (arrays of shape (B,), :class:`BatchOutputKernel`), for
        k_B (4, B) and the road (4, B or 1)."""
        return self.output_kernel(self.state, damping_ns_per_m, z0_m, v0_mps)
