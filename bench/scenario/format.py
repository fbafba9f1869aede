"""The scenario file: a TOML file that says what to drive, what to change when, and what must
hold; parsing and validation (`bench run`).

Format (every time in s from the plant's start; see scenarios/*.toml)::

    name = "paper comparison at 1.3 Hz"     # optional, default the file name
    description = "..."                      # optional
    vehicle = "quarter"                      # quarter (default) or full: the four-corner car
    duration_s = 40.0                        # required, > 0
    settle_s = 3.0                           # metrics skip the start of the run (3)
    switch_settle_s = 1.0                    # ... and this long after a strategy change (1)
    strategy = "passive_soft"                # strategy at t = 0 (skyhook)

    [road]                                   # required: a make_road spec (full car: a
    spec = "sine:amp=0.01,freq=1.3"          # wheel-road spec, rt_plant.road_wheels) ...
    # ... or its parts: kind = "iso", class = "C", speed = 20, seed = 1

    [sil]                                    # optional; SIL and the live plant alike
    sensors = "realistic"                    # realistic or ideal
    seed = 1                                 # sensor noise seed
    ideal_state = false                      # SIL only: controller sees true states

    [[schedule]]                             # strategy changes
    at_s = 10.0
    strategy = "skyhook"

    [[params]]                               # runtime parameter changes (DBC ParamId names)
    at_s = 5.0
    name = "minimax.lead_s"
    value = 0.02

    [[faults]]                               # faults on a frame (BENCH_FAULT kinds)
    at_s = 20.0
    duration_s = 0.1                         # optional: to the end
    message = "DAMPER_CMD"
    kind = "DROP"                            # DROP DELAY CORRUPT_CRC FREEZE_COUNTER SUBSTITUTE
    amount = 0.0                             # DELAY: ms; SUBSTITUTE: the value
    signal = ""                              # SUBSTITUTE: the signal name

    [[criteria]]                             # pass/fail
    name = "skyhook comfort"                 # optional, default from the fields below
    segment = "skyhook"                      # a strategy (each of its segments), "all"
                                             # (every segment), "run" (the whole run after
                                             # settle_s) or a segment index; default "run"
    metric = "body_accel_wk_rms_mps2"        # a key of bench.analysis.segments.METRIC_INFO
    max = 0.5                                # optional bounds ...
    min = 0.0
    less_than = "passive_soft"               # ... or below that strategy's segment
    factor = 1.0                             # ... times this factor
    corner = "all"                           # full car: FL, FR, RL, RR or all (default:
                                             # it must hold at every corner)

The full car (vehicle = "full") takes its strategies from controller.full_car (skyhook_modal
too); each criterion is judged on the runs of the corners it names, each corner's segments
against that corner's. Its [[faults]] name the frames of the full car's FD profile
(DAMPER_CMD4, SENS_CAR, DAMPER_STATE4; SUBSTITUTE with a signal such as PwmDutyRR). Those on
DAMPER_CMD4 (drop, delay, corrupt, freeze, a duty substituted) run in the full car's SIL as
on the rig (SilFault, bench.sim.full_car_link); the others run on the rig only (RigFault:
`bench run --live`, as BENCH_FAULT frames), so `bench run` without --live refuses a file with
one of them in one line.

A malformed file raises ConfigError naming the file and line: the TOML parser's line and
column for syntax, the line of the offending key or table for a bad value.
"""

from __future__ import annotations

import functools
import math
import re
import tomllib
from collections.abc import Collection
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bench.analysis.segments import METRIC_INFO
from bench.contract.errors import ConfigError
from bench.sim.config import SilConfig
from bench.sim.events import (
    FULL_CAR_SIL_FAULT_TARGETS,
    SIL_FAULT_TARGETS,
    SIL_PARAM_NAMES,
    FrameFault,
    ParamChange,
    SilEvent,
    SilFault,
    StrategyChange,
)
from bench.sim.full_car_config import FullCarSilConfig
from controller.full_car import FULL_CAR_STRATEGIES
from controller.strategies import STRATEGY_NAMES
from rt_plant.full_car import CORNERS, FullCarParams
from rt_plant.road import make_road
from rt_plant.road_wheels import make_wheel_roads

