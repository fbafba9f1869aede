"""`bench ui` in a real browser: a real `bench up` on udp_multicast, a real `bench ui` process,
and headless Debian Chromium (/usr/bin/chromium) driven by Playwright. The page loads, its
charts update, choosing minimax makes the controller acknowledge it (checked on the bus, in
CTRL_STATUS page 2), an out-of-range parameter is refused on the page, a malformed message is
a shown error, and the console has no errors. Also: the one-line errors of the command.

BENCH_UI_SCREENSHOT=PATH also saves the screenshot there (the README's
docs/figures/ui-dashboard.png is made so)."""

from __future__ import annotations

import asyncio
import contextlib
import os
import re
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.e2e.conftest import ROOT, one_line_error, run_bench, start_bench

pytestmark = pytest.mark.e2e

CHROMIUM = "/usr/bin/chromium"
URL_RE = re.compile(r"ui: (http://127\.0\.0\.1:\d+/)")


def _start_ui(args: list[str], log: Path) -> tuple[subprocess.Popen[bytes], str]:
    proc = start_bench(["ui", "--port", "0", "--timeout", "15", *args], log)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        m = URL_RE.search(log.read_text(errors="replace"))
        if m:
            return proc, m.group(1)
        if proc.poll() is not None:
            break
        time.sleep(0.2)
    proc.kill()
    raise AssertionError(f"bench ui did not start: {log.read_text()}")


def _stop(proc: subprocess.Popen[bytes]) -> int:
    proc.terminate()
    try:
        return proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait(timeout=10)


def _ctrl_strategy(bus_args: list[str]) -> str:
    """The controller's strategy from its next CTRL_STATUS page 2, heard on the bus."""
    import can

    from bench.contract.dbc import load_database
    from bench.rig.client import BenchClient

    kwargs = dict(a.split("=", 1) for a in bus_args[bus_args.index("--bus-kwargs") + 1 :])
    bus = can.Bus(
        interface="udp_multicast",
        channel=bus_args[bus_args.index("--channel") + 1],
        port=int(kwargs["port"]),
        hop_limit=int(kwargs["hop_limit"]),
    )
    try:
        return BenchClient(bus, load_database()).strategy(timeout_s=10)
    finally:
        bus.shutdown()


@contextlib.contextmanager
def _dashboard_page(url: str, problems: list[str]) -> Iterator[Any]:
    """The page in headless Chromium (viewport 1400 x 1050), its console errors and page
    errors appended to ``problems``, once the node table has every node in state RUN."""
    from playwright import sync_api  # the dev extra has it

    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True,
                                    args=["--no-sandbox"])  # fmt: skip
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1050})
            page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: problems.append(str(e)))
            page.goto(url)
            page.wait_for_function(  # every node's heartbeat, in state RUN
                "document.querySelectorAll('#nodes tbody tr td.state-RUN').length === 3",
                timeout=90_000,
            )
            yield page
        finally:
            browser.close()


@pytest.fixture
def bench_and_ui(bus_args: list[str], tmp_path: Path) -> Iterator[str]:
    bench = start_bench(
        ["up", "--quiet", "--strategy", "skyhook", "--log-dir", str(tmp_path / "logs"),
         *bus_args],
        tmp_path / "up.out",
    )  # fmt: skip
    ui = None
    try:  # the page itself shows when the nodes are up (no `bench get` on a loaded host)
        ui, url = _start_ui(bus_args, tmp_path / "ui.out")
        yield url
    finally:
        if ui is not None:
            assert _stop(ui) == 0, (tmp_path / "ui.out").read_text()
            assert "Traceback" not in (tmp_path / "ui.out").read_text()
        _stop(bench)


