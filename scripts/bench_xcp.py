#!/usr/bin/env python
"""Cost of the XCP slave (a benchmark, not a test), in two parts.

**Rig** (the issue's target: "a DAQ list of 10 signals at the 2 ms event keeps the
controller's overruns within 10 % of a run without it"): real `bench up` runs on udp_multicast
(hop limit 0, a random port each), alternately without and with a pyxcp master in this process
measuring 10 float32 signals of the controller (estimates, duty, the sample's values) on its
control-step event, i.e. at every control step (or every P-th with --prescaler P), with
timestamps. The controller is
event-driven: it has no ticks to overrun (its Overruns are always 0), so each run gives what
the DAQ list can cost instead: the plant's overruns (its 1 kHz loop shares the two cores and
the bus with the controller), the controller's hop time p99 (second sensor frame in ->
DAMPER_CMD out), the plant's turnaround p99 (sample out -> DAMPER_STATE back, which also
holds the time a sample waits while the controller sends DAQ frames), and CPU seconds per
second of every node (user + sys from /proc/<pid>/stat). Per run: start, wait for the
heartbeats, start the DAQ list (B runs), --warmup s, RESET_STATS on the bus (every node clears
its overruns and timing statistics), --window s, SIGINT; the figures are from the nodes' exit
reports (counters since the reset; the percentiles over their last 4096 values, 8 s at 500 Hz)
and from /proc over the window. Runs go A B B A ... (--pairs), so drift of the machine's load
falls on both.

**Micro**: per DAQ event, for the same list laid out as pyxcp lays it out (classic: 11 frames,
ODT 0 the PID and timestamp, then one float each; CAN FD: one 48-byte frame): the slave engine
alone, with python-can frames, and sent on udp_multicast; the controller's own work per sample;
a channel nobody measures; and the DAQ's bus time at 500 kbit/s (FD 500 kbit/s / 2 Mbit/s)
against the 2 ms event period, beside the DBC's own load.

Writes JSON (--json, default bench-results/xcp.json) and prints tables.
Usage: python scripts/bench_xcp.py [--window S] [--warmup S] [--pairs N] [--prescaler P] [--no-rig]
       [--no-micro] [--node-arg=--rt-priority=10 ...] [--events N] [--repeats R] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import random
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import can  # noqa: E402

from bench.contract import signals, xcp  # noqa: E402
from bench.contract.codec import FrameCodec  # noqa: E402
from bench.contract.dbc import load_database  # noqa: E402
from bench.contract.frames import frame_bits, frame_time_s  # noqa: E402
from bench.contract.protocol import Command  # noqa: E402
from bench.contract.signals import SensorSample  # noqa: E402
from bench.contract.xcp import Cmd  # noqa: E402
from bench.runtime.args import OneLineArgumentParser, bounded  # noqa: E402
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
from controller.xcp_map import VARIABLES  # noqa: E402

SIGNALS = 10
EVENT_PERIOD_S = 0.002
GROUP = "239.192.77.1"
CLK_TCK = os.sysconf("SC_CLK_TCK")
PLANT_STEPS_PER_S = 1000
"""The plant's default step (rt_plant --step-us 1000): the overrun share's denominator."""
PIDS_RE = re.compile(r"^bench up: nodes (.*)$")
PID_RE = re.compile(r"(PLANT|ECU|CTRL) \(pid (\d+)\)")
DAQ_SIGNALS = (
    "body_velocity_mps", "relative_velocity_mps", "wheel_velocity_mps", "wheel_load_lead_n",
    "wheel_load_request", "duty_pct", "body_accel_mps2", "wheel_accel_mps2", "wheel_load_n",
    "spring_travel_m",
)  # fmt: skip
"""The 10 float32 measurements of the rig's DAQ list (controller/xcp_map.py)."""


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


