"""The web server of `bench ui` (aiohttp: the page, its static files and one websocket).

The websocket carries, to the page: one JSON "config" message on connect (charts, parameter
table with units and ranges, strategies), a binary message of the charts' min/max
decimation TICK_HZ times a second (bench.rig.dashboard_data.DashboardData.snapshot), a JSON
"health" message HEALTH_HZ times a second, and a JSON "result" for every command. From the
page: JSON commands (`COMMANDS`), each with an optional "id" echoed in its result. A message
that is not such a command gets an "error" message back, shown on the page; nothing the
page sends ends the server.

Every bus operation goes to the bus thread (bench.rig.dashboard_bus) and is awaited as a
future, so the loop never blocks on the bus. A websocket whose Origin is another site than
the page's is refused (a page elsewhere must not drive the bench through the user's browser).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from aiohttp import WSCloseCode, WSMsgType, web

from bench.contract.dbc import BenchDatabase
from bench.contract.errors import BenchError, ConfigError
from bench.contract.faults import FaultKind
from bench.contract.params import PARAMS
from bench.rig.client import DEFAULT_TIMEOUT_S, BenchClient, immediate_fault, refusal
from bench.rig.dashboard_bus import DashboardBus
from bench.rig.dashboard_data import MAX_COLUMNS, DashboardData

LOG = logging.getLogger(__name__)

STATIC_DIR = Path(__file__).with_name("ui_static")
"""The page, its script and its style sheet (package data)."""
TICK_HZ = 25.0
"""Chart messages per second to each page."""
HEALTH_HZ = 4.0
"""Health messages per second to each page."""
DEFAULT_COLUMNS = 600
MAX_MESSAGE_BYTES = 16 * 1024
"""A command is a few hundred bytes; larger messages are refused by aiohttp."""
COMMANDS = ("hello", "strategy", "param", "fault", "record_start", "record_stop")


class CommandError(BenchError, ValueError):
    """A malformed message from the page."""


@dataclass(eq=False)
class PageState:
    """One connected page."""

    ws: web.WebSocketResponse
    columns: int = DEFAULT_COLUMNS


def _text(message: dict[str, Any], key: str, limit: int = 300) -> str:
    value = message.get(key)
    if not isinstance(value, str) or not value.strip():
        raise CommandError(f"{message['type']}: '{key}' must be a non-empty string")
    if len(value) > limit:
        raise CommandError(f"{message['type']}: '{key}' is longer than {limit} characters")
    return value.strip()


def _number(message: dict[str, Any], key: str) -> float:
    value = message.get(key)
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise CommandError(f"{message['type']}: '{key}' is not a number: {value!r}") from None
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise CommandError(f"{message['type']}: '{key}' must be a finite number, got {value!r}")
    return float(value)


def parse_command(raw: str) -> dict[str, Any]:
    """The page's message as a command dict; CommandError for anything else."""
    try:
        message = json.loads(raw)
    except ValueError:
        raise CommandError("message is not JSON") from None
    if not isinstance(message, dict):
        raise CommandError("message must be a JSON object")
    kind = message.get("type")
    if kind not in COMMANDS:
        raise CommandError(f"unknown message type {kind!r}; expected one of {', '.join(COMMANDS)}")
    ident = message.get("id")
    if ident is not None and (isinstance(ident, bool) or not isinstance(ident, int | str)):
        raise CommandError("'id' must be a number or a string")
    return message


def config_message(db: BenchDatabase, data: DashboardData, bus_name: str) -> dict[str, Any]:
    """What the page needs once: the charts, parameters, strategies and the bus."""
    return {
        "type": "config",
        "bus": bus_name,
        "window_s": data.window_s,
        "tick_hz": TICK_HZ,
        "charts": [
            {"key": c.key, "label": c.label, "message": c.message, "signal": c.signal,
             "unit": c.unit, "panel": c.panel, "legend": c.legend}
            for c in data.charts
        ],
        "params": [
            {"name": p.name, "unit": p.unit, "min": p.minimum, "max": p.maximum,
             "minimum_open": p.minimum_open, "default": p.default, "owner": p.owner,
             "range": p.range_text(), "description": p.description}
            for p in PARAMS.values()
            if p.name in db.param_ids
        ],
        "strategies": list(db.strategy_ids),
    }  # fmt: skip


def _same_origin(origin: str, host: str) -> bool:
    parts = urlsplit(origin)
    return parts.scheme in ("http", "https") and parts.netloc == host


