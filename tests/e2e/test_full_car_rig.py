"""`bench up --vehicle full`: the three node processes with the full car over the CAN FD frames of
dbc/full_car_fd.dbc on udp_multicast: every cyclic message at its DBC rate, the measured bus
load against `bench dbc`'s FD-aware computation, E2E on the FD frames, lockstep equal to
`bench sil --vehicle full` bit for bit, a classic-only interface refused, strategy and runtime
parameters changed with `bench set` while it runs."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import can
import numpy as np
import pytest

from bench.analysis.busload import analyze
from bench.contract.dbc import FULL_CAR_DBC_PATHS, load_database
from bench.contract.e2e import crc_ok
from bench.sim.full_car_config import FullCarSilConfig
from bench.sim.full_car_loop import run_full_car_sil
from tests.e2e.claims import running_bench
from tests.e2e.conftest import one_line_error, run_bench

pytestmark = pytest.mark.e2e
DB = load_database(vehicle="full")

RATE_REL = 0.06
"""Measured rate / DBC rate of each cyclic message over the window. Measured, 4 runs on 2 cores
loaded by other test runs: 0.9997-1.0005 for every message in three; in one DAMPER_STATE4 at
0.958 (the ECU stalled for more than 20 ticks and dropped the rest, as MAX_CATCH_UP_TICKS
documents). Margin 1.4x over that run; a sender dropping every tenth frame, or running at
2.2 instead of 2 ms, fails."""
LOAD_REL = 0.05
"""Measured load of the frames / the DBC's computed load for the same messages (issue 12: 5 %).
Measured, 3 runs: 0.9999-1.000 nominal and worst case (23.85 % / 28.19 % against bench dbc's
23.9 % / 28.2 %); a profile whose frames were counted as classic ones (17 % less) fails."""


def _load_lines(text: str) -> tuple[float, float]:
    m = re.search(r"bus load, default profile: ([\d.]+)% nominal, ([\d.]+)% worst", text)
    assert m, text
    return float(m.group(1)) / 100, float(m.group(2)) / 100


def test_full_car_runs_on_fd_frames_at_the_dbc_rates_and_load(
    tmp_path: Path, bus_args: list[str]
) -> None:
    log = tmp_path / "run.log"
    result = run_bench(
        ["up", "--vehicle", "full", "--duration", "5", "--quiet", "--record", str(log),
         "--log-dir", str(tmp_path), *bus_args]
    )  # fmt: skip
    assert result.returncode == 0, result.stderr + result.stdout
    for node in ("plant", "ecu", "ctrl"):
        totals = json.loads((tmp_path / f"{node}-totals.json").read_text())
        assert totals["steps"] > 0, (node, totals)
        for name, counts in totals["e2e"].items():  # E2E on the FD frames, none bad
            if DB.is_optional(name):  # WHEEL_LOAD_REQUEST4: nobody sent one
                assert counts["ok"] == 0, (node, name, counts)
                continue
            assert counts["ok"] > 1000, (node, name, counts)
            assert counts["crc_errors"] == counts["wrong_sequence"] == 0, (node, name, counts)
    frames = list(can.LogReader(str(log)))
    by_id = {m.frame_id: m for m in DB.db.messages}
    cyclic = [f for f in frames if f.arbitration_id in by_id]
    assert all(f.is_fd and f.bitrate_switch for f in cyclic)  # every frame of the profile
    for f in cyclic[:500]:
        assert crc_ok(DB.e2e_data_id(by_id[f.arbitration_id].name), f.data)
    # The window of the run proper: from 0.5 s after the last node's first cyclic frame (the
    # plant builds its car last) to 0.2 s before the first node stops sending.
    first: dict[int, float] = {}
    last: dict[int, float] = {}
    for f in cyclic:
        first.setdefault(f.arbitration_id, f.timestamp)
        last[f.arbitration_id] = f.timestamp
    skip_s = max(first.values()) - frames[0].timestamp + 0.5
    trim_s = frames[-1].timestamp - min(last.values()) + 0.2
    stats = analyze(frames, DB.baudrate_bps, DB, skip_s=skip_s, trim_s=trim_s)
    assert stats.duration_s > 3.0  # of the 5 s run
    rates = {m.name: m for m in stats.messages}
    for message in DB.cyclic_messages():
        if DB.is_optional(message.name):
            assert message.name not in rates  # on demand: not sent in this run
            continue
        m = rates[message.name]
        assert m.rate_ratio == pytest.approx(1.0, rel=RATE_REL), (m.name, m.rate_hz)
    dbc = run_bench(["dbc", "--dbc", str(DB.path)])
    assert dbc.returncode == 0, dbc.stderr
    nominal, worst = _load_lines(dbc.stdout)
    # The analysis's DBC figure is bench dbc's (printed to 0.1 %: 0.05 % rounding) ...
    assert stats.dbc_load_nominal == pytest.approx(nominal, abs=0.0006)
    assert stats.dbc_load_worst == pytest.approx(worst, abs=0.0006)
    # ... and the frames on the bus make that load.
    assert stats.load_ratio_nominal == pytest.approx(1.0, rel=LOAD_REL), stats.load_nominal
    assert stats.load_ratio_worst == pytest.approx(1.0, rel=LOAD_REL), stats.load_worst


@pytest.mark.no_timing
@pytest.mark.parametrize(
    ("profile", "strategy", "seed"), [("fd", "skyhook_modal", 3), ("classic", "minimax", 2)]
)
def test_lockstep_full_car_equals_sil_bit_for_bit(
    tmp_path: Path, bus_args: list[str], profile: str, strategy: str, seed: int
) -> None:
    db = load_database(FULL_CAR_DBC_PATHS[profile])
    trace = tmp_path / "trace.csv"
    road = "sine:amp=0.01,freq=1.3"
    result = run_bench(
        ["up", "--vehicle", "full", "--dbc", str(db.path), "--lockstep", "--duration", "1",
         "--quiet", "--strategy", strategy, "--road", road, "--seed", str(seed),
         "--trace", str(trace), "--log-dir", str(tmp_path), *bus_args]
    )  # fmt: skip
    assert result.returncode == 0, result.stderr + result.stdout
    got = np.genfromtxt(trace, delimiter=",", names=True)
    sil = run_full_car_sil(
        FullCarSilConfig(road=road, duration_s=1.0, settle_s=0.0, seed=seed), strategy, db
    )
    assert len(got) == sil.states.shape[0] == 1000
    for i in range(14):
        np.testing.assert_array_equal(got[f"x{i}"], sil.states[:, i])
    for i, corner in enumerate(("fl", "fr", "rl", "rr")):
        np.testing.assert_array_equal(got[f"current_{corner}_a"], sil.current_a[i])
    assert np.ptp(sil.current_a) > 0.5  # the dampers switched: the currents say something


@pytest.mark.no_timing
def test_a_classic_only_interface_is_refused_for_the_fd_profile(
    tmp_path: Path, bus_args: list[str]
) -> None:
    result = run_bench(
        ["up", "--vehicle", "full", "--duration", "1", "--quiet", "--log-dir", str(tmp_path),
         *bus_args, "fd=False"]
    )  # fmt: skip
    one_line_error(result, "classic CAN only")
    assert not list(tmp_path.glob("*.log"))  # nothing started


@pytest.mark.no_timing
@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--strategy", "nonsense"], "unknown strategy 'nonsense'"),
        (["--strategy", "skyhook/groundhook"], "one strategy or four"),
        (["--road", "csv4:path=missing.csv"], "missing.csv"),
        (["--dbc", "dbc/suspension.dbc"], "describes the quarter car"),
        (["--fmu", "plant.fmu"], "does not apply to --vehicle full"),
    ],
)
def test_bad_full_car_input_is_one_line_and_starts_nothing(
    tmp_path: Path, bus_args: list[str], args: list[str], needle: str
) -> None:
    result = run_bench(
        ["up", "--vehicle", "full", "--duration", "1", "--quiet", "--log-dir", str(tmp_path),
         *args, *bus_args]
    )  # fmt: skip
    one_line_error(result, needle)
    assert not list(tmp_path.glob("*.log"))


def test_the_classic_profile_runs_on_classic_frames(tmp_path: Path, bus_args: list[str]) -> None:
    """The same nodes with dbc/full_car_classic.dbc: five sensor frames and two state frames a
    sample, each E2E-checked, put back together by counter and echo."""
    classic = load_database(FULL_CAR_DBC_PATHS["classic"])
    log = tmp_path / "run.log"
    result = run_bench(
        ["up", "--vehicle", "full", "--dbc", str(classic.path), "--duration", "3", "--quiet",
         "--record", str(log), "--log-dir", str(tmp_path), *bus_args]
    )  # fmt: skip
    assert result.returncode == 0, result.stderr + result.stdout
    expected = {
        "plant": {"DAMPER_STATE_F", "DAMPER_STATE_R"},
        "ctrl": {"SENS_BODY", "SENS_FL", "SENS_FR", "SENS_RL", "SENS_RR", "WHEEL_LOAD_REQUEST4"},
        "ecu": {"DAMPER_CMD4"},
    }
    for node, names in expected.items():
        totals = json.loads((tmp_path / f"{node}-totals.json").read_text())
        assert set(totals["e2e"]) == names, (node, totals["e2e"])
        for name, counts in totals["e2e"].items():
            if classic.is_optional(name):  # the on-demand request: nobody sent one
                assert counts["ok"] == 0, (node, name, counts)
                continue
            # 3 s of the 4 ms loop is 750 samples; measured 692-695 on a loaded machine
            assert counts["ok"] > 300, (node, name, counts)
            assert counts["crc_errors"] == counts["wrong_sequence"] == 0, (node, name, counts)
    # Put back together: the controller steps only on a whole sample (five frames), the plant
    # measures a turnaround only for a whole state (two frames) that it applied.
    ctrl = json.loads((tmp_path / "ctrl-totals.json").read_text())
    plant = json.loads((tmp_path / "plant-totals.json").read_text())
    assert ctrl["steps"] > 300, ctrl["steps"]
    assert plant["turnaround_p50_ms"] > 0.0, plant
    ids = {m.frame_id for m in classic.db.messages}
    frames = [f for f in can.LogReader(str(log)) if f.arbitration_id in ids]
    assert frames and not any(f.is_fd for f in frames)


def _window(frames: list[can.Message], name: str, t_from: float, t_to: float) -> list[dict]:
    frame_id = DB.message(name).frame_id
    return [
        DB.db.decode_message(frame_id, f.data)
        for f in frames
        if f.arbitration_id == frame_id and t_from <= f.timestamp < t_to
    ]


def test_bench_set_changes_strategy_road_and_ecu_of_the_full_car(
    tmp_path: Path, bus_args: list[str]
) -> None:
    """passive_soft, then `bench set strategy passive_hard`: all four channels go HARD; the
    road's amplitude doubled: the spring travels, a linear system's with the dampers fixed,
    double; a controller and an ECU parameter read back as set; skyhook_modal in the command."""
    log = tmp_path / "run.log"
    fd = ["--dbc", "dbc/full_car_fd.dbc"]
    args = ["--vehicle", "full", "--strategy", "passive_soft", "--record", str(log)]
    with running_bench(args, bus_args, tmp_path):
        time.sleep(3.0)
        steps = [
            ("strategy", "passive_hard", "CTRL acknowledged strategy=passive_hard"),
            ("road.amplitude_m", "0.02", "PLANT acknowledged road.amplitude_m=0.02"),
            ("skyhook.deadband_mps", "0.05", "CTRL acknowledged skyhook.deadband_mps=0.05"),
            ("ecu.lag_tau_s", "0.012", "ECU acknowledged ecu.lag_tau_s=0.012"),
        ]
        at: dict[str, float] = {}
        for name, value, answer in steps:
            result = run_bench(["set", name, value, *fd, *bus_args], timeout_s=30)
            assert result.returncode == 0 and answer in result.stdout, result.stderr
            at[name] = time.time()
            if name == "strategy":
                time.sleep(4.0)  # the body settles on hard dampers before the road changes
        got = run_bench(
            ["get", "road.amplitude_m", "skyhook.deadband_mps", "ecu.lag_tau_s", *fd, *bus_args],
            timeout_s=30,
        )
        assert got.returncode == 0, got.stderr
        for text in ("road.amplitude_m = 0.02", "skyhook.deadband_mps = 0.05",
                     "ecu.lag_tau_s = 0.012"):  # fmt: skip
            assert text in got.stdout, got.stdout
        time.sleep(4.0)
        modal = run_bench(["set", "strategy", "skyhook_modal", *fd, *bus_args], timeout_s=30)
        assert modal.returncode == 0, modal.stderr
        at["modal"] = time.time()
        time.sleep(1.5)
    frames = list(can.LogReader(str(log)))
    t_hard = at["strategy"]
    soft = _window(frames, "DAMPER_STATE4", t_hard - 2.0, t_hard - 0.5)
    hard = _window(frames, "DAMPER_STATE4", t_hard + 0.2, at["ecu.lag_tau_s"] + 4.0)
    assert len(soft) > 500 and len(hard) > 1000
    for corner in ("FL", "FR", "RL", "RR"):
        assert np.mean([s[f"DamperState{corner}"] == "SOFT" for s in soft]) > 0.95, corner
        assert np.mean([s[f"DamperState{corner}"] == "HARD" for s in hard]) > 0.95, corner
    # The road: 2.5 s before the change (hard for over a second by then) against 2.5 s from
    # 1.5 s after it, when the step in amplitude has died out
    t_road = at["road.amplitude_m"]
    before = _window(frames, "SENS_CAR", t_road - 2.6, t_road - 0.1)
    after = _window(frames, "SENS_CAR", t_road + 1.5, t_road + 4.0)
    assert len(before) > 1000 and len(after) > 1000
    for corner in ("FL", "RR"):
        rms = [float(np.std([s[f"SpringTravel{corner}"] for s in w])) for w in (before, after)]
        assert rms[1] / rms[0] == pytest.approx(2.0, rel=0.15), (corner, rms)
    commands = _window(frames, "DAMPER_CMD4", at["modal"] + 0.2, at["modal"] + 1.2)
    assert len(commands) > 200
    assert {str(c["Strategy"]) for c in commands} == {"skyhook_modal"}


@pytest.mark.parametrize("profile", ["fd", "classic"])
def test_publish_truth_sends_every_corners_true_outputs(
    tmp_path: Path, bus_args: list[str], profile: str
) -> None:
    """--publish-truth with ideal sensors: for every sample the PLANT_TRUTH frames (FD: one
    PLANT_TRUTH4; classic: PLANT_TRUTH_FL .. _RR) carry the sample's counter and, per corner,
    exactly what the sensor frames carry (both quantized alike), the tires in contact; with
    realistic sensors they differ (the truth is no copy of the sensors)."""
    db = load_database(FULL_CAR_DBC_PATHS[profile])
    by_id = {m.frame_id: m.name for m in db.db.messages}
    runs = {}
    for sensors in ("ideal", "realistic"):
        log = tmp_path / f"{sensors}.log"
        result = run_bench(
            ["up", "--vehicle", "full", "--dbc", str(db.path), "--duration", "3", "--quiet",
             "--sensors", sensors, "--publish-truth", "--record", str(log),
             "--log-dir", str(tmp_path / sensors), *bus_args]
        )  # fmt: skip
        assert result.returncode == 0, result.stderr + result.stdout
        sensor_of: dict[int, dict] = {}  # counter -> merged sensor values of the newest sample
        pairs = []
        truth: dict[str, float] = {}
        for f in can.LogReader(str(log)):
            name = by_id.get(f.arbitration_id)
            if name is None:
                continue
            values = db.db.decode_message(f.arbitration_id, f.data, decode_choices=False)
            if name.startswith("SENS_"):
                sensor_of.setdefault(int(values["Counter"]), {}).update(values)
            elif name.startswith("PLANT_TRUTH"):
                assert db.is_optional(name)
                truth.update(values)
                if name in ("PLANT_TRUTH4", "PLANT_TRUTH_RR"):  # the sample's last truth frame
                    pairs.append((dict(sensor_of.get(int(truth["Counter"]), {})), truth))
                    truth = {}
        runs[sensors] = [(s, t) for s, t in pairs if s]
    ideal, realistic = runs["ideal"], runs["realistic"]
    assert len(ideal) > 500 and len(realistic) > 500
    names = [f"{s}{c}" for c in ("FL", "FR", "RL", "RR") for s in ("WheelLoad", "SpringTravel")]
    names += ["BodyAccelFL", "BodyAccelFR", "BodyAccelRL"]
    for sensor, true in ideal[50:]:
        assert all(sensor[n] == true[n] for n in names), (sensor, true)
        assert not any(true[f"LiftedOff{c}"] for c in ("FL", "FR", "RL", "RR"))
    differ = sum(any(s[n] != t[n] for n in names) for s, t in realistic[50:])
    assert differ > 0.9 * len(realistic[50:])
