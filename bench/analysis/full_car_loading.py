"""Loading a recording of the full car (`bench up --vehicle full --record`) for `bench report`:
one :class:`bench.analysis.runs.RunSeries` per corner (FL, FR, RL, RR), so every metric, segment
and plot of the quarter car's report applies to each corner as it stands.

Per corner the series carries the body's vertical acceleration over that corner, the corner's
wheel load (its own static load), spring travel and lift-off, its damper channel's current and
DamperState, and the strategy of DAMPER_CMD4 (the front-left law's id; CTRL_STATUS page 2
where no command was recorded). The values come from the profile's PLANT_TRUTH frames when the
recording has them (`--publish-truth`: the plant's true outputs at every sample), else from
the sensor frames: there the body acceleration over a corner is the rigid body's, from the three
body accelerometers (controller.full_car.corner_from_three, the controller's own estimate; the
rear-right corner has no accelerometer of its own), with the sensors' noise and quantization.

A sample is whole when every frame of its group (SENS_CAR, or SENS_BODY and SENS_FL .. SENS_RR;
PLANT_TRUTH4, or PLANT_TRUTH_FL .. _RR) has arrived with the same counter, each through the
nodes' receive check (bench.contract.screen); the strategy, parameter and fault changes and the
status pages are read as for the quarter car."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from bench.analysis.loading import (
    UNKNOWN,
    _bench_ctrl_changes,
    _fault_changes,
    _sample_index,
    latest_at,
    plant_clock,
)
from bench.analysis.runs import FloatArray, RunSeries
from bench.contract import signals, vehicle
from bench.contract.codec import FrameCodec
from bench.contract.dbc import BenchDatabase
from bench.contract.errors import ConfigError
from bench.contract.frame_group import FrameGroup
from bench.contract.screen import FrameScreen
from bench.runtime.logs import iter_log
from controller.full_car import corner_from_three, nominal_positions

CORNERS = signals.FULL_CAR_CORNERS
STATIC_LOADS_N = {
    "FL": vehicle.STATIC_WHEEL_LOAD_FRONT_N,
    "FR": vehicle.STATIC_WHEEL_LOAD_FRONT_N,
    "RL": vehicle.STATIC_WHEEL_LOAD_REAR_N,
    "RR": vehicle.STATIC_WHEEL_LOAD_REAR_N,
}
"""Each corner's static wheel load (N) of the default full car, as the controller's calibration."""


def load_full_car_recording(path: Path, db: BenchDatabase) -> list[RunSeries]:
    """The four corners of a full-car recording (module docstring); ConfigError in one line
    when it holds no whole sample."""
    truth_names = db.truth_messages()
    sensors = FrameGroup(db, signals.FULL_CAR_SENSOR_SIGNALS, key="Counter")
    truth = (
        FrameGroup(db, signals.FULL_CAR_TRUTH_SIGNALS, key="Counter", messages=truth_names)
        if truth_names
        else None
    )
    states = FrameGroup(db, signals.FULL_CAR_STATE_SIGNALS, key="EchoSensorCounter")
    cmd = db.signal_message("PwmDutyFL")
    screened = [*sensors.names, *states.names, cmd, *(truth.names if truth else ())]
    status_names = [signals.STATUS_MESSAGE_OF_NODE[n] for n in ("PLANT", "ECU", "CTRL")]
    screen = FrameScreen(db, [*screened, *status_names])
    events = {
        c.frame_id: c
        for c in (FrameCodec(db, signals.BENCH_CTRL), FrameCodec(db, signals.BENCH_FAULT))
    }
    group_of = {i: g for g in (sensors, states, truth) if g is not None for i in g.frame_ids}
    names = {m.frame_id: m.name for m in db.db.messages}
    samples: dict[str, list[tuple[float, dict[str, float]]]] = {"sensors": [], "truth": []}
    recs: dict[str, list[tuple[float, dict[str, float]]]] = {
        n: [] for n in ("states", cmd, signals.BENCH_CTRL, signals.BENCH_FAULT, *status_names)
    }
    for msg in iter_log(path):
        if msg.is_error_frame or msg.is_extended_id or msg.arbitration_id not in names:
            continue
        t = float(msg.timestamp)
        event = events.get(msg.arbitration_id)
        if event is not None:
            values = event.decode(msg) if event.crc_ok(msg) else None
            if values is not None:
                recs[names[msg.arbitration_id]].append((t, values))
            continue
        values = screen.check(msg, t)
        if values is None:
            continue
        group = group_of.get(msg.arbitration_id)
        if group is None:
            recs[names[msg.arbitration_id]].append((t, values))
            continue
        whole = group.feed(msg.arbitration_id, values)
        if whole is not None:
            kind = "truth" if group is truth else "sensors" if group is sensors else "states"
            (samples[kind] if kind != "states" else recs["states"]).append((t, whole))
    from_truth = bool(samples["truth"])
    if from_truth and truth is not None:
        source = f"plant truth ({', '.join(truth.names)} frames)"
    else:
        source = f"sensor frames ({', '.join(sensors.names)}: measured, not true values)"
    chosen = samples["truth"] or samples["sensors"]
    if len(chosen) < 2:
        raise ConfigError(
            f"{path}: no whole full-car samples (PLANT_TRUTH or sensor frames of "
            f"{db.path.name} that pass the receive check; {screen.summary()})"
        )
    period_s = db.cycle_time_s(sensors.names[0])
    stamps = [t for t, _ in chosen]
    index = _sample_index([int(v["Counter"]) for _, v in chosen], stamps, period_s)
    keep = index >= 0
    stamp = np.array(stamps)[keep]
    vals = [v for (_, v), k in zip(chosen, keep, strict=True) if k]
    time_s = index[keep].astype(np.float64) * period_s
    if from_truth:
        body = {c: np.array([v[f"BodyAccel{c}"] for v in vals]) for c in CORNERS}
        lifted = {c: np.array([bool(v[f"LiftedOff{c}"]) for v in vals]) for c in CORNERS}
    else:
        corners = nominal_positions()
        m = corner_from_three(corners, [corners[i] for i in (0, 1, 2)])
        three = np.array(
            [[v[f"BodyAccel{c}"] for c in signals.FULL_CAR_BODY_SENSOR_CORNERS] for v in vals]
        )
        over = three @ m.T
        body = {c: over[:, i] for i, c in enumerate(CORNERS)}
        lifted = {c: np.array([v[f"WheelLoad{c}"] <= 0.0 for v in vals]) for c in CORNERS}

    def latest(name: str, signal: str, default: float) -> FloatArray:
        return latest_at(recs[name], signal, stamp, default)

    ctrl_status = signals.STATUS_MESSAGE_OF_NODE["CTRL"]
    if recs[cmd]:
        strategy = latest(cmd, "Strategy", UNKNOWN).astype(np.int64)
    else:
        recs["_page2"] = [(t, v) for t, v in recs[ctrl_status] if int(v["Page"]) == 2]
        strategy = latest("_page2", "Strategy", UNKNOWN).astype(np.int64)

    plant_time = plant_clock(stamp, time_s)
    changes = _bench_ctrl_changes(recs[signals.BENCH_CTRL], db, plant_time)
    changes += _fault_changes(recs[signals.BENCH_FAULT], db, plant_time)
    changes.sort(key=lambda c: c.t_s)
    status = {
        node: [(plant_time(t), v) for t, v in recs[signals.STATUS_MESSAGE_OF_NODE[node]]]
        for node in ("PLANT", "ECU", "CTRL")
    }
    runs = []
    for c in CORNERS:
        runs.append(
            RunSeries(
                label=f"recording {path.name} {c}",
                source=source,
                time_s=time_s,
                body_accel_mps2=body[c],
                wheel_load_n=np.array([v[f"WheelLoad{c}"] for v in vals]),
                spring_travel_m=np.array([v[f"SpringTravel{c}"] for v in vals]),
                current_a=latest("states", f"Current{c}", math.nan),
                lifted_off=lifted[c],
                damper_state=latest("states", f"DamperState{c}", UNKNOWN).astype(np.int64),
                strategy_id=strategy,
                sample_rate_hz=1.0 / period_s,
                static_load_n=STATIC_LOADS_N[c],
                changes=changes if c == CORNERS[0] else [],
                status=status if c == CORNERS[0] else {},
                screened=screen.summary(),
            )
        )
    return runs
