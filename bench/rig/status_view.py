"""What `bench up` reads off the bus for its live view and summary: the nodes' status pages
and running statistics of a few key signals, decoded with the DBC.

Only frames that pass the nodes' own receive check and the plausibility limits reach the view
(bench.contract.screen): a foreign sender using the bench's ids cannot move a metric, and the
summary says how many frames were rejected and why."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import can

from bench.contract import signals
from bench.contract.codec import FrameCodec
from bench.contract.dbc import BenchDatabase
from bench.contract.protocol import NODES
from bench.contract.screen import FrameScreen

SATURATING_STATUS_SIGNALS = (
    "Overruns",
    "RxErrors",
    "LatenessMax",
    "LatenessP99",
    "TurnaroundP50",
    "TurnaroundP99",
    "TurnaroundMax",
)
"""Status fields a node saturates at their DBC maximum (the others wrap, as the DBC says)."""


@dataclass
class NodeView:
    """The latest status pages of one node, and its step rate."""

    name: str
    last_seen_s: float | None = None
    pages: dict[int, dict[str, float]] = field(default_factory=dict)
    _rate_ref: tuple[float, int] | None = None
    rate_hz: float = 0.0
    worst_lateness_us: float = 0.0
    """Worst LatenessMax of every page 1 seen (page 1 itself reports one status window)."""

    saturates: dict[str, float] = field(default_factory=dict)
    """Status signals that saturate, with their maximum (DBC): a value there is "at least"."""

    def value(self, signal: str, default: float = 0.0) -> float:
        for page in self.pages.values():
            if signal in page:
                return page[signal]
        return default

    def text(self, signal: str, spec: str = ".0f") -> str:
        """The value formatted; ">= MAX" when a saturating field sits at its maximum."""
        value = self.value(signal)
        top = self.saturates.get(signal)
        shown = format(value, spec)
        return f">={shown}" if top is not None and value >= top else shown


@dataclass
class SignalStats:
    """Running sums of one signal for the summary (from frames seen on the bus)."""

    count: int = 0
    total: float = 0.0
    total_sq: float = 0.0
    minimum: float = math.inf
    last: float = math.nan

    def add(self, value: float) -> None:
        self.count += 1
        self.total += value
        self.total_sq += value * value
        self.minimum = min(self.minimum, value)
        self.last = value

    @property
    def rms(self) -> float:
        return math.sqrt(self.total_sq / self.count) if self.count else math.nan

    @property
    def std(self) -> float:
        if not self.count:
            return math.nan
        mean = self.total / self.count
        return math.sqrt(max(0.0, self.total_sq / self.count - mean * mean))


_KEY_SIGNALS = {
    "body_accel": "BodyAccel",
    "wheel_load": "WheelLoad",
    "spring_travel": "SpringTravel",
    "current": "Current",
    "damper_state": "DamperState",
}
_KEY_MESSAGES = {
    "body_accel": signals.SENS_ACCEL,
    "wheel_load": signals.SENS_LOAD_TRAVEL,
    "spring_travel": signals.SENS_LOAD_TRAVEL,
    "current": signals.DAMPER_STATE,
    "damper_state": signals.DAMPER_STATE,
}


def key_signals(db: BenchDatabase) -> dict[str, tuple[str, str]]:
    """The view's key figures -> (message, signal): the quarter car's, or the full car's
    front-left corner (BodyAccelFL, WheelLoadFL, ...) in whichever frames its profile has."""
    if db.vehicle == "quarter":
        return {k: (_KEY_MESSAGES[k], name) for k, name in _KEY_SIGNALS.items()}
    return {k: (db.signal_message(f"{name}FL"), f"{name}FL") for k, name in _KEY_SIGNALS.items()}


class BusView:
    """Feeds on every frame; keeps node status and key signal statistics."""

    def __init__(self, db: BenchDatabase) -> None:
        self.db = db
        status = signals.STATUS_MESSAGE_OF_NODE[NODES[0]]
        saturating = {
            name: db.quantizer(status, name).maximum for name in SATURATING_STATUS_SIGNALS
        }
        self.nodes = {name: NodeView(name, saturates=saturating) for name in NODES}
        codecs = {n: FrameCodec(db, signals.STATUS_MESSAGE_OF_NODE[n]) for n in NODES}
        self._status_codecs = {codec.frame_id: (n, codec) for n, codec in codecs.items()}
        self._key: dict[int, list[tuple[str, str]]] = {}
        """Frame id -> (figure, signal) of the key signals it carries."""
        for figure, (message, signal) in key_signals(db).items():
            self._key.setdefault(db.message(message).frame_id, []).append((figure, signal))
        self.body_accel = SignalStats()
        self.wheel_load = SignalStats()
        self.spring_travel = SignalStats()
        self.current = SignalStats()
        self.damper_state = -1
        self.state_counts = [0, 0, 0, 0]
        self.frames = 0
        self.screen = FrameScreen(
            db,
            [
                *(signals.STATUS_MESSAGE_OF_NODE[n] for n in NODES),
                *dict.fromkeys(message for message, _ in key_signals(db).values()),
            ],
        )
        """The receive check of every frame the view uses."""
        self.strategy_names = {v: k for k, v in db.strategy_ids.items()}

    def feed(self, msg: can.Message, now_s: float | None = None) -> None:
        """Take one frame from the bus."""
        if msg.is_error_frame or msg.is_remote_frame:
            return
        now_s = time.monotonic() if now_s is None else now_s
        self.frames += 1
        fid = msg.arbitration_id
        if not self.screen.screens(msg):
            return
        values = self.screen.check(msg, msg.timestamp or time.time())
        if values is None:
            return
        entry = self._status_codecs.get(fid)
        if entry is not None:
            name, _codec = entry
            node = self.nodes[name]
            node.last_seen_s = now_s
            node.pages[int(values["Page"])] = values
            if int(values["Page"]) == 1:
                node.worst_lateness_us = max(node.worst_lateness_us, values["LatenessMax"])
            if int(values["Page"]) == 0:
                steps = int(values["StepCount"])
                if node._rate_ref is not None and now_s - node._rate_ref[0] >= 0.9:
                    t0, s0 = node._rate_ref
                    node.rate_hz = ((steps - s0) % (1 << 24)) / (now_s - t0)
                    node._rate_ref = (now_s, steps)
                elif node._rate_ref is None:
                    node._rate_ref = (now_s, steps)
            return
        for figure, signal in self._key.get(fid, ()):
            if figure == "damper_state":
                self.damper_state = int(values[signal])
                self.state_counts[self.damper_state] += 1
            else:
                getattr(self, figure).add(values[signal])

    def strategy(self) -> str:
        node = self.nodes["CTRL"]
        if 2 not in node.pages:
            return "?"
        sid = int(node.pages[2]["Strategy"])
        return self.strategy_names.get(sid, str(sid))
