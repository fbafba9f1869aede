"""Exact zero-order-hold stepping of the full car (:mod:`rt_plant.full_car`) when each of its
four dampers may have a new current at every sensor period.

The quarter car caches one discrete matrix per 1 mA current level and tire mode. The full car
cannot: its matrix depends on the four levels together, and in closed loop almost every tuple
of levels is new (each damper's current moves every 2 ms through the lag). So the matrices are
computed when needed, exactly to rounding, by a truncated Taylor series whose degree is chosen
from a bound (below), and the cost is kept down by the structure:

* A(k) = A_0(mode) + sum_i k_i b_i c_i^T: the dampers enter as four rank-one terms on a
  matrix per tire mode (16 modes), so forming A costs one small product, not a rebuild.
* x[n+1] = Phi x[n] + Gamma u with Phi = exp(A h) = I + X phi_1(X), Gamma = h phi_1(X) B,
  X = A h, phi_1(X) = sum_j X^j / (j + 1)!; and X commutes with phi_1(X), so
  [Phi - I | Gamma] = phi_1(X) [X | h B] is one product after phi_1.

Three evaluations of the same polynomial:

* :class:`FullCar` (one vehicle: the plant node and the scalar SIL) steps with its *action* on
  the state, x + h phi_1(X)(A x + B u) by Horner, d products of a constant (18, 18) operator by
  a vector with the dampers folded into its rows, every sum in a fixed order
  (:mod:`rt_plant.full_car_action`), so that the compiled SIL loop
  (:mod:`bench.sim.full_car_kernels`) repeats it bit for bit;
* :class:`rt_plant.full_car_batch.BatchFullCar` (B vehicles): the same action over the lanes,
  each Horner step one product with the constant operator over all B lanes, the dampers as a
  (4, B) scaling. No per-vehicle matrix is ever formed.
* :class:`StepMatrices`: [Phi | Gamma] itself, phi_1(X) by Horner in X (d - 2 products of
  14 x 14) then one product with [X | h B] (BLAS): what the tests hold the exactness of the
  degree to (against scipy's expm) and the two action forms to.

Degree: with X scaled by the diagonal balancing of the all-hard contact matrix, the bound of
Al-Mohy and Higham (2009, Theorem 4.2) with alpha_4 = max(||X^4||^(1/4), ||X^5||^(1/5)) (1-norm)
bounds the Taylor remainder by sum_{j > d} alpha_4^j / j!. alpha_4 is evaluated at every tuple of
{hard, mid, soft} dampers in all 16 tire modes, and the degree is the smallest d >= 12 (the
bound needs d + 1 >= p (p - 1) = 12) whose remainder is below the unit roundoff 2^-53. For the
default car at h = 1 ms: alpha_4 = 0.25, d = 12, remainder 3e-18.
"""

from __future__ import annotations

import functools
import itertools
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from bench.contract.errors import ConfigError
from rt_plant.full_car import (
    N_DOF,
    N_INPUTS,
    N_STATES,
    FullCarConstants,
    FullCarParams,
    continuous_matrices,
    full_car_outputs,
    mass_diagonal,
    suspension_vectors,
)
from rt_plant.full_car_action import ActionStep
from rt_plant.model import check_step, damper_map

__all__ = [
    "MIN_DEGREE",
    "MODES",
    "FullCar",
    "StepMatrices",
    "ZohParts",
    "mode_index",
    "taylor_alpha",
    "taylor_degree",
    "zoh_parts",
]

FloatArray = npt.NDArray[np.float64]

MIN_DEGREE = 12
"""The bound below holds from degree p (p - 1) = 12 on (p = 4)."""
_UNIT_ROUNDOFF = 2.0**-53


def _modes() -> list[tuple[bool, ...]]:
    """The 16 tire modes (contact per corner), index = sum of 2^i over the lifted corners."""
    return [tuple(not (m >> i) & 1 for i in range(4)) for m in range(16)]


MODES = _modes()


def mode_index(lifted: tuple[bool, bool, bool, bool] | list[bool]) -> int:
    """The index of a tire mode in MODES from the lifted-off flags (FL, FR, RL, RR)."""
    return (lifted[0] | lifted[1] << 1) | (lifted[2] << 2 | lifted[3] << 3)


