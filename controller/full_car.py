"""The full car's controller: every quarter-car law per corner, each corner its own
:class:`controller.core.ControllerCore` (own estimators, MiniMax request, switching hold), and a
modal skyhook over the whole body. One sample of the fifteen full-car sensors in (the channel
order of rt_plant.full_car_sensors: three body accelerometers, four wheel accelerometers, four
spring travels, four wheel loads), four PWM duties out (FL, FR, RL, RR; 0 % hard).

Body motion from three accelerometers. A rigid body's vertical acceleration at (x, y) from the
CG is a(x, y) = z'' - x theta'' + y phi'' (z up, theta > 0 nose down, phi > 0 left up; see
rt_plant/full_car.py). Three sensors at non-collinear points give [z'', theta'', phi''] =
T [a_1, a_2, a_3] with T the inverse of their 3 x 3 geometry (:func:`modal_from_three`), and the
body acceleration over corner i is then G_i T a (:func:`corner_from_three`): each corner's
core integrates that (the rear-right corner has no sensor of its own).

Modal skyhook (strategy ``skyhook_modal``): the heave, pitch and roll velocities q_b' are
estimated from the three accelerometers (each through the quarter car's body-velocity
estimator, then T). Each mode gets a sky damper in proportion to its inertia and gain,
Q = diag(g_h m, g_p I_yy, g_r I_xx) q_b' (the same damping ratio for modes of equal frequency),
and the four corner forces that produce Q with the least sum of squares, F = G (G^T G)^-1 Q,
are expressed per quarter of the body mass: v_sky = F / (m / 4) (m/s). Each corner then
switches by the on-off skyhook law on v_sky,i and its own relative velocity estimate (hard when
v_sky v_rel >= 0). For a body whose inertias are those of four corner point masses (and a
centred CG) v_sky,i with unit gains is exactly the body's velocity over corner i, so the modal
law is per-corner skyhook; for a real body it weights pitch and roll by their true inertias,
and the gains shift the weight between the modes.

The calibration of geometry and static loads defaults to the nominal full car of
bench/contract/vehicle.py; a SIL of another car passes its own (the controller never reads the
plant's parameters). The batch twin (:class:`BatchFullCarController`) runs the same kernels on
(4, B) lanes through :class:`controller.batch.BatchController`, so car b equals the scalar
controller bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from bench.contract import vehicle
from bench.contract.errors import ConfigError
from bench.contract.signals import IdealState, SensorSample
from controller import strategies as law
from controller.batch import BatchController, BatchIdealState
from controller.core import PARAM_FIELDS, ControllerCore, ControllerParams, with_param
from controller.estimators import BodyVelocityEstimator, RelativeVelocityEstimator
from controller.strategies import STRATEGY_NAMES

__all__ = [
    "FULL_CAR_STRATEGIES",
    "MODAL_SKYHOOK",
    "BatchFullCarController",
    "FullCarController",
    "FullCarControllerParams",
    "FullCarIdeal",
    "corner_from_three",
    "modal_from_three",
    "nominal_positions",
]

FloatArray = npt.NDArray[np.float64]
Num = Any  # a float or a numpy array
MODAL_SKYHOOK = "skyhook_modal"
FULL_CAR_STRATEGIES: tuple[str, ...] = (*STRATEGY_NAMES, MODAL_SKYHOOK)
"""The per-corner laws (the DBC's Strategy table) and the modal skyhook (not in the quarter
car's DBC; the full car's FD DBC gives it the next id, 10)."""
Position = tuple[float, float]


def nominal_positions() -> tuple[Position, Position, Position, Position]:
    """(x, y) from the CG (m) of the corners FL, FR, RL, RR of the nominal full car."""
    a = vehicle.CG_BEHIND_FRONT_AXLE_M
    b = vehicle.WHEELBASE_M - a
    y0 = vehicle.CG_LEFT_OF_CENTRE_M
    hf, hr = vehicle.TRACK_FRONT_M / 2, vehicle.TRACK_REAR_M / 2
    return ((a, hf - y0), (a, -hf - y0), (-b, hr - y0), (-b, -hr - y0))


def modal_from_three(sensors: Sequence[Position]) -> FloatArray:
    """T (3, 3): [z'', theta'', phi''] = T [a_1, a_2, a_3] for accelerometers at the three
    (x, y) (m from the CG); ConfigError when they are collinear."""
    g = np.array([[1.0, -x, y] for x, y in sensors])
    if g.shape != (3, 3) or abs(np.linalg.det(g)) < 1e-9:
        raise ConfigError("the three body accelerometers must sit at non-collinear points")
    t: FloatArray = np.linalg.inv(g)
    return t


def corner_from_three(corners: Sequence[Position], sensors: Sequence[Position]) -> FloatArray:
    """(4, 3): the body acceleration over each corner from the three accelerometers."""
    g = np.array([[1.0, -x, y] for x, y in corners])
    m: FloatArray = g @ modal_from_three(sensors)
    return m


class FullCarIdeal(NamedTuple):
    """True plant states for the labelled ideal-state mode (SIL only): per corner (lists of
    four) IdealState's fields, and the body's heave, pitch and roll velocities (m/s, rad/s)."""

    corners: list[IdealState]
    modal_velocity: tuple[float, float, float]


@dataclass(frozen=True)
class FullCarControllerParams:
    """The full car's controller: ``base`` for every corner's law and estimator parameters,
    ``strategy`` one of FULL_CAR_STRATEGIES for all four corners (or ``corner_strategies``,
    four names), geometry (m from the CG) and static wheel loads (N) of the calibration, the
    modal skyhook's gains (heave, pitch, roll; dimensionless)."""

    base: ControllerParams = field(default_factory=ControllerParams)
    strategy: str = "skyhook"
    corner_strategies: tuple[str, ...] | None = None
    corner_positions_m: tuple[Position, ...] = field(default_factory=nominal_positions)
    sensor_corners: tuple[int, int, int] = (0, 1, 2)
    static_loads_n: tuple[float, ...] = (
        vehicle.STATIC_WHEEL_LOAD_FRONT_N,
        vehicle.STATIC_WHEEL_LOAD_FRONT_N,
        vehicle.STATIC_WHEEL_LOAD_REAR_N,
        vehicle.STATIC_WHEEL_LOAD_REAR_N,
    )
    modal_gains: tuple[float, float, float] = (1.0, 1.0, 1.0)
    body_mass_kg: float = vehicle.FULL_CAR_BODY_MASS_KG
    pitch_inertia_kg_m2: float = vehicle.PITCH_INERTIA_KG_M2
    roll_inertia_kg_m2: float = vehicle.ROLL_INERTIA_KG_M2

    def __post_init__(self) -> None:
        for name in self.strategies:
            if name not in FULL_CAR_STRATEGIES:
                raise ConfigError(
                    f"unknown strategy {name!r}; choose from {', '.join(FULL_CAR_STRATEGIES)}"
                )
        if len(self.corner_positions_m) != 4 or len(self.static_loads_n) != 4:
            raise ConfigError("the full car's controller needs four corners")
        if not all(g >= 0.0 for g in self.modal_gains) or len(self.modal_gains) != 3:
            raise ConfigError(f"modal gains must be three numbers >= 0, got {self.modal_gains}")
        modal_from_three(self.sensor_positions_m)

    @property
    def strategies(self) -> tuple[str, ...]:
        """The strategy of each corner."""
        if self.corner_strategies is None:
            return (self.strategy,) * 4
        if len(self.corner_strategies) != 4:
            raise ConfigError("corner_strategies needs four names (FL, FR, RL, RR)")
        return tuple(self.corner_strategies)

    @property
    def sensor_positions_m(self) -> tuple[Position, ...]:
        """(x, y) of the three body accelerometers."""
        return tuple(self.corner_positions_m[i] for i in self.sensor_corners)

    def corner(self, i: int) -> ControllerParams:
        """Corner i's ControllerParams: its law (skyhook under the modal one, whose duty
        replaces it) and its static load."""
        name = self.strategies[i]
        return replace(
            self.base,
            strategy="skyhook" if name == MODAL_SKYHOOK else name,
            minimax=replace(self.base.minimax, static_load_n=self.static_loads_n[i]),
        )


