"""What `bench ui` shows, kept from the frames of the bus: ring buffers of the charted signals,
their min/max decimation per pixel column, the nodes' health (bench.rig.status_view.BusView)
and the bus load.

The bus thread calls :meth:`DashboardData.feed` for every frame: status frames go to the
BusView at once; a chart frame's timestamp and payload are only put aside. The web server's
loop calls :meth:`DashboardData.chart_bytes` (which decodes the frames put aside in one numpy
batch, bench.rig.frame_batch, into the ring buffers, and folds the new samples into the column
grids of bench.rig.column_grid) and :meth:`DashboardData.health`. A lock guards the buffers.

Decimation keeps every peak: each pixel column of the window gets the minimum and the maximum
of all the samples that fall in it, so a single 2 ms spike of the 500 Hz frames is one column
with its value, however wide the window (:func:`decimate_minmax`).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import can
import numpy as np

from bench.contract import signals
from bench.contract.dbc import BenchDatabase
from bench.contract.errors import DbcError
from bench.contract.frames import frame_bits, frame_time_s
from bench.contract.protocol import NODES
from bench.rig.column_grid import ColumnGrid
from bench.rig.frame_batch import FrameBatch
from bench.rig.live_view import e2e_text, enum_name
from bench.rig.status_view import BusView, key_signals

WINDOW_S = 10.0
"""The charts' time window."""
CAPACITY = 6144
"""Samples kept per signal: 12.3 s of the 500 Hz frames, a little more than the window (each
tick decimates the whole ring)."""
MAX_COLUMNS = 4096
"""Most pixel columns a page may ask for."""
ABSORB_FRAMES = 2048
"""Pending chart frames of one message decoded at once when no page asks first."""
GRID_IDLE_S = 5.0
"""The column grids of a page width no page asked for this long are dropped."""
LOAD_WINDOW_S = 1.0
"""Bus load and frame rate are averaged over this long."""


@dataclass(frozen=True)
class Chart:
    """One charted series: a signal of a message, with its DBC unit, drawn in the strip chart
    ``panel`` (the quarter car: one series a panel, ``legend`` ""; the full car: a series per
    corner, ``legend`` FL, FR, RL or RR)."""

    key: str
    label: str
    message: str
    signal: str
    unit: str
    scale: float = 1.0
    """Shown value = decoded value * scale (spring travel in mm)."""
    panel: str = ""
    """The key of the strip chart it is drawn in (the quarter car's: ``key``)."""
    legend: str = ""


_LABELS = {
    "body_accel": ("body acceleration", 1.0, ""),
    "wheel_accel": ("wheel acceleration", 1.0, ""),
    "wheel_load": ("wheel load", 1.0, ""),
    "spring_travel": ("spring travel", 1e3, "mm"),
    "current": ("damper current", 1.0, ""),
    "damper_state": ("damper state", 1.0, ""),
}
_FULL_CAR_SIGNALS = {
    "body_accel": "BodyAccel",
    "wheel_accel": "WheelAccel",
    "wheel_load": "WheelLoad",
    "spring_travel": "SpringTravel",
    "current": "Current",
    "damper_state": "DamperState",
}
"""The full car's signal of each panel, one per corner: {name}FL, {name}FR, {name}RL, {name}RR
where a cyclic frame of the profile carries it."""


def charts(db: BenchDatabase) -> list[Chart]:
    """The dashboard's series: the live view's key signals plus the wheel acceleration, one
    panel each; the quarter car's signals, or every corner of the full car in each panel (the
    corners its profile carries)."""
    if db.vehicle == "quarter":
        keys = {**key_signals(db), "wheel_accel": (signals.SENS_ACCEL, "WheelAccel")}
        figures = {panel: [("", keys[panel])] for panel in _LABELS}
    else:
        figures = {
            panel: [(corner, (message, f"{name}{corner}")) for corner in signals.FULL_CAR_CORNERS
                    if (message := _cyclic_message(db, f"{name}{corner}")) is not None]
            for panel, name in _FULL_CAR_SIGNALS.items()
        }  # fmt: skip
    out = []
    for panel, series in figures.items():
        label, scale, unit = _LABELS[panel]
        for corner, (message, signal) in series:
            dbc_unit = db.db.get_message_by_name(message).get_signal_by_name(signal).unit or ""
            key = f"{panel}_{corner.lower()}" if corner else panel
            out.append(Chart(key, label, message, signal, unit or dbc_unit, scale, panel, corner))
    return out


