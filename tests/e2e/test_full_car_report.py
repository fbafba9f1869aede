"""`bench report` of a full-car recording: one run per corner (FL, FR, RL, RR), each with the
quarter car's metrics, segments and plots. A real `bench up --vehicle full --publish-truth
--record` (skyhook, then `bench set strategy passive_hard`), then:

* from the truth frames, each corner's skyhook figures agree with `bench sil --vehicle full` of
  the same road, sensors and seed (real time against SIL, as the quarter car's report test), and
  the passive_hard segment is all hard;
* from the sensor frames alone (the truth frames taken out of the recording), the same
  segments, labelled as sensor values, with the body acceleration over each corner from the
  three accelerometers (the rear-right one included) near the truth;
* without --dbc the report reads the profile from the recording's frames (FD and classic) and
  gives the same segments as with it;
* a full-car recording read with the quarter car's DBC, and an empty one, are one line each."""

from __future__ import annotations

import json
import time
from pathlib import Path

import can
import pytest

from bench.contract.dbc import DEFAULT_DBC_PATH, FULL_CAR_DBC_PATHS, load_database
from bench.sim.full_car_config import FullCarSilConfig
from bench.sim.full_car_loop import run_full_car_sil
from tests.e2e.claims import running_bench
from tests.e2e.conftest import one_line_error, private_bus_args, run_bench

pytestmark = pytest.mark.e2e
FD = str(FULL_CAR_DBC_PATHS["fd"])
DB = load_database(FD)
CORNERS = ("FL", "FR", "RL", "RR")
ROAD = "iso:class=C,speed=20,seed=1"
"""Coherent ISO tracks and the rear a wheelbase late: the four corners differ (body RMS by
2.6-15 % in SIL), so a corner read from another one fails."""
LIVE_VS_SIL_REL = 0.02
"""A corner's RMS body acceleration and wheel-load std of the skyhook segment, live against
SIL over the same window. Measured on this road beside a loaded host (a parallel test stage):
0.37-0.89 % (body), 0.07-0.48 % (wheel load); on a 1.3 Hz sine 0.07-0.12 %. The rough road
makes the loop's real turnaround (1-2 samples, SIL: always the same) count more."""
SENSORS_VS_TRUTH_REL = 0.02
"""The same figures from the sensor frames against the truth of the same recording: measured
0.09-0.23 % (the sensors' noise and bias are small against a 1.7-2 m/s^2 body RMS). The body
over a corner read from a neighbour's figures is 2.6-15 % off and fails."""


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("full_car_report")
    bus_args = private_bus_args()
    log = tmp / "run.log"
    args = ["--vehicle", "full", "--publish-truth", "--road", ROAD, "--seed", "3",
            "--record", str(log)]  # fmt: skip
    with running_bench(args, bus_args, tmp):
        time.sleep(8.0)
        result = run_bench(["set", "strategy", "passive_hard", "--dbc", FD, *bus_args])
        assert result.returncode == 0, result.stderr
        time.sleep(4.0)
    return log


@pytest.fixture(scope="module")
def truth_report(recording: Path, tmp_path_factory: pytest.TempPathFactory) -> list[dict]:  # type: ignore[type-arg]
    """The report of the recording with the FD profile, shared by the tests that read it."""
    return _report(recording, tmp_path_factory.mktemp("truth_report"))


def _report(path: Path, out: Path) -> list[dict]:  # type: ignore[type-arg]
    result = run_bench(["report", str(path), "--dbc", FD, "--out", str(out)], timeout_s=180)
    assert result.returncode == 0, result.stderr + result.stdout
    for corner in CORNERS:
        assert f"{path.name} {corner}:" in result.stdout, result.stdout
    assert "from plant truth (PLANT_TRUTH4 frames)" in result.stdout, result.stdout
    segments: list[dict] = json.loads((out / "report.json").read_text())["segments"]  # type: ignore[type-arg]
    assert (out / "report.md").exists() and list(out.glob("*.png"))
    return segments


def _by_corner(segments: list[dict]) -> dict[str, list[dict]]:  # type: ignore[type-arg]
    return {c: [s for s in segments if s["run"].endswith(f" {c}")] for c in CORNERS}


