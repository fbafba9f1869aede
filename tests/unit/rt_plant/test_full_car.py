"""The full car against independent solutions: modes from a separately built quadratic
eigenvalue problem, the quarter car for inputs a rigid body passes on corner by corner, the
static equilibrium, and the analytic frequency response; exactness of the stepping against
scipy's expm; batch against scalar."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import eig, expm

from bench.contract import vehicle
from bench.contract.errors import ConfigError
from rt_plant.full_car import FullCarConstants, FullCarParams, continuous_matrices, full_car_outputs
from rt_plant.full_car_batch import BatchFullCar
from rt_plant.full_car_batch_outputs import BatchOutputKernel
from rt_plant.full_car_zoh import (
    MODES,
    FullCar,
    StepMatrices,
    taylor_alpha,
    taylor_degree,
    zoh_parts,
)
from rt_plant.model import QuarterCar, QuarterCarParams

H = 0.001
SOFT_A, HARD_A = vehicle.CURRENT_SOFT_A, 0.0


def independent_mck(p: FullCarParams, k_b: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M, C, K written out from the free-body diagram (not the module's code): body forces
    from each corner's spring and damper on s_i = z - x_i theta + y_i phi - z_Wi."""
    a = p.cg_behind_front_axle_m
    b = p.wheelbase_m - a
    pos = [
        (a, p.track_front_m / 2),
        (a, -p.track_front_m / 2),
        (-b, p.track_rear_m / 2),
        (-b, -p.track_rear_m / 2),
    ]
    m = np.diag([p.mass_kg, p.pitch_inertia_kg_m2, p.roll_inertia_kg_m2] + [31.0] * 4)
    k = np.zeros((7, 7))
    c = np.zeros((7, 7))
    for i, (x, y) in enumerate(pos):
        g = np.zeros(7)
        g[0], g[1], g[2], g[3 + i] = 1.0, -x, y, -1.0
        k += 29000.0 * np.outer(g, g)
        c += k_b * np.outer(g, g)
        k[3 + i, 3 + i] += 228000.0
        c[3 + i, 3 + i] += 400.0
    return m, c, k


def classify(vector: np.ndarray, mass: np.ndarray) -> str:
    """A mode by where its kinetic energy sits (mass-weighted shape): the body's heave, pitch
    or roll, or a wheel hop of one axle, with the two wheels in phase or in anti-phase."""
    energy = np.abs(vector[:7]) ** 2 * mass
    if energy[:3].sum() > energy[3:].sum():
        return ("heave", "pitch", "roll")[int(np.argmax(energy[:3]))]
    axle = "front" if energy[3:5].sum() > energy[5:].sum() else "rear"
    pair = vector[3:5] if axle == "front" else vector[5:7]
    return f"hop {axle} {'in phase' if (pair[0] * np.conj(pair[1])).real > 0 else 'anti-phase'}"


@pytest.mark.parametrize("current_a", [SOFT_A, HARD_A])
def test_modes_match_an_independent_quadratic_eigenvalue_problem(current_a: float) -> None:
    p = FullCarParams(cg_left_of_centre_m=0.0)
    k_b = p.corners[0].damping_ns_per_m(current_a)
    m, c, k = independent_mck(p, k_b)
    # (lambda^2 M + lambda C + K) v = 0 as a generalized problem on [v, lambda v].
    big_a = np.block([[np.zeros((7, 7)), np.eye(7)], [-k, -c]])
    big_b = np.block([[np.eye(7), np.zeros((7, 7))], [np.zeros((7, 7)), m]])
    expected, vectors = eig(big_a, big_b)
    phi = StepMatrices(zoh_parts(p, H)).compute((k_b,) * 4, 0)[:, :14]
    got = np.log(np.linalg.eigvals(phi).astype(complex)) / H
    for lam in expected:
        assert np.min(np.abs(got - lam)) <= 1e-9 * abs(lam)
    # Every mode is there: heave, pitch and roll of the body and the four wheel hops.
    if current_a == SOFT_A:  # soft: all seven modes oscillate
        mass = np.diag(m)
        hz = {
            classify(vectors[:, j], mass): abs(expected[j]) / (2 * math.pi)
            for j in range(14)
            if expected[j].imag > 1e-6
        }
        assert set(hz) == {
            "heave",
            "pitch",
            "roll",
            "hop front in phase",
            "hop front anti-phase",
            "hop rear in phase",
            "hop rear anti-phase",
        }
        assert all(1.0 < hz[name] < 2.0 for name in ("heave", "pitch", "roll"))
        assert all(12.0 < f < 16.0 for name, f in hz.items() if name.startswith("hop"))


def quarter(body_mass_kg: float) -> QuarterCar:
    return QuarterCar(QuarterCarParams(body_mass_kg=body_mass_kg), H)


