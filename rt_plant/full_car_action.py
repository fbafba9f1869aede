"""The full car's exact step as the *action* of the degree-d Taylor polynomial on the state
(:mod:`rt_plant.full_car_batch`'s form), for one vehicle, with every sum in a fixed order.

Per step: w = [A_0 h; C; T] x plus the road forcing B u h on the state rows; r = w;
r = w + (X / n) r for n = d .. 2; x' = x + r, the factor rows of r expanded into the rate rows.
The dampers' k_B and the lifted-tire flags enter by row: each operator's factor rows are
multiplied by them once per damper tuple and tire mode (K_i o_ij, rounded), not the products
after the sum as in the batch (so the two agree to rounding). Every matrix-vector product sums
its terms in ascending column order, starting from the first term: numpy's reduction over the
outer axis of a C-contiguous (n, m) array adds its rows one after the other, so
``np.add.reduce(m_t * v[:, None], axis=0)`` is that sum, and the compiled loop written the same
way (:mod:`bench.sim.full_car_kernels`) gives the same bits. BLAS (``np.dot``) chooses its own
order, which no other code can repeat.

Why the action and not a matrix per damper tuple (:class:`rt_plant.full_car_zoh.StepMatrices`):
d products of (18, 18) by a vector per step, against d - 1 products of (14, 14) by (14, 14) per
new tuple (every sensor period in closed loop); without BLAS the matrix form's products cost
14.2 us each in numpy (measured), the action's 2 numpy calls per level; compiled, the action is
a tenth of the matrix form's arithmetic.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from rt_plant.full_car import N_DOF, N_STATES

if TYPE_CHECKING:  # full_car_zoh's FullCar steps with ActionStep
    from rt_plant.full_car_zoh import ZohParts

__all__ = ["N_AUGMENTED", "N_CONTACT", "ActionOperators", "ActionStep"]

FloatArray = npt.NDArray[np.float64]

N_AUGMENTED = N_STATES + 8
"""The augmented vector: 14 states, 4 damper factors, 4 lifted-tire factors."""
N_CONTACT = N_STATES + 4
"""Its length while every tire is in contact (the lifted-tire factors dropped)."""


class ActionOperators:
    """The constant operators of the action form for a car and step (module docstring of
    :mod:`rt_plant.full_car_batch`): ``first`` [A_0 h; C; T] (22, 14), ``operators`` the
    augmented (22, 22) divided by n = d .. 2 ((d - 1, 22, 22)), ``columns`` (7, 8) the factor
    directions on the rate rows; the tire gains (4,) h c_W / m_W, h k_W / m_W and the lifted
    tire's -h F_static / m_W. Transposed copies (``*_t``) for the fixed-order numpy sums."""

    def __init__(self, parts: ZohParts) -> None:
        directions = np.zeros((N_STATES, 8))  # b_i and e_i on the rate rows
        directions[N_DOF:] = parts.b_columns
        rows = np.vstack((parts.base[0], parts.c_rows))  # (22, 14): A_0 h, c_i, t_i
        augmented = np.hstack((rows, rows @ directions))  # (22, 22)
        self.degree = parts.degree
        self.first = np.ascontiguousarray(rows)
        self.operators = np.ascontiguousarray(
            np.array([augmented / n for n in range(self.degree, 1, -1)])
        )
        self.columns = np.ascontiguousarray(parts.b_columns)
        self.tire_gain_z = np.array(parts.tire_gain_z)
        self.tire_gain_v = np.array(parts.tire_gain_v)
        self.lift_gain = np.array(parts.lift_gain)
        self.first_t = {n: np.ascontiguousarray(rows[:n].T) for n in (N_CONTACT, N_AUGMENTED)}
        self.operators_t = {
            n: [np.ascontiguousarray(o[:n, :n].T) for o in self.operators]
            for n in (N_CONTACT, N_AUGMENTED)
        }
        self.columns_t = {
            n: np.ascontiguousarray(self.columns[:, : n - N_STATES].T)
            for n in (N_CONTACT, N_AUGMENTED)
        }