def test_each_corner_from_the_truth_agrees_with_sil(truth_report: list[dict]) -> None:  # type: ignore[type-arg]
    corners = _by_corner(truth_report)
    sils = {}  # one SIL run per segment window (the four corners' windows are the same)
    for corner, segs in corners.items():
        assert [s["strategy"] for s in segs] == ["skyhook", "passive_hard"], (corner, segs)
        sky, hard = segs
        assert hard["metrics"]["hard_share"] > 0.99, hard["metrics"]
        assert sky["metrics"]["hard_share"] < 0.9, sky["metrics"]
        window = (sky["end_s"], sky["eval_start_s"])
        if window not in sils:
            sils[window] = run_full_car_sil(
                FullCarSilConfig(road=ROAD, duration_s=window[0], settle_s=window[1], seed=3),
                "skyhook",
                DB,
            )
        sil = sils[window]
        i = CORNERS.index(corner)
        want = sil.metrics.corners[i]
        for key in ("body_accel_rms_mps2", "wheel_load_std_n"):
            got = sky["metrics"][key]
            assert got == pytest.approx(want[key], rel=LIVE_VS_SIL_REL), (corner, key, got, want)


def test_each_corner_from_the_sensors_alone(
    recording: Path,
    truth_report: list[dict],  # type: ignore[type-arg]
    tmp_path: Path,
) -> None:
    truth_ids = {m.frame_id for m in DB.db.messages if m.name.startswith("PLANT_TRUTH")}
    sensors_only = tmp_path / "sensors.log"
    with can.Logger(str(sensors_only)) as out:  # type: ignore[attr-defined]
        for msg in can.LogReader(str(recording)):
            if msg.arbitration_id not in truth_ids:
                out.on_message_received(msg)
    truth = _by_corner(truth_report)
    result = run_bench(["report", str(sensors_only), "--dbc", FD, "--no-plots",
                        "--out", str(tmp_path / "sensors")], timeout_s=180)  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "from sensor frames (SENS_CAR: measured" in result.stdout, result.stdout
    sensed = _by_corner(json.loads((tmp_path / "sensors" / "report.json").read_text())["segments"])
    for corner in CORNERS:
        got, want = sensed[corner][0]["metrics"], truth[corner][0]["metrics"]
        for key in ("body_accel_rms_mps2", "wheel_load_std_n"):
            assert got[key] == pytest.approx(want[key], rel=SENSORS_VS_TRUTH_REL), (corner, key)


def test_without_dbc_the_profile_is_read_from_the_recording(
    recording: Path,
    truth_report: list[dict],  # type: ignore[type-arg]
    tmp_path: Path,
) -> None:
    with_dbc = truth_report
    result = run_bench(["report", str(recording), "--out", str(tmp_path / "auto")], timeout_s=180)
    assert result.returncode == 0, result.stderr + result.stdout
    assert "a full-car recording; reading it with full_car_fd.dbc" in result.stdout, result.stdout
    auto = json.loads((tmp_path / "auto" / "report.json").read_text())["segments"]
    assert auto == with_dbc


def test_a_full_car_recording_with_the_quarter_cars_dbc_and_an_empty_one(
    recording: Path, tmp_path: Path
) -> None:
    quarter = run_bench(
        ["report", str(recording), "--dbc", str(DEFAULT_DBC_PATH), "--out", str(tmp_path / "q")]
    )
    one_line_error(quarter, "no plant samples")
    empty = tmp_path / "empty.log"
    empty.write_text("")
    result = run_bench(["report", str(empty), "--dbc", FD, "--out", str(tmp_path / "e")])
    one_line_error(result, "no whole full-car samples")


def test_the_classic_profile_reports_its_four_corners(tmp_path: Path, bus_args: list[str]) -> None:
    """The classic profile's five sensor frames and four truth frames a sample, put back
    together by counter: the same four runs; without --dbc the report reads the profile from
    the recording."""
    classic = str(FULL_CAR_DBC_PATHS["classic"])
    log = tmp_path / "run.log"
    result = run_bench(
        ["up", "--vehicle", "full", "--dbc", classic, "--duration", "6", "--quiet",
         "--publish-truth", "--record", str(log), "--log-dir", str(tmp_path), *bus_args]
    )  # fmt: skip
    assert result.returncode == 0, result.stderr + result.stdout
    report = run_bench(["report", str(log), "--no-plots", "--out", str(tmp_path / "rep")],
                       timeout_s=180)  # fmt: skip
    assert report.returncode == 0, report.stderr + report.stdout
    assert "reading it with full_car_classic.dbc" in report.stdout, report.stdout
    sources = "plant truth (PLANT_TRUTH_FL, PLANT_TRUTH_FR, PLANT_TRUTH_RL, PLANT_TRUTH_RR frames)"
    assert report.stdout.count(sources) == 4, report.stdout
    segments = json.loads((tmp_path / "rep" / "report.json").read_text())["segments"]
    corners = _by_corner(segments)
    for corner, segs in corners.items():
        assert [s["strategy"] for s in segs] == ["skyhook"], (corner, segs)
        assert segs[0]["end_s"] > 4.0 and segs[0]["metrics"]["body_accel_rms_mps2"] > 0.1
