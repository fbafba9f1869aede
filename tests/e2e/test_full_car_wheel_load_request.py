"""WHEEL_LOAD_REQUEST4 on the full car: an external wheel-load request per corner for MiniMax
(+1 raise, -1 lower, 0 none), as the quarter car's WHEEL_LOAD_REQUEST per corner
(tests/e2e/test_readme_claims_wheel_load_request.py): a non-zero request overrides that
corner's own MiniMax request, 0 leaves it its own, and the requests lapse after 10 of the
frame's cycle times (100 ms) without a frame.

A real `bench up --vehicle full --strategy minimax` on udp_multicast with CAN FD; this process
sends the FD frames as an external ECU would (E2E counter and CRC, every 10 ms): FL lowered,
RR raised, FR and RL none. Among them, frames whose RequestRL carries -2 (the 2-bit field's
fourth value, which means nothing) with a good CRC: counted as bad by the controller and
changing nothing. The controller's --trace shows the request each corner's law used."""

from __future__ import annotations

import json
import random
import time
from pathlib import Path

import can
import numpy as np
import pytest

from bench.contract import signals
from bench.contract.codec import FrameCodec
from bench.contract.dbc import load_database
from bench.contract.e2e import protect
from tests.e2e.claims import running_bench

pytestmark = pytest.mark.e2e
DB = load_database(vehicle="full")
LAPSE_NS = 100_000_000
HOLD_SLACK_NS = 10_000_000
"""As the quarter car's test: a step whose newest frame is at most LAPSE_NS - HOLD_SLACK_NS
old must use it (the frame's trip to the controller: 0.1-2 ms p99 on this host)."""
REQUESTS = {"RequestFL": -1, "RequestFR": 0, "RequestRL": 0, "RequestRR": 1}
MALFORMED_EVERY = 40
"""Every 40th frame of the phase (5 in 2 s) has RequestRL = -2."""


def _malformed(codec: FrameCodec) -> can.Message:
    """A request frame with RequestRL's raw bits 0b10 (-2), then a valid CRC."""
    msg = codec.encode(REQUESTS)
    data = bytearray(msg.data)
    start = DB.signal(signals.WHEEL_LOAD_REQUEST4, "RequestRL").start
    data[start // 8] = (data[start // 8] & ~(0b11 << (start % 8))) | (0b10 << (start % 8))
    protect(codec.data_id, data)
    msg.data = data
    return msg


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[np.ndarray, list[int], int, dict]:  # type: ignore[type-arg]
    tmp: Path = tmp_path_factory.mktemp("wlr4")
    port = random.Random().randrange(40000, 60000)
    bus_args = ["--interface", "udp_multicast", "--channel", "239.192.77.1",
                "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip
    trace = tmp / "ctrl.csv"
    sent: list[int] = []
    malformed = 0
    args = ["--vehicle", "full", "--strategy", "minimax", f"--ctrl-arg=--trace={trace}"]
    with running_bench(args, bus_args, tmp):
        bus = can.Bus(
            interface="udp_multicast", channel="239.192.77.1", port=port, hop_limit=0, fd=True
        )
        try:
            codec = FrameCodec(DB, signals.WHEEL_LOAD_REQUEST4)
            time.sleep(2.0)
            start = time.monotonic()
            k = 0
            while time.monotonic() < start + 2.0:
                k += 1
                if k % MALFORMED_EVERY == 0:
                    bus.send(_malformed(codec))
                    malformed += 1
                else:
                    bus.send(codec.encode(REQUESTS))
                    sent.append(time.monotonic_ns())
                time.sleep(max(0.0, start + k * 0.010 - time.monotonic()))
            time.sleep(1.5)
        finally:
            bus.shutdown()
    totals = json.loads((tmp / "logs" / "ctrl-totals.json").read_text())
    return np.genfromtxt(trace, delimiter=",", names=True), sent, malformed, totals


def test_each_corner_takes_its_own_request_while_they_come(run) -> None:  # type: ignore[no-untyped-def]
    trace, sent, _, _ = run
    rx = trace["rx_ns"].astype(np.int64)
    sent_arr = np.asarray(sent, dtype=np.int64)
    i = np.searchsorted(sent_arr, rx, side="right") - 1
    age = np.where(i >= 0, rx - sent_arr[np.maximum(i, 0)], np.iinfo(np.int64).max)
    fresh = (age <= LAPSE_NS - HOLD_SLACK_NS) & (rx >= sent_arr[0] + HOLD_SLACK_NS)
    assert fresh.sum() > 800, fresh.sum()  # about 2 s of 500 Hz steps
    assert np.all(trace["request_fl"][fresh] == -1)
    assert np.all(trace["request_rr"][fresh] == 1)
    for corner in ("fr", "rl"):  # MiniMax's own: both signs on the 1.3 Hz road
        own = trace[f"request_{corner}"][fresh]
        assert 0.2 < np.mean(own == 1) < 0.8 and 0.2 < np.mean(own == -1) < 0.8, corner


def test_the_requests_lapse_100_ms_after_the_last_frame(run) -> None:  # type: ignore[no-untyped-def]
    trace, sent, _, _ = run
    rx = trace["rx_ns"].astype(np.int64)
    after = (rx > sent[-1]) & (rx < sent[-1] + 1_000_000_000)
    age = rx[after] - sent[-1]
    for corner, value in (("fl", -1), ("rr", 1)):
        request = trace[f"request_{corner}"][after]
        assert np.all(request[age <= LAPSE_NS - HOLD_SLACK_NS] == value), corner
        later = request[age > LAPSE_NS]  # its own again: the other sign within the second
        assert (later == -value).any() and np.mean(later == value) < 0.9, corner


def test_a_request_of_minus_two_is_counted_and_changes_nothing(run) -> None:  # type: ignore[no-untyped-def]
    _, _, malformed, totals = run
    assert malformed == 5
    assert totals["rx_errors"] == malformed, totals
    counts = totals["e2e"][signals.WHEEL_LOAD_REQUEST4]
    assert counts["ok"] >= 190 and counts["crc_errors"] == 0, counts
