"""`bench sweep --vehicle full`: heave, pitch and roll transmissibility of the full car.

References, each independent of the sweep's own code path:
* the point-mass car (CG centred, the inertias of four corner masses) driven in a pure mode is
  four quarter cars, so its gain in every mode equals the quarter car's sweep (another plant,
  another batch runner);
* the default car's passive transmissibility equals the steady state of its linear equations
  of motion (dx/dt = A x + B u solved at j w), per mode;
* skyhook lowers the body peak in every mode (the paper's comfort claim, per mode).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from bench.analysis.full_car_sweep import (
    MODES,
    FullCarSweepResult,
    FullCarSweepSpec,
    run_full_car_sweep,
    wheel_amplitudes_m,
)
from bench.analysis.sweep import SweepSpec, run_sweep
from bench.cli import main
from rt_plant.full_car import FullCarParams, continuous_matrices

FREQS = (0.75, 1.25, 2.0, 5.0, 10.0, 14.0, 20.0)
COMMON = {"frequencies_hz": FREQS, "settle_s": 6.0, "window_s": 4.0, "sensors": "ideal"}

POINT_MASS_REL = 1e-9
"""Point-mass car against the quarter car: two plants that agree to rounding (the issue asks
1e-9 of the states); measured 2e-14 relative here. Mis-signed wheels or a wrong input scaling
give errors of order one."""

ANALYTIC_REL = 0.005
"""Passive soft against the linear steady state (the issue's 0.5 %): the window's RMS carries
what is left of the start transient after 6 s (the slowest mode decays at 1.4 /s) and the
1 ms step's sampling of the road. Measured (deterministic: ideal sensors, passive): at most
0.04 % in heave and roll, 0.24 % and 0.39 % in pitch at 14 and 20 Hz, where the pitch response
is a small difference of the axles' inputs. A 1 % mis-scaled input exceeds it."""


@pytest.fixture(scope="module")
def point_mass() -> FullCarSweepResult:
    spec = FullCarSweepSpec(
        strategies=("passive_soft",), vehicle=FullCarParams.point_mass_variant(), **COMMON
    )
    return run_full_car_sweep(spec, workers=1, progress=False)


@pytest.fixture(scope="module")
def default_car() -> FullCarSweepResult:
    spec = FullCarSweepSpec(strategies=("passive_soft", "skyhook", "skyhook_modal"), **COMMON)
    return run_full_car_sweep(spec, workers=2, progress=False)


@pytest.mark.parametrize("mode", MODES)
def test_the_point_mass_car_in_a_pure_mode_is_the_quarter_car(
    point_mass: FullCarSweepResult, mode: str
) -> None:
    quarter = run_sweep(SweepSpec(strategies=("passive_soft",), **COMMON), workers=1)
    np.testing.assert_allclose(
        point_mass.body_gain(mode, "passive_soft"),
        quarter.body_accel_gain("passive_soft"),
        rtol=POINT_MASS_REL,
    )
    np.testing.assert_allclose(
        point_mass.wheel_load_gain(mode, "passive_soft"),
        quarter.wheel_load_gain("passive_soft"),
        rtol=POINT_MASS_REL,
    )


def linear_transmissibility(p: FullCarParams, mode: str, freq_hz: float) -> tuple[float, float]:
    """|q_mode / q_0| and the corners' mean |F_dyn,i / z_0i| (N/m) of the passive soft car."""
    k_b = p.corners[0].damping_ns_per_m(1.6)
    a, b = continuous_matrices(p, (k_b,) * 4)
    w = 2.0 * math.pi * freq_hz
    wheels = wheel_amplitudes_m(p, mode, 1.0)
    u = np.concatenate([wheels, 1j * w * wheels, [0.0]])
    x = np.linalg.solve(1j * w * np.eye(14) - a, b @ u)
    q0 = {"heave": 1.0, "pitch": 1.0 / (p.wheelbase_m / 2), "roll": 0.0}
    q0["roll"] = 1.0 / ((p.track_front_m + p.track_rear_m) / 4)
    body = abs(x[MODES.index(mode)]) / q0[mode]
    loads = [
        abs((c.tire_stiffness_n_per_m + 1j * w * c.tire_damping_ns_per_m) * (z0 - x[3 + i]))
        / abs(z0)
        for i, (c, z0) in enumerate(zip(p.corners, wheels, strict=True))
    ]
    return body, float(np.mean(loads))


@pytest.mark.parametrize("mode", MODES)
def test_passive_transmissibility_is_the_linear_steady_state(
    default_car: FullCarSweepResult, mode: str
) -> None:
    p = default_car.spec.vehicle
    expected = np.array([linear_transmissibility(p, mode, f) for f in FREQS])
    np.testing.assert_allclose(
        default_car.transmissibility(mode, "passive_soft"), expected[:, 0], rtol=ANALYTIC_REL
    )
    np.testing.assert_allclose(
        default_car.wheel_load_gain(mode, "passive_soft"), expected[:, 1], rtol=ANALYTIC_REL
    )


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("law", ["skyhook", "skyhook_modal"])
def test_skyhook_lowers_the_body_peak_in_every_mode(
    default_car: FullCarSweepResult, mode: str, law: str
) -> None:
    """Measured: skyhook's transmissibility at passive soft's peak is 0.46 (heave), 0.47
    (pitch) and 0.61 (roll) of passive soft's, the modal skyhook's the same (an on-off damper
    with the same decisions); passive soft itself gives 1."""
    soft = default_car.transmissibility(mode, "passive_soft")
    sky = default_car.transmissibility(mode, law)
    at_peak = int(np.argmax(np.where(default_car.frequencies_hz <= 3.0, soft, 0.0)))
    assert sky[at_peak] < 0.7 * soft[at_peak], (mode, law, sky[at_peak], soft[at_peak])


def test_bench_sweep_full_car_cli_writes_csv_json_and_plot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sweep"
    code = main(
        ["sweep", "--vehicle", "full", "--strategies", "passive_soft,skyhook_modal",
         "--modes", "heave,roll", "--fmin", "1", "--fmax", "16", "--count", "5", "--settle", "1",
         "--window", "2", "--workers", "1", "--no-progress", "--out", str(out)]
    )  # fmt: skip
    assert code == 0
    text = capsys.readouterr().out
    assert "full car" in text and "skyhook_modal" in text
    assert max(len(line) for line in text.splitlines() if str(out) not in line) <= 100
    assert (out / "transmissibility.png").stat().st_size > 0
    rows = (out / "sweep.csv").read_text().splitlines()
    assert rows[0].startswith("mode,strategy,frequency_hz") and len(rows) == 1 + 2 * 2 * 5
    summary = json.loads((out / "sweep.json").read_text())
    assert set(summary["peaks"]) == {"heave", "roll"}
    assert set(summary["peaks"]["roll"]) == {"passive_soft", "skyhook_modal"}


@pytest.mark.parametrize(
    "argv",
    [
        ["--modes", "warp"],
        ["--modes", ","],
        ["--strategies", "flyhook"],
    ],
)
def test_bad_full_car_sweep_arguments_are_one_line(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["sweep", "--vehicle", "full", "--count", "2", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err


def test_modes_without_the_full_car_are_refused(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", "--modes", "roll", "--count", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--vehicle full" in err[0], err