def _distribution(p: FullCarControllerParams) -> list[list[float]]:
    """Per corner the weights of (z', theta', phi') in v_sky,i (module docstring)."""
    g = np.array([[1.0, -x, y] for x, y in p.corner_positions_m])
    inertia = np.array([p.body_mass_kg, p.pitch_inertia_kg_m2, p.roll_inertia_kg_m2])
    weights = g @ np.linalg.inv(g.T @ g) @ np.diag(np.array(p.modal_gains) * inertia)
    rows: list[list[float]] = (weights / (p.body_mass_kg / 4.0)).tolist()
    return rows


class FullCarController:
    """Four corner cores and the modal skyhook; ``step(measured) -> four duties (%)``."""

    __slots__ = (
        "_body",
        "_corner_m",
        "_deadband",
        "_modal",
        "_modal_t",
        "_steps",
        "_weights",
        "cores",
        "modal_velocity",
        "params",
    )

    def __init__(self, params: FullCarControllerParams | None = None) -> None:
        self.params = p = params or FullCarControllerParams()
        self.cores = tuple(ControllerCore(p.corner(i)) for i in range(4))
        self._steps = [c.step for c in self.cores]
        self._corner_m = corner_from_three(p.corner_positions_m, p.sensor_positions_m).tolist()
        self._modal_t = modal_from_three(p.sensor_positions_m).tolist()
        self._modal = [i for i, name in enumerate(p.strategies) if name == MODAL_SKYHOOK]
        self._weights = _distribution(p)
        self._deadband = p.base.skyhook.deadband_mps
        est = p.base.estimator
        self._body = [
            BodyVelocityEstimator(est.body_highpass_hz, p.base.sample_period_s) for _ in range(3)
        ]
        self.modal_velocity = (0.0, 0.0, 0.0)

    def reset(self) -> None:
        """Every estimator and law state back to the start."""
        for c in self.cores:
            c.reset()
        for e in self._body:
            e.reset()
        self.modal_velocity = (0.0, 0.0, 0.0)

    def set_strategy(self, name: str) -> None:
        """One law (of FULL_CAR_STRATEGIES) on all four corners from the next sample on;
        ConfigError if unknown (nothing changed then). Estimator and law states are kept
        (bumpless, as the quarter car's core)."""
        if name not in FULL_CAR_STRATEGIES:
            raise ConfigError(
                f"unknown strategy {name!r}; choose from {', '.join(FULL_CAR_STRATEGIES)}"
            )
        for core in self.cores:
            core.set_strategy("skyhook" if name == MODAL_SKYHOOK else name)
        self.params = replace(self.params, strategy=name, corner_strategies=None)
        self._modal = list(range(4)) if name == MODAL_SKYHOOK else []

    def set_param(self, name: str, value: float) -> None:
        """A runtime parameter (controller.core.PARAM_FIELDS) on every corner's core and, for
        the dead band and the body high-pass, on the modal skyhook too; ConfigError on an
        unknown name or a bad value (nothing changed then)."""
        base = with_param(self.params.base, name, value)
        for core in self.cores:  # each keeps its own static load; base checked the value
            core.set_param(name, value)
        self.params = replace(self.params, base=base)
        self._deadband = base.skyhook.deadband_mps
        for e in self._body:
            if e.highpass_hz != base.estimator.body_highpass_hz:
                e.set_cutoff(base.estimator.body_highpass_hz)

    def get_param(self, name: str) -> float:
        """The present value of a runtime parameter; ConfigError on an unknown name."""
        try:
            section, field_name = PARAM_FIELDS[name]
        except (KeyError, TypeError):
            raise ConfigError(f"unknown controller parameter {name!r}") from None
        return float(getattr(getattr(self.params.base, section), field_name))

    def step(
        self,
        measured: Sequence[float],
        ideal: FullCarIdeal | None = None,
        external_requests: Sequence[int] | None = None,
    ) -> list[float]:
        """One sample of the 15 sensors (SI units, channel order); the four duties (%).
        ``external_requests``: per corner (FL, FR, RL, RR) a wheel-load request from CAN
        (WHEEL_LOAD_REQUEST4: +1 raise, -1 lower, 0 none) that overrides that corner's own
        MiniMax request, as the quarter car's core takes one."""
        a0, a1, a2 = measured[0], measured[1], measured[2]
        duties = []
        for i in range(4):
            m = self._corner_m[i]
            acc = m[0] * a0
            acc += m[1] * a1
            acc += m[2] * a2
            sample = SensorSample(acc, measured[3 + i], measured[11 + i], measured[7 + i])
            one = None if ideal is None else ideal.corners[i]
            if external_requests is None:
                duties.append(self._steps[i](sample, one))
            else:
                duties.append(self._steps[i](sample, one, external_requests[i]))
        if ideal is not None:
            self.modal_velocity = ideal.modal_velocity
        else:
            v = [e.update(a) for e, a in zip(self._body, (a0, a1, a2), strict=True)]
            self.modal_velocity = modal_combination(self._modal_t, v[0], v[1], v[2])
        for i in self._modal:
            v_sky = modal_combination([self._weights[i]], *self.modal_velocity)[0]
            duties[i] = law.skyhook(v_sky, self.cores[i].relative_velocity_mps, self._deadband)
        return duties


