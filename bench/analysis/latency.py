"""This machine's scheduling floor, measured as cyclictest does, against the plant loop's
lateness at its rate, in the same run (`bench latency`).

Floor: an empty loop sleeping to absolute deadlines at the interval (a `FixedRateLoop` on a
`MonotonicClock` with the nodes' spin window), recording how late each wake-up is; no work per
tick, as cyclictest's measuring thread. Plant: a real `rt_plant` node (quarter car, road,
sensors, frame encoding, status frames) in this process on python-can's ``virtual`` bus, stepping
on the same kind of loop at the same rate. The two alternate in blocks of ``block_s`` (ABBA
order), so both see the same load of a noisy machine and their ratio means something. Both run
with the real-time options the caller applied to this process. With an FMU (``fmu``), a third
loop joins them: the same plant node stepping the FMU as its plant (rt_plant.fmu_plant), in
the order floor, plant, FMU plant, FMU plant, plant, floor. Where cyclictest (Debian
rt-tests) is installed it can run afterwards for as many loops as the floor had ticks.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import threading
from typing import Any

DEFAULT_BLOCK_S = 0.5
CYCLICTEST_HIST_US = 20_000
"""Histogram range of cyclictest in us (-h): wake-ups later than that count as overflows."""


def lateness_figures(values_ns: Any, overruns: int = 0) -> dict[str, float]:
    """count, p50/p99/max/mean in us (numpy's default percentile method) and overruns."""
    import numpy as np

    arr = np.asarray(values_ns, dtype=np.float64)
    if arr.size == 0:
        return {"count": 0, "p50_us": math.nan, "p99_us": math.nan, "max_us": math.nan,
                "mean_us": math.nan, "overruns": overruns}  # fmt: skip
    p50, p99 = np.percentile(arr, [50.0, 99.0])
    return {
        "count": int(arr.size),
        "p50_us": float(p50) / 1e3,
        "p99_us": float(p99) / 1e3,
        "max_us": float(arr.max()) / 1e3,
        "mean_us": float(arr.mean()) / 1e3,
        "overruns": overruns,
    }


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 and math.isfinite(a) and math.isfinite(b) else math.nan


def measure(
    duration_s: float,
    rate_hz: float,
    road: str,
    spin_us: float = 0.0,
    dbc: str | None = None,
    block_s: float = DEFAULT_BLOCK_S,
    fmu: str | None = None,
    fmu_map: str | None = None,
) -> dict[str, Any]:
    """Floor and plant-loop lateness, interleaved; returns figures in us and their ratios.

    The plant drives `road` (a make_road spec) and steps at ``1 / rate_hz`` (its sensor
    period, from the DBC, must be a whole number of steps). ``block_s`` is capped so one block
    fits the lateness window (4096 ticks). ``fmu`` (and its ``fmu_map``; None: the map it
    carries): also the plant node with that FMU as its plant, interleaved with the other two
    ("fmu_plant", "ratio_fmu" in the result).
    """
    import can
    import numpy as np

    from bench.contract.dbc import load_database
    from bench.contract.errors import ConfigError
    from bench.runtime.clock import DEFAULT_STATS_WINDOW, FixedRateLoop, MonotonicClock
    from rt_plant.node import PlantNode, make_plant, plant_road

    period_ns = round(1e9 / rate_hz)
    if period_ns < 10_000:
        raise ConfigError(f"--rate {rate_hz:g} Hz is above the 100 kHz this can measure")
    spin_ns = round(spin_us * 1e3)
    ticks_per_block = max(1, min(DEFAULT_STATS_WINDOW, round(block_s * 1e9 / period_ns)))
    loops = ["floor", "plant", *(["fmu"] if fmu is not None else [])]
    order = [*loops, *reversed(loops)]  # ABBA: floor, plant, plant, floor (with an FMU: ABCCBA)
    blocks = max(len(order), math.ceil(duration_s * 1e9 / period_ns / ticks_per_block))
    blocks += -blocks % len(order)  # as many blocks of each loop
    db = load_database(dbc)
    step_s = period_ns / 1e9
    fmu_plant = make_plant(fmu, fmu_map, step_s) if fmu is not None else None
    bus = can.Bus(interface="virtual", channel=f"bench-latency-{os.getpid()}")
    nodes: dict[str, PlantNode] = {}
    try:
        nodes["plant"] = PlantNode(
            db, bus, plant_road(road, None), step_s=step_s, overrun="catch_up", spin_ns=spin_ns,
        )  # fmt: skip
        if fmu_plant is not None:
            own = fmu_plant.makes_own_road
            nodes["fmu"] = PlantNode(
                db, bus, plant_road(None if own else road, fmu_plant), step_s=step_s,
                overrun="catch_up", spin_ns=spin_ns, plant=fmu_plant,
            )  # fmt: skip
        floor_loop = FixedRateLoop(period_ns, MonotonicClock(spin_ns), "catch_up", name="floor")
        per_loop = blocks // len(loops)
        values_ns = {name: np.zeros(per_loop * ticks_per_block, dtype=np.int64) for name in loops}
        counts = dict.fromkeys(loops, 0)
        overruns = dict.fromkeys(loops, 0)
        stop = threading.Event()
        for b in range(blocks):
            name = order[b % len(order)]
            n = counts[name]
            if name == "floor":
                clock = floor_loop.clock
                floor_loop.stats.reset()
                floor_loop.start(clock.now_ns() + period_ns)
                floor_ns = values_ns[name]
                for _ in range(ticks_per_block):
                    floor_ns[n] = floor_loop.wait_next().lateness_ns
                    n += 1
                counts[name] = n
                overruns[name] += floor_loop.overruns
            else:
                node = nodes[name]
                loop = node.loop
                loop.stats.reset()
                loop.start(loop.clock.now_ns() + period_ns)
                node.run(stop, (node.step_count + ticks_per_block) * node.step_s)
                values = loop.stats.window_values_ns()
                values_ns[name][n : n + len(values)] = values
                counts[name] = n + len(values)
                overruns[name] += loop.overruns
        failure = nodes["fmu"].failsafe_reason if "fmu" in nodes else None
    finally:
        for node in nodes.values():
            node.close()
        if fmu_plant is not None:
            fmu_plant.close()
        bus.shutdown()
    figures = {
        name: lateness_figures(values_ns[name][: counts[name]], overruns[name]) for name in loops
    }
    floor = figures["floor"]
    result: dict[str, Any] = {
        "rate_hz": 1e9 / period_ns,
        "duration_s": duration_s,
        "block_ticks": ticks_per_block,
        "spin_us": spin_us,
        "dbc": str(db.path),
        "floor": floor,
        "plant": figures["plant"],
        "ratio": _ratios(figures["plant"], floor),
    }
    if fmu is not None:
        result["fmu"] = str(fmu)
        result["fmu_plant"] = figures["fmu"]
        result["ratio_fmu"] = _ratios(figures["fmu"], floor)
        result["fmu_failsafe"] = failure
    return result


def _ratios(loop: dict[str, float], floor: dict[str, float]) -> dict[str, float]:
    return {k: _ratio(loop[f"{k}_us"], floor[f"{k}_us"]) for k in ("p50", "p99", "max")}


def _histogram_percentiles(counts: list[int], overflows: int, qs: tuple[float, ...]) -> list[float]:
    """Percentiles (us) from cyclictest's 1-us histogram; NaN where they fall in the overflow."""
    total = sum(counts) + overflows
    out = []
    for q in qs:
        target = q / 100.0 * total
        acc = 0
        value = math.nan
        for us, n in enumerate(counts):
            acc += n
            if acc >= target and n:
                value = float(us)
                break
        out.append(value)
    return out


def parse_cyclictest(stdout: str) -> dict[str, float]:
    """Figures of ``cyclictest -q -t1 -h N`` output: count, p50/p99 (histogram), max, mean us."""
    counts: list[int] = []
    fields: dict[str, int] = {}
    for line in stdout.splitlines():
        m = re.fullmatch(r"(\d{6})\s+(\d+)", line.strip())
        if m:
            counts.append(int(m.group(2)))
            continue
        m = re.match(r"# (Total|Min Latencies|Avg Latencies|Max Latencies|Histogram Overflows):"
                     r"\s+(\d+)", line)  # fmt: skip
        if m:
            fields[m.group(1)] = int(m.group(2))
    if "Max Latencies" not in fields:
        raise ValueError("no '# Max Latencies' line in the cyclictest output")
    overflows = fields.get("Histogram Overflows", 0)
    p50, p99 = _histogram_percentiles(counts, overflows, (50.0, 99.0))
    return {
        "count": sum(counts) + overflows,
        "p50_us": p50,
        "p99_us": p99,
        "max_us": float(fields["Max Latencies"]),
        "mean_us": float(fields.get("Avg Latencies", math.nan)),
        "min_us": float(fields.get("Min Latencies", math.nan)),
        "overflows": overflows,
    }


def run_cyclictest(
    loops: int, interval_us: int, priority: int | None, cpus: frozenset[int] | None
) -> dict[str, Any] | None:
    """Run cyclictest where installed (None where not). Without the privilege for memory
    locking or a real-time priority it runs again without -m, then without -p, and says so."""
    exe = shutil.which("cyclictest")
    if exe is None:
        return None
    base = [exe, "-q", "-t1", f"-i{interval_us}", f"-l{loops}", f"-h{CYCLICTEST_HIST_US}"]
    if cpus:
        base.append(f"-a{','.join(str(c) for c in sorted(cpus))}")
    attempts = []
    prio = [f"-p{priority}"] if priority else []
    attempts.append(([*base, "-m", *prio], "with -m" + (f" -p{priority}" if prio else "")))
    attempts.append(([*base, *prio], "without -m (mlockall refused)"))
    if prio:
        attempts.append((base, "without -m and -p (not permitted)"))
    timeout_s = loops * interval_us / 1e6 * 3 + 30
    last_error = ""
    for argv, note in attempts:
        try:
            proc = subprocess.run(argv, capture_output=True, text=True, timeout=timeout_s)
        except (OSError, subprocess.TimeoutExpired) as exc:
            return {"error": f"cyclictest failed: {exc}"}
        if proc.returncode == 0:
            try:
                figures: dict[str, Any] = parse_cyclictest(proc.stdout)
            except ValueError as exc:
                return {"error": str(exc)}
            figures["command"] = " ".join(["cyclictest", *argv[1:]])
            figures["note"] = note
            return figures
        last_error = (proc.stderr.strip().splitlines() or [f"exit {proc.returncode}"])[-1]
    return {"error": f"cyclictest failed: {last_error}"}


def _row(label: str, f: dict[str, Any]) -> str:
    return (
        f"{label:<30} {f['count']:>7} {f['p50_us']:>8.1f} {f['p99_us']:>8.1f} {f['max_us']:>8.1f}"
        + (f" {f['overruns']:>8}" if "overruns" in f else "")
    )


def format_report(result: dict[str, Any]) -> str:
    """The table `bench latency` prints."""
    lines = [
        f"bench latency: {result['rate_hz']:g} Hz, {result['duration_s']:g} s in blocks of "
        f"{result['block_ticks']} ticks (floor and plant interleaved); real time: {result['rt']}",
        f"{'':<30} {'ticks':>7} {'p50 us':>8} {'p99 us':>8} {'max us':>8} {'overruns':>8}",
        _row("floor (empty loop, wake-up)", result["floor"]),
        _row(f"plant loop ({result['rate_hz']:g} Hz step work)", result["plant"]),
    ]
    if "fmu_plant" in result:
        lines.append(_row("plant loop, FMU plant", result["fmu_plant"]))
    r = result["ratio"]
    lines.append(
        f"{'ratio plant / floor':<30} {'':>7} {r['p50']:>8.2f} {r['p99']:>8.2f} {r['max']:>8.2f}"
    )
    if "fmu_plant" in result:
        r = result["ratio_fmu"]
        lines.append(
            f"{'ratio FMU plant / floor':<30} {'':>7} {r['p50']:>8.2f} {r['p99']:>8.2f} "
            f"{r['max']:>8.2f}   FMU {result['fmu']}"
        )
        if result.get("fmu_failsafe"):
            lines.append(f"the FMU plant went FAILSAFE: {result['fmu_failsafe']}")
    ct = result.get("cyclictest")
    if ct is None:
        lines.append("cyclictest: not installed (Debian: apt install rt-tests)")
    elif "error" in ct:
        lines.append(f"cyclictest: {ct['error']}")
    else:
        lines.append(_row("cyclictest (C, clock_nanosleep)", ct) + f"   {ct['note']}")
        lines.append(
            f"{'ratio floor / cyclictest':<30} {'':>7} "
            f"{_ratio(result['floor']['p50_us'], ct['p50_us']):>8.2f} "
            f"{_ratio(result['floor']['p99_us'], ct['p99_us']):>8.2f} "
            f"{_ratio(result['floor']['max_us'], ct['max_us']):>8.2f}"
        )
    return "\n".join(lines)
