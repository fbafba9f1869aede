#!/usr/bin/env python
"""Benchmark of `bench ui` (a benchmark, not a test): the dashboard process's CPU and the refresh
rate its page sees, with a live `bench up` at the default profile on a private udp_multicast
bus of this host (hop limit 0, a random port).

1. `bench up --quiet` and `bench ui --port 0` start; the script waits until the dashboard hears
   the nodes' heartbeats.
2. A client connects for --duration seconds: a websocket client (aiohttp, as the page's
   script talks to the server: hello with 600 columns, then it counts the binary chart
   messages), or with --browser headless Chromium (/usr/bin/chromium, driven by Playwright)
   loading the real page, whose own figures (window.dashboard.stats: chart messages drawn per
   second, mean draw time) are read at the end.
3. CPU of the dashboard process: user + sys seconds per second of wall time, from
   /proc/<pid>/stat, over the connected span after a warm-up; also the receive lag of the
   last frame and the frame rate the dashboard counts (its health message).

4. Beside it, over the same span, the baseline: a bare reader of the same bus (python-can's
   recv() through bench.runtime.receive.Receiver, the way every bench reader opens the bus,
   doing nothing with the frames), so the dashboard's own share shows as a ratio to what
   receiving alone costs on this host and load.

Prints the figures (and --json PATH); asserts nothing about wall-clock time. Target: at most
0.15 s/s (15 % of one core) for the dashboard process.
Usage: python scripts/bench_ui.py [--duration S] [--browser] [--json PATH]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parent.parent
CLK_TCK = os.sysconf("SC_CLK_TCK")
TARGET_CPU = 0.15
URL_RE = re.compile(r"ui: (http://\S+/)")


def bus_args() -> list[str]:
    port = random.Random().randrange(40000, 60000)
    return ["--interface", "udp_multicast", "--channel", "239.192.77.1",
            "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip


def child_env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(REPO_ROOT), PYTHONUNBUFFERED="1")


def cpu_s(pid: int, tid: int | None = None) -> float:
    """utime + stime of a process (or of one of its threads), in s."""
    path = f"/proc/{pid}/stat" if tid is None else f"/proc/{pid}/task/{tid}/stat"
    stat = Path(path).read_text()
    fields = stat[stat.rindex(")") + 2 :].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def thread_cpu_s(pid: int) -> dict[str, float]:
    """CPU s of the main thread (the web server's loop) and of all the others (the bus
    thread and any helper) of a process."""
    out = {"loop": 0.0, "other threads": 0.0}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            used = cpu_s(pid, int(task.name))
        except OSError:
            continue  # ended meanwhile
        out["loop" if int(task.name) == pid else "other threads"] += used
    return out


BARE_READER = """
import json, sys, time
from bench.runtime.bus import bus_config_from_args, open_bus, add_bus_arguments
from bench.runtime.receive import Receiver
import argparse
parser = argparse.ArgumentParser()
add_bus_arguments(parser)
parser.add_argument("--span", type=float)
parser.add_argument("--wait", type=float)
args = parser.parse_args()
bus = open_bus(bus_config_from_args(args))
receiver = Receiver(bus, "bare reader")
end_wait = time.monotonic() + args.wait
while time.monotonic() < end_wait:
    receiver.recv(0.02)
frames, t0, c0 = 0, time.monotonic(), time.process_time()
while time.monotonic() - t0 < args.span:
    if receiver.recv(0.02) is not None:
        frames += 1
