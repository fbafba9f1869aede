"""Bus statistics from frames (a live capture or any python-can log) and from the DBC.

Per message (arbitration id and id format): count, rate, mean period, period jitter (standard
deviation and largest deviation from the mean period), and its share of the bus; in total: the
load the actual frames make with the same frame model as the DBC computation
(`bench.contract.frames.frame_bits`: nominal, and worst-case bit stuffing), error frames, and the
ratio to the load the DBC predicts for the same messages.

Definitions (all times in s, loads as a share 0..1 of ``bitrate_bps``):

* window: a live capture's own duration; for a log, from its first to its last frame, narrowed
  by ``skip_s`` at the start and ``trim_s`` at the end (start-up and shut-down of a rig);
* rate: ``(count - 1) / (last - first)`` of that message's timestamps in the window, so start-up
  does not dilute it; mean period is its inverse; jitter is over the successive differences;
* load: sum of the frames' bits in the window / (window * bitrate). Error frames are counted
  but not in the load; remote frames count as frames without data; a CAN FD frame counts as
  its time on the bus (`bench.contract.frames.frame_time_s`, data phase at the data bitrate
  when it switches) in bits at the nominal rate, so it is in the load as the DBC counts it;
* DBC load: the default profile's cyclic messages (`BenchDatabase.bus_load`) plus the on-demand
  ones that appear in the frames, at their GenMsgCycleTime;
* XCP (the DBC's XCP request and response messages, bench.contract.signals.XCP_MESSAGES): on
  demand and without a cycle time, so the DBC predicts nothing for them. Their frames are in the
  load of the frames (the bus carries them) and counted apart, per message (marked XCP) and in
  total (``xcp_load_*``); the measured / DBC ratio compares the frames without XCP.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import Any

import can
import numpy as np

from bench.contract import signals
from bench.contract.dbc import BenchDatabase
from bench.contract.errors import ConfigError, DbcError
from bench.contract.frames import frame_bits, frame_time_s
from bench.runtime.receive import Receiver

DEFAULT_BITRATE_BPS = 500_000


@dataclass(frozen=True, slots=True)
class MessageStats:
    """Statistics of one message in the window (periods in s, rates in Hz)."""

    frame_id: int
    is_extended: bool
    name: str
    dlc: int
    count: int
    rate_hz: float
    mean_period_s: float
    period_std_s: float
    period_max_dev_s: float
    min_period_s: float
    max_period_s: float
    bits_nominal: float
    """Bits of all its frames in the window, no stuff bits (a CAN FD frame's in bits at the
    nominal rate: fd_equivalent_bits)."""
    bits_worst: float
    """Bits of all its frames in the window, worst-case stuff bits."""
    dbc_rate_hz: float | None = None
    """1 / GenMsgCycleTime when the DBC has the message as cyclic."""
    xcp: bool = False
    """One of the DBC's XCP messages (on demand, no cycle time)."""

    @property
    def rate_ratio(self) -> float:
        """Measured rate / DBC rate (NaN without a DBC rate)."""
        return self.rate_hz / self.dbc_rate_hz if self.dbc_rate_hz else math.nan


@dataclass(frozen=True)
class BusStats:
    """Statistics of a capture or log (loads as a share 0..1 of ``bitrate_bps``)."""

    bitrate_bps: float
    duration_s: float
    frames: int
    error_frames: int
    remote_frames: int
    fd_frames: int
    bits_nominal: float
    bits_worst: float
    messages: list[MessageStats] = field(default_factory=list)
    dbc_load_nominal: float | None = None
    dbc_load_worst: float | None = None
    xcp_bits_nominal: float = 0
    """Bits of the XCP frames in the window (included in bits_nominal)."""
    xcp_bits_worst: float = 0

    @property
    def load_nominal(self) -> float:
        """Load of the frames in the window, without stuff bits."""
        return _share(self.bits_nominal, self.duration_s, self.bitrate_bps)

    @property
    def load_worst(self) -> float:
        """Load of the frames in the window, worst-case stuff bits."""
        return _share(self.bits_worst, self.duration_s, self.bitrate_bps)

    @property
    def xcp_load_nominal(self) -> float:
        """Load of the XCP frames in the window, without stuff bits (part of load_nominal)."""
        return _share(self.xcp_bits_nominal, self.duration_s, self.bitrate_bps)

    @property
    def xcp_load_worst(self) -> float:
        """Load of the XCP frames in the window, worst-case stuff bits."""
        return _share(self.xcp_bits_worst, self.duration_s, self.bitrate_bps)

    @property
    def load_ratio_nominal(self) -> float:
        """Measured load without XCP / DBC load, nominal (NaN without a DBC)."""
        return _div(self.load_nominal - self.xcp_load_nominal, self.dbc_load_nominal)

    @property
    def load_ratio_worst(self) -> float:
        """Measured load without XCP / DBC load, worst case (NaN without a DBC)."""
        return _div(self.load_worst - self.xcp_load_worst, self.dbc_load_worst)

    def to_dict(self) -> dict[str, Any]:
        """Every field and derived figure, for JSON."""
        out = asdict(self)
        out["messages"] = [
            {**asdict(m), "rate_ratio": m.rate_ratio, "load_nominal": self.message_load(m)}
            for m in self.messages
        ]
        out.update(
            load_nominal=self.load_nominal,
            load_worst=self.load_worst,
            load_ratio_nominal=self.load_ratio_nominal,
            load_ratio_worst=self.load_ratio_worst,
            xcp_load_nominal=self.xcp_load_nominal,
            xcp_load_worst=self.xcp_load_worst,
        )
        return out

    def message_load(self, m: MessageStats, stuffing: str = "none") -> float:
        """One message's share of the bus in the window."""
        bits = m.bits_worst if stuffing == "worst" else m.bits_nominal
        return _share(bits, self.duration_s, self.bitrate_bps)