class ZohParts:
    """The pieces of X = A(k) h and of B h per tire mode, for a step h (s).

    ``base[m]`` = A_0(mode m) h (14, 14), the matrix without dampers; ``gain[m]`` = B h
    (14, 9); ``damper_out`` (4, 14, 14) the rank-one terms h b_i c_i^T per 1 Ns/m of k_B,i, so
    that X = base[m] + sum_i k_i damper_out[i]. Their factors for the batch: ``c_rows`` (8, 14):
    c_i (the relative velocity of corner i) and t_i (what a lifted tire no longer pulls:
    h c_W / m_W at z_Wi, h k_W / m_W at v_Wi); ``b_columns`` (7, 8): h b_i on the rate rows and
    the unit column of wheel i's rate for t_i. ``tire_gain_z``, ``tire_gain_v`` and
    ``lift_gain`` (4,): h c_W / m_W, h k_W / m_W and -h F_static / m_W per corner.
    """

    def __init__(self, params: FullCarParams, step_s: float) -> None:
        if not step_s > 0:
            raise ConfigError(f"plant step must be > 0 s, got {step_s}")
        self.params = params
        self.step_s = step_s
        h = step_s
        zero = (0.0, 0.0, 0.0, 0.0)
        pairs = [continuous_matrices(params, zero, mode) for mode in MODES]
        self.base = np.array([a * h for a, _ in pairs])
        self.gain = np.array([b * h for _, b in pairs])
        g = suspension_vectors(params)
        inv_m = 1.0 / mass_diagonal(params)
        self.c_rows = np.zeros((8, N_STATES))
        self.b_columns = np.zeros((N_DOF, 8))
        self.c_rows[:4, N_DOF:] = g
        self.b_columns[:, :4] = (-h * inv_m[:, None]) * g.T
        wheel_m = np.array([c.wheel_mass_kg for c in params.corners])
        self.tire_gain_z = (
            h * np.array([c.tire_stiffness_n_per_m for c in params.corners]) / wheel_m
        )
        self.tire_gain_v = h * np.array([c.tire_damping_ns_per_m for c in params.corners]) / wheel_m
        self.lift_gain = -h * np.array(params.static_wheel_loads_n) / wheel_m
        for i in range(4):
            self.c_rows[4 + i, 3 + i] = self.tire_gain_z[i]
            self.c_rows[4 + i, N_DOF + 3 + i] = self.tire_gain_v[i]
            self.b_columns[3 + i, 4 + i] = 1.0
        lower = np.zeros((N_STATES, 4))
        lower[N_DOF:] = self.b_columns[:, :4]
        self.damper_out = np.einsum("ri,ic->irc", lower, self.c_rows[:4])
        for array in (
            self.base,
            self.gain,
            self.damper_out,
            self.c_rows,
            self.b_columns,
            self.tire_gain_z,
            self.tire_gain_v,
            self.lift_gain,
        ):
            array.setflags(write=False)
        self._damper_flat = self.damper_out.reshape(4, -1)
        self._base_flat = self.base.reshape(len(MODES), -1)
        self.degree = taylor_degree(params, step_s)

    def exponent(self, damping_ns_per_m: tuple[float, ...] | list[float], mode: int) -> FloatArray:
        """X = A(k) h (14, 14) for k_B per corner (Ns/m) in tire mode ``mode`` (MODES index)."""
        x: FloatArray = np.dot(damping_ns_per_m, self._damper_flat)
        x += self._base_flat[mode]
        return x.reshape(N_STATES, N_STATES)


@functools.lru_cache(maxsize=8)
def taylor_degree(params: FullCarParams, step_s: float) -> int:
    """The Taylor degree that is exact to rounding for this car and step (module docstring)."""
    alpha = taylor_alpha(params, step_s)
    for degree in range(MIN_DEGREE, 40):
        remainder = sum(alpha**j / math.factorial(j) for j in range(degree + 1, degree + 40))
        if remainder <= _UNIT_ROUNDOFF:
            return degree
    raise ConfigError(  # pragma: no cover - a step of seconds
        f"plant step {step_s} s is too long for exact stepping of this car (alpha {alpha:.2f})"
    )