wall = time.monotonic() - t0
print(json.dumps({"cpu_s_per_s": (time.process_time() - c0) / wall, "frames_per_s": frames / wall}))
bus.shutdown()
"""
"""A process that only receives (the baseline of step 4); it measures itself."""


def start_bare_reader(bus: list[str], wait_s: float, span_s: float) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-c", BARE_READER, *bus, "--wait", f"{wait_s}", "--span", f"{span_s}"],
        stdout=subprocess.PIPE, text=True, env=child_env(), cwd=REPO_ROOT,
    )  # fmt: skip


def start(argv: list[str], log: Path) -> subprocess.Popen[bytes]:
    with log.open("wb") as fh:
        return subprocess.Popen(
            [sys.executable, "-m", "bench", *argv], stdout=fh, stderr=subprocess.STDOUT,
            env=child_env(), cwd=REPO_ROOT,
        )  # fmt: skip


def wait_for_url(log: Path, proc: subprocess.Popen[bytes], timeout_s: float = 60) -> str:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = URL_RE.search(log.read_text(errors="replace"))
        if m:
            return m.group(1)
        if proc.poll() is not None:
            raise SystemExit(f"bench_ui: bench ui ended: {log.read_text()[-600:]}")
        time.sleep(0.2)
    raise SystemExit("bench_ui: bench ui printed no address")


async def websocket_client(
    url: str, duration_s: float, warmup_s: float, pid: int
) -> dict[str, Any]:
    import aiohttp

    async with aiohttp.ClientSession() as session, session.ws_connect(url + "ws") as ws:
        await ws.send_json({"type": "hello", "columns": 600})
        health: dict[str, Any] = {}
        charts = 0
        t_start = time.monotonic()
        cpu_from = wall_from = None
        counted_from = 0
        while True:
            now = time.monotonic()
            if cpu_from is None and now - t_start >= warmup_s:
                cpu_from, wall_from, counted_from = cpu_s(pid), now, charts
                threads_from = thread_cpu_s(pid)
            if now - t_start >= warmup_s + duration_s:
                break
            msg = await ws.receive(timeout=5)
            if msg.type == aiohttp.WSMsgType.BINARY:
                charts += 1
            elif msg.type == aiohttp.WSMsgType.TEXT:
                data = json.loads(msg.data)
                if data.get("type") == "health":
                    health = data
            else:
                raise SystemExit(f"bench_ui: websocket ended: {msg.type}")
        assert cpu_from is not None and wall_from is not None
        wall = time.monotonic() - wall_from
        threads_to = thread_cpu_s(pid)
        return {
            "client": "websocket",
            "cpu_s_per_s": (cpu_s(pid) - cpu_from) / wall,
            "thread_cpu_s_per_s": {k: (threads_to[k] - threads_from[k]) / wall for k in threads_to},
            "chart_messages_per_s": (charts - counted_from) / wall,
            "health": health,
            "span_s": wall,
        }


def browser_client(url: str, duration_s: float, warmup_s: float, pid: int) -> dict[str, Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", headless=True,
                                    args=["--no-sandbox"])  # fmt: skip
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.goto(url)
        page.wait_for_function("window.dashboard.seq > 0", timeout=30000)
        time.sleep(warmup_s)
        cpu_from, wall_from = cpu_s(pid), time.monotonic()
        threads_from = thread_cpu_s(pid)
        seq_from = page.evaluate("window.dashboard.seq")
        time.sleep(duration_s)
        seq_to = page.evaluate("window.dashboard.seq")
        wall = time.monotonic() - wall_from
        cpu = (cpu_s(pid) - cpu_from) / wall
        threads_to = thread_cpu_s(pid)
        stats = page.evaluate("window.dashboard.stats")
        health = page.evaluate("window.dashboard.health")
        browser.close()
    return {
        "client": "chromium",
        "cpu_s_per_s": cpu,
        "thread_cpu_s_per_s": {k: (threads_to[k] - threads_from[k]) / wall for k in threads_to},
        "chart_messages_per_s": (seq_to - seq_from) / wall,
        "page_stats": stats,
        "health": health,
        "span_s": wall,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0, help="measured span, s (20)")
    parser.add_argument("--warmup", type=float, default=3.0, help="before measuring, s (3)")
    parser.add_argument("--browser", action="store_true", help="headless Chromium as the client")
    parser.add_argument("--json", type=Path, help="write the figures here")
    args = parser.parse_args(argv)
    bus = bus_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        up = start(["up", "--quiet", "--log-dir", str(work / "logs"), *bus], work / "up.log")
        ui_log = work / "ui.log"
        ui = start(["ui", "--port", "0", *bus], ui_log)
        try:
            url = wait_for_url(ui_log, ui)
            time.sleep(3.0)  # the nodes' start-up
            bare = start_bare_reader(bus, args.warmup + 1.0, args.duration)
            if args.browser:
                result = browser_client(url, args.duration, args.warmup, ui.pid)
            else:
                result = asyncio.run(websocket_client(url, args.duration, args.warmup, ui.pid))
            out, _ = bare.communicate(timeout=60)
            result["baseline"] = json.loads(out)
        finally:
            for proc in (ui, up):
                proc.terminate()
            for proc in (ui, up):
                try:
                    proc.wait(30)
                except subprocess.TimeoutExpired:
                    proc.kill()
    health = result.get("health") or {}
    result["frames_per_s"] = health.get("frames_per_s")
    result["bus_load"] = health.get("bus_load")
    result["lag_ms"] = health.get("lag_ms")
    result["nproc"] = os.cpu_count()
    result["loadavg_1min"] = os.getloadavg()[0]
    result["target_cpu_s_per_s"] = TARGET_CPU
    cpu = result["cpu_s_per_s"]
    print(f"bench ui with a live bench up (default profile), client {result['client']}, "
          f"{result['span_s']:.1f} s measured, load average {result['loadavg_1min']:.1f} on "
          f"{result['nproc']} cores")  # fmt: skip
    print(f"  dashboard CPU        {cpu:.3f} s/s ({100 * cpu:.1f} % of one core; target "
          f"<= {100 * TARGET_CPU:.0f} %)")  # fmt: skip
    split = ", ".join(f"{k} {v:.3f}" for k, v in result["thread_cpu_s_per_s"].items())
    print(f"  of which             {split} s/s")
    base = result["baseline"]["cpu_s_per_s"]
    print(f"  baseline             a bare reader of the same bus {base:.3f} s/s "
          f"({result['baseline']['frames_per_s']:.0f} frames/s): the dashboard is "
          f"{cpu / base:.2f}x receiving alone")  # fmt: skip
    print(f"  chart refresh        {result['chart_messages_per_s']:.1f} Hz at the client")
    if "page_stats" in result:
        stats = result["page_stats"]
        print(f"  page draws           {stats['chartHz']:.1f} Hz, {stats['drawMs']:.2f} ms per "
              "draw of six charts")  # fmt: skip
    print(
        f"  frames heard         {result['frames_per_s']} /s, bus load "
        f"{100 * (result['bus_load'] or 0):.1f} %, receive lag {result['lag_ms']} ms"
    )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        result.pop("health", None)
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