def test_the_dashboard_in_chromium(bench_and_ui: str, bus_args: list[str], tmp_path: Path) -> None:
    # Fails, never skips, without the browser: .ci/run installs it (as gcc for the FMU tests).
    assert Path(CHROMIUM).exists(), "needs Debian's chromium: apt-get install chromium"

    problems: list[str] = []
    with _dashboard_page(bench_and_ui, problems) as page:
        page.wait_for_function("window.dashboard.seq > 5", timeout=30_000)
        # The charts update: the last values differ between two reads.
        first = page.evaluate("JSON.stringify(window.dashboard.last)")
        page.wait_for_function(
            f"JSON.stringify(window.dashboard.last) !== {first!r}", timeout=10_000
        )
        seq = page.evaluate("window.dashboard.seq")
        page.wait_for_function(f"window.dashboard.seq > {seq} + 5", timeout=10_000)
        assert page.get_attribute("canvas[data-key=body_accel]", "data-last") not in (
            None, "NaN",
        )  # fmt: skip

        # minimax chosen on the page: the controller acknowledges it, on the bus too.
        page.select_option("#strategy-select", "minimax")
        page.click("#strategy-apply")
        result = page.locator("#strategy-result")
        page.wait_for_function(
            "!document.getElementById('strategy-result').textContent.startsWith('sent')",
            timeout=30_000,
        )
        assert result.inner_text() == "CTRL acknowledged strategy=minimax"
        assert _ctrl_strategy(bus_args) == "minimax"
        page.wait_for_function(
            "document.getElementById('strategy').textContent === 'minimax'", timeout=10_000
        )

        # An out-of-range value is refused, and the refusal is shown beside the input.
        page.fill("input[data-param='minimax.lead_s']", "5")
        page.click("tr[data-param='minimax.lead_s'] button")
        answer = page.locator("td[data-answer='minimax.lead_s']")
        answer.filter(has_text="out of range").wait_for(timeout=10_000)
        assert "minimax.lead_s = 5 is out of range [0, 0.1] s" in answer.inner_text()
        assert "refused" in (answer.get_attribute("class") or "")
        assert answer.is_visible()
        # A good value is acknowledged by its owner.
        page.fill("input[data-param='minimax.lead_s']", "0.02")
        page.click("tr[data-param='minimax.lead_s'] button")
        answer.filter(has_text="acknowledged").wait_for(timeout=30_000)
        assert answer.inner_text() == "CTRL acknowledged minimax.lead_s=0.02"

        # A fault from the page: the sending node applies it, and clears it after 1 s.
        page.fill("#fault-spec", "corrupt:DAMPER_CMD:0.5+1s")
        page.click("#fault-inject")
        fault = page.locator("#fault-result")
        fault.filter(has_text="applied").wait_for(timeout=30_000)
        assert fault.inner_text().startswith("CTRL applied corrupt:DAMPER_CMD:0.5"), (
            fault.inner_text()
        )
        assert "clearing it after 1 s" in fault.inner_text()
        fault.filter(has_text="cleared").wait_for(timeout=30_000)

        # A recording started and stopped on the page: a log file python-can reads back.
        recording = tmp_path / "from-the-page.log"
        page.fill("#record-path", str(recording))
        page.click("#record-start")
        record = page.locator("#record-result")
        record.filter(has_text="recording to").wait_for(timeout=10_000)
        page.locator("#recording-state").filter(has_text="recording").wait_for(timeout=10_000)
        time.sleep(1.5)
        page.click("#record-stop")
        record.filter(has_text="recorded").wait_for(timeout=10_000)
        written = int(record.inner_text().split()[1])
        import can

        frames = list(can.LogReader(str(recording)))
        assert written == len(frames) > 1000, (written, len(frames))  # 2,000 frames/s
        page.wait_for_function(  # the next health message (4 a second) shows it stopped
            "!document.getElementById('recording-state').textContent.includes('recording')",
            timeout=5_000,
        )

        # A malformed message from the page: an error shown in the page's messages.
        page.evaluate("window.dashboard.sendRaw('{not json')")
        page.locator("#log li.error").first.wait_for(timeout=10_000)
        assert "message is not JSON" in page.locator("#log li.error").first.inner_text()

        page.wait_for_function(
            "document.querySelectorAll('#nodes tbody tr td.state-RUN').length === 3",
            timeout=30_000,
        )
        shot = tmp_path / "ui-dashboard.png"
        page.screenshot(path=str(shot), full_page=True)
    assert shot.stat().st_size > 10_000
    if os.environ.get("BENCH_UI_SCREENSHOT"):
        shutil.copyfile(shot, os.environ["BENCH_UI_SCREENSHOT"])
    assert problems == [], problems


@pytest.mark.no_timing
def test_a_port_in_use_is_one_line(bus_args: list[str]) -> None:
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = run_bench(["ui", "--port", str(port), "--duration", "1", *bus_args])
    one_line_error(result, f"cannot serve on 127.0.0.1:{port}")


@pytest.mark.no_timing
def test_bad_options_are_one_line(bus_args: list[str]) -> None:
    one_line_error(run_bench(["ui", "--port", "70000", *bus_args]), "--port")
    one_line_error(run_bench(["ui", "--host", "no.such.host.invalid", "--duration", "1",
                              *bus_args]), "cannot serve on no.such.host.invalid")  # fmt: skip


def test_no_bench_on_the_bus_is_one_notice(bus_args: list[str]) -> None:
    result = run_bench(["ui", "--port", "0", "--duration", "4", *bus_args])
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("ui: http://127.0.0.1:")
    assert "no frames on udp_multicast" in result.stderr and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.no_timing
