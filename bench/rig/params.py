"""Parameter sets of a running bench (`bench params`): the nodes' runtime parameters (every name
of the DBC's BENCH_CTRL.ParamId table) to a TOML file and back, through bench.rig.client.

File format::

    # bench params, saved 2025-01-01T12:00:00 from udp_multicast 239.192.77.1 ...
    strategy = "skyhook"
    [params]
    "minimax.lead_s" = 0.01
    "road.frequency_hz" = 1.3

A parameter the running model lacks (e.g. road.frequency_hz on an ISO road) is saved as a
comment and skipped on load. Loading sets only the values that differ from the running ones
(compared as BENCH_CTRL.ParamValue carries them, IEEE 754 single), unless asked for every one,
and says which were already in place. The strategy is optional in a file (older files have
none); when given it is set the same way (only when another one runs).
"""

from __future__ import annotations

import math
import struct
import tomllib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from bench.contract.errors import ConfigError
from bench.rig.client import BenchClient


def float32(value: float) -> float:
    """The value as BENCH_CTRL.ParamValue carries it (IEEE 754 single)."""
    return float(struct.unpack("<f", struct.pack("<f", value))[0])


def shortest_float32(value: float) -> str:
    """The shortest decimal that reads back as the same IEEE single (0.01, not 0.0099999...)."""
    import numpy as np

    text = np.format_float_positional(np.float32(value), trim="0")
    return text if "." in text else text + ".0"


@dataclass(frozen=True)
class ParamsFile:
    """What a parameter file asks for: the strategy (None: not given) and values by name."""

    strategy: str | None
    values: dict[str, float]


@dataclass(frozen=True)
class Loaded:
    """One entry of a load: set (acknowledged by `owner`) or already in place."""

    name: str
    """'strategy' or a parameter name."""
    value: float | str
    owner: str
    changed: bool


def read_params_file(path: Path, names: list[str], strategies: list[str]) -> ParamsFile:
    """The strategy and name -> value of a parameter file; ConfigError naming the line
    otherwise."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: bad TOML: {exc}") from None

    def line_of(key: str) -> int:
        return next((i for i, t in enumerate(text.splitlines(), 1) if key in t), 0)

    table = data.get("params")
    if not isinstance(table, dict) or set(data) - {"params", "strategy"}:
        raise ConfigError(f"{path}: needs one [params] table, optionally a strategy, nothing else")
    strategy = data.get("strategy")
    if strategy is not None and strategy not in strategies:
        raise ConfigError(
            f"{path}: line {line_of('strategy')}: unknown strategy {strategy!r}; "
            f"choose from {', '.join(strategies)}"
        )
    out: dict[str, float] = {}
    for name, value in table.items():
        line = line_of(f'"{name}"')
        if name not in names:
            raise ConfigError(f"{path}: line {line}: unknown parameter {name!r}")
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{path}: line {line}: {name} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{path}: line {line}: {name} must be finite")
        out[name] = float(value)
    return ParamsFile(strategy, out)


def save_params(client: BenchClient, path: Path, source: str, timeout_s: float) -> int:
    """Read the strategy and every parameter from the running nodes and write them to path;
    returns how many parameters were saved (those the running model lacks are comments)."""
    strategy = client.strategy(timeout_s)
    lines = [
        f"# bench params, saved {datetime.now().isoformat(timespec='seconds')} from {source}",
        f'strategy = "{strategy}"',
        "[params]",
    ]
    saved = 0
    for name in client.db.param_ids:
        value = client.get_param(name, timeout_s)
        if math.isnan(value):
            lines.append(f'# "{name}": not in the running model')
        else:
            lines.append(f'"{name}" = {shortest_float32(value)}')
            saved += 1
    try:
        path.write_text("\n".join(lines) + "\n")
    except OSError as exc:
        raise ConfigError(f"cannot write {path}: {exc.strerror}") from None
    return saved


def load_params(
    client: BenchClient, wanted: ParamsFile, timeout_s: float, *, every: bool = False
) -> Iterator[Loaded]:
    """Set the wanted strategy and values on the running nodes (only those that differ,
    unless every); yields each as it is acknowledged or found already in place."""
    from bench.contract.protocol import param_owner

    if wanted.strategy is not None:
        same = not every and client.strategy(timeout_s) == wanted.strategy
        if not same:
            client.set_strategy(wanted.strategy, timeout_s)
        yield Loaded("strategy", wanted.strategy, "CTRL", not same)
    for name, value in wanted.values.items():
        if not every:
            now = client.get_param(name, timeout_s)
            if not math.isnan(now) and float32(now) == float32(value):
                yield Loaded(name, value, param_owner(name), False)
                continue
        yield Loaded(name, value, client.set_param(name, value, timeout_s), True)


def current_values(client: BenchClient, nodes: set[str], timeout_s: float) -> dict[str, float]:
    """The present value of every parameter whose owner is among the running `nodes` (NaN
    where the running model has none)."""
    from bench.contract.params import PARAMS

    return {
        name: client.get_param(name, timeout_s) for name, spec in PARAMS.items()
        if spec.owner in nodes
    }  # fmt: skip


def params_table(current: Mapping[str, float] | None) -> list[str]:
    """`bench params list`: one row per parameter (name, owner, unit, range, default, and the
    current value when `current` is given; "-" where its node does not run), at most 100
    columns wide."""
    from bench.contract.params import PARAMS

    width = max(len(name) for name in PARAMS)
    head = f"{'parameter':<{width}} {'owner':<5} {'unit':<4} {'range':<12} {'default':>8}"
    rows = [head + (f" {'current':>10}" if current is not None else "")]
    for name, spec in PARAMS.items():
        left = "(" if spec.minimum_open else "["
        span = f"{left}{spec.minimum:g}, {spec.maximum:g}]"
        row = f"{name:<{width}} {spec.owner:<5} {spec.unit or '-':<4} {span:<12} {spec.default:>8g}"
        if current is not None:
            value = current.get(name)
            shown = "-" if value is None else ("n/a" if math.isnan(value) else f"{value:.7g}")
            row += f" {shown:>10}"
        rows.append(row)
    return rows
