#!/usr/bin/env python
"""Real-time benchmarks of the rig (a benchmark, not a test), for two profiles:

* ``default``: dbc/suspension.dbc as it is (sensors, command and state every 2 ms);
* ``1khz``: a temporary copy with GenMsgCycleTime 1 for SENS_ACCEL, SENS_LOAD_TRAVEL, DAMPER_CMD
  and DAMPER_STATE (the plant steps at 1 ms, so 1 ms is the shortest sensor period).

For each profile:

1. loop lateness against the floor: ``bench latency`` (floor and the plant loop at 1 kHz with
   the profile's DBC, interleaved in one run) — p50/p99/max and the ratio;
2. a real ``bench up`` run over udp_multicast on this host (hop limit 0, a random port), with
   ``--record``: the plant's closed-loop turnaround from its status frames (page 3, as the
   summary shows it) and, as a cross-check, the same chain measured on the recording (sensor
   frame on the bus -> the first DAMPER_STATE echoing its counter); lateness and overruns from
   the status frames; bus load of the recording against the DBC computation (at 500 kbit/s and
   1 Mbit/s); CPU per node (user + sys seconds per second of run, from /proc/<pid>/stat of the
   node processes whose pids `bench up` prints), sampled after a warm-up.

Writes JSON (--json, default bench-results/rt.json) and prints a short table.
Usage: python scripts/bench_rt.py [--quick] [--duration S] [--latency-duration S]
       [--profiles default,1khz] [--node-arg=--rt-priority=10 ...] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import random
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import numpy as np  # noqa: E402

from bench.analysis import busload  # noqa: E402
from bench.contract.dbc import BenchDatabase, load_database, write_loop_profile  # noqa: E402
from bench.runtime.logs import read_log  # noqa: E402

PROFILES = ("default", "1khz")
TARGETS = {
    "lateness_p99_ratio_max": 1.5,
    "overrun_share_max": 0.001,
    "turnaround_p50_cycles_max": 2,
    "turnaround_p99_cycles_max": 4,
    "cpu_per_node_max": 0.15,
    "busload_ratio_tolerance": 0.05,
}
CLK_TCK = os.sysconf("SC_CLK_TCK")
PIDS_RE = re.compile(r"^bench up: nodes (.*)$")
PID_RE = re.compile(r"(PLANT|ECU|CTRL) \(pid (\d+)\)")


def write_1khz_dbc(source: Path, target: Path) -> Path:
    """A copy of the DBC with GenMsgCycleTime 1 for the four messages of the loop."""
    return write_loop_profile(source, target, 1)


def bus_args() -> list[str]:
    """A private udp_multicast bus on this host (hop limit 0: nothing leaves the machine)."""
    port = random.Random().randrange(40000, 60000)
    return ["--interface", "udp_multicast", "--channel", "239.192.77.1",
            "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip


def child_env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(REPO_ROOT), PYTHONUNBUFFERED="1")


def run_latency(dbc: Path, duration_s: float, node_args: list[str], out: Path) -> dict[str, Any]:
    """`bench latency` for the profile's DBC; its JSON."""
    argv = [sys.executable, "-m", "bench", "latency", "--duration", str(duration_s),
            "--dbc", str(dbc), "--json", str(out), *node_args]  # fmt: skip
    proc = subprocess.run(argv, capture_output=True, text=True, env=child_env(), cwd=REPO_ROOT,
                          timeout=duration_s * 4 + 120)  # fmt: skip
    if proc.returncode != 0:
        raise SystemExit(f"bench_rt: bench latency failed: {proc.stderr.strip()[-500:]}")
    print(proc.stdout.rstrip())
    result: dict[str, Any] = json.loads(out.read_text())
    return result


