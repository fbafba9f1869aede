"""`bench sweep`: the stepped-sine frequency response shows the body resonance near 1.3 Hz and
wheel hop near 14-15 Hz for passive soft, skyhook's lower body peak; a local Dask cluster gives
the same numbers as local worker processes; constant road velocity gives the same gains for
the (linear) passive car; the CLI writes CSV, JSON and the plot."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bench.analysis.sweep import SweepResult, SweepSpec, run_sweep, sweep_frequencies
from bench.cli import main

# A coarse grid to keep CI short: 0.25 Hz steps at the low end, about 14 % at wheel hop.
SPEC = SweepSpec(
    strategies=("passive_soft", "skyhook"),
    frequencies_hz=sweep_frequencies(0.5, 25.0, 30, window_s=4.0),
    settle_s=2.0,
    window_s=4.0,
)


@pytest.fixture(scope="module")
def local() -> SweepResult:
    return run_sweep(SPEC, workers=2, tasks=2, progress=False)


def test_frequencies_hold_whole_periods_in_the_window() -> None:
    freqs = sweep_frequencies(0.5, 25.0, 40, window_s=8.0)
    assert freqs[0] == 0.5 and freqs[-1] == 25.0
    assert all(abs(f * 8.0 - round(f * 8.0)) < 1e-12 for f in freqs)
    assert list(freqs) == sorted(set(freqs))


def test_passive_soft_shows_body_resonance_and_wheel_hop(local: SweepResult) -> None:
    p = local.peaks("passive_soft")
    assert p["body_is_peak"] == 1.0
    assert 1.15 <= p["body_hz"] <= 1.55, p  # linear model: 1.39 Hz
    assert 13.5 <= p["wheel_hop_hz"] <= 15.0, p  # linear model: 14.2 Hz (load per road velocity)
    # Per metre of road the load peak sits above the natural frequency (tire damping).
    assert p["wheel_load_per_m_hz"] > p["wheel_hop_hz"]
    # Both resonances are real peaks of the gain curves.
    f = local.frequencies_hz
    gain = local.body_accel_gain("passive_soft")
    assert p["body_gain"] > 1.5 * gain[np.argmin(np.abs(f - 3.0))]


def test_skyhook_has_the_lower_body_peak(local: SweepResult) -> None:
    soft = local.peaks("passive_soft")
    sky = local.peaks("skyhook")
    assert sky["body_gain"] < 0.8 * soft["body_gain"], (sky, soft)
    at_resonance = np.argmin(np.abs(local.frequencies_hz - soft["body_hz"]))
    assert local.body_accel_gain("skyhook")[at_resonance] < 0.6 * soft["body_gain"]


def test_dask_cluster_gives_the_same_numbers(local: SweepResult) -> None:
    import distributed  # a dev dependency: a missing one is a failure, not a skip

    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    ) as cluster:
        remote = run_sweep(SPEC, scheduler=cluster.scheduler_address, tasks=2, progress=False)
    assert remote.metrics == local.metrics
    for s in SPEC.strategies:
        np.testing.assert_array_equal(remote.body_accel_gain(s), local.body_accel_gain(s))


def test_constant_road_velocity_gives_the_same_gains_for_the_passive_car() -> None:
    freqs = (1.25, 5.0, 14.0)
    common = {"strategies": ("passive_soft",), "frequencies_hz": freqs, "settle_s": 2.0,
              "window_s": 4.0, "sensors": "ideal"}  # fmt: skip
    amp = run_sweep(SweepSpec(amplitude_m=0.005, **common), workers=1)  # type: ignore[arg-type]
    vel = run_sweep(SweepSpec(velocity_mps=0.1, **common), workers=1)  # type: ignore[arg-type]
    assert vel.spec.amplitude_at(14.0) == pytest.approx(0.1 / (2 * np.pi * 14.0))
    np.testing.assert_allclose(
        vel.body_accel_gain("passive_soft"), amp.body_accel_gain("passive_soft"), rtol=0.01
    )
    np.testing.assert_allclose(
        vel.wheel_load_gain("passive_soft"), amp.wheel_load_gain("passive_soft"), rtol=0.01
    )


def test_bench_sweep_cli_writes_csv_json_and_plot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sweep"
    code = main(
        ["sweep", "--strategies", "passive_soft", "--fmin", "1", "--fmax", "16", "--count", "6",
         "--settle", "1", "--window", "2", "--workers", "1", "--no-progress", "--out", str(out)]
    )  # fmt: skip
    assert code == 0
    text = capsys.readouterr().out
    assert "passive_soft" in text and "wheel hop" in text
    # the table (it was 105 wide) and the prose fit 100 columns; the last line names the folder
    assert max(len(line) for line in text.splitlines() if str(out) not in line) <= 100
    assert (out / "transmissibility.png").stat().st_size > 0
    rows = (out / "sweep.csv").read_text().splitlines()
    assert rows[0].startswith("strategy,frequency_hz") and len(rows) == 7
    peaks = json.loads((out / "sweep.json").read_text())["peaks"]
    assert set(peaks) == {"passive_soft"}
    assert main(["sweep", "--strategies", "flyhook"]) == 2