class ActionStep:
    """One vehicle's step in the fixed-order action form (numpy; the plant node's).

    The lanes' coefficients (k_B on the damper factor rows, 1.0 or 0.0 on the lifted-tire
    rows, 1.0 on the state rows) are folded into the operators' rows once per damper tuple and
    tire mode: row i of each product is sum_j (K_i o_ij) r_j, each K_i o_ij rounded first."""

    __slots__ = ("_buffers", "_forcing", "_key", "_scaled", "ops")

    def __init__(self, parts: ZohParts) -> None:
        self.ops = ActionOperators(parts)
        self._forcing = np.zeros(N_STATES)
        # Per length n: the first product's terms (14, n); the stack (n + 1, n) whose first n
        # rows take a product's terms and whose last row is w, so that one reduction over its
        # rows gives sum_j (K_i o_ij) r_j + w_i in that order (the compiled loop's big + w); r.
        self._buffers = {
            n: (np.empty((N_STATES, n)), np.empty((n + 1, n)), np.empty(n))
            for n in (N_CONTACT, N_AUGMENTED)
        }
        self._key: tuple[object, ...] = ()
        self._scaled: tuple[FloatArray, list[FloatArray]] = (np.empty(0), [])

    def row_scales(self, damping_ns_per_m: tuple[float, ...], lifted_mode: int) -> FloatArray:
        """K: 1.0 on the state rows, k_B on the damper rows, the lifted flags after them (the
        lifted rows only in a mode with a tire off)."""
        scales = [1.0] * N_STATES + list(damping_ns_per_m)
        if lifted_mode:
            scales += [float(lifted_mode >> i & 1) for i in range(4)]
        return np.array(scales)

    def _operators(
        self, damping_ns_per_m: tuple[float, ...], lifted_mode: int
    ) -> tuple[FloatArray, list[FloatArray]]:
        key = (*damping_ns_per_m, lifted_mode)
        if key != self._key:
            n = N_AUGMENTED if lifted_mode else N_CONTACT
            scales = self.row_scales(damping_ns_per_m, lifted_mode)
            ops = self.ops
            self._scaled = (ops.first_t[n] * scales, [o * scales for o in ops.operators_t[n]])
            self._key = key
        return self._scaled

    def __call__(
        self,
        x: list[float],
        damping_ns_per_m: tuple[float, ...],
        lifted_mode: int,
        z0_mid_m: list[float],
        v0_mid_mps: list[float],
    ) -> list[float]:
        """The state after one step from ``x`` (14 floats), k_B per corner (Ns/m), the tire
        mode (bit i: corner i lifted off) and the road at mid-step (m, m/s)."""
        ops = self.ops
        n = N_AUGMENTED if lifted_mode else N_CONTACT
        first_buf, stack, r = self._buffers[n]
        first_t, operators_t = self._operators(damping_ns_per_m, lifted_mode)
        gz, gv, lg = ops.tire_gain_z, ops.tire_gain_v, ops.lift_gain
        road = [
            lg[i] if lifted_mode >> i & 1 else z0_mid_m[i] * gz[i] + v0_mid_mps[i] * gv[i]
            for i in range(4)
        ]  # each as numpy's (z gz) + (v gv): the same two roundings
        f = self._forcing
        f[N_DOF + 3 :] = road
        xa = np.array(x)
        w = stack[n]
        np.multiply(first_t, xa[:, None], out=first_buf)
        np.add.reduce(first_buf, axis=0, out=w)
        w[:N_STATES] += f
        np.copyto(r, w)
        r_column = r[:, None]
        terms = stack[:n]
        for op_t in operators_t:
            np.multiply(op_t, r_column, out=terms)
            np.add.reduce(stack, axis=0, out=r)
        out = xa + r[:N_STATES]
        out[N_DOF:] += np.add.reduce(ops.columns_t[n] * r[N_STATES:, None], axis=0)
        result: list[float] = out.tolist()
        return result
