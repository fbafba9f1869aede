"""The full vehicle of the bench: one rigid body (heave, pitch, roll) on four corners of the
paper's quarter car, 7 degrees of freedom, each corner with its own switchable damper and tire
lift-off; optional anti-roll bars. This module holds the parameters, the geometry, the linear
equations of motion and the output kernels; :mod:`rt_plant.full_car_zoh` steps them exactly.

Axes and signs (ISO 8855, shared/notes/domain.md): x forward, y to the left, z up. Corners in
the order FL, FR, RL, RR at (x_i, y_i) from the CG: x = +a at the front axle, -b at the rear
(a + b = wheelbase), y = +-track/2 - y_CG. Body coordinates q_b = [z, theta, phi] at the CG:
heave z (m, up), pitch theta (rad, > 0 nose down: a right-hand rotation about +y) and roll phi
(rad, > 0 left side up: a right-hand rotation about +x); for small angles the body point above
corner i moves by z_i = z - x_i theta + y_i phi = G_i . q_b, G_i = [1, -x_i, y_i].

States are deviations from static equilibrium, x = [z, theta, phi, z_W1..z_W4, and their rates]
(14; m, rad, m/s, rad/s). Road input u = [z_01..z_04, v_01..v_04, 1] (m, m/s, and the constant
that carries a lifted wheel's lost static load). Per corner i, as in :mod:`rt_plant.model`:
spring travel s_i = z_i - z_Wi (> 0 rebound), v_rel,i = ds_i/dt (> 0 rebound); the suspension
force F_i = c_B s_i + k_B,i v_rel,i (+ the anti-roll bar's) acts as -F_i on the body at the
corner and +F_i on the wheel; the tire force F_z,i = F_static,i + c_W (z_0i - z_Wi)
+ k_W (v_0i - v_Wi) is clamped at 0 (lift-off). Anti-roll bar of an axle: rate c_arb (N/m at
the wheel) on the travel difference, F_arb = c_arb (s_L - s_R) added to F_L, subtracted from F_R.

The body's mass matrix is diag(m, I_yy, I_xx) (principal axes through the CG, no product of
inertia). Static wheel loads come from the static equilibrium of the same elastic model (four
supports carry three equations, so the split depends on the stiffnesses); they sum to the
weight.

The output kernels (:func:`full_car_outputs`) use plain arithmetic per corner, so they take
Python floats (the scalar plant) or numpy arrays of any shape (the batch, recorded series).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from bench.contract import vehicle
from bench.contract.errors import ConfigError
from rt_plant.model import QuarterCarParams

__all__ = [
    "CORNERS",
    "N_INPUTS",
    "N_STATES",
    "FullCarConstants",
    "FullCarParams",
    "continuous_matrices",
    "full_car_outputs",
    "point_acceleration",
]

Num = Any
"""A Python float or a numpy float64 array (the output kernels take either)."""
FloatArray = npt.NDArray[np.float64]

CORNERS = ("FL", "FR", "RL", "RR")
"""Corner names in state order: front left, front right, rear left, rear right."""
N_DOF = 7
N_STATES = 14
N_INPUTS = 9
"""u = [z_0 x 4, v_0 x 4, 1]."""

_TABLE_I = QuarterCarParams()


@dataclass(frozen=True)
class FullCarParams:
    """The full car. SI units; geometry as in the module docstring.

    corners: the four corners (FL, FR, RL, RR) as quarter-car data sheets: wheel mass, body
    spring, tire, damper map. A corner's body_mass_kg is its share of the body: the body mass
    is their sum unless ``body_mass_kg`` is given. pitch_inertia_kg_m2 (I_yy) and
    roll_inertia_kg_m2 (I_xx) about the CG. anti_roll_*_n_per_m: anti-roll bar rate at the
    wheel (0: none).
    """

    corners: tuple[QuarterCarParams, QuarterCarParams, QuarterCarParams, QuarterCarParams] = (
        _TABLE_I,
        _TABLE_I,
        _TABLE_I,
        _TABLE_I,
    )
    body_mass_kg: float | None = None
    wheelbase_m: float = vehicle.WHEELBASE_M
    track_front_m: float = vehicle.TRACK_FRONT_M
    track_rear_m: float = vehicle.TRACK_REAR_M
    cg_behind_front_axle_m: float = vehicle.CG_BEHIND_FRONT_AXLE_M
    cg_left_of_centre_m: float = vehicle.CG_LEFT_OF_CENTRE_M
    pitch_inertia_kg_m2: float = vehicle.PITCH_INERTIA_KG_M2
    roll_inertia_kg_m2: float = vehicle.ROLL_INERTIA_KG_M2
    anti_roll_front_n_per_m: float = 0.0
    anti_roll_rear_n_per_m: float = 0.0
    gravity_mps2: float = vehicle.GRAVITY_MPS2
    _static: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.corners) != 4 or not all(isinstance(c, QuarterCarParams) for c in self.corners):
            raise ConfigError("full car: corners must be four QuarterCarParams (FL, FR, RL, RR)")
        object.__setattr__(self, "corners", tuple(self.corners))
        for name in ("wheelbase_m", "track_front_m", "track_rear_m", "gravity_mps2"):
            _positive(name, getattr(self, name))
        for name in ("pitch_inertia_kg_m2", "roll_inertia_kg_m2"):
            _positive(name, getattr(self, name), "an inertia must be > 0")
        if self.body_mass_kg is not None:
            _positive("body_mass_kg", self.body_mass_kg)
        for name in ("anti_roll_front_n_per_m", "anti_roll_rear_n_per_m"):
            value = getattr(self, name)
            if not value >= 0.0 or value == float("inf"):
                raise ConfigError(f"full car: {name} must be finite and >= 0, got {value!r}")
        a = self.cg_behind_front_axle_m
        if not 0.0 < a < self.wheelbase_m:
            raise ConfigError(
                f"full car: the CG ({a!r} m behind the front axle) must lie inside the "
                f"wheelbase (0 .. {self.wheelbase_m!r} m)"
            )
        y = self.cg_left_of_centre_m
        half = 0.5 * min(self.track_front_m, self.track_rear_m)
        if not -half < y < half:
            raise ConfigError(
                f"full car: the CG ({y!r} m left of the centre line) must lie inside the "
                f"track (+-{half!r} m)"
            )
        object.__setattr__(self, "_static", tuple(_static_loads(self)))
        if not all(load > 0.0 for load in self._static):
            loads = ", ".join(f"{n} {f:.0f} N" for n, f in zip(CORNERS, self._static, strict=True))
            raise ConfigError(
                f"full car: a static wheel load is not positive (the CG is too far out for "
                f"these springs): {loads}"
            )

    @classmethod
    def point_mass_variant(
        cls, corner: QuarterCarParams | None = None, **geometry: float
    ) -> FullCarParams:
        """The test variant: the CG centred (a = b, on the centre line) and the inertias of four
        point masses of a quarter of the body mass at the corners, I_yy = m (L/2)^2 and
        I_xx = m (t_f^2 + t_r^2) / 8. Then pure heave, pitch and roll inputs leave every corner
        a quarter car with a quarter of the body mass; a warp input cannot (a rigid body has
        no warp mode)."""
        c = corner or _TABLE_I
        wheelbase = geometry.pop("wheelbase_m", vehicle.WHEELBASE_M)
        tf = geometry.pop("track_front_m", vehicle.TRACK_FRONT_M)
        tr = geometry.pop("track_rear_m", vehicle.TRACK_REAR_M)
        mass = 4.0 * c.body_mass_kg
        return cls(
            corners=(c, c, c, c),
            wheelbase_m=wheelbase,
            track_front_m=tf,
            track_rear_m=tr,
            cg_behind_front_axle_m=0.5 * wheelbase,
            cg_left_of_centre_m=0.0,
            pitch_inertia_kg_m2=mass * (0.5 * wheelbase) ** 2,
            roll_inertia_kg_m2=mass * (tf * tf + tr * tr) / 8.0,
            **geometry,
        )

    @functools.cached_property
    def mass_kg(self) -> float:
        """The body (sprung) mass m (kg)."""
        if self.body_mass_kg is not None:
            return self.body_mass_kg
        return float(sum(c.body_mass_kg for c in self.corners))

    @functools.cached_property
    def positions_m(self) -> tuple[tuple[float, float], ...]:
        """(x_i, y_i) of the four corners from the CG (m), FL, FR, RL, RR."""
        a = self.cg_behind_front_axle_m
        b = self.wheelbase_m - a
        y0 = self.cg_left_of_centre_m
        hf, hr = 0.5 * self.track_front_m, 0.5 * self.track_rear_m
        return ((a, hf - y0), (a, -hf - y0), (-b, hr - y0), (-b, -hr - y0))

    @property
    def static_wheel_loads_n(self) -> tuple[float, float, float, float]:
        """F_static,i (N), FL, FR, RL, RR: the tire forces at rest; they sum to the weight."""
        s = self._static
        return (s[0], s[1], s[2], s[3])

    @functools.cached_property
    def weight_n(self) -> float:
        """(m + sum m_W) g (N)."""
        return (self.mass_kg + sum(c.wheel_mass_kg for c in self.corners)) * self.gravity_mps2

    def geometry_rows(self) -> FloatArray:
        """G (4, 3): row i maps q_b = [z, theta, phi] to the body's height above corner i."""
        return np.array([[1.0, -x, y] for x, y in self.positions_m])

    def quarter_car(self, corner: int) -> QuarterCarParams:
        """Corner ``corner`` as a quarter car carrying its static share of the body."""
        c = self.corners[corner]
        share = self._static[corner] / self.gravity_mps2 - c.wheel_mass_kg
        return dataclasses.replace(c, body_mass_kg=share)