def _cyclic_message(db: BenchDatabase, signal: str) -> str | None:
    """The cyclic message that carries a signal (a sensor frame, not the truth frames); None
    when none does (the body acceleration over the rear right is truth only)."""
    try:
        return db.signal_message(signal)
    except DbcError:
        return None


def decimate_minmax(
    t_s: np.ndarray, y: np.ndarray, t0_s: float, t1_s: float, columns: int
) -> tuple[np.ndarray, np.ndarray]:
    """Minimum and maximum of the samples (t_s, y) in each of `columns` equal columns of the
    window [t0_s, t1_s]; NaN where a column has no sample. Samples outside the window and
    non-finite times or values are left out; the order of the samples does not matter.
    ValueError for columns < 1, an empty window or arrays of different lengths."""
    ((lo, hi),) = decimate_many(t_s, [y], t0_s, t1_s, columns)
    return lo, hi


def decimate_many(
    t_s: np.ndarray, ys: list[np.ndarray], t0_s: float, t1_s: float, columns: int
) -> list[tuple[np.ndarray, np.ndarray]]:
    """:func:`decimate_minmax` of several signals sampled at the same times t_s (the signals
    of one message): the columns are found once."""
    if columns < 1:
        raise ValueError(f"columns must be >= 1, got {columns}")
    if not (math.isfinite(t0_s) and math.isfinite(t1_s) and t1_s > t0_s):
        raise ValueError(f"empty window [{t0_s}, {t1_s}]")
    t = np.asarray(t_s, dtype=float).ravel()
    values = [np.asarray(y, dtype=float).ravel() for y in ys]
    for v in values:
        if v.shape != t.shape:
            raise ValueError(f"times and values differ in length: {t.size} != {v.size}")
    out = [(np.full(columns, np.nan), np.full(columns, np.nan)) for _ in values]
    ok = (t >= t0_s) & (t <= t1_s)  # False for NaN times too
    if not ok.any():
        return out
    col = np.minimum(((t[ok] - t0_s) * (columns / (t1_s - t0_s))).astype(np.intp), columns - 1)
    order = None
    if col.size > 1 and np.any(col[1:] < col[:-1]):  # out of order: sort (stable) first
        order = np.argsort(col, kind="stable")
        col = col[order]
    starts = np.flatnonzero(np.r_[True, col[1:] != col[:-1]])
    where = col[starts]
    for (lo, hi), v in zip(out, values, strict=True):
        v = v[ok] if order is None else v[ok][order]
        v = np.where(np.isfinite(v), v, np.nan)  # +-inf is no sample either
        with np.errstate(invalid="ignore"):
            lo[where] = np.fmin.reduceat(v, starts)  # fmin/fmax skip NaN: a column of only
            hi[where] = np.fmax.reduceat(v, starts)  # NaN values stays NaN (no sample)
    return out


