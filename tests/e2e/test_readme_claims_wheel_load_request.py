"""README, "The DBC": WHEEL_LOAD_REQUEST (0x110, BENCH, 10 ms) is an "external MiniMax request
-1/0/+1 (e.g. from a braking system)". In the controller (controller/node.py, core.py) a
non-zero request overrides MiniMax's own, 0 means none (MiniMax's own request applies), and a
request lapses after 10 of its cycle times (100 ms) without a frame.

A real `bench up --strategy minimax` on udp_multicast; this process sends the frames as an
external ECU would (E2E counter and CRC, every 10 ms); the controller's --trace (every control
step: receive time on CLOCK_MONOTONIC, the request the law used, the relative velocity, the
duty) shows what it did with them, step by step. The road (1.3 Hz sine) moves the wheel load
well beyond MiniMax's dead band, so its own request takes both signs every half period: a
controller that ignores the frames, never lets them lapse or lets them lapse early is seen."""

from __future__ import annotations

import random
import time

import can
import numpy as np
import pytest

from bench.contract import signals
from bench.contract.codec import FrameCodec
from tests.e2e.claims import DB, running_bench

pytestmark = pytest.mark.e2e
LAPSE_NS = 100_000_000  # 10 cycles of 10 ms (controller.node.REQUEST_LAPSE_CYCLES, DBC)
HOLD_SLACK_NS = 10_000_000
"""A step whose newest request frame is at most LAPSE_NS - HOLD_SLACK_NS old must use it. The
slack covers the frame's trip from this process to the controller (sent before it is
received), measured at 0.1-2 ms p99 on this host (the controller's hop time); 10 ms is 5x
that and still fails a lapse of 9 cycles or fewer."""


def send_requests(bus: can.BusABC, codec: FrameCodec, value: int, seconds: float) -> list[int]:
    """WHEEL_LOAD_REQUEST = value every 10 ms (absolute deadlines) for `seconds`; the
    CLOCK_MONOTONIC ns of each send."""
    sent: list[int] = []
    start = time.monotonic()
    k = 0
    while time.monotonic() < start + seconds:
        bus.send(codec.encode({"Request": value}))
        sent.append(time.monotonic_ns())
        k += 1
        time.sleep(max(0.0, start + k * 0.010 - time.monotonic()))
    return sent


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[np.ndarray, dict[int, list[int]]]:
    tmp = tmp_path_factory.mktemp("wlr")
    port = random.Random().randrange(40000, 60000)
    bus_args = ["--interface", "udp_multicast", "--channel", "239.192.77.1",
                "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip
    trace = tmp / "ctrl.csv"
    phases: dict[int, list[int]] = {}
    with running_bench(["--strategy", "minimax", f"--ctrl-arg=--trace={trace}"], bus_args, tmp):
        bus = can.Bus(interface="udp_multicast", channel="239.192.77.1", port=port, hop_limit=0)
        try:
            codec = FrameCodec(DB, signals.WHEEL_LOAD_REQUEST)
            time.sleep(2.0)
            phases[1] = send_requests(bus, codec, 1, 2.0)
            time.sleep(1.0)
            phases[-1] = send_requests(bus, codec, -1, 2.0)
            time.sleep(1.0)
            phases[0] = send_requests(bus, codec, 0, 2.0)
            time.sleep(0.5)
        finally:
            bus.shutdown()
    return np.genfromtxt(trace, delimiter=",", names=True), phases


def newest_frame_age_ns(rx_ns: np.ndarray, sent: list[int]) -> np.ndarray:
    """Per step: ns since the newest request frame sent before it (inf before the first)."""
    sent_arr = np.asarray(sent, dtype=np.int64)
    i = np.searchsorted(sent_arr, rx_ns, side="right") - 1
    age = np.where(i >= 0, rx_ns - sent_arr[np.maximum(i, 0)], np.iinfo(np.int64).max)
    return age.astype(np.float64)


@pytest.mark.parametrize("value", [1, -1])
def test_a_request_overrides_minimax_while_it_comes(
    run: tuple[np.ndarray, dict[int, list[int]]], value: int
) -> None:
    trace, phases = run
    sent = phases[value]
    rx = trace["rx_ns"].astype(np.int64)
    age = newest_frame_age_ns(rx, sent)
    # From the slack after the first frame (a step may come before the frame is received:
    # seen once in 11 runs at the start of a phase), while the newest frame is fresh.
    fresh = (age <= LAPSE_NS - HOLD_SLACK_NS) & (rx >= sent[0] + HOLD_SLACK_NS)
    assert fresh.sum() > 800, fresh.sum()  # about 2 s of 500 Hz steps
    request = trace["wheel_load_request"][fresh]
    assert np.all(request == value), np.unique(request, return_counts=True)
    # And the law follows it (Table II): hard (0 %) exactly where request * v_rel < 0.
    v_rel, duty = trace["relative_velocity_mps"][fresh], trace["duty_pct"][fresh]
    assert np.array_equal(duty == 0.0, value * v_rel < 0.0)
    # Both halves of the cycle were there (measured 0.46-0.59 in 3 runs; a sanity bound, not
    # a figure: a stuck v_rel estimate would give 0 or 1).
    assert 0.2 < np.mean(duty == 0.0) < 0.8


@pytest.mark.parametrize("value", [1, -1])
def test_a_request_lapses_100_ms_after_its_last_frame(
    run: tuple[np.ndarray, dict[int, list[int]]], value: int
) -> None:
    trace, phases = run
    last = phases[value][-1]
    rx = trace["rx_ns"].astype(np.int64)
    after = (rx > last) & (rx < last + 1_000_000_000)
    request = trace["wheel_load_request"][after]
    age = rx[after] - last
    # Never before the lapse (a frame is received after it is sent) ...
    assert np.all(request[age <= LAPSE_NS - HOLD_SLACK_NS] == value)
    # ... and MiniMax's own request (both signs on this road) in the second after it: the
    # request's own value in 0.43-0.54 of those steps in 3 runs (6 cases), and the first
    # step of the other sign came 100.3-170 ms after the last frame. A request that never
    # lapses gives 1.0 and no other sign (tried: fails).
    later = request[age > LAPSE_NS]
    assert (later == -value).any() and np.mean(later == value) < 0.9, np.mean(later == value)


def test_request_zero_leaves_minimax_its_own(run: tuple[np.ndarray, dict[int, list[int]]]) -> None:
    trace, phases = run
    sent = phases[0]
    rx = trace["rx_ns"].astype(np.int64)
    during = (rx > sent[0]) & (rx < sent[-1])
    request = trace["wheel_load_request"][during]
    assert during.sum() > 800
    # Its own request: both signs within the 2 s (1.3 Hz road); +1 in 0.44-0.55 of the steps
    # in 3 runs. A 0 taken as a request (held at 0) gives neither sign and fails.
    assert 0.2 < np.mean(request == 1) < 0.8 and 0.2 < np.mean(request == -1) < 0.8