def _positive(name: str, value: float, why: str = "must be > 0") -> None:
    if not (isinstance(value, int | float) and 0.0 < value < float("inf")):
        raise ConfigError(f"full car: {name} {why}, got {value!r}")


def suspension_vectors(p: FullCarParams) -> FloatArray:
    """g_i (4, 7): s_i = g_i . q, q = [z, theta, phi, z_W1..z_W4]."""
    g = np.zeros((4, N_DOF))
    g[:, :3] = p.geometry_rows()
    g[:, 3:] = -np.eye(4)
    return g


def stiffness_matrix(p: FullCarParams, contact: tuple[bool, ...] = (True,) * 4) -> FloatArray:
    """K (7, 7) (N/m, N, N m): springs, anti-roll bars and the tires in contact."""
    g = suspension_vectors(p)
    k = np.zeros((N_DOF, N_DOF))
    for i, c in enumerate(p.corners):
        k += c.body_spring_n_per_m * np.outer(g[i], g[i])
        if contact[i]:
            k[3 + i, 3 + i] += c.tire_stiffness_n_per_m
    for rate, left, right in ((p.anti_roll_front_n_per_m, 0, 1), (p.anti_roll_rear_n_per_m, 2, 3)):
        d = g[left] - g[right]
        k += rate * np.outer(d, d)
    return k