class MessageRing:
    """The last CAPACITY samples of some signals of one message: times (s) and one row of
    values per signal; the oldest are overwritten."""

    def __init__(self, rows: int, capacity: int = CAPACITY) -> None:
        self.t = np.full(capacity, np.nan)
        self.y = np.full((rows, capacity), np.nan)
        self.count = 0
        self.last = np.full(rows, np.nan)

    def extend(self, t_s: np.ndarray, values: np.ndarray) -> None:
        """Append samples (values: rows x n) in their order; of a batch longer than the ring
        only its last CAPACITY samples stay."""
        n = len(t_s)
        if n == 0:
            return
        size = self.t.size
        if n > size:
            t_s, values, self.count, n = t_s[-size:], values[:, -size:], self.count + n - size, size
        index = (self.count + np.arange(n)) % size
        self.t[index] = t_s
        self.y[:, index] = values
        self.count += n
        self.last = values[:, -1].copy()

    def since(self, count: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The samples appended after the ring's running count was `count`, oldest first:
        (times, rows x n); None when some of them are overwritten already."""
        n = self.count - count
        if n < 0 or n > self.t.size:
            return None
        index = (count + np.arange(n)) % self.t.size
        return self.t[index], self.y[:, index]


class DashboardData:
    """Everything the dashboard shows, fed frame by frame from the bus thread."""

    def __init__(self, db: BenchDatabase, window_s: float = WINDOW_S) -> None:
        self.db = db
        self.window_s = window_s
        self.charts = charts(db)
        self.view = BusView(db)
        self._node_of_id = {
            db.message(signals.STATUS_MESSAGE_OF_NODE[n]).frame_id: n for n in NODES
        }
        self._batches: dict[int, FrameBatch] = {}
        self._rings: dict[int, MessageRing] = {}
        self._charts_of_id: dict[int, list[Chart]] = {}
        self._place: list[tuple[int, int]] = []
        """Chart index -> (frame id, row in that message's ring)."""
        for message in dict.fromkeys(c.message for c in self.charts):
            mine = [c for c in self.charts if c.message == message]
            batch = FrameBatch(db, message, [c.signal for c in mine])
            self._batches[batch.frame_id] = batch
            self._rings[batch.frame_id] = MessageRing(len(mine))
            self._charts_of_id[batch.frame_id] = mine
        for chart in self.charts:
            fid = db.message(chart.message).frame_id
            self._place.append((fid, self._charts_of_id[fid].index(chart)))
        self._raw: dict[int, tuple[list[float], list[bytes]]] = {
            fid: ([], []) for fid in self._batches
        }
        """Chart frames not decoded yet: frame id -> (timestamps, payloads)."""
        self._grids: dict[int, tuple[float, dict[int, ColumnGrid]]] = {}
        """Page width -> (when last asked, monotonic s; the grid of each chart message)."""
        self.length_errors = 0
        self._lock = threading.Lock()
        self.frames = 0
        self.started_s = time.monotonic()
        self.last_frame_s: float | None = None
        self.e2e: dict[str, dict[int, dict[str, float]]] = {n: {} for n in NODES}
        """Node -> E2E frame id -> its latest page-5 counters."""
        self._bits_of_kind: dict[tuple[object, ...], float] = {}
        self._bits: deque[tuple[float, float]] = deque()
        self._bits_total = 0.0
        self.bitrate_bps = db.baudrate_bps
        self.bus_error = ""
        """Why the bus thread stopped, when it did."""
        self.lag_s = math.nan
        """How long the last frame waited between its timestamp and this process (s)."""

    # -- the bus thread ----------------------------------------------------------------

    def _frame_bits(self, msg: can.Message) -> float:
        """The frame's length in nominal bit times (remembered per kind of frame)."""
        kind = (msg.dlc, len(msg.data), msg.is_fd, msg.bitrate_switch, msg.is_extended_id,
                msg.is_remote_frame, msg.is_error_frame)  # fmt: skip
        bits = self._bits_of_kind.get(kind)
        if bits is None:
            if msg.is_error_frame:
                bits = 0.0
            elif msg.is_fd:
                time_s = frame_time_s(
                    len(msg.data), fd=True, brs=bool(msg.bitrate_switch),
                    extended=bool(msg.is_extended_id), nominal_bps=self.bitrate_bps,
                    data_bps=self.db.data_bitrate_bps, stuffing="none",
                )  # fmt: skip
                bits = time_s * self.bitrate_bps
            else:
                dlc = 0 if msg.is_remote_frame else msg.dlc
                bits = float(frame_bits(dlc, extended=msg.is_extended_id, stuffing="none"))
            if len(self._bits_of_kind) < 4096:  # hostile frames: bounded
                self._bits_of_kind[kind] = bits
        return bits

    def feed(self, msg: can.Message, now_s: float | None = None) -> None:
        """Take one frame from the bus (now_s: monotonic receive time)."""
        now_s = time.monotonic() if now_s is None else now_s
        bits = self._frame_bits(msg)
        fid = msg.arbitration_id
        with self._lock:
            self.frames += 1
            self.last_frame_s = now_s
            if msg.timestamp:
                self.lag_s = time.time() - msg.timestamp
            self._bits.append((now_s, bits))
            self._bits_total += bits
            if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
                return
            node = self._node_of_id.get(fid)
            if node is not None:
                self.view.feed(msg, now_s)
                page = self.view.nodes[node].pages.get(5)
                if page is not None:
                    self.e2e[node][int(page["E2EFrameId"])] = page
                return
            raw = self._raw.get(fid)
            if raw is None:
                return
            if len(msg.data) != self._batches[fid].dlc:
                self.length_errors += 1
                return
            raw[0].append(msg.timestamp or time.time())
            raw[1].append(bytes(msg.data))
            if len(raw[0]) >= ABSORB_FRAMES:
                self._absorb()

    def _absorb(self) -> None:
        """Decode the pending chart frames into the rings (the lock held)."""
        for fid, (times, payloads) in self._raw.items():
            if not times:
                continue
            batch = self._batches[fid]
            keep, values = batch.decode(b"".join(payloads), len(payloads))
            t_s = np.asarray(times)[keep]
            times.clear()
            payloads.clear()
            rows = np.array([values[c.signal] * c.scale for c in self._charts_of_id[fid]])
            self._rings[fid].extend(t_s, rows)

    def rejected(self) -> str:
        """The chart frames left out: "no frame rejected", or the counts by reason."""
        with self._lock:
            crc = sum(b.crc_errors for b in self._batches.values())
            repeated = sum(b.repeated for b in self._batches.values())
            length = self.length_errors
        if not (crc or length):
            return "no frame rejected" + (f" ({repeated} repeated)" if repeated else "")
        return f"rejected: crc {crc}, length {length}; {repeated} repeated"

    # -- the web server's loop ------------------------------------------------------------

    def snapshot(self, columns: int, now_s: float | None = None) -> np.ndarray:
        """The charts' decimation as one float32 array: [columns, charts, window_s, frames
        mod 2**24], then per chart its `columns` minima and `columns` maxima (NaN: no sample),
        then each chart's last value."""
        columns = max(1, min(MAX_COLUMNS, int(columns)))
        t_now = time.time() if now_s is None else now_s
        with self._lock:
            self._absorb()
            grids = self._grids_of(columns)
            decimated = {}
            for fid, ring in self._rings.items():
                grid = grids[fid]
                k_now = grid.column_of(t_now)
                new = ring.since(grid.cursor)
                if new is None:  # the page is new, or fell behind the ring: start over
                    grid = grids[fid] = ColumnGrid(ring.y.shape[0], columns, self.window_s)
                    new = ring.since(max(0, ring.count - ring.t.size))
                    assert new is not None
                grid.fold(*new, k_now)
                grid.cursor = ring.count
                decimated[fid] = grid.window(k_now)
            last = [self._rings[fid].last[row] for fid, row in self._place]
            frames = self.frames
        n = len(self.charts)
        out = np.empty(4 + 2 * n * columns + n, dtype=np.float32)
        out[:4] = (columns, n, self.window_s, frames % (1 << 24))
        for k, (fid, row) in enumerate(self._place):
            lo, hi = decimated[fid][0][row], decimated[fid][1][row]
            base = 4 + 2 * k * columns
            out[base : base + columns] = lo
            out[base + columns : base + 2 * columns] = hi
        out[4 + 2 * n * columns :] = last
        return out

    def _grids_of(self, columns: int) -> dict[int, ColumnGrid]:
        """The column grids of a page width (kept while pages of that width ask)."""
        now = time.monotonic()
        grids = self._grids.get(columns)
        if grids is None:
            self._grids = {c: g for c, g in self._grids.items() if now - g[0] < GRID_IDLE_S}
            rows = {fid: ring.y.shape[0] for fid, ring in self._rings.items()}
            grids = (now, {fid: ColumnGrid(r, columns, self.window_s) for fid, r in rows.items()})
        self._grids[columns] = (now, grids[1])
        return grids[1]

    def chart_bytes(self, columns: int) -> bytes:
        """:meth:`snapshot` as little-endian bytes (a websocket binary message)."""
        return self.snapshot(columns).astype("<f4").tobytes()

    def load(self, now_s: float) -> tuple[float, float]:
        """(bus load as a share of the bitrate, frames per s) over the last LOAD_WINDOW_S."""
        with self._lock:
            while self._bits and self._bits[0][0] < now_s - LOAD_WINDOW_S:
                self._bits_total -= self._bits.popleft()[1]
            count = len(self._bits)
            bits = self._bits_total
        span = min(LOAD_WINDOW_S, max(1e-9, now_s - self.started_s))
        return bits / (span * self.bitrate_bps), count / span

    def health(self, now_s: float | None = None) -> dict[str, Any]:
        """The node table, strategy, bus load and frame rate, as JSON-ready values."""
        from bench.contract.signals import NodeState

        now_s = time.monotonic() if now_s is None else now_s
        load, rate = self.load(now_s)
        rejected = self.rejected()
        with self._lock:
            nodes = []
            for name in NODES:
                nv = self.view.nodes[name]
                row: dict[str, Any] = {"name": name, "seen": nv.last_seen_s is not None}
                if nv.last_seen_s is not None:
                    row.update(
                        age_s=round(now_s - nv.last_seen_s, 2),
                        state=enum_name(NodeState, nv.value("NodeState"), "?"),
                        rate_hz=round(nv.rate_hz, 1),
                        overruns=nv.text("Overruns"),
                        lateness_us=f"{nv.text('LatenessMax')}/{nv.text('LatenessP99')}",
                        turnaround_ms=(
                            f"{nv.value('TurnaroundP50'):.1f}/{nv.value('TurnaroundP99'):.1f}"
                            f"/{nv.text('TurnaroundMax', '.1f')}"
                        ),
                        rx_errors=nv.text("RxErrors"),
                        e2e=e2e_text(int(nv.value("Flags"))),
                        e2e_counters=self._e2e_rows(name),
                    )
                nodes.append(row)
            idle_s = None if self.last_frame_s is None else now_s - self.last_frame_s
            return {
                "type": "health",
                "strategy": self.view.strategy(),
                "bus_load": round(load, 4),
                "frames_per_s": round(rate, 1),
                "frames": self.frames,
                "lag_ms": None if math.isnan(self.lag_s) else round(self.lag_s * 1e3, 1),
                "idle_s": None if idle_s is None else round(idle_s, 2),
                "uptime_s": round(now_s - self.started_s, 1),
                "rejected": rejected,
                "bus_error": self.bus_error,
                "nodes": nodes,
            }

    def _e2e_rows(self, node: str) -> list[dict[str, Any]]:
        rows = []
        for fid, page in sorted(self.e2e[node].items()):
            try:
                message = self.db.db.get_message_by_frame_id(fid).name
            except KeyError:
                message = f"0x{fid:03X}"
            rows.append(
                {
                    "message": message,
                    "crc": int(page["E2ECrcErrors"]),
                    "sequence": int(page["E2EWrongSequence"]),
                    "repeated": int(page["E2ERepeated"]),
                    "timeouts": int(page["E2ETimeouts"]),
                }
            )
        return rows