def run_pair(
    p: FullCarParams, pattern: list[float], freq_hz: float, amp_m: float, n: int = 3000
) -> tuple[np.ndarray, np.ndarray]:
    """Corner body height and wheel height of the full car under road pattern * r(t), and of
    quarter cars (a quarter of the body mass) each under its corner's road; also switching the
    dampers alike in all corners."""
    car = FullCar(p, H)
    qcs = [quarter(p.mass_kg / 4) for _ in range(4)]
    g = p.geometry_rows()
    w = 2 * math.pi * freq_hz
    full, ref = [], []
    for j in range(n):
        t0, tm = j * H, (j + 0.5) * H
        cur = [SOFT_A if (j // 40) % 2 else HARD_A] * 4
        z0 = [s * amp_m * math.sin(w * t0) for s in pattern]
        v0 = [s * amp_m * w * math.cos(w * t0) for s in pattern]
        zm = [s * amp_m * math.sin(w * tm) for s in pattern]
        vm = [s * amp_m * w * math.cos(w * tm) for s in pattern]
        car.step(cur, zm, vm, z0, v0)
        for i, qc in enumerate(qcs):
            qc.step(cur[i], zm[i], vm[i], z0[i], v0[i])
        body = g @ np.array(car.x[:3])
        full.append(np.concatenate((body, car.x[3:7])))
        ref.append([qc.x[0] for qc in qcs] + [qc.x[1] for qc in qcs])
    return np.array(full), np.array(ref)


def test_same_road_under_all_wheels_makes_each_corner_the_quarter_car() -> None:
    # The CG centred on the wheelbase (the default inertias): heave only; the wheel lifts off.
    p = FullCarParams(cg_behind_front_axle_m=vehicle.WHEELBASE_M / 2)
    full, ref = run_pair(p, [1.0] * 4, 14.0, 0.02)
    assert np.abs(full - ref).max() <= 1e-9 * np.abs(ref).max()


@pytest.mark.parametrize("motion", ["pitch", "roll"])
def test_point_mass_car_passes_pure_pitch_and_roll_to_the_corners(motion: str) -> None:
    p = FullCarParams.point_mass_variant()
    x, y = zip(*p.positions_m, strict=True)
    pattern = [-v / x[0] for v in x] if motion == "pitch" else [v / y[0] for v in y]
    full, ref = run_pair(p, pattern, 1.3, 0.01)
    assert np.abs(full - ref).max() <= 1e-9 * np.abs(ref).max()


def test_a_diagonal_input_cannot_warp_the_rigid_body() -> None:
    """Warp [+1, -1, -1, +1] under the point-mass car with equal tracks: the body does not move
    at all, so each wheel is a quarter car on a fixed body, not the quarter car."""
    p = FullCarParams.point_mass_variant(track_front_m=1.58, track_rear_m=1.58)
    full, ref = run_pair(p, [1.0, -1.0, -1.0, 1.0], 1.3, 0.01)
    body = full[:, :4]
    assert np.abs(body).max() <= 1e-12
    # The quarter car's body moves (and so its wheel differs) ...
    assert np.abs(ref[:, :4]).max() > 1e-3
    assert np.abs(full[:, 4:] - ref[:, 4:]).max() > 0.1 * np.abs(ref[:, 4:]).max()
    # ... while a quarter car with an immovable body is what each corner is.
    _, fixed = run_pair_fixed_body([1.0, -1.0, -1.0, 1.0], 1.3, 0.01)
    assert np.abs(full[:, 4:] - fixed[:, 4:]).max() <= 1e-6 * np.abs(fixed[:, 4:]).max()


def run_pair_fixed_body(
    pattern: list[float], freq_hz: float, amp_m: float
) -> tuple[None, np.ndarray]:
    heavy = FullCarParams.point_mass_variant(
        QuarterCarParams(body_mass_kg=1e12), track_front_m=1.58, track_rear_m=1.58
    )
    _, ref = run_pair(heavy, pattern, freq_hz, amp_m)
    return None, ref


@pytest.mark.parametrize(
    "params",
    [
        FullCarParams(),
        FullCarParams(anti_roll_front_n_per_m=25000.0, anti_roll_rear_n_per_m=10000.0),
        FullCarParams(cg_left_of_centre_m=0.1, cg_behind_front_axle_m=1.0),
    ],
    ids=["default", "anti-roll bars", "off-centre"],
)
def test_static_wheel_loads_sum_to_the_weight(params: FullCarParams) -> None:
    loads = params.static_wheel_loads_n
    assert sum(loads) == pytest.approx(params.weight_n, rel=1e-12)
    assert all(f > 0 for f in loads)
    # At rest the car stays at rest: the deviation model carries the loads exactly.
    car = FullCar(params, H)
    for _ in range(100):
        car.step([0.0] * 4, [0.0] * 4, [0.0] * 4, [0.0] * 4, [0.0] * 4)
    assert max(abs(v) for v in car.x) == 0.0


def test_front_heavy_default_loads_the_front_axle_more() -> None:
    fl, fr, rl, rr = FullCarParams().static_wheel_loads_n
    assert fl == pytest.approx(fr) and rl == pytest.approx(rr) and fl > rl


@pytest.mark.parametrize("current_a", [SOFT_A, HARD_A])
@pytest.mark.parametrize("freq_hz", [0.5, 1.3, 3.0, 8.0, 14.0, 20.0])
def test_passive_frequency_response_matches_the_analytic_one(
    current_a: float, freq_hz: float
) -> None:
    """Body acceleration at every corner and wheel loads under a front-left-only sine (every
    mode takes part), within 0.5 % of (-w^2 M + j w C + K) Z = F."""
    p = FullCarParams(anti_roll_front_n_per_m=20000.0)
    k_b = p.corners[0].damping_ns_per_m(current_a)
    a_, b_ = continuous_matrices(p, (k_b,) * 4)
    w = 2 * math.pi * freq_hz
    # Steady state of dx/dt = A x + B u for u = [e_FL, j w e_FL, 0] e^{j w t} (state space).
    u = np.zeros(9, dtype=complex)
    u[0], u[4] = 1.0, 1j * w
    x_amp = np.linalg.solve(1j * w * np.eye(14) - a_, b_ @ u)
    amp = 1e-3
    car = FullCar(p, H)
    car.reset(list((x_amp * amp).imag))
    n = round(4 / freq_hz / H) if freq_hz > 1 else round(2 / freq_hz / H)
    t = np.arange(n) * H
    loads = np.empty((n, 4))
    corner = np.empty((n, 4))
    for j in range(n):
        z0 = [amp * math.sin(w * t[j]), 0.0, 0.0, 0.0]
        v0 = [amp * w * math.cos(w * t[j]), 0.0, 0.0, 0.0]
        out = car.outputs([current_a] * 4, z0, v0)
        loads[j], corner[j] = out.wheel_load, out.corner_accel
        tm = t[j] + H / 2
        zm = [amp * math.sin(w * tm), 0.0, 0.0, 0.0]
        vm = [amp * w * math.cos(w * tm), 0.0, 0.0, 0.0]
        car.step([current_a] * 4, zm, vm, z0, v0)
    g = p.geometry_rows()
    acc_amp = -(w**2) * (g @ x_amp[:3])
    tire = np.array([228000.0 + 1j * w * 400.0] * 4)
    road = np.array([1.0, 0, 0, 0])
    load_amp = tire * (road - x_amp[3:7])
    for i in range(4):
        for series, expected in ((corner[:, i], acc_amp[i]), (loads[:, i], load_amp[i])):
            got = fitted_amplitude(t, series, freq_hz) / amp
            assert got == pytest.approx(abs(expected), rel=5e-3)


def fitted_amplitude(t: np.ndarray, y: np.ndarray, freq_hz: float) -> float:
    w = 2 * math.pi * freq_hz
    basis = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    return float(math.hypot(coef[0], coef[1]))


def _alpha_one_matrix_at_a_time(p: FullCarParams, step_s: float) -> float:
    """The bound's alpha_4 as the module docstring defines it, one (damper tuple, tire mode)
    at a time, with continuous_matrices and numpy's matrix_power and norm."""
    import itertools

    from scipy.linalg import matrix_balance

    soft = min(c.damping_soft_ns_per_m for c in p.corners)
    hard = max(c.damping_hard_ns_per_m for c in p.corners)
    a, _ = continuous_matrices(p, (hard,) * 4)
    _, (scale, _) = matrix_balance(a * step_s, permute=False, separate=True)
    alpha = 0.0
    for ks in itertools.product((soft, 0.5 * (soft + hard), hard), repeat=4):
        for mode in MODES:
            a, _ = continuous_matrices(p, ks, mode)
            x = a * step_s / scale[:, None] * scale[None, :]
            x4 = np.linalg.matrix_power(x, 4)
            norms = (np.linalg.norm(x4, 1) ** 0.25, np.linalg.norm(x4 @ x, 1) ** 0.2)
            alpha = max(alpha, float(max(norms)))
    return alpha


@pytest.mark.parametrize(
    ("params", "step_s", "degree"),
    [
        (FullCarParams(), 0.001, 12),
        (FullCarParams(anti_roll_front_n_per_m=20000.0, anti_roll_rear_n_per_m=8000.0), 0.001, 12),
        (FullCarParams(cg_behind_front_axle_m=1.0, cg_left_of_centre_m=0.1), 0.0005, 12),
        (FullCarParams(), 0.002, 14),
        (FullCarParams(), 0.005, 19),
    ],
)
def test_the_stacked_alpha_is_the_one_matrix_at_a_time_alpha(
    params: FullCarParams, step_s: float, degree: int
) -> None:
    """taylor_alpha forms all 81 x 16 matrices at once (A linear in the dampers) and takes
    their powers as stacked products: the same alpha to rounding, so the same degree."""
    stacked = taylor_alpha(params, step_s)
    assert stacked == pytest.approx(_alpha_one_matrix_at_a_time(params, step_s), rel=1e-12)
    assert taylor_degree(params, step_s) == degree


def test_step_matrices_are_exact_to_rounding_against_expm() -> None:
    p = FullCarParams(anti_roll_front_n_per_m=20000.0)
    parts = zoh_parts(p, H)
    assert parts.degree == 12
    matrices = StepMatrices(parts)
    rng = np.random.default_rng(0)
    for _ in range(100):
        ks = tuple(float(v) for v in rng.uniform(1500.0, 6000.0, 4))
        mode = int(rng.integers(16))
        a, b = continuous_matrices(p, ks, MODES[mode])
        aug = np.zeros((23, 23))
        aug[:14, :14], aug[:14, 14:] = a * H, b * H
        exact = expm(aug)[:14]
        got = matrices.matrix(ks, mode)
        assert np.abs(got - exact).max() <= 4e-15 * np.abs(exact).max()
        assert np.array_equal(got, matrices.compute(ks, mode))  # deterministic


def test_batch_agrees_with_scalar_to_rounding_with_lift_off() -> None:
    lanes = 6
    batch = BatchFullCar(lanes)
    cars = [FullCar() for _ in range(lanes)]
    rng = np.random.default_rng(2)
    phase = np.arange(4)[:, None] + np.arange(lanes)[None, :]
    worst = 0.0
    any_lifted = False
    for j in range(2000):
        cur = rng.uniform(0.0, SOFT_A, (4, lanes))
        arg = 2 * math.pi * 14 * j * H + phase
        z, v = 0.03 * np.sin(arg), 0.03 * 2 * math.pi * 14 * np.cos(arg)
        batch.set_dampers(batch.damping_ns_per_m(cur))
        lifted = batch.lifted(z, v)
        any_lifted |= bool(lifted.any())
        batch.step(z, v, lifted)
        for b, car in enumerate(cars):
            zb, vb = list(z[:, b]), list(v[:, b])
            car.step(list(cur[:, b]), zb, vb, zb, vb)
        xs = np.array([car.x for car in cars]).T
        worst = max(worst, float(np.abs(xs - batch.state).max() / np.abs(xs).max()))
    assert any_lifted
    assert worst <= 1e-13


def test_batch_outputs_agree_with_the_kernel_to_rounding() -> None:
    p = FullCarParams(anti_roll_front_n_per_m=20000.0, anti_roll_rear_n_per_m=5000.0)
    c = FullCarConstants.of(p)
    rng = np.random.default_rng(1)
    x = rng.normal(0.0, 0.03, (3, 14, 50))  # (steps, states, lanes); a third of tires off
    k = rng.uniform(1000.0, 6000.0, (3, 4, 50))
    z, v = rng.normal(0.0, 0.05, (3, 4, 1)), rng.normal(0.0, 0.5, (3, 4, 50))
    mine = BatchOutputKernel(c)(x, k, z, v)
    rows = [list(a) for a in (x.transpose(1, 0, 2), k.transpose(1, 0, 2))]
    theirs = full_car_outputs(c, rows[0][:7], rows[0][7:], rows[1], list(z[:, :, 0].T[:, :, None]),
                              list(v.transpose(1, 0, 2)))  # fmt: skip
    assert 0.1 < np.mean(theirs.lifted_off) < 0.9
    for name in theirs._fields:
        for a, b in zip(getattr(mine, name), getattr(theirs, name), strict=True):
            b = np.broadcast_to(b, a.shape)
            if name == "lifted_off":
                assert np.array_equal(a, b)
            else:
                assert np.abs(a - b).max() <= 4e-15 * np.abs(b).max(), name


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"pitch_inertia_kg_m2": -5.0}, "inertia"),
        ({"roll_inertia_kg_m2": 0.0}, "inertia"),
        ({"cg_behind_front_axle_m": 3.0}, "inside the wheelbase"),
        ({"cg_behind_front_axle_m": -0.1}, "inside the wheelbase"),
        ({"cg_left_of_centre_m": 0.9}, "inside the track"),
        ({"wheelbase_m": 0.0}, "wheelbase_m"),
        ({"anti_roll_front_n_per_m": -1.0}, "anti_roll_front"),
    ],
)
def test_an_inconsistent_vehicle_is_one_config_error(change: dict[str, float], words: str) -> None:
    with pytest.raises(ConfigError, match=words) as info:
        FullCarParams(**change)
    assert "\n" not in str(info.value)