def damping_matrix(
    p: FullCarParams, damping_ns_per_m: tuple[float, ...], contact: tuple[bool, ...] = (True,) * 4
) -> FloatArray:
    """C (7, 7) (Ns/m ...): the four dampers k_B,i and the tires in contact."""
    g = suspension_vectors(p)
    c = np.zeros((N_DOF, N_DOF))
    for i, corner in enumerate(p.corners):
        c += damping_ns_per_m[i] * np.outer(g[i], g[i])
        if contact[i]:
            c[3 + i, 3 + i] += corner.tire_damping_ns_per_m
    return c


def mass_diagonal(p: FullCarParams) -> FloatArray:
    """diag(M) (7,): m, I_yy, I_xx, m_W1..m_W4."""
    return np.array(
        [p.mass_kg, p.pitch_inertia_kg_m2, p.roll_inertia_kg_m2]
        + [c.wheel_mass_kg for c in p.corners]
    )


def _static_loads(p: FullCarParams) -> list[float]:
    """Tire forces at rest (N): K q = f with gravity on every mass (the CG carries no moment
    in these coordinates), then F_i = -c_W z_Wi."""
    k = stiffness_matrix(p)
    weights = -p.gravity_mps2 * mass_diagonal(p)
    weights[1:3] = 0.0
    q = np.linalg.solve(k, weights)
    return [float(-c.tire_stiffness_n_per_m * q[3 + i]) for i, c in enumerate(p.corners)]