def modal_combination(
    rows: Sequence[Sequence[float]], v0: Num, v1: Num, v2: Num
) -> tuple[Num, ...]:
    """Each row's weights times (v0, v1, v2), summed in that order; floats or arrays."""
    out: list[Num] = []
    for r in rows:
        s = r[0] * v0
        s += r[1] * v1
        s += r[2] * v2
        out.append(s)
    return tuple(out)


def _combine_rows(matrix: FloatArray, v0: FloatArray, v1: FloatArray, v2: FloatArray) -> FloatArray:
    """(n, B): row i is matrix[i] times (v0, v1, v2) (each (B,)), summed in that order: element
    for element the arithmetic of :func:`modal_combination` (bit for bit)."""
    out: FloatArray = matrix[:, 0:1] * v0
    out += matrix[:, 1:2] * v1
    out += matrix[:, 2:3] * v2
    return out


class BatchFullCarController:
    """B full-car controllers: sensors (15, B) in, duties (4, B) out; car b equals
    :class:`FullCarController` with ``params[b]`` bit for bit. Shared by all cars (ConfigError
    otherwise): the geometry, the sensor corners and the modal gains (one calibration)."""

    def __init__(self, params: Sequence[FullCarControllerParams]) -> None:
        if not params:
            raise ConfigError("BatchFullCarController needs at least one car")
        first = params[0]
        for p in params:
            if (p.corner_positions_m, p.sensor_corners, p.modal_gains) != (
                first.corner_positions_m,
                first.sensor_corners,
                first.modal_gains,
            ):
                raise ConfigError("all cars of a batch need the same controller geometry")
        self.size = b = len(params)
        corners = {id(p): [p.corner(i) for i in range(4)] for p in params}  # shared by equal cars
        self._lanes = BatchController([corners[id(p)][i] for i in range(4) for p in params])
        self._corner_m = corner_from_three(first.corner_positions_m, first.sensor_positions_m)
        self._modal_t = modal_from_three(first.sensor_positions_m)
        self._weights = np.array(_distribution(first))  # (4, 3)
        modal = np.array([[s == MODAL_SKYHOOK for s in p.strategies] for p in params]).T
        self._modal = modal  # (4, B)
        self._any_modal = bool(modal.any())
        self._deadband = np.array([p.base.skyhook.deadband_mps for p in params])
        period_s = first.base.sample_period_s
        body_hz = np.array([p.base.estimator.body_highpass_hz for p in params])
        self._body = BodyVelocityEstimator(np.tile(body_hz, (3, 1)), period_s)
        # The modal lanes' v_rel: the corner lanes' own estimator, run again on the same input
        # (BatchController keeps its estimates inside its step).
        rel_hz = np.array([p.base.estimator.rel_lowpass_hz for p in params])
        self._rel = RelativeVelocityEstimator(np.tile(rel_hz, (4, 1)), period_s)
        self.modal_velocity: FloatArray = np.zeros((3, b))

    def reset(self) -> None:
        """Every car's states back to the start."""
        self._lanes.reset()
        self._body.reset()
        self._rel.reset()
        self.modal_velocity = np.zeros((3, self.size))

    def step(
        self, measured: FloatArray, ideal: tuple[BatchIdealState, FloatArray] | None = None
    ) -> FloatArray:
        """One sample (15, B); the duties (4, B). ``ideal``: per-corner truths as one
        BatchIdealState of (4 B,) lanes (corner-major) and the modal velocities (3, B)."""
        a = measured[0:3]
        acc = _combine_rows(self._corner_m, a[0], a[1], a[2])
        duty = self._lanes.step(
            acc.reshape(-1),
            measured[3:7].reshape(-1),
            measured[11:15].reshape(-1),
            measured[7:11].reshape(-1),
            ideal=None if ideal is None else ideal[0],
        ).reshape(4, self.size)
        if ideal is not None:
            self.modal_velocity = ideal[1]
        else:
            v = self._body.update(a)
            self.modal_velocity = _combine_rows(self._modal_t, v[0], v[1], v[2])
        if self._any_modal:
            if ideal is None:
                v_rel = self._rel.update(measured[7:11].copy())
            else:
                v_rel = np.asarray(ideal[0].relative_velocity_mps).reshape(4, self.size)
            v_sky = _combine_rows(self._weights, *self.modal_velocity)
            sky = law.skyhook(v_sky, v_rel, self._deadband)
            duty = np.where(self._modal, sky, duty)
        return duty