def test_ui_is_registered_with_its_help() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "bench", "ui", "--help"], capture_output=True, text=True,
        cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)), check=True,
    )  # fmt: skip
    assert "--port" in result.stdout and "--host" in result.stdout


def test_sigterm_with_a_page_open_ends_at_once(bus_args: list[str], tmp_path: Path) -> None:
    """A page left open does not hold `bench ui` at SIGTERM (aiohttp waits up to 60 s for open
    websockets unless the server closes them): it ends within seconds, exit 0, and the page
    gets close code 1001 (going away)."""
    import aiohttp

    proc, url = _start_ui(bus_args, tmp_path / "ui.out")

    async def page() -> tuple[float, int | None]:
        async with aiohttp.ClientSession() as session, session.ws_connect(url + "ws") as ws:
            config = await ws.receive_json(timeout=10)
            assert config["type"] == "config"
            proc.terminate()
            sent = time.monotonic()
            while (await ws.receive(timeout=20)).type not in (
                aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED, aiohttp.WSMsgType.CLOSING
            ):  # fmt: skip
                pass
            return time.monotonic() - sent, ws.close_code

    try:
        waited_s, code = asyncio.run(page())
        rc = proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert code == 1001 and waited_s < 5, (code, waited_s)
    assert rc == 0, (tmp_path / "ui.out").read_text()


@pytest.mark.no_timing  # judges what the page shows, not how fast: beside the unit tests
def test_the_full_cars_dashboard_shows_every_corner(bus_args: list[str], tmp_path: Path) -> None:
    """`bench up --vehicle full` and `bench ui --dbc dbc/full_car_fd.dbc`: six strip charts,
    each with a series and a legend per corner its sensor frames carry (three body
    accelerometers, four of everything else), every series' value live and the front-left one
    on the canvas, the running strategy in the strategy control, no console error.
    BENCH_UI_SCREENSHOT_FULL=PATH saves the screenshot (the README's
    docs/figures/ui-dashboard-full-car.png is made so)."""
    assert Path(CHROMIUM).exists(), "needs Debian's chromium: apt-get install chromium"

    from bench.contract.dbc import FULL_CAR_DBC_PATHS

    fd = str(FULL_CAR_DBC_PATHS["fd"])
    bench = start_bench(["up", "--vehicle", "full", "--quiet", "--log-dir",
                         str(tmp_path / "logs"), *bus_args], tmp_path / "up.out")  # fmt: skip
    ui = None
    problems: list[str] = []
    shot = tmp_path / "ui-dashboard-full-car.png"
    try:
        ui, url = _start_ui(["--dbc", fd, *bus_args], tmp_path / "ui.out")
        with _dashboard_page(url, problems) as page:
            page.wait_for_function("window.dashboard.seq > 10", timeout=30_000)
            # The strategy control shows the running strategy until the user picks one.
            assert page.input_value("#strategy-select") == "skyhook"
            legends = page.evaluate(
                "window.dashboard.panels.map(p => [p.key, p.series.map(s => s.legend)])"
            )
            four = ["FL", "FR", "RL", "RR"]
            assert legends == [
                ["body_accel", ["FL", "FR", "RL"]], ["wheel_accel", four],
                ["wheel_load", four], ["spring_travel", four], ["current", four],
                ["damper_state", four],
            ]  # fmt: skip
            assert page.locator("#charts canvas").count() == 6
            assert page.locator("#charts .legend").count() == 23
            last = page.evaluate("window.dashboard.last")
            assert len(last) == 23 and all(v == v for v in last.values()), last
            loads = [last[f"wheel_load_{c.lower()}"] for c in four]
            assert all(2000.0 < v < 6000.0 for v in loads), loads  # near the static loads
            # The panel's canvas carries its first series' value (the front left).
            on_canvas = page.get_attribute("canvas[data-key=wheel_load]", "data-last")
            assert on_canvas is not None and 2000.0 < float(on_canvas) < 6000.0, on_canvas
            # The screenshot after some 6 s more of charts (150 at 25 Hz): most of the
            # window drawn, the nodes' rates settled.
            page.wait_for_function("window.dashboard.seq > 150", timeout=60_000)
            page.screenshot(path=str(shot), full_page=True)
    finally:
        if ui is not None:
            assert _stop(ui) == 0, (tmp_path / "ui.out").read_text()
            assert "Traceback" not in (tmp_path / "ui.out").read_text()
        _stop(bench)
    assert shot.stat().st_size > 10_000
    if os.environ.get("BENCH_UI_SCREENSHOT_FULL"):
        shutil.copyfile(shot, os.environ["BENCH_UI_SCREENSHOT_FULL"])
    assert problems == [], problems