def continuous_matrices(
    p: FullCarParams,
    damping_ns_per_m: tuple[float, ...],
    contact: tuple[bool, ...] = (True,) * 4,
) -> tuple[FloatArray, FloatArray]:
    """A (14, 14) and B (14, 9) of dx/dt = A x + B u for the dampers k_B,i (Ns/m) and the
    tires in contact (False: lifted off; the tire then carries nothing, and the wheel sees
    -F_static,i / m_W through the constant input)."""
    inv_m = 1.0 / mass_diagonal(p)
    a = np.zeros((N_STATES, N_STATES))
    a[:N_DOF, N_DOF:] = np.eye(N_DOF)
    a[N_DOF:, :N_DOF] = -inv_m[:, None] * stiffness_matrix(p, contact)
    a[N_DOF:, N_DOF:] = -inv_m[:, None] * damping_matrix(p, damping_ns_per_m, contact)
    b = np.zeros((N_STATES, N_INPUTS))
    for i, c in enumerate(p.corners):
        row = N_DOF + 3 + i
        if contact[i]:
            b[row, i] = c.tire_stiffness_n_per_m / c.wheel_mass_kg
            b[row, 4 + i] = c.tire_damping_ns_per_m / c.wheel_mass_kg
        else:
            b[row, 8] = -p.static_wheel_loads_n[i] / c.wheel_mass_kg
    return a, b


class FullCarConstants(NamedTuple):
    """What the output kernel needs, unpacked once (SI units): per corner tuples of four."""

    mass_kg: float
    pitch_inertia_kg_m2: float
    roll_inertia_kg_m2: float
    x_m: tuple[float, ...]
    y_m: tuple[float, ...]
    wheel_mass_kg: tuple[float, ...]
    body_spring_n_per_m: tuple[float, ...]
    tire_stiffness_n_per_m: tuple[float, ...]
    tire_damping_ns_per_m: tuple[float, ...]
    static_wheel_load_n: tuple[float, ...]
    anti_roll_n_per_m: tuple[float, float]

    @classmethod
    def of(cls, p: FullCarParams) -> FullCarConstants:
        """The constants of a parameter set."""
        cs = p.corners
        return cls(
            p.mass_kg,
            p.pitch_inertia_kg_m2,
            p.roll_inertia_kg_m2,
            tuple(x for x, _ in p.positions_m),
            tuple(y for _, y in p.positions_m),
            tuple(c.wheel_mass_kg for c in cs),
            tuple(c.body_spring_n_per_m for c in cs),
            tuple(c.tire_stiffness_n_per_m for c in cs),
            tuple(c.tire_damping_ns_per_m for c in cs),
            p.static_wheel_loads_n,
            (p.anti_roll_front_n_per_m, p.anti_roll_rear_n_per_m),
        )


class FullCarOutputs(NamedTuple):
    """What the sensors and the metrics see at one instant (floats or arrays).

    body_accel: (heave m/s^2, pitch rad/s^2, roll rad/s^2); per corner, four each (FL, FR,
    RL, RR): wheel_accel (m/s^2), wheel_load (N, clamped at 0), spring_travel (m, > 0
    rebound), relative_velocity (m/s, > 0 rebound), lifted_off (the unclamped tire force is
    negative) and corner_accel (m/s^2: the body's vertical acceleration above the corner).
    """

    body_accel: tuple[Num, Num, Num]
    wheel_accel: Sequence[Num]
    wheel_load: Sequence[Num]
    spring_travel: Sequence[Num]
    relative_velocity: Sequence[Num]
    lifted_off: Sequence[Num]
    corner_accel: Sequence[Num]


def point_acceleration(body_accel: tuple[Num, Num, Num], x_m: float, y_m: float) -> Num:
    """Vertical acceleration (m/s^2) of the body point (x_m, y_m) from the CG:
    z'' - x theta'' + y phi''."""
    heave, pitch, roll = body_accel
    acc = pitch * -x_m
    acc += heave
    acc += roll * y_m
    return acc


def _corner_motion(
    c: FullCarConstants, q: list[Num], dq: list[Num], damping_ns_per_m: list[Num], i: int
) -> tuple[Num, Num, Num]:
    """Corner i's spring travel s_i and relative velocity v_rel,i (rebound > 0) and its
    suspension force F_i = c_B s_i + k_B v_rel,i without the anti-roll bar."""
    s = q[1] * -c.x_m[i]
    s += q[0]
    s += q[2] * c.y_m[i]
    s -= q[3 + i]
    v = dq[1] * -c.x_m[i]
    v += dq[0]
    v += dq[2] * c.y_m[i]
    v -= dq[3 + i]
    f = damping_ns_per_m[i] * v
    f += c.body_spring_n_per_m[i] * s
    return s, v, f