def micro(args: argparse.Namespace, db: Any) -> dict[str, Any]:
    """The per-event costs (module docstring, part 2)."""
    port = random.Random().randrange(40000, 60000)
    bus = open_bus(BusConfig("udp_multicast", GROUP, {"port": port, "hop_limit": 0}))
    results: dict[str, Any] = {"events": args.events, "repeats": args.repeats}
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

        node = ControllerNode(db, bus)  # its slave attached, no DAQ list: the flag test only
        sample = SensorSample(0.3, -2.0, 4100.0, 0.004)

        def control(k: int) -> None:
            node.compute(k & 0xF, sample, time.monotonic_ns())

        results["controller_compute_udp_multicast"] = timed(control, args.events // 4, args.repeats)
    finally:
        bus.shutdown()
    return results


def print_micro(results: dict[str, Any]) -> None:
    period_us = EVENT_PERIOD_S * 1e6
    ctrl = results["controller_compute_udp_multicast"]["median_us"]
    print(f"XCP DAQ of {SIGNALS} float32 signals + timestamp, per event (median / p99, us):")
    print(
        f"  {'':8} {'packets':>7} {'engine':>15} {'+ frames':>15} {'+ sent (udp)':>15} "
        f"{'sent/2ms':>8} {'sent/ctrl':>9} {'bus':>13}"
    )
    for name in ("classic", "fd"):
        r = results[name]
        line = f"  {name:8} {r['packets_per_event']:>7}"
        for key in ("engine", "frames", "frames_sent_udp_multicast"):
            line += f" {r[key]['median_us']:>7.1f} / {r[key]['p99_us']:>5.1f}"
        sent_us = r["frames_sent_udp_multicast"]["median_us"]
        line += (
            f" {sent_us / period_us:>8.1%} {sent_us / ctrl:>9.2f} "
            f"{r['bus_share_nominal']:>5.0%}-{r['bus_share_worst']:.0%}"
        )
        print(line)
    idle = results["idle_channel"]
    print(f"  a channel nobody measures: {idle['median_us']:.2f} us per event")
    print(
        f"  for scale: the controller's own work per sample (compute + DAMPER_CMD sent): "
        f"{ctrl:.1f} us median, {results['controller_compute_udp_multicast']['p99_us']:.1f} us p99"
    )


# -- the rig ---------------------------------------------------------------------------------


def pyxcp_config(path: Path, port: int) -> Path:
    """The README's pyxcp configuration for the controller, on this run's port."""
    path.write_text(
        "c = get_config()  # noqa: F821\n"
        'c.Transport.layer = "CAN"\n'
        "c.Transport.timeout = 2.0\n"
        'c.Transport.Can.interface = "udp_multicast"\n'
        f'c.Transport.Can.channel = "{GROUP}"\n'
        f"c.Transport.Can.Udp_Multicast.port = {port}\n"
        "c.Transport.Can.Udp_Multicast.hop_limit = 0\n"
        "c.Transport.Can.can_id_master = 0x7E0\n"
        "c.Transport.Can.can_id_slave = 0x7E1\n"
        "c.Transport.Can.max_dlc_required = False\n"
        "c.General.disable_error_handling = True\n"
        "c.PyXCP.log_level = 40\n"
    )
    return path


def cpu_ticks(pid: int) -> int | None:
    """utime + stime of a process in clock ticks (None once it is gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2 :].split()
    return int(fields[11]) + int(fields[12])


def own_cpu_s() -> float:
    t = os.times()
    return t.user + t.system


class _Master:
    """pyxcp in this process, measuring the 10 signals on the controller's event 0."""

    def __init__(self, config: Path, port: int, prescaler: int = 1) -> None:
        from pyxcp.config import PyXCP, set_application
        from pyxcp.daq_stim import DaqList, DaqOnlinePolicy
        from pyxcp.master import Master

        class Count(DaqOnlinePolicy):  # type: ignore[misc]
            rows = 0

            def initialize(self) -> None:
                pass

            def finalize(self) -> None:
                pass

            def on_daq_list(self, *_: object) -> None:
                Count.rows += 1

        app = PyXCP()
        app.config_file = str(config)
        app.start()
        set_application(app)
        address = {v.name: v.address for v in VARIABLES}
        measured = [(n, address[n], 0, "F32") for n in DAQ_SIGNALS]
        self.policy = Count([DaqList("rig", 0, False, True, measured, prescaler=prescaler)])
        self.counter = Count
        self.bus = open_bus(BusConfig("udp_multicast", GROUP, {"port": port, "hop_limit": 0}))
        self.master = Master(
            app.transport.layer, config=app, policy=self.policy, transport_layer_interface=self.bus
        )
        self.master.__enter__()

    def start(self) -> None:
        self.master.connect()
        self.policy.setup()
        self.policy.start()

    @property
    def rows(self) -> int:
        return int(self.counter.rows)

    def close(self) -> None:
        from pyxcp.config import reset_application

        try:
            self.policy.stop()
            self.master.disconnect()
        except Exception as exc:  # the slave may be gone already: only the figures matter
            print(f"  (pyxcp at the end: {type(exc).__name__})", file=sys.stderr)
        try:
            self.master.__exit__(None, None, None)
        finally:
            self.bus.shutdown()
            reset_application()


class _RawMaster:
    """The same DAQ list set up by this script over the bench's bus (the request sequence pyxcp
    sends, ODT 0 the timestamp and one float per further ODT), then left running with nobody
    reading the DAQ frames: the slave's and the bus's share of the cost without a master
    process competing for the two cores."""

    def __init__(self, bus: Any, prescaler: int = 1) -> None:
        self.bus = bus
        self.prescaler = prescaler

    def request(self, packet: bytes) -> bytes:
        self.bus.send(can.Message(arbitration_id=0x7E0, data=packet, is_extended_id=False))
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            msg = self.bus.recv(0.1)
            if msg is not None and msg.arbitration_id == 0x7E1 and msg.data[0] in (0xFF, 0xFE):
                if msg.data[0] != 0xFF:
                    raise SystemExit(f"bench_xcp: {packet.hex()} answered {bytes(msg.data).hex()}")
                return bytes(msg.data)
        raise SystemExit(f"bench_xcp: no answer to {packet.hex()}")

    def start(self) -> None:
        address = {v.name: v.address for v in VARIABLES}
        ask = self.request
        ask(bytes((Cmd.CONNECT, 0)))
        ask(bytes((Cmd.FREE_DAQ,)))
        ask(xcp.REQ_ALLOC_DAQ.pack(Cmd.ALLOC_DAQ, 1))
        ask(xcp.REQ_ALLOC_ODT.pack(Cmd.ALLOC_ODT, 0, 1 + len(DAQ_SIGNALS)))
        ask(xcp.REQ_ALLOC_ODT_ENTRY.pack(Cmd.ALLOC_ODT_ENTRY, 0, 0, 0))
        for j in range(len(DAQ_SIGNALS)):
            ask(xcp.REQ_ALLOC_ODT_ENTRY.pack(Cmd.ALLOC_ODT_ENTRY, 0, j + 1, 1))
        for j, name in enumerate(DAQ_SIGNALS):
            ask(xcp.REQ_SET_DAQ_PTR.pack(Cmd.SET_DAQ_PTR, 0, j + 1, 0))
            ask(xcp.REQ_WRITE_DAQ.pack(Cmd.WRITE_DAQ, 0xFF, 4, 0, address[name]))
        mode = xcp.REQ_SET_DAQ_LIST_MODE.pack(Cmd.SET_DAQ_LIST_MODE, 0x10, 0, 0, self.prescaler, 0)
        ask(mode)
        ask(xcp.REQ_START_STOP_DAQ_LIST.pack(Cmd.START_STOP_DAQ_LIST, 1, 0))

    @property
    def rows(self) -> int:
        return 0  # nobody reads them: the controller's exit report counts what it sent

    def close(self) -> None:
        try:
            self.request(bytes((Cmd.START_STOP_SYNCH, 0)))
            self.request(bytes((Cmd.DISCONNECT,)))
        except SystemExit as exc:  # the slave may be gone already: only the figures matter
            print(f"  (raw master at the end: {exc})", file=sys.stderr)


def rig_run(args: argparse.Namespace, db: Any, daq: bool, workdir: Path) -> dict[str, Any]:
    """One `bench up` run, with or without the DAQ list (module docstring, part 1)."""
    port = random.Random().randrange(40000, 60000)
    bus_args = ["--interface", "udp_multicast", "--channel", GROUP,
                "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip
    logs = workdir / "logs"
    argv = [sys.executable, "-m", "bench", "up", "--quiet", "--duration",
            str(args.warmup + args.window + 60), "--log-dir", str(logs), *bus_args]  # fmt: skip
    for arg in args.node_arg:
        argv += [f"--plant-arg={arg}", f"--ecu-arg={arg}", f"--ctrl-arg={arg}"]
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT), PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=REPO_ROOT)  # fmt: skip
    pids: dict[str, int] = {}
    seen = threading.Event()
    err_lines: list[str] = []

    def read_stderr() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            err_lines.append(line)
            m = PIDS_RE.search(line)
            if m and not pids:
                pids.update({n: int(pid) for n, pid in PID_RE.findall(m.group(1))})
                seen.set()

    threading.Thread(target=read_stderr, daemon=True).start()
    bus = open_bus(BusConfig("udp_multicast", GROUP, {"port": port, "hop_limit": 0}))
    master: _Master | _RawMaster | None = None
    try:
        if not seen.wait(120):
            raise SystemExit(f"bench_xcp: bench up did not start: {''.join(err_lines)[-800:]}")
        status = {db.message(signals.STATUS_MESSAGE_OF_NODE[n]).frame_id for n in pids}
        heard: set[int] = set()
        deadline = time.monotonic() + 120
        while heard != status and time.monotonic() < deadline:
            msg = bus.recv(0.2)
            if msg is not None and msg.arbitration_id in status:
                heard.add(msg.arbitration_id)
        if heard != status:
            raise SystemExit("bench_xcp: not every node's heartbeat was heard")
        if daq:
            if args.master == "raw":
                master = _RawMaster(bus, int(args.prescaler))
            else:
                config = pyxcp_config(workdir / "pyxcp_conf.py", port)
                master = _Master(config, port, int(args.prescaler))
            master.start()
        time.sleep(args.warmup)
        bus.send(FrameCodec(db, signals.BENCH_CTRL).encode({"Command": int(Command.RESET_STATS)}))
        rows0 = master.rows if master else 0
        t0, cpu0, own0 = time.monotonic(), {n: cpu_ticks(p) for n, p in pids.items()}, own_cpu_s()
        time.sleep(args.window)
        t1, cpu1, own1 = time.monotonic(), {n: cpu_ticks(p) for n, p in pids.items()}, own_cpu_s()
        rows = (master.rows if master else 0) - rows0
        proc.send_signal(signal.SIGINT)  # stop while the list runs: the reports cover it
        proc.wait(timeout=120)
    finally:
        if master is not None:
            master.close()
        bus.shutdown()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    stdout = proc.stdout.read() if proc.stdout else ""
    totals = {n: json.loads((logs / f"{n.lower()}-totals.json").read_text()) for n in pids}
    cpu = {
        n: (cpu1[n] - cpu0[n]) / CLK_TCK / (t1 - t0)  # type: ignore[operator]
        for n in pids
        if cpu0[n] is not None and cpu1[n] is not None
    }
    plant, ctrl = totals["PLANT"], totals["CTRL"]
    return {
        "daq": daq,
        "window_s": t1 - t0,
        "plant_overruns": plant["overruns"],
        "plant_steps": plant["steps"],
        "plant_turnaround_p99_ms": plant["turnaround_p99_ms"],
        "ecu_overruns": totals["ECU"]["overruns"],
        "ctrl_overruns": ctrl["overruns"],
        "ctrl_hop_p99_ms": ctrl["turnaround_p99_ms"],
        "ctrl_hop_p50_ms": ctrl["turnaround_p50_ms"],
        "cpu_s_per_s": cpu,
        "master_cpu_s_per_s": (own1 - own0) / (t1 - t0) if daq else 0.0,
        "daq_samples": rows,
        "daq_samples_per_s": rows / (t1 - t0),
        "xcp": ctrl["xcp"],
        "summary": stdout.strip(),
    }