class DashboardServer:
    """The aiohttp application over the dashboard's data and its bus thread."""

    def __init__(
        self,
        db: BenchDatabase,
        data: DashboardData,
        bus: DashboardBus,
        bus_name: str,
        timeout_s: float = DEFAULT_TIMEOUT_S,
    ) -> None:
        self.db = db
        self.timeout_s = timeout_s
        """The wait for each node's answer."""
        self.data = data
        self.bus = bus
        self.bus_name = bus_name
        self.pages: set[PageState] = set()
        self._cache: dict[tuple[int, int], bytes] = {}
        self.app = web.Application()
        self.app.router.add_get("/", self._index)
        self.app.router.add_get("/ws", self._websocket)
        self.app.router.add_static("/static/", STATIC_DIR)
        self.app.on_shutdown.append(self._close_pages)

    async def _close_pages(self, _app: web.Application) -> None:
        """On shutdown, close every page's websocket (aiohttp would otherwise wait up to its
        shutdown timeout, 60 s, for open pages to leave before the process ends)."""
        for page in list(self.pages):
            with contextlib.suppress(ConnectionError, RuntimeError):
                await page.ws.close(code=WSCloseCode.GOING_AWAY, message=b"bench ui stopped")

    # -- HTTP ------------------------------------------------------------------------------

    async def _index(self, _request: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC_DIR / "index.html", headers={"Cache-Control": "no-cache"})

    async def _websocket(self, request: web.Request) -> web.StreamResponse:
        origin = request.headers.get("Origin")
        if origin is not None and not _same_origin(origin, request.host):
            return web.Response(status=403, text=f"websocket from {origin} refused\n")
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=MAX_MESSAGE_BYTES, compress=False)
        await ws.prepare(request)
        page = PageState(ws)
        self.pages.add(page)
        tasks: set[asyncio.Task[None]] = set()
        pusher = asyncio.create_task(self._push(page))
        try:
            await ws.send_json(config_message(self.db, self.data, self.bus_name))
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    task = asyncio.create_task(self._command(page, msg.data))
                    tasks.add(task)
                    task.add_done_callback(tasks.discard)
                elif msg.type == WSMsgType.BINARY:
                    await self._send(page, {"type": "error", "text": "binary messages are not "
                                            "commands; send JSON text"})  # fmt: skip
        finally:
            self.pages.discard(page)
            pusher.cancel()
            for task in tasks:
                task.cancel()
        return ws

    # -- to the page -----------------------------------------------------------------------

    async def _send(self, page: PageState, message: dict[str, Any]) -> None:
        if not page.ws.closed:
            with contextlib.suppress(ConnectionError, RuntimeError):  # the page went away
                await page.ws.send_json(message)

    def chart_bytes(self, columns: int) -> bytes:
        """The charts of this tick at `columns` columns (computed once per tick and width)."""
        key = (int(time.monotonic() * TICK_HZ), columns)
        cached = self._cache.get(key)
        if cached is None:
            self._cache = {k: v for k, v in self._cache.items() if k[0] == key[0]}
            cached = self._cache[key] = self.data.chart_bytes(columns)
        return cached

    def health(self) -> dict[str, Any]:
        message = self.data.health()
        message["recording"] = self.bus.recording()
        message["recording_error"] = self.bus.recording_error
        message["bus"] = self.bus_name
        return message

    async def _push(self, page: PageState) -> None:
        loop = asyncio.get_running_loop()
        period_s = 1.0 / TICK_HZ
        next_s = loop.time()
        next_health_s = next_s
        try:
            while not page.ws.closed:
                await page.ws.send_bytes(self.chart_bytes(page.columns))
                now = loop.time()
                if now >= next_health_s:
                    await page.ws.send_json(self.health())
                    next_health_s = now + 1.0 / HEALTH_HZ
                next_s += period_s
                delay = next_s - loop.time()
                if delay < -period_s:  # fell behind (a stalled page): do not try to catch up
                    next_s = loop.time()
                    delay = 0.0
                await asyncio.sleep(max(0.0, delay))
        except (ConnectionError, RuntimeError):
            return  # the page went away

    # -- from the page ---------------------------------------------------------------------

    async def _command(self, page: PageState, raw: str) -> None:
        try:
            message = parse_command(raw)
        except CommandError as exc:
            await self._send(page, {"type": "error", "text": str(exc)})
            return
        kind = message["type"]
        reply: dict[str, Any] = {"type": "result", "id": message.get("id"), "action": kind}
        try:
            text = await self._do(page, message)
        except BenchError as exc:
            reply.update(ok=False, text=str(exc))
        except Exception as exc:  # shown on the page, never a dead connection
            LOG.exception("dashboard command %s failed", kind)
            reply.update(ok=False, text=f"{type(exc).__name__}: {exc}")
        else:
            if text is None:
                return
            reply.update(ok=not text.startswith("!"), text=text.lstrip("!"))
        await self._send(page, reply)

    async def _do(self, page: PageState, message: dict[str, Any]) -> str | None:
        """Carry out one command; the text of its result ('!' first: a refusal), or None when
        it has none (hello)."""
        kind = message["type"]
        if kind == "hello":
            columns = message.get("columns", DEFAULT_COLUMNS)
            if (
                isinstance(columns, bool)
                or not isinstance(columns, int)
                or not (1 <= columns <= MAX_COLUMNS)
            ):
                raise CommandError(f"hello: 'columns' must be an integer 1..{MAX_COLUMNS}")
            page.columns = columns
            return None
        if kind == "strategy":
            name = _text(message, "name", 60)
            return await self._acknowledged(lambda c: c.strategy_request(name))
        if kind == "param":
            name = _text(message, "name", 80)
            value = _number(message, "value")
            return await self._acknowledged(lambda c: c.param_request(name, value))
        if kind == "fault":
            return await self._fault(_text(message, "spec"))
        if kind == "record_start":
            path = Path(_text(message, "path", 500)).expanduser()
            started = await asyncio.wrap_future(self.bus.start_recording(path))
            return f"recording to {Path(started).resolve()}"
        path_text, frames = await asyncio.wrap_future(self.bus.stop_recording())
        return f"recorded {frames} frames to {Path(path_text).resolve()}"

    async def _acknowledged(self, make: Any) -> str:
        request, page = await asyncio.wrap_future(self.bus.request(make, self.timeout_s))
        refused = refusal(request, page)
        return f"!{refused}" if refused else f"{request.node} acknowledged {request.what}"

    async def _fault(self, text: str) -> str:
        spec = immediate_fault(text, self.db)
        if spec.kind == FaultKind.FLOOD:
            raise ConfigError(
                "flood runs the babbling node in its own process: use `bench fault "
                f"{text}` in a terminal"
            )

        def make(client: BenchClient) -> Any:
            frame, request = client.fault_request(spec)
            return frame if request is None else request

        request, _page = await asyncio.wrap_future(self.bus.request(make, self.timeout_s))
        if request is not None:
            done = f"{request.node} applied {text}"
        else:
            sender = self.bus.client.fault_sender(spec)
            done = f"sent {text}" + (
                ""
                if sender is None
                else f" ({spec.message} is sent by {sender}, which has no status)"
            )
        message = spec.message
        if spec.is_frame_fault and spec.duration_s is not None and message:
            asyncio.get_running_loop().call_later(
                spec.duration_s, lambda: asyncio.ensure_future(self._clear_later(message))
            )
            done += f"; clearing it after {spec.duration_s:g} s"
        return done

    async def _clear_later(self, message: str) -> None:
        clear = immediate_fault(f"clear:{message}", self.db)

        def make(client: BenchClient) -> Any:
            frame, request = client.fault_request(clear)
            return frame if request is None else request

        try:
            request, _page = await asyncio.wrap_future(self.bus.request(make, self.timeout_s))
            result = {"ok": True, "text": f"{request.node if request else 'sent'} cleared "
                      f"{message}"}  # fmt: skip
        except BenchError as exc:
            result = {"ok": False, "text": f"clearing {message} failed: {exc}"}
        for page in list(self.pages):
            await self._send(page, {"type": "result", "id": None, "action": "fault", **result})


async def serve(server: DashboardServer, host: str, port: int) -> web.AppRunner:
    """Start serving on host:port; ConfigError of one line when the address cannot be bound."""
    runner = web.AppRunner(server.app, access_log=None, handle_signals=False)
    await runner.setup()
    site = web.TCPSite(runner, host, port)
    try:
        await site.start()
    except OSError as exc:
        await runner.cleanup()
        raise ConfigError(f"cannot serve on {host}:{port}: {exc.strerror or exc}") from None
    return runner


def bound_port(runner: web.AppRunner) -> int:
    """The port actually bound (for --port 0)."""
    for site in runner.sites:
        server = getattr(site, "_server", None)
        if server is not None and server.sockets:
            return int(server.sockets[0].getsockname()[1])
    raise ConfigError("the dashboard is not serving")