def _share(bits: float, duration_s: float, bitrate_bps: float) -> float:
    return bits / (duration_s * bitrate_bps) if duration_s > 0 else math.nan


def _div(a: float, b: float | None) -> float:
    return a / b if b else math.nan


def dbc_bitrate_bps(db: BenchDatabase | None) -> int:
    """The DBC's Baudrate attribute, else `DEFAULT_BITRATE_BPS`."""
    return db.baudrate_bps if db is not None else DEFAULT_BITRATE_BPS


def message_frame_bits(msg: can.Message, stuffing: str) -> int:
    """Bits of one classic frame as `frame_bits` counts them (remote: no data)."""
    dlc = 0 if msg.is_remote_frame else msg.dlc
    return frame_bits(dlc, extended=msg.is_extended_id, stuffing=stuffing)


def fd_equivalent_bits(
    msg: can.Message, bitrate_bps: float, data_bps: float, stuffing: str
) -> float:
    """One CAN FD frame's time on the bus (bench.contract.frames.frame_time_s) in bits at the
    nominal rate (fractional where the data phase is faster): the unit the load of the
    classic frames is counted in."""
    time_s = frame_time_s(
        len(msg.data),
        fd=True,
        brs=bool(msg.bitrate_switch),
        extended=bool(msg.is_extended_id),
        nominal_bps=bitrate_bps,
        data_bps=data_bps,
        stuffing=stuffing,
    )
    return time_s * bitrate_bps


def dbc_load(
    db: BenchDatabase, bitrate_bps: float, seen: Iterable[tuple[int, bool]] = ()
) -> tuple[float, float]:
    """(nominal, worst) DBC load: the default profile plus the on-demand messages in ``seen``;
    CAN FD frames with their data phase at the DBC's data bitrate (BenchDatabase.bus_load)."""
    seen_set = set(seen)
    nominal = worst = 0.0
    extended = {m.frame_id: m.is_extended_frame for m in db.db.messages}
    data_bps = db.data_bitrate_bps
    for ml in db.message_loads():
        if ml.optional and (ml.frame_id, extended[ml.frame_id]) not in seen_set:
            continue
        nominal += ml.load(bitrate_bps, data_bps, "none")
        worst += ml.load(bitrate_bps, data_bps, "worst")
    return nominal, worst


