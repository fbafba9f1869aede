"""A SIL folder of the full car (``bench run`` of a full-car scenario writes one time series
per corner) keeps each corner's static wheel load, the reference of the report's relative
wheel-load figure; the front and rear loads differ, the quarter car's default fits neither."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bench.analysis.loading import load_runs
from bench.analysis.runs import runs_from_full_car_sil, write_run_csv
from bench.analysis.segments import segments
from bench.contract.errors import ConfigError
from bench.sim.full_car_config import FullCarSilConfig
from bench.sim.full_car_loop import run_full_car_sil
from rt_plant.model import QuarterCarParams

CORNERS = ("FL", "FR", "RL", "RR")


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, FullCarSilConfig]:
    config = FullCarSilConfig(duration_s=3.0, settle_s=1.0)
    result = run_full_car_sil(config, "skyhook")
    out = tmp_path_factory.mktemp("sil")
    for run, corner in zip(runs_from_full_car_sil(result, "scenario"), CORNERS, strict=True):
        write_run_csv(run, out / f"timeseries_scenario_{corner}.csv")
    return out, config


def test_each_corner_reads_back_its_own_static_load(folder: tuple[Path, FullCarSilConfig]) -> None:
    out, config = folder
    runs, _ = load_runs(out)
    static = config.vehicle.static_wheel_loads_n
    assert [r.label for r in runs] == [f"SIL scenario_{c}" for c in CORNERS]
    assert [r.static_load_n for r in runs] == list(static)
    assert static[0] != static[2]  # front and rear differ: the test would see a shared value
    for run, load in zip(runs, static, strict=True):
        (seg,) = segments(run, settle_s=1.0)
        std = float(np.std(run.wheel_load_n[run.time_s >= seg.eval_start_s]))
        assert seg.metrics["wheel_load_std_rel"] == pytest.approx(std / load, rel=1e-9)


def test_a_series_without_the_column_keeps_the_quarter_cars_load(tmp_path: Path) -> None:
    path = tmp_path / "timeseries_skyhook.csv"
    rows = ["time_s,body_accel_mps2,wheel_load_n,spring_travel_m,current_a"]
    rows += [f"{i * 0.001!r},0.1,4000.0,0.0,1.6" for i in range(20)]
    path.write_text("\n".join(rows) + "\n")
    (run,), _ = load_runs(tmp_path)
    assert run.static_load_n == QuarterCarParams().static_wheel_load_n


@pytest.mark.parametrize("bad", ["x", "-4000.0", "0", "nan", "4000.5"])
def test_a_bad_static_load_is_one_line(
    folder: tuple[Path, FullCarSilConfig], tmp_path: Path, bad: str
) -> None:
    """Malformed twins: a value that is not a positive number, or one row that differs."""
    src = folder[0] / "timeseries_scenario_RL.csv"
    lines = src.read_text().splitlines()
    head, *rows = lines
    assert head.endswith(",static_load_n")
    rows[7] = rows[7].rsplit(",", 1)[0] + "," + bad
    (tmp_path / src.name).write_text("\n".join([head, *rows]) + "\n")
    with pytest.raises(ConfigError) as info:
        load_runs(tmp_path)
    message = str(info.value)
    assert "\n" not in message and "static_load_n" in message and src.name in message
