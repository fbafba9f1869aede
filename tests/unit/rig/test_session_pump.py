"""bench up's loop under a bus it cannot keep up with: one pass of `_Session._pump` takes
frames for at most PUMP_BUDGET_S, counts the cut, and leaves the rest on the bus (none lost by
the pass). Before the bound, a soak with hostile traffic and a flood on a loaded machine kept
bench up decoding for minutes past its --duration."""

from __future__ import annotations

import io
import itertools
from collections.abc import Iterator
from pathlib import Path

import can
import pytest

from bench.contract.dbc import load_database
from bench.rig import session as session_module
from bench.rig.session import PUMP_BUDGET_S, RigOptions, _Session
from bench.runtime.bus import BusConfig

DB = load_database()
TICK_S = 0.001
"""The fake clock advances this much each time the pump reads it."""


class EndlessBus:
    """A receiver with always one more heartbeat waiting (an endless flood)."""

    def __init__(self) -> None:
        self.taken = 0
        msg = DB.message("ECU_STATUS")
        data = bytes(msg.length)
        self.frame = can.Message(arbitration_id=msg.frame_id, data=data, is_extended_id=False)

    def recv(self, timeout_s: float) -> can.Message | None:
        self.taken += 1
        if self.taken > 100_000:
            raise AssertionError("the pump never stopped taking frames")
        return self.frame


class QuietBus(EndlessBus):
    """Three frames, then nothing."""

    def recv(self, timeout_s: float) -> can.Message | None:
        if self.taken >= 3:
            return None
        self.taken += 1
        return self.frame


def _session(tmp_path: Path) -> _Session:
    bus = can.Bus(interface="virtual", channel="pump-test")
    config = BusConfig(interface="virtual", channel="pump-test")
    options = RigOptions(log_dir=tmp_path, quiet=True)
    return _Session(options, config, DB, bus, [], io.StringIO(), io.StringIO())


@pytest.fixture
def fake_clock(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    ticks = itertools.count()
    monkeypatch.setattr(session_module.time, "monotonic", lambda: next(ticks) * TICK_S)
    yield


def test_a_flood_cuts_one_pass_short_after_its_budget(tmp_path: Path, fake_clock: None) -> None:
    session = _session(tmp_path)
    flood = EndlessBus()
    session._receiver = flood  # type: ignore[assignment]
    session._pump(0.02, with_campaign=False)
    # The clock is read at least once a frame (the view reads it too), so the pass ends
    # within the budget's ticks of the fake clock; without the bound it never ends.
    assert 10 <= flood.taken <= round(PUMP_BUDGET_S / TICK_S) + 2
    assert session.view.frames == flood.taken  # every frame taken was fed, none lost
    assert session.pump_cut_short == 1
    session._pump(0.02, with_campaign=False)
    assert session.pump_cut_short == 2
    session.bus.shutdown()


def test_a_quiet_bus_is_drained_whole(tmp_path: Path, fake_clock: None) -> None:
    session = _session(tmp_path)
    quiet = QuietBus()
    session._receiver = quiet  # type: ignore[assignment]
    session._pump(0.02, with_campaign=False)
    assert session.view.frames == 3 and session.pump_cut_short == 0
    session.bus.shutdown()