def rig(args: argparse.Namespace, db: Any) -> dict[str, Any]:
    order = []
    for k in range(args.pairs):
        order += [False, True] if k % 2 == 0 else [True, False]
    runs = []
    with tempfile.TemporaryDirectory(prefix="bench_xcp_") as tmp:
        for i, daq in enumerate(order):
            print(f"rig run {i + 1}/{len(order)}: {'with' if daq else 'without'} the DAQ list",
                  file=sys.stderr, flush=True)  # fmt: skip
            runs.append(rig_run(args, db, daq, Path(tmp) / f"run{i}"))
    return {
        "window_s": args.window,
        "warmup_s": args.warmup,
        "node_args": args.node_arg,
        "signals": list(DAQ_SIGNALS),
        "prescaler": int(args.prescaler),
        "master": args.master,
        "runs": runs,
        "without": aggregate([r for r in runs if not r["daq"]]),
        "with": aggregate([r for r in runs if r["daq"]]),
    }


def aggregate(runs: list[dict[str, Any]]) -> dict[str, float]:
    """Means over the runs of one kind (overruns summed over their windows, as a share)."""
    if not runs:
        return {}
    nominal_steps = sum(r["window_s"] * PLANT_STEPS_PER_S for r in runs)
    out = {
        "plant_overruns": sum(r["plant_overruns"] for r in runs) / len(runs),
        "plant_overrun_share": sum(r["plant_overruns"] for r in runs) / nominal_steps,
        "plant_turnaround_p99_ms": statistics.fmean(r["plant_turnaround_p99_ms"] for r in runs),
        "ecu_overruns": sum(r["ecu_overruns"] for r in runs) / len(runs),
        "ctrl_overruns": sum(r["ctrl_overruns"] for r in runs) / len(runs),
        "ctrl_hop_p50_ms": statistics.fmean(r["ctrl_hop_p50_ms"] for r in runs),
        "ctrl_hop_p99_ms": statistics.fmean(r["ctrl_hop_p99_ms"] for r in runs),
        "master_cpu_s_per_s": statistics.fmean(r["master_cpu_s_per_s"] for r in runs),
        "daq_samples_per_s": statistics.fmean(r["daq_samples_per_s"] for r in runs),
    }
    for node in ("PLANT", "ECU", "CTRL"):
        values = [r["cpu_s_per_s"][node] for r in runs if node in r["cpu_s_per_s"]]
        out[f"cpu_{node.lower()}_s_per_s"] = statistics.fmean(values) if values else math.nan
    return out