def cpu_ticks(pid: int) -> int | None:
    """utime + stime of a process in clock ticks (None once it is gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2 :].split()
    return int(fields[11]) + int(fields[12])  # fields 14 and 15 of proc(5)


def run_rig(dbc: Path, duration_s: float, node_args: list[str], workdir: Path) -> dict[str, Any]:
    """One `bench up` run with a recording; CPU per node sampled from /proc while it runs."""
    record = workdir / "run.log"
    argv = [sys.executable, "-m", "bench", "up", "--duration", str(duration_s), "--quiet",
            "--record", str(record), "--log-dir", str(workdir / "logs"), "--dbc", str(dbc),
            *bus_args()]  # fmt: skip
    for arg in node_args:
        argv += [f"--plant-arg={arg}", f"--ecu-arg={arg}", f"--ctrl-arg={arg}"]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=child_env(), cwd=REPO_ROOT)  # fmt: skip
    pids: dict[str, int] = {}
    stderr_lines: list[str] = []
    seen_pids = threading.Event()

    def read_stderr() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            stderr_lines.append(line)
            m = PIDS_RE.search(line)
            if m and not pids:
                pids.update({name: int(pid) for name, pid in PID_RE.findall(m.group(1))})
                seen_pids.set()

    reader = threading.Thread(target=read_stderr, daemon=True)
    reader.start()
    samples: list[tuple[float, dict[str, int | None]]] = []
    while not seen_pids.wait(0.1):
        if proc.poll() is not None:
            break
    while proc.poll() is None:
        samples.append((time.time(), {name: cpu_ticks(pid) for name, pid in pids.items()}))
        time.sleep(0.25)
    stdout, _ = proc.communicate(timeout=duration_s + 120)
    reader.join(5)
    if proc.returncode != 0:
        raise SystemExit(
            f"bench_rt: bench up failed ({proc.returncode}): {''.join(stderr_lines)[-800:]}"
        )
    if not pids:  # the CPU figures need them: a changed start-up line must not pass unseen
        raise SystemExit(f"bench_rt: bench up printed no 'nodes ... (pid N)' line: "
                         f"{''.join(stderr_lines)[-800:]}")  # fmt: skip
    return {"summary": stdout.strip(), "pids": pids, "cpu_samples": samples,
            "record": str(record), "argv": argv[1:]}  # fmt: skip


def cpu_per_node(
    samples: list[tuple[float, dict[str, int | None]]], t_from: float, t_to: float
) -> dict[str, float]:
    """user + sys seconds per second of each node between the samples nearest inside
    [t_from, t_to] (wall-clock times, as the recording's timestamps)."""
    inside = [s for s in samples if t_from <= s[0] <= t_to]
    if len(inside) < 2:
        return {}
    (t_a, a), (t_b, b) = inside[0], inside[-1]
    out = {}
    for name in a:
        ta, tb = a[name], b.get(name)
        if ta is not None and tb is not None:
            out[name] = (tb - ta) / CLK_TCK / (t_b - t_a)
    return out


def percentiles_ms(values_s: list[float]) -> dict[str, float]:
    if not values_s:
        return {"count": 0, "p50_ms": math.nan, "p99_ms": math.nan, "max_ms": math.nan}
    arr = np.asarray(values_s) * 1e3
    p50, p99 = np.percentile(arr, [50.0, 99.0])
    return {"count": int(arr.size), "p50_ms": float(p50), "p99_ms": float(p99),
            "max_ms": float(arr.max())}  # fmt: skip


def analyze_recording(db: BenchDatabase, record: Path, bitrates: list[int]) -> dict[str, Any]:
    """Turnaround (status frames and bus-side), lateness and overruns, bus load vs the DBC."""
    frames = read_log(record)
    sens_id = db.message("SENS_ACCEL").frame_id
    state_id = db.message("DAMPER_STATE").frame_id
    status_id = db.message("PLANT_STATUS").frame_id
    decode = db.db.decode_message
    published: dict[int, float] = {}
    last_echo: int | None = None
    bus_side: list[float] = []
    pages: dict[int, dict[str, Any]] = {}
    first_sens_t: float | None = None
    stopping_t: float | None = None
    for f in frames:
        fid = f.arbitration_id
        if fid == sens_id:
            published[f.data[1] & 0x0F] = f.timestamp
            if first_sens_t is None:
                first_sens_t = f.timestamp
        elif fid == state_id:
            values = decode(fid, f.data, decode_choices=False)
            echo = int(values["EchoSensorCounter"])
            if echo != last_echo:
                last_echo = echo
                t_pub = published.pop(echo, None)
                if t_pub is not None:
                    bus_side.append(f.timestamp - t_pub)
        elif fid == status_id:
            values = decode(fid, f.data, decode_choices=False)
            page = int(values["Page"])
            if int(values["NodeState"]) != 4:  # not STOPPING: steady-state figures
                pages[page] = {k: float(v) for k, v in values.items()}  # type: ignore[arg-type]
            elif stopping_t is None:
                stopping_t = f.timestamp
    p0, p1, p3 = pages.get(0, {}), pages.get(1, {}), pages.get(3, {})
    steps = p0.get("StepCount", math.nan)
    overruns = p0.get("Overruns", math.nan)
    if not frames or first_sens_t is None:
        raise SystemExit(f"bench_rt: {record} has no sensor frames: the plant never ran")
    # Steady state: 1 s after the plant's first sample, to 0.5 s before the plant stopped.
    t_from = first_sens_t + 1.0
    t_to = (stopping_t or frames[-1].timestamp) - 0.5
    skip_s = t_from - frames[0].timestamp
    trim_s = frames[-1].timestamp - t_to
    loads = {}
    for bitrate in bitrates:
        stats = busload.analyze(frames, bitrate, db, skip_s=skip_s, trim_s=trim_s)
        loads[str(bitrate)] = {
            "live_nominal": stats.load_nominal,
            "live_worst": stats.load_worst,
            "dbc_nominal": stats.dbc_load_nominal,
            "dbc_worst": stats.dbc_load_worst,
            "ratio_nominal": stats.load_ratio_nominal,
            "ratio_worst": stats.load_ratio_worst,
            "window_s": stats.duration_s,
            "error_frames": stats.error_frames,
            "rate_ratio": {m.name: m.rate_ratio for m in stats.messages if m.dbc_rate_hz},
        }
    return {
        "turnaround_status_ms": {
            "p50_ms": p3.get("TurnaroundP50", math.nan),
            "p99_ms": p3.get("TurnaroundP99", math.nan),
            "max_ms": p3.get("TurnaroundMax", math.nan),
        },
        "turnaround_bus_ms": percentiles_ms(bus_side),
        "plant_steps": steps,
        "plant_overruns": overruns,
        "plant_overrun_share": overruns / steps if steps else math.nan,
        "plant_lateness_status_us": {
            "p99_us": p1.get("LatenessP99", math.nan),
            "max_us": p1.get("LatenessMax", math.nan),
        },
        "busload": loads,
        "steady_window": [t_from, t_to],
    }


def profile_run(name: str, dbc: Path, args: argparse.Namespace, workdir: Path) -> dict[str, Any]:
    db = load_database(dbc)
    cycle_ms = db.cycle_time_s("DAMPER_CMD") * 1e3
    print(f"\n== profile {name}: {dbc.name}, command cycle {cycle_ms:g} ms")
    latency = run_latency(dbc, args.latency_duration, args.node_arg, workdir / "latency.json")
    rig = run_rig(dbc, args.duration, args.node_arg, workdir)
    rec = analyze_recording(db, Path(rig["record"]), [500_000, 1_000_000])
    t_from, t_to = rec["steady_window"]
    rig["cpu_s_per_s"] = cpu_per_node(rig.pop("cpu_samples"), t_from + args.warmup, t_to)
    return {
        "dbc": str(dbc),
        "command_cycle_ms": cycle_ms,
        "latency": latency,
        "rig": {k: v for k, v in rig.items() if k != "record"},
        **rec,
    }


def fmt(value: float, spec: str = ".2f") -> str:
    return format(value, spec) if isinstance(value, (int, float)) and math.isfinite(value) else "-"


def table(results: dict[str, Any]) -> str:
    """The short table: one block per profile, each line a target."""
    lines = []
    for name, r in results["profiles"].items():
        lat = r["latency"]
        cyc = r["command_cycle_ms"]
        ts, tb = r["turnaround_status_ms"], r["turnaround_bus_ms"]
        lines.append(f"profile {name} (command cycle {cyc:g} ms), {results['duration_s']:g} s rig")
        lines.append(
            f"  lateness p99 at 1 kHz: plant {fmt(lat['plant']['p99_us'], '.0f')} us / floor "
            f"{fmt(lat['floor']['p99_us'], '.0f')} us = {fmt(lat['ratio']['p99'])} (target <= "
            f"{TARGETS['lateness_p99_ratio_max']}); p50 ratio {fmt(lat['ratio']['p50'])}, max "
            f"ratio {fmt(lat['ratio']['max'])}"
        )
        lines.append(
            f"  overruns in the rig: {fmt(r['plant_overruns'], '.0f')} of "
            f"{fmt(r['plant_steps'], '.0f')} steps = {fmt(r['plant_overrun_share'] * 100, '.3f')}% "
            f"(target < 0.1%)"
        )
        lines.append(
            f"  turnaround (plant status) p50/p99/max {fmt(ts['p50_ms'], '.1f')}/"
            f"{fmt(ts['p99_ms'], '.1f')}/{fmt(ts['max_ms'], '.1f')} ms = "
            f"{fmt(ts['p50_ms'] / cyc, '.1f')}/{fmt(ts['p99_ms'] / cyc, '.1f')} cycles (target "
            f"<= 2/4); on the bus {fmt(tb['p50_ms'], '.1f')}/{fmt(tb['p99_ms'], '.1f')}/"
            f"{fmt(tb['max_ms'], '.1f')} ms"
        )
        for bitrate, load in r["busload"].items():
            pct = {k: fmt(load[k] * 100, ".1f") for k in
                   ("live_nominal", "live_worst", "dbc_nominal", "dbc_worst")}  # fmt: skip
            lines.append(
                f"  bus load at {int(bitrate) // 1000} kbit/s: live {pct['live_nominal']}% / "
                f"worst {pct['live_worst']}%, DBC {pct['dbc_nominal']}% / {pct['dbc_worst']}%, "
                f"ratio {fmt(load['ratio_nominal'], '.3f')} (target 1 +- 0.05)"
            )
        cpu = r["rig"]["cpu_s_per_s"]
        lines.append(
            "  CPU per node (s/s): "
            + ", ".join(f"{n} {fmt(cpu.get(n, math.nan), '.3f')}" for n in ("PLANT", "ECU", "CTRL"))
            + f" (target <= {TARGETS['cpu_per_node_max']})"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short smoke run (a few seconds)")
    parser.add_argument("--duration", type=float, help="rig seconds per profile (30; quick 4)")
    parser.add_argument(
        "--latency-duration", type=float, help="bench latency seconds per profile (20; quick 1)"
    )
    parser.add_argument(
        "--warmup", type=float, help="CPU: skip this many s of steady state (2; quick 0.5)"
    )
    parser.add_argument("--profiles", default=",".join(PROFILES), help="default,1khz")
    parser.add_argument(
        "--node-arg", action="append", default=[], metavar="ARG",
        help="extra argument for every node and bench latency, e.g. --node-arg=--rt-priority=10",
    )  # fmt: skip
    parser.add_argument("--json", type=Path, default=REPO_ROOT / "bench-results" / "rt.json")
    args = parser.parse_args(argv)
    args.duration = args.duration or (4.0 if args.quick else 30.0)
    args.latency_duration = args.latency_duration or (1.0 if args.quick else 20.0)
    args.warmup = args.warmup if args.warmup is not None else (0.5 if args.quick else 2.0)
    profiles = [p.strip() for p in args.profiles.split(",") if p.strip()]
    for p in profiles:
        if p not in PROFILES:
            parser.error(f"unknown profile {p!r}; choose from {', '.join(PROFILES)}")
    results: dict[str, Any] = {
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "loadavg": os.getloadavg(),
        },
        "quick": args.quick,
        "duration_s": args.duration,
        "latency_duration_s": args.latency_duration,
        "node_args": args.node_arg,
        "targets": TARGETS,
        "profiles": {},
    }
    with tempfile.TemporaryDirectory(prefix="bench-rt-") as tmp:
        for name in profiles:
            workdir = Path(tmp) / name
            workdir.mkdir()
            dbc = load_database().path
            if name == "1khz":
                dbc = write_1khz_dbc(dbc, workdir / "suspension_1khz.dbc")
            results["profiles"][name] = profile_run(name, dbc, args, workdir)
    results["machine"]["loadavg_after"] = os.getloadavg()
    print()
    print(table(results))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