def _tire(
    c: FullCarConstants, q: list[Num], dq: list[Num], z0: Num, v0: Num, force: Num, i: int
) -> tuple[Num, Num, Num]:
    """Wheel i's load (the tire force clamped at 0), its acceleration and whether the tire is
    lifted off (the unclamped force is negative), the road under it (m, m/s) given."""
    contact = z0 - q[3 + i]
    contact *= c.tire_stiffness_n_per_m[i]
    contact += c.static_wheel_load_n[i]
    damping = v0 - dq[3 + i]
    damping *= c.tire_damping_ns_per_m[i]
    contact += damping
    off = contact < 0.0
    contact -= contact * off  # max(tire, 0) as +0.0, for floats and arrays
    acc = force + contact
    acc -= c.static_wheel_load_n[i]
    acc /= c.wheel_mass_kg[i]
    return contact, acc, off


def full_car_outputs(
    c: FullCarConstants,
    q: list[Num],
    dq: list[Num],
    damping_ns_per_m: list[Num],
    z0_m: list[Num],
    v0_mps: list[Num],
) -> FullCarOutputs:
    """The outputs from the state (positions q, rates dq: lists of 7, deviations), k_B per
    corner in force (Ns/m) and the road under each wheel (m, m/s). Plain arithmetic, the same
    for floats and arrays; the suspension force F_i = c_B s_i + k_B v_rel,i (+ anti-roll bar)
    acts as -F_i on the body. Tuples, not lists (numba compiles this function for the full
    car's SIL loop, bench.sim.full_car_kernels, and would put each list on the heap)."""
    s0, v0, f0 = _corner_motion(c, q, dq, damping_ns_per_m, 0)
    s1, v1, f1 = _corner_motion(c, q, dq, damping_ns_per_m, 1)
    s2, v2, f2 = _corner_motion(c, q, dq, damping_ns_per_m, 2)
    s3, v3, f3 = _corner_motion(c, q, dq, damping_ns_per_m, 3)
    front, rear = c.anti_roll_n_per_m
    if front:
        bar = s0 - s1
        bar *= front
        f0 = f0 + bar
        f1 = f1 - bar
    if rear:
        bar = s2 - s3
        bar *= rear
        f2 = f2 + bar
        f3 = f3 - bar
    heave = f0 + f1
    heave += f2
    heave += f3
    heave /= -c.mass_kg
    pitch = f0 * c.x_m[0]
    pitch += f1 * c.x_m[1]
    pitch += f2 * c.x_m[2]
    pitch += f3 * c.x_m[3]
    pitch /= c.pitch_inertia_kg_m2  # -x_i (-F_i) summed
    roll = f0 * c.y_m[0]
    roll += f1 * c.y_m[1]
    roll += f2 * c.y_m[2]
    roll += f3 * c.y_m[3]
    roll /= -c.roll_inertia_kg_m2
    body = (heave, pitch, roll)
    l0, w0, o0 = _tire(c, q, dq, z0_m[0], v0_mps[0], f0, 0)
    l1, w1, o1 = _tire(c, q, dq, z0_m[1], v0_mps[1], f1, 1)
    l2, w2, o2 = _tire(c, q, dq, z0_m[2], v0_mps[2], f2, 2)
    l3, w3, o3 = _tire(c, q, dq, z0_m[3], v0_mps[3], f3, 3)
    corner = (
        point_acceleration(body, c.x_m[0], c.y_m[0]),
        point_acceleration(body, c.x_m[1], c.y_m[1]),
        point_acceleration(body, c.x_m[2], c.y_m[2]),
        point_acceleration(body, c.x_m[3], c.y_m[3]),
    )
    return FullCarOutputs(
        body, (w0, w1, w2, w3), (l0, l1, l2, l3), (s0, s1, s2, s3), (v0, v1, v2, v3),
        (o0, o1, o2, o3), corner,
    )  # fmt: skip