def every(prescaler: int) -> str:
    if prescaler == 1:
        return "at every control step (2 ms)"
    return f"at every {prescaler}th control step ({2 * prescaler} ms, prescaler {prescaler})"


def print_rig(result: dict[str, Any]) -> None:
    a, b = result["without"], result["with"]
    print(
        f"rig: bench up on udp_multicast, {len(result['runs'])} runs of {result['window_s']:g} s "
        f"(after {result['warmup_s']:g} s), a DAQ list of {len(result['signals'])} float32 "
        f"signals {every(result['prescaler'])} or none; master: "
        + ("pyxcp in this process" if result["master"] == "pyxcp" else "none reading (raw setup)")
    )
    due = 500 / result["prescaler"]
    print(f"  {'':34} {'without':>10} {'with DAQ':>10} {'ratio':>7}")
    rows = [
        ("plant overruns per run", "plant_overruns", ".0f"),
        ("plant overruns, share of 1 kHz steps", "plant_overrun_share", ".2%"),
        ("plant turnaround p99 [ms]", "plant_turnaround_p99_ms", ".2f"),
        ("ECU overruns per run", "ecu_overruns", ".0f"),
        ("controller overruns", "ctrl_overruns", ".0f"),
        ("controller hop p50 [ms]", "ctrl_hop_p50_ms", ".3f"),
        ("controller hop p99 [ms]", "ctrl_hop_p99_ms", ".3f"),
        ("CPU plant [s/s]", "cpu_plant_s_per_s", ".3f"),
        ("CPU ECU [s/s]", "cpu_ecu_s_per_s", ".3f"),
        ("CPU controller [s/s]", "cpu_ctrl_s_per_s", ".3f"),
        ("CPU master (this script) [s/s]", "master_cpu_s_per_s", ".3f"),
        (f"DAQ samples received per s ({due:g} due)", "daq_samples_per_s", ".0f"),
    ]
    for label, key, spec in rows:
        x, y = a.get(key, math.nan), b.get(key, math.nan)
        ratio = f"{y / x:7.2f}" if x and math.isfinite(x) and math.isfinite(y) else f"{'-':>7}"
        print(f"  {label:34} {x:>10{spec}} {y:>10{spec}} {ratio}")
    for r in result["runs"]:
        print(
            f"  run {'with' if r['daq'] else 'without':7}: plant overruns {r['plant_overruns']}, "
            f"hop p99 {r['ctrl_hop_p99_ms']:.3f} ms, CPU ctrl {r['cpu_s_per_s'].get('CTRL', 0):.3f}"
            f" s/s, DAQ {r['daq_samples_per_s']:.0f}/s"
        )


