"""bench.rig.dashboard_server over python-can's virtual bus: the page's websocket gets the
config, chart messages of the documented size and health; a malformed message, an unknown
parameter, an out-of-range value and a request nobody answers are each one shown error or
refusal, never a dead connection; the owning node's acknowledgement reaches the page; a
websocket from another site is refused."""

from __future__ import annotations

import asyncio
import json
import os
import threading
import time
from collections.abc import Iterator
from typing import Any

import can
import pytest
from aiohttp import WSMsgType  # the dev extra has it (and the ui extra)
from aiohttp.test_utils import TestClient, TestServer

from bench.contract import signals
from bench.contract.codec import FrameCodec
from bench.contract.dbc import load_database
from bench.contract.protocol import Ack, Page
from bench.rig.dashboard_bus import DashboardBus
from bench.rig.dashboard_data import DashboardData
from bench.rig.dashboard_server import DashboardServer, parse_command

DB = load_database()


class FakeCtrl:
    """Acknowledges every SET_STRATEGY with OK, and sends sensor frames."""

    def __init__(self, bus: can.BusABC) -> None:
        self.bus = bus
        self.stop = threading.Event()
        self._ctrl = FrameCodec(DB, signals.BENCH_CTRL)
        self._status = FrameCodec(DB, signals.CTRL_STATUS)
        self._accel = FrameCodec(DB, signals.SENS_ACCEL)
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        k = 0
        while not self.stop.is_set():
            k += 1
            self.bus.send(self._accel.encode({"BodyAccel": 0.01 * (k % 100), "WheelAccel": 0}))
            msg = self.bus.recv(0.002)
            if msg is None or msg.arbitration_id != self._ctrl.frame_id:
                continue
            values = self._ctrl.decode(msg)
            if values is None or int(values["Command"]) != 1:
                continue
            page = {"Page": Page.ACK, "NodeState": 1, "Flags": 0, "AckResult": Ack.OK,
                    "AckCounter": int(values["Counter"]), "Strategy": int(values["Strategy"]),
                    "AckParamId": 0}  # fmt: skip
            self.bus.send(self._status.encode(page))


@pytest.fixture
def rig() -> Iterator[DashboardServer]:
    channel = f"dashboard-{os.getpid()}-{time.monotonic_ns()}"
    ours = can.Bus(interface="virtual", channel=channel)
    node = FakeCtrl(can.Bus(interface="virtual", channel=channel))
    data = DashboardData(DB)
    thread = DashboardBus(ours, DB, data)
    thread.start()
    yield DashboardServer(DB, data, thread, "virtual test", timeout_s=0.6)
    thread.stop()
    node.stop.set()
    node.thread.join(2)
    node.bus.shutdown()
    ours.shutdown()


async def _next(ws: Any, kind: str, timeout_s: float = 5.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = await ws.receive(timeout=timeout_s)
        if msg.type == WSMsgType.TEXT:
            data = json.loads(msg.data)
            if data["type"] == kind:
                return data  # type: ignore[no-any-return]
    raise AssertionError(f"no {kind} message")


def test_parse_command_refuses_malformed_messages() -> None:
    for raw, needle in [("{nope", "not JSON"), ("[1]", "JSON object"),
                        ('{"type": "explode"}', "unknown message type"),
                        ('{"type": "param", "id": [1]}', "'id'")]:  # fmt: skip
        with pytest.raises(ValueError, match=needle):
            parse_command(raw)


def test_the_page_protocol(rig: DashboardServer) -> None:
    async def scenario() -> None:
        async with TestClient(TestServer(rig.app)) as client:
            page = await client.get("/")
            assert page.status == 200 and "dashboard.js" in await page.text()
            script = await client.get("/static/dashboard.js")
            assert script.status == 200
            foreign = await client.get("/ws", headers={"Origin": "http://evil.example"})
            assert foreign.status == 403
            ws = await client.ws_connect("/ws")
            config = await _next(ws, "config")
            assert config["charts"][0]["key"] == "body_accel"
            lead = next(p for p in config["params"] if p["name"] == "minimax.lead_s")
            assert (lead["unit"], lead["min"], lead["max"]) == ("s", 0.0, 0.1)
            await ws.send_json({"type": "hello", "columns": 100})
            n = len(config["charts"])
            for _ in range(20):
                msg = await ws.receive(timeout=5)
                if msg.type == WSMsgType.BINARY and len(msg.data) == 4 * (4 + 2 * n * 100 + n):
                    break
            else:
                raise AssertionError("no chart message of 100 columns")
            health = await _next(ws, "health")
            assert {row["name"] for row in health["nodes"]} == {"PLANT", "ECU", "CTRL"}

            await ws.send_str("{nope")
            assert "not JSON" in (await _next(ws, "error"))["text"]
            await ws.send_json({"type": "hello", "columns": "wide"})
            assert "columns" in (await _next(ws, "result"))["text"]
            await ws.send_json({"type": "param", "name": "minimax.lead_s", "value": 5, "id": 7})
            refused = await _next(ws, "result")
            assert refused["id"] == 7 and not refused["ok"]
            assert "out of range [0, 0.1] s" in refused["text"]
            await ws.send_json({"type": "param", "name": "no.such", "value": 1})
            assert "unknown parameter 'no.such'" in (await _next(ws, "result"))["text"]
            await ws.send_json({"type": "param", "name": "minimax.lead_s", "value": "x"})
            assert "not a number" in (await _next(ws, "result"))["text"]
            await ws.send_json({"type": "strategy", "name": "minimax", "id": "s"})
            ack = await _next(ws, "result")
            assert ack["ok"] and ack["text"] == "CTRL acknowledged strategy=minimax"
            await ws.send_json({"type": "param", "name": "ecu.lag_tau_s", "value": 0.01})
            silent = await _next(ws, "result")  # no ECU on this bus
            assert not silent["ok"] and "no answer from ECU within 0.6 s" in silent["text"]
            await ws.send_json({"type": "fault", "spec": "flood:0x100"})
            assert "bench fault" in (await _next(ws, "result"))["text"]
            await ws.send_json({"type": "fault", "spec": "drop:NOPE"})
            assert not (await _next(ws, "result"))["ok"]
            await ws.send_json({"type": "record_stop"})
            assert "not recording" in (await _next(ws, "result"))["text"]
            await ws.close()

    asyncio.run(scenario())


def test_recording_from_the_page(rig: DashboardServer, tmp_path: Any) -> None:
    path = tmp_path / "page.log"

    async def scenario() -> None:
        async with TestClient(TestServer(rig.app)) as client:
            ws = await client.ws_connect("/ws")
            await ws.send_json({"type": "record_start", "path": str(tmp_path / "x.nope")})
            assert "unknown log format" in (await _next(ws, "result"))["text"]
            await ws.send_json({"type": "record_start", "path": str(path)})
            assert (await _next(ws, "result"))["ok"]
            await asyncio.sleep(0.5)
            await ws.send_json({"type": "record_start", "path": str(path)})
            assert "already recording" in (await _next(ws, "result"))["text"]
            await ws.send_json({"type": "record_stop"})
            stopped = await _next(ws, "result")
            assert stopped["ok"] and "frames to" in stopped["text"]
            await ws.close()

    asyncio.run(scenario())
    assert len(list(can.LogReader(path))) > 10