def analyze(
    frames: Iterable[can.Message],
    bitrate_bps: float = DEFAULT_BITRATE_BPS,
    db: BenchDatabase | None = None,
    duration_s: float | None = None,
    skip_s: float = 0.0,
    trim_s: float = 0.0,
    data_bitrate_bps: float | None = None,
) -> BusStats:
    """Statistics of ``frames`` (in timestamp order, as a capture or log has them).

    ``duration_s``: the window of a live capture (default: first to last frame, narrowed by
    ``skip_s`` and ``trim_s``). ``db`` names the messages and gives the DBC comparison.
    CAN FD frames count with their data phase at ``data_bitrate_bps`` (default: the DBC's
    BaudrateCANFD, else 2 Mbit/s) when they switch bit rate.
    """
    if not bitrate_bps > 0 or math.isinf(bitrate_bps):
        raise ConfigError(f"bitrate must be a positive number of bit/s, not {bitrate_bps}")
    if skip_s < 0 or trim_s < 0:
        raise ConfigError("skip and trim must be >= 0 s")
    all_frames = list(frames)
    if all_frames and (skip_s or trim_s):
        t0, t1 = all_frames[0].timestamp + skip_s, all_frames[-1].timestamp - trim_s
        if t1 <= t0:
            raise ConfigError(f"skip {skip_s:g} s and trim {trim_s:g} s leave no time window")
        all_frames = [f for f in all_frames if t0 <= f.timestamp <= t1]
        window_s = t1 - t0
    elif all_frames:
        window_s = all_frames[-1].timestamp - all_frames[0].timestamp
    else:
        window_s = 0.0
    if duration_s is not None:
        window_s = duration_s
    errors = remote = fd = 0
    data_bps = data_bitrate_bps or (db.data_bitrate_bps if db is not None else 2_000_000)
    total_nominal = total_worst = 0.0
    times: dict[tuple[int, bool], list[float]] = {}
    last_dlc: dict[tuple[int, bool], int] = {}
    bits: dict[tuple[int, bool], list[float]] = {}
    for f in all_frames:
        if f.is_error_frame:
            errors += 1
            continue
        key = (f.arbitration_id, bool(f.is_extended_id))
        if f.is_fd:
            fd += 1
            nominal = fd_equivalent_bits(f, bitrate_bps, data_bps, "none")
            worst = fd_equivalent_bits(f, bitrate_bps, data_bps, "worst")
        else:
            if f.is_remote_frame:
                remote += 1
            nominal, worst = message_frame_bits(f, "none"), message_frame_bits(f, "worst")
        total_nominal += nominal
        total_worst += worst
        times.setdefault(key, []).append(f.timestamp)
        last_dlc[key] = f.dlc
        acc = bits.setdefault(key, [0, 0])
        acc[0] += nominal
        acc[1] += worst
    by_key = {} if db is None else {(m.frame_id, m.is_extended_frame): m for m in db.db.messages}
    messages = []
    xcp_nominal = xcp_worst = 0.0
    for key in sorted(times):
        ts = np.asarray(times[key], dtype=np.float64)
        m = by_key.get(key)
        name = m.name if m is not None else (f"0x{key[0]:08X}" if key[1] else f"0x{key[0]:03X}")
        dbc_rate = 1000.0 / m.cycle_time if m is not None and m.cycle_time else None
        if ts.size >= 2:
            periods = np.diff(ts)
            mean = float(periods.mean())
            rate = 1.0 / mean if mean > 0 else math.inf
            std = float(periods.std())
            max_dev = float(np.abs(periods - mean).max())
            lo, hi = float(periods.min()), float(periods.max())
        else:
            rate = mean = std = max_dev = lo = hi = math.nan
        is_xcp = m is not None and m.name in signals.XCP_MESSAGES
        if is_xcp:
            xcp_nominal += bits[key][0]
            xcp_worst += bits[key][1]
        messages.append(
            MessageStats(
                frame_id=key[0],
                is_extended=key[1],
                name=name,
                dlc=last_dlc[key],
                count=int(ts.size),
                rate_hz=rate,
                mean_period_s=mean,
                period_std_s=std,
                period_max_dev_s=max_dev,
                min_period_s=lo,
                max_period_s=hi,
                bits_nominal=bits[key][0],
                bits_worst=bits[key][1],
                dbc_rate_hz=dbc_rate,
                xcp=is_xcp,
            )
        )
    dbc_nominal = dbc_worst = None
    if db is not None:
        dbc_nominal, dbc_worst = dbc_load(db, bitrate_bps, times)
    return BusStats(
        bitrate_bps=float(bitrate_bps),
        duration_s=float(window_s),
        frames=len(all_frames) - errors,
        error_frames=errors,
        remote_frames=remote,
        fd_frames=fd,
        bits_nominal=total_nominal,
        bits_worst=total_worst,
        messages=messages,
        dbc_load_nominal=dbc_nominal,
        dbc_load_worst=dbc_worst,
        xcp_bits_nominal=xcp_nominal,
        xcp_bits_worst=xcp_worst,
    )


def capture(bus: can.BusABC, duration_s: float) -> tuple[list[can.Message], float]:
    """Every frame received in ``duration_s``; returns them and the measured window in s."""
    frames: list[can.Message] = []
    receiver = Receiver(bus, "bench busload")
    start = time.monotonic()
    end = start + duration_s
    while True:
        remaining = end - time.monotonic()
        if remaining <= 0:
            break
        msg = receiver.recv(min(remaining, 0.1))
        if msg is not None:
            frames.append(msg)
    return frames, time.monotonic() - start


def _f(value: float, spec: str, width: int) -> str:
    return f"{value:{width}{spec}}" if math.isfinite(value) else f"{'-':>{width}}"