def print_bus(results: dict[str, Any], db: Any) -> None:
    classic, fd = results["classic"], results["fd"]
    load_n, load_w = db.bus_load(500_000, stuffing="none"), db.bus_load(500_000, stuffing="worst")
    print(
        f"bus at 500 kbit/s (real CAN; udp_multicast and vcan have no bit rate): the DBC's loop "
        f"{load_n:.1%}-{load_w:.1%}; the {SIGNALS}-float DAQ list at 2 ms adds "
        f"{classic['bus_share_nominal']:.0%}-{classic['bus_share_worst']:.0%} (classic, "
        f"{classic['packets_per_event']} frames per event): it does not fit; with prescaler 5 "
        f"(10 ms) {classic['bus_share_nominal'] / 5:.0%}-{classic['bus_share_worst'] / 5:.0%}; "
        f"on CAN FD (500 kbit/s / 2 Mbit/s, one {fd['frame_lengths'][0]}-byte frame) "
        f"{fd['bus_share_nominal']:.0%}-{fd['bus_share_worst']:.0%}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = OneLineArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--window",
        type=bounded(0, 3600, "s", low_open=True),
        default=20.0,
        help="rig: measured s per run (20)",
    )
    parser.add_argument(
        "--warmup", type=bounded(0, 600, "s"), default=3.0, help="rig: s before the window (3)"
    )
    parser.add_argument(
        "--pairs",
        type=bounded(1, 50, integer=True),
        default=2,
        help="rig: pairs of runs, A B B A (2)",
    )
    parser.add_argument(
        "--prescaler",
        type=bounded(1, 255, integer=True),
        default=1,
        help="rig: the DAQ list's prescaler: 1 every control step (2 ms), 5 every 10 ms (1)",
    )
    parser.add_argument(
        "--master",
        choices=("pyxcp", "raw"),
        default="pyxcp",
        help="rig: pyxcp in this process receiving the DAQ list (default), or the list set up "
        "over the bench's bus and left unread (the slave's cost without a master's CPU)",
    )
    parser.add_argument("--no-rig", action="store_true", help="only the per-event figures")
    parser.add_argument("--no-micro", action="store_true", help="only the rig runs")
    parser.add_argument(
        "--node-arg", action="append", default=[], metavar="ARG",
        help="extra argument for every node, e.g. --node-arg=--rt-priority=10",
    )  # fmt: skip
    parser.add_argument(
        "--events",
        type=bounded(8, 10_000_000, integer=True),
        default=20_000,
        help="micro: events per run",
    )
    parser.add_argument(
        "--repeats", type=bounded(1, 100, integer=True), default=3, help="micro: runs, best kept"
    )
    parser.add_argument("--json", type=Path, default=REPO_ROOT / "bench-results" / "xcp.json")
    args = parser.parse_args(argv)

    db = load_database()
    results: dict[str, Any] = {
        "machine": platform.platform(),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "load_average_at_start": os.getloadavg(),
        "signals": SIGNALS,
        "dbc_load_500k": {
            "nominal": db.bus_load(500_000, stuffing="none"),
            "worst": db.bus_load(500_000, stuffing="worst"),
        },
    }
    if not args.no_rig:
        results["rig"] = rig(args, db)
        print_rig(results["rig"])
    if not args.no_micro:
        micro_results = micro(args, db)
        results.update(micro_results)
        print_micro(micro_results)
        print_bus(micro_results, db)
    results["load_average_at_end"] = os.getloadavg()
    print(
        f"load average at start {results['load_average_at_start'][0]:.1f}, at end "
        f"{results['load_average_at_end'][0]:.1f} ({results['cpus']} CPUs)"
    )
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
