#!/usr/bin/env python
"""Cost of the XCP slave per DAQ event (a benchmark, not a test).

A DAQ list of 10 float32 signals with a timestamp on one event channel, laid out the way pyxcp
lays it out (the integration tests check the frame count):

* classic CAN (MAX_DTO 8): ODT 0 carries the PID and the 4-byte timestamp only (a float does
  not fit beside it), then one float per ODT: 11 frames per event;
* CAN FD (MAX_DTO 64): one ODT, PID + timestamp + 40 bytes, one 48-byte frame per event.

Measured per event, on one core of this machine, median and p99 over --events events, best of
--repeats runs:

1. ``XcpSlave.event``: sampling the getters and building the DAQ packets;
2. ``XcpOnCan.event``: the same as python-can frames;
3. the frames sent on a real udp_multicast bus (hop limit 0, a random port): what a node pays
   per event in real time;
4. for scale, the controller node's own work per sensor sample (``ControllerNode.compute``:
   estimators and law, DAMPER_CMD encoded and sent on the same bus), and ``XcpSlave.event`` on
   a channel nobody measures (what every tick pays once the slave is in a node).

Also the bus time the DAQ frames take at 500 kbit/s (classic, worst-case stuffing) and at
500 kbit/s / 2 Mbit/s (FD), against the 2 ms event period, beside the DBC's own load.

Writes JSON (--json, default bench-results/xcp.json) and prints a table.
Usage: python scripts/bench_xcp.py [--events N] [--repeats R] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import platform
import random
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

from bench.contract import xcp  # noqa: E402
from bench.contract.dbc import load_database  # noqa: E402
from bench.contract.frames import frame_bits, frame_time_s  # noqa: E402
from bench.contract.signals import SensorSample  # noqa: E402
from bench.contract.xcp import Cmd  # noqa: E402
from bench.runtime.bus import BusConfig, open_bus  # noqa: E402
from bench.runtime.xcp_can import XcpCanConfig, XcpOnCan  # noqa: E402
from bench.runtime.xcp_memory import (  # noqa: E402
    MEASUREMENT_BASE,
    DataType,
    Measurement,
    MemoryMap,
)
from bench.runtime.xcp_slave import EventChannel, SlaveConfig, XcpSlave  # noqa: E402
from controller.node import ControllerNode  # noqa: E402

SIGNALS = 10
EVENT_PERIOD_S = 0.002
GROUP = "239.192.77.1"


class Signals:
    """Ten values a node would hold, changing every event."""

    def __init__(self) -> None:
        self.values = [0.1 * i for i in range(SIGNALS)]

    def advance(self) -> None:
        v = self.values
        for i in range(SIGNALS):
            v[i] = v[i] * 0.999 + 0.001


def make_slave(fd: bool, sig: Signals) -> XcpSlave:
    objects = [
        Measurement(f"s{i}", MEASUREMENT_BASE + 4 * i, DataType.FLOAT32, lambda i=i: sig.values[i])
        for i in range(SIGNALS)
    ]
    slave = XcpSlave(
        MemoryMap("BENCH", objects),
        [EventChannel(0, "tick", 2_000_000), EventChannel(1, "idle", 0)],
        a2l_name="bench",
        config=SlaveConfig.can(fd),
    )

    def ok(request: bytes) -> bytes:
        response = slave.handle(request)
        assert response is not None and response[0] == 0xFF, (request.hex(), response)
        return response

    ok(bytes((Cmd.CONNECT, 0)))
    ok(bytes((Cmd.FREE_DAQ,)))
    ok(xcp.REQ_ALLOC_DAQ.pack(Cmd.ALLOC_DAQ, 1))
    layout: list[list[int]] = [list(range(SIGNALS))] if fd else [[]] + [[i] for i in range(SIGNALS)]
    ok(xcp.REQ_ALLOC_ODT.pack(Cmd.ALLOC_ODT, 0, len(layout)))
    for j, entries in enumerate(layout):
        ok(xcp.REQ_ALLOC_ODT_ENTRY.pack(Cmd.ALLOC_ODT_ENTRY, 0, j, len(entries)))
    for j, entries in enumerate(layout):
        if entries:
            ok(xcp.REQ_SET_DAQ_PTR.pack(Cmd.SET_DAQ_PTR, 0, j, 0))
        for i in entries:
            ok(xcp.REQ_WRITE_DAQ.pack(Cmd.WRITE_DAQ, 0xFF, 4, 0, MEASUREMENT_BASE + 4 * i))
    ok(xcp.REQ_SET_DAQ_LIST_MODE.pack(Cmd.SET_DAQ_LIST_MODE, 0x10, 0, 0, 1, 0))
    ok(xcp.REQ_START_STOP_DAQ_LIST.pack(Cmd.START_STOP_DAQ_LIST, 2, 0))
    ok(bytes((Cmd.START_STOP_SYNCH, 1)))
    return slave


def timed(step: Callable[[int], object], events: int, repeats: int) -> dict[str, float]:
    """Median, p99 and mean of one call in us (best run by median)."""
    best: dict[str, float] | None = None
    for _ in range(repeats):
        samples = []
        clock = time.perf_counter_ns
        for k in range(events):
            t0 = clock()
            step(k)
            samples.append(clock() - t0)
        samples.sort()
        run = {
            "median_us": samples[len(samples) // 2] / 1000,
            "p99_us": samples[int(len(samples) * 0.99)] / 1000,
            "mean_us": statistics.fmean(samples) / 1000,
        }
        if best is None or run["median_us"] < best["median_us"]:
            best = run
    assert best is not None
    return best


def bus_time(frames: list[int], fd: bool) -> dict[str, float]:
    """Bus seconds of one event's frames, and the share of the bus at one event per 2 ms."""
    if fd:
        t = sum(frame_time_s(n, fd=True) for n in frames)
        t_none = sum(frame_time_s(n, fd=True, stuffing="none") for n in frames)
    else:
        t = sum(frame_bits(n) for n in frames) / 500_000
        t_none = sum(frame_bits(n, stuffing="none") for n in frames) / 500_000
    return {
        "bus_us_per_event_worst": t * 1e6,
        "bus_us_per_event_nominal": t_none * 1e6,
        "bus_share_worst": t / EVENT_PERIOD_S,
        "bus_share_nominal": t_none / EVENT_PERIOD_S,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--events", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", type=Path, default=REPO_ROOT / "bench-results" / "xcp.json")
    args = parser.parse_args(argv)

    db = load_database()
    port = random.Random().randrange(40000, 60000)
    bus = open_bus(BusConfig("udp_multicast", GROUP, {"port": port, "hop_limit": 0}))
    results: dict[str, Any] = {
        "machine": platform.platform(),
        "python": platform.python_version(),
        "events": args.events,
        "repeats": args.repeats,
        "signals": SIGNALS,
    }
    try:
        for fd in (False, True):
            sig = Signals()
            slave = make_slave(fd, sig)
            can_side = XcpOnCan(slave, XcpCanConfig(0x7E0, 0x7E1, fd=fd))
            packets = slave.event(0, 0)
            frames = [len(m.data) for m in can_side.event(0, 0)]

            def engine(k: int, slave: XcpSlave = slave, sig: Signals = sig) -> object:
                sig.advance()
                return slave.event(0, k * 2_000_000)

            def framed(k: int, can_side: XcpOnCan = can_side, sig: Signals = sig) -> object:
                sig.advance()
                return can_side.event(0, k * 2_000_000)

            def sent(k: int, can_side: XcpOnCan = can_side, sig: Signals = sig) -> None:
                sig.advance()
                for msg in can_side.event(0, k * 2_000_000):
                    bus.send(msg)

            name = "fd" if fd else "classic"
            results[name] = {
                "packets_per_event": len(packets),
                "frame_lengths": frames,
                "engine": timed(engine, args.events, args.repeats),
                "frames": timed(framed, args.events, args.repeats),
                "frames_sent_udp_multicast": timed(sent, args.events // 4, args.repeats),
                **bus_time(frames, fd),
            }
            if not fd:
                results["idle_channel"] = timed(
                    lambda k, slave=slave: slave.event(1, k), args.events, args.repeats
                )

        node = ControllerNode(db, bus)
        sample = SensorSample(0.3, -2.0, 4100.0, 0.004)

        def control(k: int) -> None:
            node.compute(k & 0xF, sample, time.monotonic_ns())

        results["controller_compute_udp_multicast"] = timed(control, args.events // 4, args.repeats)
    finally:
        bus.shutdown()
    results["dbc_load_500k"] = {
        "nominal": db.bus_load(500_000, stuffing="none"),
        "worst": db.bus_load(500_000, stuffing="worst"),
    }
    period_us = EVENT_PERIOD_S * 1e6
    ctrl = results["controller_compute_udp_multicast"]["median_us"]
    print(f"XCP DAQ of {SIGNALS} float32 signals + timestamp, per event (median / p99, us):")
    print(
        f"  {'':8} {'packets':>7} {'engine':>15} {'+ frames':>15} {'+ sent (udp)':>15} "
        f"{'sent/2ms':>8} {'sent/ctrl':>9} {'bus worst':>9}"
    )
    for name in ("classic", "fd"):
        r = results[name]
        line = f"  {name:8} {r['packets_per_event']:>7}"
        for key in ("engine", "frames", "frames_sent_udp_multicast"):
            line += f" {r[key]['median_us']:>7.1f} / {r[key]['p99_us']:>5.1f}"
        sent_us = r["frames_sent_udp_multicast"]["median_us"]
        line += f" {sent_us / period_us:>8.1%} {sent_us / ctrl:>9.2f} {r['bus_share_worst']:>9.1%}"
        print(line)
    idle = results["idle_channel"]
    print(f"  a channel nobody measures: {idle['median_us']:.2f} us per event")
    print(
        f"  for scale: the controller's own work per sample (compute + DAMPER_CMD sent): "
        f"{ctrl:.1f} us median, {results['controller_compute_udp_multicast']['p99_us']:.1f} us p99"
    )
    load = results["dbc_load_500k"]
    print(
        f"  bus: the DBC's own load at 500 kbit/s {load['nominal']:.1%} nominal, "
        f"{load['worst']:.1%} worst; the DAQ adds the 'bus worst' column"
    )
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