def format_stats(stats: BusStats) -> str:
    """The per-message table and the totals `bench busload` prints for frames."""
    lines = [
        f"{'id':>10} {'message':<20} {'count':>7} {'rate Hz':>8} {'DBC Hz':>7} {'ratio':>6} "
        f"{'period ms':>9} {'std us':>7} {'maxdev us':>9} {'load':>6}"
    ]
    for m in stats.messages:
        ident = f"0x{m.frame_id:08X}" if m.is_extended else f"0x{m.frame_id:03X}"
        dbc_rate = f"{'XCP':>7}" if m.xcp else _f(m.dbc_rate_hz or math.nan, ".1f", 7)
        lines.append(
            f"{ident:>10} {m.name:<20} {m.count:>7} {_f(m.rate_hz, '.1f', 8)} "
            f"{dbc_rate} {_f(m.rate_ratio, '.3f', 6)} "
            f"{_f(m.mean_period_s * 1e3, '.3f', 9)} {_f(m.period_std_s * 1e6, '.0f', 7)} "
            f"{_f(m.period_max_dev_s * 1e6, '.0f', 9)} "
            f"{_f(stats.message_load(m) * 100, '.2f', 5)}%"
        )
    lines.append(
        f"window {stats.duration_s:.2f} s, {stats.frames} frames, {stats.error_frames} error "
        f"frames, {stats.remote_frames} remote, {stats.fd_frames} CAN FD"
    )
    lines.append(
        f"bus load at {stats.bitrate_bps:g} bit/s from the frames: "
        f"{stats.load_nominal:.1%} nominal, {stats.load_worst:.1%} worst case with bit stuffing"
    )
    if stats.xcp_bits_nominal:
        lines.append(
            f"  of which XCP (on demand, not in the DBC load): {stats.xcp_load_nominal:.1%} "
            f"nominal, {stats.xcp_load_worst:.1%} worst"
        )
    if stats.dbc_load_nominal is not None and stats.dbc_load_worst is not None:
        lines.append(
            f"DBC computation for the same messages: {stats.dbc_load_nominal:.1%} nominal, "
            f"{stats.dbc_load_worst:.1%} worst; measured"
            + (" without XCP" if stats.xcp_bits_nominal else "")
            + f" / DBC {stats.load_ratio_nominal:.3f} nominal, {stats.load_ratio_worst:.3f} worst"
        )
    return "\n".join(lines)


def format_dbc(db: BenchDatabase, bitrate_bps: float) -> str:
    """The DBC's cyclic messages and their load at ``bitrate_bps``, nominal and worst case."""
    lines = [
        f"{db.path}  bitrate {bitrate_bps:g} bit/s",
        f"{'id':>6} {'message':<20} {'dlc':>3} {'rate Hz':>8} {'bits':>9} {'nominal':>8} "
        f"{'worst':>7}",
    ]
    data_bps = db.data_bitrate_bps
    for ml in db.message_loads():
        lines.append(
            f"0x{ml.frame_id:03X} {ml.name:<20} {ml.dlc:>3} {ml.rate_hz:>8.1f} "
            f"{ml.bits_nominal:>4}/{ml.bits_worst:<4} "
            f"{ml.load(bitrate_bps, data_bps, 'none'):>8.2%} "
            f"{ml.load(bitrate_bps, data_bps, 'worst'):>7.2%}"
            + ("  on demand" if ml.optional else "")
            + ("  CAN FD" if ml.fd else "")
        )
    lines.extend(xcp_lines(db))
    lines.append(
        f"bus load, default profile: {db.bus_load(bitrate_bps, stuffing='none'):.1%} nominal, "
        f"{db.bus_load(bitrate_bps, stuffing='worst'):.1%} worst case; with the on-demand "
        f"messages {db.bus_load(bitrate_bps, stuffing='none', include_optional=True):.1%} / "
        f"{db.bus_load(bitrate_bps, stuffing='worst', include_optional=True):.1%} (without XCP)"
    )
    return "\n".join(lines)


def xcp_lines(db: BenchDatabase) -> list[str]:
    """The DBC's XCP messages as `bench dbc` and `bench busload` list them: on demand, no
    cycle time, so in no computed load; a live bus or a log shows what they add."""
    lines = []
    for name in sorted(signals.XCP_MESSAGES):
        try:
            m = db.message(name)
        except DbcError:
            continue
        lines.append(
            f"0x{m.frame_id:03X} {m.name:<20} {m.length:>3}      XCP  on demand, not in the "
            "load (a live bus or a log shows its frames)"
        )
    return lines
