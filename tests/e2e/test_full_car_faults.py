"""Faults on the full car's bus, per channel: one `bench up --vehicle full` run over the CAN FD
frames with a schedule of faults, recorded; then, from the recording, what each receiver did.

* ``substitute:DAMPER_CMD4.PwmDutyRR:102.3``: the rear-right duty out of range in frames that
  pass E2E. The rear-right channel flags FaultDutyRange and goes FAILSAFE on its own command
  timeout; the other three channels keep their good duties (SOFT): a channel fault stays in
  its channel.
* ``drop:DAMPER_CMD4``: no command at all; all four channels go FAILSAFE.
* ``corrupt:SENS_CAR``: the sensor frame fails its CRC at the controller, which counts it and
  commands hard (0 %) on all four corners while it lasts.

Each, then, recovers (tests/e2e/claims.recovered): SOFT on every channel, 100 % on every
command, before the next fault.
The controller runs passive_soft, so a healthy loop is 100 % (SOFT) everywhere."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np
import pytest

from bench.contract.dbc import load_database
from bench.contract.faults import FaultKind
from tests.e2e.claims import recovered
from tests.e2e.conftest import private_bus_args, run_bench

pytestmark = pytest.mark.e2e
DB = load_database(vehicle="full")
ID = {m.name: m.frame_id for m in DB.db.messages}
CORNERS = ("FL", "FR", "RL", "RR")
FAILSAFE, HARD, SOFT = 3, 0, 1
SCHEDULE = ["substitute:DAMPER_CMD4.PwmDutyRR:102.3", "drop:DAMPER_CMD4", "corrupt:SENS_CAR"]
START_S, EVERY_S, LENGTH_S = 3.0, 3.0, 1.0


@dataclass
class Frame:
    t: float
    values: dict[str, float]


@dataclass
class Run:
    frames: dict[str, list[Frame]]
    windows: list[tuple[float, float]]
    totals: dict[str, dict]  # type: ignore[type-arg]

    def of(self, name: str, t0: float, t1: float) -> list[Frame]:
        return [f for f in self.frames[name] if t0 <= f.t < t1]

    def recovery(self, index: int) -> tuple[float, float]:
        """From 1 s after the clear of fault ``index`` to the next onset (or 1.5 s later)."""
        _, clear = self.windows[index]
        end = self.windows[index + 1][0] if index + 1 < len(self.windows) else clear + 1.5
        return clear + 1.0, end


def _windows(faults: list[can.Message]) -> list[tuple[float, float]]:
    """Onset and clear (wall clock) of each frame fault, from its BENCH_FAULT frames."""
    out: list[tuple[float, float]] = []
    onset: float | None = None
    for f in faults:
        values = DB.db.decode_message(f.arbitration_id, f.data, decode_choices=False)
        kind = int(values["FaultKind"])  # type: ignore[arg-type]
        if kind == FaultKind.CLEAR and onset is not None:
            out.append((onset, f.timestamp))
            onset = None
        elif 0 < kind <= FaultKind.SUBSTITUTE and onset is None:
            onset = f.timestamp
    return out


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Run:
    tmp: Path = tmp_path_factory.mktemp("full_car_faults")
    bus_args = private_bus_args()
    faults: list[str] = []
    for i, spec in enumerate(SCHEDULE):
        faults += ["--fault", f"{spec}@{START_S + i * EVERY_S:g}s+{LENGTH_S:g}s"]
    log = tmp / "run.log"
    duration = START_S + len(SCHEDULE) * EVERY_S + 1.0
    result = run_bench(
        ["up", "--vehicle", "full", "--duration", f"{duration:g}", "--quiet",
         "--strategy", "passive_soft", "--record", str(log), "--log-dir", str(tmp),
         *faults, *bus_args],
        timeout_s=180,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr + result.stdout
    names = {ID[n]: n for n in ("DAMPER_CMD4", "DAMPER_STATE4", "CTRL_STATUS")}
    frames: dict[str, list[Frame]] = {n: [] for n in names.values()}
    fault_frames = []
    for msg in can.LogReader(str(log)):
        if msg.arbitration_id == ID["BENCH_FAULT"]:
            fault_frames.append(msg)
        elif msg.arbitration_id in names:
            try:
                values = DB.db.decode_message(msg.arbitration_id, msg.data, decode_choices=False)
            except Exception:  # a frame the fault made undecodable
                continue
            frames[names[msg.arbitration_id]].append(Frame(msg.timestamp, values))  # type: ignore[arg-type]
    totals = {node: json.loads((tmp / f"{node}-totals.json").read_text())
              for node in ("plant", "ecu", "ctrl")}  # fmt: skip
    windows = _windows(fault_frames)
    assert len(windows) == len(SCHEDULE), windows
    return Run(frames, windows, totals)


def _share(frames: list[Frame], test) -> float:  # type: ignore[no-untyped-def]
    assert frames
    return float(np.mean([bool(test(f.values)) for f in frames]))


def _all_soft(v: dict[str, float]) -> bool:
    return all(int(v[f"DamperState{c}"]) == SOFT for c in CORNERS)


def test_an_out_of_range_duty_fails_its_own_channel_only(run: Run) -> None:
    t_on, t_off = run.windows[0]
    cmds = run.of("DAMPER_CMD4", t_on, t_off)
    assert any(f.values["PwmDutyRR"] == pytest.approx(102.3) for f in cmds)
    assert all(f.values[f"PwmDuty{c}"] == 100.0 for f in cmds for c in CORNERS[:3])
    # from 0.2 s in (the RR channel's 20 ms timeout and the frames in flight) to the clear
    states = run.of("DAMPER_STATE4", t_on + 0.2, t_off)
    assert len(states) > 200
    assert _share(states, lambda v: v["FaultDutyRangeRR"] == 1) > 0.9
    assert _share(states, lambda v: int(v["DamperStateRR"]) == FAILSAFE) > 0.9
    for c in CORNERS[:3]:
        assert _share(states, lambda v, c=c: int(v[f"DamperState{c}"]) == SOFT) > 0.95, c
        assert _share(states, lambda v, c=c: v[f"FaultDutyRange{c}"] == 0) == 1.0, c
    assert recovered(run.of("DAMPER_STATE4", *run.recovery(0)), _all_soft)


def test_no_command_fails_all_four_channels(run: Run) -> None:
    t_on, t_off = run.windows[1]
    states = run.of("DAMPER_STATE4", t_on + 0.2, t_off)
    assert len(states) > 200
    for c in CORNERS:
        assert _share(states, lambda v, c=c: int(v[f"DamperState{c}"]) == FAILSAFE) > 0.9, c
        assert _share(states, lambda v, c=c: v[f"FaultCmdTimeout{c}"] == 1) > 0.9, c
    assert recovered(run.of("DAMPER_STATE4", *run.recovery(1)), _all_soft)


def test_a_corrupt_sensor_frame_is_counted_and_commands_hard_on_all_corners(run: Run) -> None:
    t_on, t_off = run.windows[2]
    cmds = run.of("DAMPER_CMD4", t_on + 0.1, t_off)
    assert len(cmds) > 100
    assert all(f.values[f"PwmDuty{c}"] == 0.0 for f in cmds for c in CORNERS)
    crc = run.totals["ctrl"]["e2e"]["SENS_CAR"]["crc_errors"]
    assert 300 < crc <= 520, crc  # 1 s of 500 frames/s, all corrupted (and no other)
    assert recovered(
        run.of("DAMPER_CMD4", *run.recovery(2)),
        lambda v: all(v[f"PwmDuty{c}"] == 100.0 for c in CORNERS),
    )
