"""The full car's outputs (:func:`rt_plant.full_car.full_car_outputs`) over many lanes at once,
as matrix products over the four corners instead of the kernel's per-corner arithmetic: for a
batch of B cars, or for the steps of several periods of them, a few array operations instead of
a hundred or so per evaluation.

The same formulas, linear in the state but for the dampers and the tire clamp:

* one product of a constant (16, 14) matrix with the states gives per corner the relative
  velocity v_rel,i, the spring and anti-roll bar force (c_B s + bar), the spring travel s_i and
  the state's part of the tire force, -(c_W z_Wi + k_W v_Wi);
* the suspension forces F = k_B v_rel + (c_B s + bar); one (7, 4) product gives the body's
  heave, pitch and roll accelerations and the body's vertical acceleration over each corner;
* the tire force F_static + c_W z_0 + k_W v_0 - (c_W z_W + k_W v_W), clamped at 0 (lifted off
  below), and the wheels' accelerations (F + tire - F_static) / m_W.

The sums run in another order than the kernel's, so the values agree with it to rounding (about
1e-16 relative), not bit for bit.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from rt_plant.full_car import N_DOF, N_STATES, FullCarConstants, FullCarOutputs

__all__ = ["BatchOutputKernel"]

FloatArray = npt.NDArray[np.float64]


class BatchOutputKernel:
    """full_car_outputs on arrays: states (..., 14, B), k_B (..., 4, B) (Ns/m) and the road
    (..., 4, B or 1) (m, m/s); the outputs' per-corner lists hold views (..., B) of (..., 4, B)
    arrays, the body accelerations views of a (..., 3, B) one."""

    def __init__(self, c: FullCarConstants) -> None:
        travel = np.zeros((4, N_DOF))  # s_i = z - x_i theta + y_i phi - z_Wi
        for i in range(4):
            travel[i, :3] = (1.0, -c.x_m[i], c.y_m[i])
            travel[i, 3 + i] = -1.0
        spring = np.diag(c.body_spring_n_per_m)
        for rate, (left, right) in zip(c.anti_roll_n_per_m, ((0, 1), (2, 3)), strict=True):
            spring[np.ix_((left, right), (left, right))] += rate * np.array([[1, -1], [-1, 1]])
        rows = np.zeros((16, N_STATES))
        rows[0:4, N_DOF:] = travel
        rows[4:8, :N_DOF] = spring @ travel
        rows[8:12, :N_DOF] = travel
        for i in range(4):
            rows[12 + i, 3 + i] = -c.tire_stiffness_n_per_m[i]
            rows[12 + i, N_DOF + 3 + i] = -c.tire_damping_ns_per_m[i]
        x, y = np.array(c.x_m), np.array(c.y_m)
        body = np.stack(
            (
                -np.ones(4) / c.mass_kg,
                x / c.pitch_inertia_kg_m2,
                -y / c.roll_inertia_kg_m2,
            )
        )
        corner = np.stack((np.ones(4), -x, y), axis=1) @ body
        self._rows = rows
        self._body = np.vstack((body, corner))  # (7, 4)
        self._static = np.array(c.static_wheel_load_n).reshape(4, 1)
        self._tire_c = np.array(c.tire_stiffness_n_per_m).reshape(4, 1)
        self._tire_k = np.array(c.tire_damping_ns_per_m).reshape(4, 1)
        self._wheel_m = np.array(c.wheel_mass_kg).reshape(4, 1)

    def __call__(
        self, state: FloatArray, damping_ns_per_m: FloatArray, z0_m: FloatArray, v0_mps: FloatArray
    ) -> FullCarOutputs:
        """The outputs now (class docstring for the shapes)."""
        parts = np.matmul(self._rows, state)
        v_rel, force, travel, tire = (parts[..., i : i + 4, :] for i in (0, 4, 8, 12))
        force += damping_ns_per_m * v_rel
        accel = np.matmul(self._body, force)
        tire += z0_m * self._tire_c
        tire += v0_mps * self._tire_k
        tire += self._static
        lifted = tire < 0.0
        load = np.maximum(tire, 0.0)
        wheel = force + load
        wheel -= self._static
        wheel /= self._wheel_m

        def corners(a: npt.NDArray[np.generic]) -> list[npt.NDArray[np.generic]]:
            return [a[..., i, :] for i in range(4)]

        return FullCarOutputs(
            (accel[..., 0, :], accel[..., 1, :], accel[..., 2, :]),
            corners(wheel),
            corners(load),
            corners(travel),
            corners(v_rel),
            corners(lifted),
            corners(accel[..., 3:, :]),
        )