if TYPE_CHECKING:
    from bench.contract.dbc import BenchDatabase

TOP_KEYS = {
    "name", "description", "vehicle", "duration_s", "settle_s", "switch_settle_s", "strategy",
    "road", "sil", "schedule", "params", "faults", "criteria",
}  # fmt: skip
SIL_KEYS = {"sensors", "seed", "ideal_state"}
SCHEDULE_KEYS = {"at_s", "strategy"}
PARAM_KEYS = {"at_s", "name", "value"}
FAULT_KEYS = {"at_s", "duration_s", "message", "kind", "amount", "signal"}
CRITERION_KEYS = {"name", "segment", "metric", "max", "min", "less_than", "factor", "corner"}
VEHICLES = ("quarter", "full")
CORNER_CHOICES = (*CORNERS, "all")


@dataclass(frozen=True)
class Criterion:
    """A pass/fail condition on one metric of one or more segments."""

    name: str
    metric: str
    segment: str | int = "run"
    max: float | None = None
    min: float | None = None
    less_than: str | None = None
    factor: float = 1.0
    line: int = 0
    corner: str = "all"
    """Full car: the corner (FL, FR, RL, RR) it is judged on, or all of them."""


FAULT_ACTIONS = {
    "DROP": "drop", "DELAY": "delay", "CORRUPT_CRC": "corrupt", "FREEZE_COUNTER": "freeze",
    "SUBSTITUTE": "substitute",
}  # fmt: skip
"""Scenario fault kinds (BENCH_FAULT.FaultKind names) and their word in a fault spec
(bench.contract.faults)."""


@dataclass(frozen=True)
class RigFault(FrameFault):
    """A fault of a full-car scenario on one frame of the full car's profile, from ``at_s`` for
    ``duration_s`` (s; None: to the end): applied on the rig only (bench run --live). Fields
    as SilFault's."""


def fault_action(fault: FrameFault) -> str:
    """The fault spec of a scenario fault, without its time part (e.g. drop:DAMPER_CMD)."""
    kind = FAULT_ACTIONS[fault.kind]
    if fault.kind == "SUBSTITUTE":
        return f"{kind}:{fault.message}.{fault.signal}:{fault.amount:g}"
    if fault.kind == "DELAY":
        return f"{kind}:{fault.message}:{fault.amount:g}"
    return f"{kind}:{fault.message}"


@dataclass(frozen=True)
class Scenario:
    """A parsed, validated scenario file."""

    name: str
    path: Path
    duration_s: float
    road: str
    strategy: str = "skyhook"
    description: str = ""
    settle_s: float = 3.0
    switch_settle_s: float = 1.0
    sensors: str = "realistic"
    seed: int = 1
    ideal_state: bool = False
    schedule: tuple[StrategyChange, ...] = ()
    params: tuple[ParamChange, ...] = ()
    faults: tuple[SilFault | RigFault, ...] = ()
    criteria: tuple[Criterion, ...] = ()
    vehicle: str = "quarter"

    @property
    def events(self) -> tuple[SilEvent, ...]:
        """Schedule, parameter changes and SIL faults in time order (stable); a full-car
        scenario's rig faults are not SIL events (see rig_faults)."""
        faults = [f for f in self.faults if isinstance(f, SilFault)]
        items: list[SilEvent] = [*self.schedule, *self.params, *faults]
        return tuple(sorted(items, key=lambda e: e.at_s))

    @property
    def rig_faults(self) -> tuple[RigFault, ...]:
        """The faults that run on the rig only (a full-car scenario's on frames other than
        DAMPER_CMD4)."""
        return tuple(f for f in self.faults if isinstance(f, RigFault))

    def sil_config(self) -> SilConfig:
        """The SilConfig of this scenario."""
        return SilConfig(**self._config_fields())

    def full_car_config(self) -> FullCarSilConfig:
        """The FullCarSilConfig of this (full-car) scenario."""
        return FullCarSilConfig(**self._config_fields())

    def _config_fields(self) -> dict[str, Any]:
        """The fields a scenario sets in either vehicle's SIL config."""
        return {
            "road": self.road,
            "duration_s": self.duration_s,
            "settle_s": self.settle_s,
            "sensors": self.sensors,
            "seed": self.seed,
            "ideal_state": self.ideal_state,
        }