def taylor_alpha(params: FullCarParams, step_s: float) -> float:
    """alpha_4 = max(||X^4||^(1/4), ||X^5||^(1/5)) (1-norm) of the balanced X = A h, the
    largest over every tuple of {soft, mid, hard} dampers in every tire mode."""
    from scipy.linalg import matrix_balance  # here, not at import: scipy is slow to import

    soft = min(c.damping_soft_ns_per_m for c in params.corners)
    hard = max(c.damping_hard_ns_per_m for c in params.corners)
    a, _ = continuous_matrices(params, (hard,) * 4)
    _, (scale, _) = matrix_balance(a * step_s, permute=False, separate=True)
    # Every tuple of {soft, mid, hard} dampers in every tire mode at once: A is linear in the
    # dampers, A(k, mode) = A(0, mode) + sum_i k_i (A(e_i) - A(0)), so the 81 x 16 matrices are
    # one broadcast sum, and their powers are stacked products.
    zero = (0.0, 0.0, 0.0, 0.0)
    base = np.array([continuous_matrices(params, zero, mode)[0] for mode in MODES])
    units = (np.eye(4)[i] for i in range(4))
    per_ns = np.array([continuous_matrices(params, tuple(u))[0] - base[0] for u in units])
    levels = np.array(list(itertools.product((soft, 0.5 * (soft + hard), hard), repeat=4)))
    a_all = base[None] + np.einsum("ti,irc->trc", levels, per_ns)[:, None]
    x = (a_all * step_s / scale[:, None] * scale[None, :]).reshape(-1, N_STATES, N_STATES)
    x2 = x @ x
    x4 = x2 @ x2
    # The 1-norm: the largest column sum of absolute values.
    norm4 = np.abs(x4).sum(axis=-2).max(axis=-1)
    norm5 = np.abs(x4 @ x).sum(axis=-2).max(axis=-1)
    return float(max(norm4.max() ** 0.25, norm5.max() ** 0.2))


class StepMatrices:
    """[Phi | Gamma] (14, 23) per (damper tuple, tire mode) for one vehicle (the reference of
    the tests, module docstring): phi_1(X) by Horner
    in X (degree d - 1, d - 2 products of 14 x 14), then one product with [X | h B]. Kept in a
    bounded cache (a passive car, or dampers resting at their ends, reuse their tuples); the
    same tuple gives the same bits whether cached or recomputed."""

    __slots__ = ("_buffers", "_cache", "_cache_size", "_coef", "_diagonals", "_inputs", "parts")

    def __init__(self, parts: ZohParts, cache_size: int = 4096) -> None:
        self.parts = parts
        self._coef = [1.0 / math.factorial(j + 1) for j in range(parts.degree)]
        self._cache: dict[tuple[object, ...], FloatArray] = {}
        self._cache_size = cache_size
        self._inputs = [np.hstack((np.zeros((N_STATES, N_STATES)), g)) for g in parts.gain]
        # Horner ping-pongs between two buffers; their diagonals as flat views, made once.
        self._buffers = (np.empty((N_STATES, N_STATES)), np.empty((N_STATES, N_STATES)))
        self._diagonals = tuple(b.reshape(-1)[:: N_STATES + 1] for b in self._buffers)

    def matrix(self, damping_ns_per_m: tuple[float, ...], mode: int) -> FloatArray:
        """[Phi | Gamma] (14, 23), read-only, for k_B per corner (Ns/m) and a tire mode."""
        key = (*damping_ns_per_m, mode)
        cached = self._cache.get(key)
        if cached is None:
            cached = self.compute(damping_ns_per_m, mode)
            if len(self._cache) >= self._cache_size:
                self._cache.clear()
            self._cache[key] = cached
        return cached

    def compute(self, damping_ns_per_m: tuple[float, ...], mode: int) -> FloatArray:
        """[Phi | Gamma] without the cache: q = c_top X + c_top-1 I, then q = X q + c_j I
        down to j = 0 gives phi_1(X); then phi_1 [X | h B] + [I | 0]."""
        x = self.parts.exponent(damping_ns_per_m, mode)
        coef = self._coef
        top = len(coef) - 1
        (q, spare), (dq, dspare) = self._buffers, self._diagonals
        np.multiply(x, coef[top], out=q)
        dq += coef[top - 1]
        for j in range(top - 2, -1, -1):
            np.matmul(x, q, out=spare)
            dspare += coef[j]
            q, spare, dq, dspare = spare, q, dspare, dq
        out = self._inputs[mode].copy()
        out[:, :N_STATES] = x
        out = q @ out
        out.reshape(-1)[:: N_STATES + N_INPUTS + 1] += 1.0  # + I on the Phi block
        out.setflags(write=False)
        return out


