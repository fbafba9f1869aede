"""Loading runs (:func:`load_runs`) from:

* a bus recording in any python-can log format (.log .asc .blf .csv .trc .mf4 ...). The
  signals come from PLANT_TRUTH frames when the recording has them (``bench up
  --publish-truth``: the plant sends its true body acceleration, wheel load, spring travel
  and lift-off at every sensor sample), else from the sensor frames SENS_ACCEL and
  SENS_LOAD_TRAVEL (noise, bias, bandwidth and quantization of the sensors included); the
  report says which. Time is the plant's: the sample index (alive counters unwrapped with
  the frame timestamps) times the sensor period, from the first sample. The damper current
  and DamperState are the latest DAMPER_STATE at each sample, the strategy the latest
  DAMPER_CMD.Strategy (CTRL_STATUS page 2 where no command was recorded); timing figures
  come from the status pages (page 0 overruns, page 1 lateness, page 3 turnaround);
  BENCH_CTRL frames list strategy and parameter changes.
* a SIL result: a folder (or its metrics.json) written by ``bench sil --out`` (one run per
  strategy) or by ``bench run`` (one run with a strategy schedule); true plant outputs at
  every plant step.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from bench.analysis.runs import (
    SOURCE_SENSORS,
    SOURCE_SIL,
    SOURCE_TRUTH,
    UNKNOWN,
    FloatArray,
    IntArray,
    ParamRecord,
    RunSeries,
)
from bench.contract import signals
from bench.contract.codec import FrameCodec
from bench.contract.dbc import BenchDatabase, load_database
from bench.contract.e2e import SampleIndex
from bench.contract.errors import ConfigError
from bench.contract.screen import FrameScreen
from bench.runtime.logs import iter_log
from controller.strategies import STRATEGY_IDS, STRATEGY_NAMES
from rt_plant.model import QuarterCarParams


def _load_sil_folder(folder: Path) -> tuple[list[RunSeries], float | None]:
    meta_path = folder / "metrics.json"
    settle_s: float | None = None
    road = ""
    step_s = 0.001
    if meta_path.exists():
        try:
            meta = json.loads(meta_path.read_text())
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{meta_path}: not a SIL result: {exc}") from None
        config = meta.get("config", {}) if isinstance(meta, dict) else {}
        settle_s = config.get("settle_s")
        road = str(config.get("road", ""))
        step_s = float(config.get("plant_step_s", step_s))
    files = sorted(folder.glob("timeseries_*.csv"))
    if not files:
        raise ConfigError(f"{folder}: no timeseries_*.csv (not a SIL result folder)")
    runs = []
    for path in files:
        name = path.stem.removeprefix("timeseries_")
        try:
            data = np.genfromtxt(path, delimiter=",", names=True)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{path}: cannot read: {exc}") from None
        fields = data.dtype.names or ()
        need = ("time_s", "body_accel_mps2", "wheel_load_n", "spring_travel_m", "current_a")
        missing = [c for c in need if c not in fields]
        if missing:
            raise ConfigError(f"{path}: lacks columns {', '.join(missing)}")
        data = np.atleast_1d(data)
        n = data.size
        if "strategy_id" in fields:
            strategy = data["strategy_id"].astype(np.int64)
        elif name in STRATEGY_IDS:
            strategy = np.full(n, STRATEGY_IDS[name], dtype=np.int64)
        else:
            strategy = np.full(n, UNKNOWN, dtype=np.int64)
        state = (
            data["damper_state"].astype(np.int64)
            if "damper_state" in fields
            else np.full(n, UNKNOWN, dtype=np.int64)
        )
        load = np.asarray(data["wheel_load_n"], dtype=np.float64)
        runs.append(
            RunSeries(
                label=f"SIL {name}",
                source=SOURCE_SIL,
                time_s=np.asarray(data["time_s"], dtype=np.float64),
                body_accel_mps2=np.asarray(data["body_accel_mps2"], dtype=np.float64),
                wheel_load_n=load,
                spring_travel_m=np.asarray(data["spring_travel_m"], dtype=np.float64),
                current_a=np.asarray(data["current_a"], dtype=np.float64),
                lifted_off=load <= 0.0,
                damper_state=state,
                strategy_id=strategy,
                sample_rate_hz=1.0 / step_s,
                road=road,
                static_load_n=(
                    _static_load(path, data) if "static_load_n" in fields else QUARTER_STATIC_N
                ),
            )
        )
    return runs, settle_s


QUARTER_STATIC_N = QuarterCarParams().static_wheel_load_n
"""The static wheel load of a SIL time series without a static_load_n column (the quarter
car's)."""


def _static_load(path: Path, data: npt.NDArray[Any]) -> float:
    """The static wheel load of a SIL time series that names it (a full car's corner; without
    the column the quarter car's is taken): one positive value; ConfigError otherwise."""
    values = np.unique(np.asarray(data["static_load_n"], dtype=np.float64))
    if values.size != 1 or not (math.isfinite(values[0]) and values[0] > 0.0):
        raise ConfigError(f"{path}: static_load_n must be one positive number (N) in every row")
    return float(values[0])


def _sample_index(counters: Sequence[int], times_s: Sequence[float], period_s: float) -> IntArray:
    """Sample index of each frame from its 4-bit alive counter and timestamp
    (bench.contract.e2e.SampleIndex); -1 for a repeat."""
    unwrap = SampleIndex(period_s)
    out = np.empty(len(counters), dtype=np.int64)
    for i, (counter, stamp_s) in enumerate(zip(counters, times_s, strict=True)):
        index = unwrap.feed(counter, stamp_s)
        out[i] = -1 if index is None else index
    return out


def latest_at(
    recs: Sequence[tuple[float, dict[str, float]]], signal: str, stamp: FloatArray, default: float
) -> FloatArray:
    """At each of the times ``stamp`` (s), the value of ``signal`` in the latest of ``recs``
    (time, decoded values) received by then; ``default`` before the first or without any."""
    if not recs:
        return np.full(stamp.size, default)
    t = np.array([r[0] for r in recs])
    v = np.array([r[1][signal] for r in recs], dtype=np.float64)
    where = np.searchsorted(t, stamp, side="right") - 1
    return np.where(where >= 0, v[np.clip(where, 0, None)], default)


def plant_clock(stamp: FloatArray, time_s: FloatArray) -> Callable[[float], float]:
    """Wall-clock time (s) to plant time, interpolated between the samples' receive times and
    their plant times (before the first sample: at the wall clock's rate)."""

    def plant_time(t_wall: float) -> float:
        return float(np.interp(t_wall, stamp, time_s, left=time_s[0] - (stamp[0] - t_wall)))

    return plant_time


def _load_recording(path: Path, db: BenchDatabase) -> RunSeries:

    ids = {m.frame_id: m.name for m in db.db.messages}
    wanted = {
        signals.PLANT_TRUTH, signals.SENS_ACCEL, signals.SENS_LOAD_TRAVEL, signals.DAMPER_STATE,
        signals.DAMPER_CMD, signals.BENCH_CTRL, signals.PLANT_STATUS, signals.ECU_STATUS,
        signals.CTRL_STATUS, "BENCH_FAULT",
    }  # fmt: skip
    frames: dict[str, list[tuple[float, dict[str, float]]]] = {name: [] for name in wanted}
    # The cyclic messages pass the nodes' receive check (and the plausibility limits), so a
    # foreign frame with one of the bench's ids never reaches a metric; the event-driven
    # control frames pass their CRC.
    screen = FrameScreen(db, sorted(wanted - {signals.BENCH_CTRL, signals.BENCH_FAULT}))
    events = {
        codec.frame_id: codec
        for codec in (FrameCodec(db, signals.BENCH_CTRL), FrameCodec(db, signals.BENCH_FAULT))
    }
    for msg in iter_log(path):
        name = ids.get(msg.arbitration_id)
        if name not in wanted or msg.is_error_frame or msg.is_extended_id:
            continue
        rx_s = float(msg.timestamp)
        event = events.get(msg.arbitration_id)
        if event is not None:
            values = event.decode(msg) if event.crc_ok(msg) else None
        else:
            values = screen.check(msg, rx_s)
        if values is not None:
            frames[name].append((rx_s, values))
    period_s = db.cycle_time_s(signals.SENS_ACCEL)
    truth = frames[signals.PLANT_TRUTH]
    if truth:
        source = SOURCE_TRUTH
        samples = truth
    else:
        source = SOURCE_SENSORS
        samples = frames[signals.SENS_ACCEL]
    if len(samples) < 2:
        raise ConfigError(
            f"{path}: no plant samples (neither PLANT_TRUTH nor SENS_ACCEL frames that pass the "
            f"receive check; {screen.summary()})"
        )
    stamps = [t for t, _ in samples]
    index = _sample_index([int(v["Counter"]) for _, v in samples], stamps, period_s)
    keep = index >= 0
    idx = index[keep]
    stamp = np.array(stamps)[keep]
    vals = [v for (_, v), k in zip(samples, keep, strict=True) if k]
    if truth:
        acc = np.array([v["BodyAccel"] for v in vals])
        load = np.array([v["WheelLoad"] for v in vals])
        travel = np.array([v["SpringTravel"] for v in vals])
        lifted = np.array([bool(v["LiftedOff"]) for v in vals])
    else:
        acc = np.array([v["BodyAccel"] for v in vals])
        lt = frames[signals.SENS_LOAD_TRAVEL]
        lt_idx = _sample_index(
            [int(v["Counter"]) for _, v in lt], [t for t, _ in lt], period_s
        ) if lt else np.empty(0, dtype=np.int64)  # fmt: skip
        # A SENS_LOAD_TRAVEL frame follows the SENS_ACCEL frame of its sample: align in time.
        lt_t = np.array([t for t, _ in lt])
        lt_keep = lt_idx >= 0
        lt_t = lt_t[lt_keep] if lt else lt_t
        lt_vals = [v for (_, v), k in zip(lt, lt_keep, strict=True) if k] if lt else []
        if not lt_vals:
            raise ConfigError(f"{path}: SENS_ACCEL frames but no SENS_LOAD_TRAVEL frames")
        pos = np.clip(np.searchsorted(lt_t, stamp, side="left"), 0, len(lt_vals) - 1)
        load = np.array([lt_vals[p]["WheelLoad"] for p in pos])
        travel = np.array([lt_vals[p]["SpringTravel"] for p in pos])
        lifted = load <= 0.0
    time_s = idx.astype(np.float64) * period_s

    def latest(name: str, signal: str, default: float) -> FloatArray:
        return latest_at(frames[name], signal, stamp, default)

    current = latest(signals.DAMPER_STATE, "Current", math.nan)
    state = latest(signals.DAMPER_STATE, "DamperState", UNKNOWN).astype(np.int64)
    if frames[signals.DAMPER_CMD]:
        strategy = latest(signals.DAMPER_CMD, "Strategy", UNKNOWN).astype(np.int64)
    else:
        page2 = [(t, v) for t, v in frames[signals.CTRL_STATUS] if int(v["Page"]) == 2]
        frames["_CTRL_PAGE2"] = page2
        strategy = latest("_CTRL_PAGE2", "Strategy", UNKNOWN).astype(np.int64)

    plant_time = plant_clock(stamp, time_s)

    changes = _bench_ctrl_changes(frames[signals.BENCH_CTRL], db, plant_time)
    changes += _fault_changes(frames["BENCH_FAULT"], db, plant_time)
    changes.sort(key=lambda c: c.t_s)
    status = {
        node: [(plant_time(t), v) for t, v in frames[signals.STATUS_MESSAGE_OF_NODE[node]]]
        for node in ("PLANT", "ECU", "CTRL")
    }
    return RunSeries(
        label=f"recording {path.name}",
        source=source,
        time_s=time_s,
        body_accel_mps2=acc,
        wheel_load_n=load,
        spring_travel_m=travel,
        current_a=current,
        lifted_off=lifted,
        damper_state=state,
        strategy_id=strategy,
        sample_rate_hz=1.0 / period_s,
        changes=changes,
        status=status,
        screened=screen.summary(),
    )


def _bench_ctrl_changes(
    recs: list[tuple[float, dict[str, float]]], db: BenchDatabase, plant_time: Any
) -> list[ParamRecord]:
    """SET_STRATEGY and SET_PARAM commands, one per command (resends of it dropped)."""
    param_names = {v: k for k, v in db.param_ids.items()}
    out: list[ParamRecord] = []
    seen: set[tuple[Any, ...]] = set()
    for t, v in recs:
        command = int(v["Command"])
        if command == 1:
            key: tuple[Any, ...] = (1, int(v["Counter"]), int(v["Strategy"]))
            sid = int(v["Strategy"])
            name = STRATEGY_NAMES[sid] if 0 <= sid < len(STRATEGY_NAMES) else str(sid)
            record = ParamRecord(plant_time(t), "strategy", "strategy", name)
        elif command == 2:
            pid = int(v["ParamId"])
            value = float(v["ParamValue"])
            key = (2, int(v["Counter"]), pid, value)
            record = ParamRecord(plant_time(t), "param", param_names.get(pid, str(pid)), value)
        else:
            continue
        if key in seen:
            continue
        seen.add(key)
        out.append(record)
    return out


def _fault_changes(
    recs: list[tuple[float, dict[str, float]]], db: BenchDatabase, plant_time: Any
) -> list[ParamRecord]:
    """BENCH_FAULT injections (kind and frame), one per frame counter."""
    kinds = {v: k for k, v in db.value_table("BENCH_FAULT", "FaultKind").items()}
    names = {m.frame_id: m.name for m in db.db.messages}
    out: list[ParamRecord] = []
    seen: set[tuple[int, int, int]] = set()
    for t, v in recs:
        key = (int(v["Counter"]), int(v["FaultKind"]), int(v["FaultFrameId"]))
        if key in seen:
            continue
        seen.add(key)
        kind = kinds.get(key[1], str(key[1]))
        frame = names.get(key[2], f"0x{key[2]:03X}")
        out.append(ParamRecord(plant_time(t), "fault", f"{kind} {frame}", float(v["FaultAmount"])))
    return out


DETECT_FRAMES = 5000
"""How many frames of a recording :func:`recording_database` looks at (10 s of a loop at
2 ms is 15000; the loop's frames all appear within its first cycle)."""


def recording_database(path: Path, default: BenchDatabase | None = None) -> BenchDatabase:
    """The DBC a recording speaks: of ``default`` (the quarter car's or $BENCH_DBC) and the
    full car's two packaged profiles, the one with the most loop frames (id and length; the
    profiles share ids) among the recording's first DETECT_FRAMES frames; ``default`` on a
    tie. A recording that cannot be read raises the reader's one-line ConfigError."""
    from bench.contract.dbc import FULL_CAR_DBC_PATHS

    default = default or load_database()
    seen: set[tuple[int, int]] = set()
    frames = iter_log(path)
    try:
        for msg in itertools.islice(frames, DETECT_FRAMES):
            if not (msg.is_error_frame or msg.is_extended_id):
                seen.add((msg.arbitration_id, len(msg.data)))
    finally:
        frames.close()
    best, best_score = default, -1
    for db in (default, *(load_database(p) for p in FULL_CAR_DBC_PATHS.values())):
        loop = [db.db.get_message_by_name(n) for n in db.loop_messages()]
        score = sum((m.frame_id, m.length) in seen for m in loop)
        if score > best_score:
            best, best_score = db, score
    return best


def load_runs(path: Path, db: BenchDatabase | None = None) -> tuple[list[RunSeries], float | None]:
    """The runs of a recording or SIL result, and the settle time it states (SIL) or None."""
    if not path.exists():
        raise ConfigError(f"{path}: no such file or folder")
    if path.is_dir():
        return _load_sil_folder(path)
    if path.suffix.lower() == ".json":
        return _load_sil_folder(path.parent)
    db = db or load_database()
    if db.vehicle == "full":
        from bench.analysis.full_car_loading import load_full_car_recording

        return load_full_car_recording(path, db), None
    return [_load_recording(path, db)], None