class _Lines:
    """Line numbers of tables and keys in a TOML text (for messages; not a TOML parser).

    Knows "[table]" and "[[array]]" headers (the n-th entry of an array) and "key =" lines;
    falls back to the table's header line, then to line 1.
    """

    _header = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.\"' -]+?)\s*\]\]?\s*(#.*)?$")
    _key = re.compile(r"^\s*([A-Za-z0-9_\-\"'.]+)\s*=")

    def __init__(self, text: str) -> None:
        self.tables: dict[tuple[str, int], int] = {}
        self.keys: dict[tuple[str, int, str], int] = {}
        counts: dict[str, int] = {}
        table, index = "", 0
        for number, line in enumerate(text.splitlines(), start=1):
            m = self._header.match(line)
            if m:
                table = m.group(2).strip().strip("\"'")
                if m.group(1) == "[[":
                    index = counts.get(table, 0)
                    counts[table] = index + 1
                else:
                    index = 0
                self.tables.setdefault((table, index), number)
                continue
            k = self._key.match(line)
            if k:
                self.keys.setdefault((table, index, k.group(1).strip("\"'")), number)

    def of(self, table: str = "", index: int = 0, key: str | None = None) -> int:
        """The line of ``key`` in the table (entry ``index`` of an array), else of the table."""
        if key is not None and (table, index, key) in self.keys:
            return self.keys[(table, index, key)]
        return self.tables.get((table, index), 1)