class FullCar:
    """The full car at a fixed step, one vehicle. Pure: no I/O, no clock.

    ``step(currents_a, z0_mid, v0_mid, z0, v0)`` advances one step: valve currents (A) per
    corner (FL, FR, RL, RR) through each corner's damper map (1 mA levels, as the quarter
    car), the tire modes from the road at the step start (z0, v0: four heights in m, four
    rates in m/s), the propagation with the road at mid-step. ``outputs(currents_a, z0, v0)``
    evaluates :func:`rt_plant.full_car.full_car_outputs` now. ``x`` is the state as a list of
    14 floats (module docstring of :mod:`rt_plant.full_car`); ``step`` rebinds it.
    """

    __slots__ = (
        "_action",
        "_constants",
        "_damping",
        "_held",
        "_held_k",
        "_levels",
        "_lift",
        "_static",
        "_tire",
        "dampers",
        "params",
        "parts",
        "step_s",
        "x",
    )

    def __init__(
        self,
        params: FullCarParams | None = None,
        step_s: float = 0.001,
        current_resolution_a: float = 0.001,
    ) -> None:
        check_step(step_s)
        self.params = params or FullCarParams()
        self.step_s = step_s
        self.parts = zoh_parts(self.params, step_s)
        self._action = ActionStep(self.parts)
        self.dampers = tuple(damper_map(c, current_resolution_a) for c in self.params.corners)
        self._levels = [d.level_function() for d in self.dampers]
        self._damping = [d.damping_ns_per_m for d in self.dampers]
        self._constants = FullCarConstants.of(self.params)
        c = self._constants
        self._static = c.static_wheel_load_n
        self._tire = tuple(zip(c.tire_stiffness_n_per_m, c.tire_damping_ns_per_m, strict=True))
        self._held: object = None
        self._held_k: tuple[float, ...] = ()
        self.x = [0.0] * N_STATES

    def reset(self, x: list[float] | None = None) -> None:
        """Back to a state (static equilibrium by default)."""
        self.x = [0.0] * N_STATES if x is None else [float(v) for v in x]
        self._held = None

    def damping_ns_per_m(self, currents_a: list[float]) -> tuple[float, ...]:
        """k_B per corner (Ns/m) in force for valve currents (A): each corner's damper map;
        kept while the caller passes the very same list object (one lockstep period)."""
        if currents_a is self._held:
            return self._held_k
        lv, dm = self._levels, self._damping
        k = (
            dm[0][lv[0](currents_a[0])],
            dm[1][lv[1](currents_a[1])],
            dm[2][lv[2](currents_a[2])],
            dm[3][lv[3](currents_a[3])],
        )
        self._held = currents_a
        self._held_k = k
        return k

    def lifted(self, z0_m: list[float], v0_mps: list[float]) -> int:
        """The tire mode index now (bit i: corner i lifted off: its tire force < 0)."""
        x = self.x
        mode = 0
        for i in range(4):
            cw, kw = self._tire[i]
            if self._static[i] + cw * (z0_m[i] - x[3 + i]) + kw * (v0_mps[i] - x[10 + i]) < 0.0:
                mode |= 1 << i
        return mode

    def step(
        self,
        currents_a: list[float],
        z0_mid_m: list[float],
        v0_mid_mps: list[float],
        z0_m: list[float],
        v0_mps: list[float],
    ) -> None:
        """Advance one step (see the class docstring); rebinds self.x to a new list."""
        k = self.damping_ns_per_m(currents_a)
        self.x = self._action(self.x, k, self.lifted(z0_m, v0_mps), z0_mid_m, v0_mid_mps)

    def outputs(self, currents_a: list[float], z0_m: list[float], v0_mps: list[float]) -> Any:
        """:class:`rt_plant.full_car.FullCarOutputs` now, for valve currents (A) and the road
        under each wheel (m, m/s)."""
        x = self.x
        k = self.damping_ns_per_m(currents_a)
        return full_car_outputs(self._constants, x[:N_DOF], x[N_DOF:], list(k), z0_m, v0_mps)


@functools.lru_cache(maxsize=8)
def zoh_parts(params: FullCarParams, step_s: float) -> ZohParts:
    """The :class:`ZohParts` of a car and step, shared in a process."""
    return ZohParts(params, step_s)