class _Checker:
    def __init__(self, path: Path, lines: _Lines) -> None:
        self.path = path
        self.lines = lines
        self.strategies: tuple[str, ...] = STRATEGY_NAMES

    def fail(
        self, msg: str, table: str = "", index: int = 0, key: str | None = None
    ) -> ConfigError:
        return ConfigError(f"{self.path}: line {self.lines.of(table, index, key)}: {msg}")

    def keys(self, data: dict[str, Any], allowed: set[str], table: str, index: int = 0) -> None:
        for key in data:
            if key not in allowed:
                where = f"[{table}]" if table else "the top level"
                raise self.fail(
                    f"unknown key {key!r} in {where} (allowed: {', '.join(sorted(allowed))})",
                    table, index, key,
                )  # fmt: skip

    def number(
        self, data: dict[str, Any], key: str, table: str, index: int = 0, *,
        default: float | None = None, positive: bool = False, non_negative: bool = False,
    ) -> float | None:  # fmt: skip
        if key not in data:
            return default
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(f"{key} must be a number, got {value!r}", table, index, key)
        value = float(value)
        if not math.isfinite(value):
            raise self.fail(f"{key} must be finite, got {value!r}", table, index, key)
        if positive and not value > 0:
            raise self.fail(f"{key} must be > 0, got {value:g}", table, index, key)
        if non_negative and value < 0:
            raise self.fail(f"{key} must be >= 0, got {value:g}", table, index, key)
        return value

    def text(
        self, data: dict[str, Any], key: str, table: str, index: int = 0,
        default: str | None = None,
    ) -> str | None:  # fmt: skip
        if key not in data:
            return default
        value = data[key]
        if not isinstance(value, str):
            raise self.fail(f"{key} must be a string, got {value!r}", table, index, key)
        return value

    def member(
        self, data: dict[str, Any], key: str, table: str, index: int, allowed: Collection[str],
        message: str,
    ) -> str:  # fmt: skip
        """A string that must be one of `allowed`; message is the error, with {value!r} and
        {allowed} in it."""
        value = self.text(data, key, table, index)
        if value is None or value not in allowed:
            raise self.fail(
                message.format(value=value, allowed=", ".join(allowed)), table, index, key
            )
        return value

    def strategy(self, data: dict[str, Any], key: str, table: str, index: int = 0) -> str | None:
        if key not in data:
            return None
        return self.member(
            data, key, table, index, self.strategies,
            "unknown strategy {value!r}; choose from {allowed}",
        )  # fmt: skip

    def array(self, data: dict[str, Any], key: str) -> list[dict[str, Any]]:
        value = data.get(key, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.fail(f"{key} must be an array of tables ([[{key}]])", key=key)
        return value


def _road_spec(road: Any, check: _Checker, vehicle: str) -> str:
    if not isinstance(road, dict):
        raise check.fail("road must be a table ([road] with spec = ...)", key="road")
    if "spec" in road:
        if len(road) > 1:
            raise check.fail("[road]: give either spec or kind with its keys", "road", key="spec")
        spec = check.text(road, "spec", "road")
        assert spec is not None
    else:
        kind = check.text(road, "kind", "road")
        if kind is None:
            raise check.fail("[road] needs spec = '...' or kind = '...'", "road")
        parts = []
        for key, value in road.items():
            if key == "kind":
                continue
            if isinstance(value, bool) or not isinstance(value, int | float | str):
                raise check.fail(f"[road] {key} must be a number or string", "road", key=key)
            parts.append(f"{key}={value}")
        spec = kind + (":" + ",".join(parts) if parts else "")
    try:
        if vehicle == "full":
            make_wheel_roads(spec, FullCarParams().wheelbase_m)
        else:
            make_road(spec)
    except ConfigError as exc:
        raise check.fail(str(exc), "road", key="spec" if "spec" in road else "kind") from None
    return spec


def _full_car_fault(
    check: _Checker, entry: dict[str, Any], i: int, at_s: float
) -> SilFault | RigFault:
    """A full-car scenario's fault, checked against the full car's FD profile the way
    `bench fault` checks a spec (message, signal, amount): a SilFault where the full car's SIL
    models it (FULL_CAR_SIL_FAULT_TARGETS), else a RigFault."""
    from bench.contract.faults import parse_fault_spec

    message = check.text(entry, "message", "faults", i)
    if message is None:
        raise check.fail("[[faults]] needs message", "faults", i)
    kind = (check.text(entry, "kind", "faults", i) or "").upper()
    if kind not in FAULT_ACTIONS:
        raise check.fail(
            f"fault kind {kind!r}: choose from {', '.join(FAULT_ACTIONS)}", "faults", i, "kind"
        )
    fault = RigFault(at_s=at_s, message=message, kind=kind, **_fault_values(check, entry, i))
    try:
        parse_fault_spec(fault_action(fault), _full_car_db(), timed=False)
    except ConfigError as exc:
        raise check.fail(str(exc), "faults", i, "message") from None
    if kind in FULL_CAR_SIL_FAULT_TARGETS.get(message, ()):
        return SilFault(**{f.name: getattr(fault, f.name) for f in fields(FrameFault)})
    return fault


def _fault_values(check: _Checker, entry: dict[str, Any], i: int) -> dict[str, Any]:
    """A [[faults]] entry's duration, amount and signal, checked (both vehicles' faults)."""
    return {
        "duration_s": check.number(entry, "duration_s", "faults", i, positive=True),
        "amount": check.number(entry, "amount", "faults", i, default=0.0) or 0.0,
        "signal": check.text(entry, "signal", "faults", i, default="") or "",
    }


@functools.lru_cache(maxsize=1)
def _full_car_db() -> BenchDatabase:
    """The full car's FD profile, which a full-car scenario's faults are checked against
    (loaded once, not once per fault)."""
    from bench.contract.dbc import load_database

    return load_database(vehicle="full")


def parse_scenario(text: str, path: Path) -> Scenario:
    """Parse and validate a scenario's TOML text; ConfigError naming the line otherwise."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        if m:
            reason = msg[: m.start()].strip()
            raise ConfigError(
                f"{path}: line {m.group(1)}, column {m.group(2)}: bad TOML: {reason}"
            ) from None
        if "(at end of document)" in msg:
            reason = msg.replace("(at end of document)", "").strip()
            last = max(1, len(text.splitlines()))
            raise ConfigError(f"{path}: line {last}: bad TOML: {reason} at the end") from None
        raise ConfigError(f"{path}: bad TOML: {msg.splitlines()[0]}") from None
    check = _Checker(path, _Lines(text))
    check.keys(data, TOP_KEYS, "")
    duration = check.number(data, "duration_s", "", positive=True)
    if duration is None:
        raise check.fail("duration_s is required")
    settle = check.number(data, "settle_s", "", default=3.0, non_negative=True)
    switch_settle = check.number(data, "switch_settle_s", "", default=1.0, non_negative=True)
    assert settle is not None and switch_settle is not None
    if settle >= duration:
        raise check.fail(f"settle_s ({settle:g}) must be below duration_s", key="settle_s")
    vehicle = check.text(data, "vehicle", "", default="quarter")
    if vehicle not in VEHICLES:
        raise check.fail(f"vehicle must be {' or '.join(VEHICLES)}, got {vehicle!r}", key="vehicle")
    if vehicle == "full":
        check.strategies = FULL_CAR_STRATEGIES
    if "road" not in data:
        raise check.fail("a [road] table is required")
    road = _road_spec(data["road"], check, vehicle)
    strategy = check.strategy(data, "strategy", "") or "skyhook"

    sil = data.get("sil", {})
    if not isinstance(sil, dict):
        raise check.fail("sil must be a table", key="sil")
    check.keys(sil, SIL_KEYS, "sil")
    sensors = check.text(sil, "sensors", "sil", default="realistic")
    if sensors not in ("realistic", "ideal"):
        raise check.fail(
            f"sensors must be realistic or ideal, got {sensors!r}", "sil", 0, "sensors"
        )
    seed = sil.get("seed", 1)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise check.fail(f"seed must be an integer, got {seed!r}", "sil", 0, "seed")
    ideal = sil.get("ideal_state", False)
    if not isinstance(ideal, bool):
        raise check.fail(
            f"ideal_state must be true or false, got {ideal!r}", "sil", 0, "ideal_state"
        )

    def at(entry: dict[str, Any], table: str, i: int) -> float:
        value = check.number(entry, "at_s", table, i, non_negative=True)
        if value is None:
            raise check.fail(f"[[{table}]] entry {i + 1} needs at_s", table, i)
        if value > duration:
            raise check.fail(f"at_s {value:g} is after the end ({duration:g} s)", table, i, "at_s")
        return value

    schedule = []
    for i, entry in enumerate(check.array(data, "schedule")):
        check.keys(entry, SCHEDULE_KEYS, "schedule", i)
        name = check.strategy(entry, "strategy", "schedule", i)
        if name is None:
            raise check.fail("[[schedule]] needs strategy", "schedule", i)
        schedule.append(StrategyChange(at(entry, "schedule", i), name))

    params = []
    for i, entry in enumerate(check.array(data, "params")):
        check.keys(entry, PARAM_KEYS, "params", i)
        name = check.member(
            entry, "name", "params", i, SIL_PARAM_NAMES,
            "unknown parameter {value!r}; choose from {allowed}",
        )  # fmt: skip
        value = check.number(entry, "value", "params", i)
        if value is None:
            raise check.fail("[[params]] needs value", "params", i)
        params.append(ParamChange(at(entry, "params", i), name, value))

    faults: list[SilFault | RigFault] = []
    for i, entry in enumerate(check.array(data, "faults")):
        check.keys(entry, FAULT_KEYS, "faults", i)
        if vehicle == "full":
            faults.append(_full_car_fault(check, entry, i, at(entry, "faults", i)))
            continue
        message = check.member(
            entry, "message", "faults", i, SIL_FAULT_TARGETS,
            "fault message must be one of {allowed}, got {value!r}",
        )  # fmt: skip
        kind = (check.text(entry, "kind", "faults", i) or "").upper()
        try:
            at_s = at(entry, "faults", i)
            faults.append(
                SilFault(at_s=at_s, message=message, kind=kind, **_fault_values(check, entry, i))
            )
        except ConfigError as exc:
            raise check.fail(str(exc), "faults", i, "kind") from None

    criteria = []
    for i, entry in enumerate(check.array(data, "criteria")):
        check.keys(entry, CRITERION_KEYS, "criteria", i)
        metric = check.text(entry, "metric", "criteria", i)
        if metric is None:
            raise check.fail("[[criteria]] needs metric", "criteria", i)
        if metric not in METRIC_INFO:
            raise check.fail(
                f"unknown metric {metric!r}; choose from {', '.join(METRIC_INFO)}",
                "criteria", i, "metric",
            )  # fmt: skip
        segment = entry.get("segment", "run")
        if isinstance(segment, bool) or not isinstance(segment, str | int):
            raise check.fail("segment must be a strategy, all, run or an index", "criteria", i,
                             "segment")  # fmt: skip
        if isinstance(segment, str) and segment not in (*check.strategies, "all", "run"):
            raise check.fail(
                f"segment {segment!r} is not a strategy, 'all', 'run' or an index",
                "criteria", i, "segment",
            )  # fmt: skip
        corner = check.text(entry, "corner", "criteria", i, default="all") or "all"
        if vehicle != "full" and "corner" in entry:
            raise check.fail('corner applies to vehicle = "full" only', "criteria", i, "corner")
        if corner not in CORNER_CHOICES:
            raise check.fail(
                f"corner must be one of {', '.join(CORNER_CHOICES)}, got {corner!r}",
                "criteria", i, "corner",
            )  # fmt: skip
        less_than = check.strategy(entry, "less_than", "criteria", i)
        hi = check.number(entry, "max", "criteria", i)
        lo = check.number(entry, "min", "criteria", i)
        factor = check.number(entry, "factor", "criteria", i, default=1.0, positive=True)
        if hi is None and lo is None and less_than is None:
            raise check.fail("[[criteria]] needs max, min or less_than", "criteria", i)
        parts = []
        if lo is not None:
            parts.append(f">= {lo:g}")
        if hi is not None:
            parts.append(f"<= {hi:g}")
        if less_than is not None:
            parts.append(f"< {'' if factor == 1.0 else f'{factor:g} x '}{less_than}")
        where = f"{corner} " if vehicle == "full" and corner != "all" else ""
        default_name = f"{where}{segment}: {metric} {' and '.join(parts)}"
        name = check.text(entry, "name", "criteria", i, default=default_name) or default_name
        criteria.append(
            Criterion(
                name=name, metric=metric, segment=segment, max=hi, min=lo,
                less_than=less_than, factor=factor or 1.0,
                line=check.lines.of("criteria", i), corner=corner,
            )
        )  # fmt: skip

    for s in schedule:
        if s.at_s == 0.0:
            strategy = s.strategy  # a change at t = 0 is the starting strategy
    return Scenario(
        name=check.text(data, "name", "", default=path.stem) or path.stem,
        path=path,
        duration_s=duration,
        road=road,
        strategy=strategy,
        description=check.text(data, "description", "", default="") or "",
        settle_s=settle,
        switch_settle_s=switch_settle,
        sensors=sensors or "realistic",
        seed=seed,
        ideal_state=ideal,
        schedule=tuple(s for s in schedule if s.at_s > 0.0),
        params=tuple(params),
        faults=tuple(faults),
        criteria=tuple(criteria),
        vehicle=vehicle,
    )


def load_scenario(path: Path) -> Scenario:
    """Read and validate a scenario file."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such scenario file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None
    return parse_scenario(text, path)
