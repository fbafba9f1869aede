"""The bus thread of `bench ui`: it alone reads and writes the bus. It drains every frame into
the dashboard's buffers (bench.rig.dashboard_data) and, when recording, into a log file
(bench.rig.recorder.RecordSink); it sends the page's requests through the one client
(bench.rig.client.BenchClient, whose recv() matches the answers and resends what is due, as
in bench up).

The web server's loop never waits on the bus: it hands a job to this thread and gets a
concurrent.futures.Future back, answered when the node acknowledges, refuses or the
request times out.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import can

from bench.contract.dbc import BenchDatabase
from bench.contract.errors import BenchError, NodeError
from bench.rig.client import DEFAULT_TIMEOUT_S, BenchClient, Pending, Request
from bench.rig.dashboard_data import DashboardData
from bench.rig.recorder import RecordingError, RecordSink, check_output_path

LOG = logging.getLogger(__name__)

RECV_S = 0.02
"""Longest wait in one recv(): a job from the page waits at most this long to start."""
PAUSE_S = 0.005
"""After taking every waiting frame the thread sleeps this long, so the next pass finds a few
frames waiting instead of waking up for each one: the plant's frames come in bursts every
2 ms, and a wake-up per frame cost about as much CPU again as receiving it (scripts/bench_ui.py).
The charts and the health lag by at most this much more."""
DRAIN_MAX = 2048
"""Most frames taken in one pass before the page's jobs get their turn."""


class DashboardBus:
    """The thread that owns the bus (see the module docstring)."""

    def __init__(self, bus: can.BusABC, db: BenchDatabase, data: DashboardData) -> None:
        self.bus = bus
        self.db = db
        self.data = data
        self.client = BenchClient(bus, db)
        self._jobs: queue.SimpleQueue[tuple[Callable[[], Any], Future[Any]]] = queue.SimpleQueue()
        self._waiting: list[tuple[Pending, Future[Any]]] = []
        self._sink: RecordSink | None = None
        self.recording_error = ""
        """Why the last recording stopped on its own (a full disk), if it did."""
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="dashboard-bus", daemon=True)

    # -- any thread ------------------------------------------------------------------------

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        """End the thread (closing a recording) and wait for it."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout_s)

    def call(self, job: Callable[[], Any]) -> Future[Any]:
        """Run job() in the bus thread; its result or exception goes to the future."""
        future: Future[Any] = Future()
        if self._stop.is_set() or not self._thread.is_alive():
            future.set_exception(NodeError(self.data.bus_error or "the bus thread has stopped"))
            return future
        self._jobs.put((job, future))
        return future

    def request(
        self,
        make: Callable[[BenchClient], Request | can.Message],
        timeout_s: float = DEFAULT_TIMEOUT_S,
    ) -> Future[Any]:
        """Build a request in the bus thread (make(client): a Request, or a frame that expects
        no answer) and send it. The future gets (request, answering page), (None, None) for a
        frame sent without an answer, the exception make() raised (ConfigError for a bad
        name or value), or NodeError when no answer came within timeout_s."""
        future: Future[Any] = Future()

        def submit() -> None:
            made = make(self.client)
            if isinstance(made, can.Message):
                self.client.send(made)
                future.set_result((None, None))
                return
            self._waiting.append((self.client.submit(made, timeout_s), future))

        started = self.call(submit)
        started.add_done_callback(
            lambda f: future.set_exception(e) if (e := f.exception()) is not None else None
        )
        return future

    def send(self, frame: can.Message, what: str) -> Future[Any]:
        """Put one frame on the bus (no answer expected)."""
        return self.call(lambda: self.client.send(frame, what))

    def start_recording(self, path: Path) -> Future[Any]:
        """Record every frame from now on into path (a new file); the future gets the path."""

        def start() -> str:
            if self._sink is not None:
                raise RecordingError(f"already recording to {self._sink.path}")
            if path.exists():
                raise RecordingError(f"{path}: exists; choose a new file name")
            check_output_path(path)
            self._sink = RecordSink(path)
            self.recording_error = ""
            return str(path)

        return self.call(start)

    def stop_recording(self) -> Future[Any]:
        """Close the recording; the future gets (path, frames written)."""

        def stop() -> tuple[str, int]:
            sink, self._sink = self._sink, None
            if sink is None:
                raise RecordingError("not recording")
            sink.close()
            return str(sink.path), sink.frames

        return self.call(stop)

    def recording(self) -> dict[str, Any] | None:
        """The recording now running: its path and frames so far, or None."""
        sink = self._sink
        return None if sink is None else {"path": str(sink.path), "frames": sink.frames}

    # -- the thread ------------------------------------------------------------------------

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                self._do_jobs()
                taken = self._drain()
                if self._sink is not None:
                    self._record(None)  # flush when due
                if self._waiting:
                    self._settle()
                if taken:
                    time.sleep(PAUSE_S)
        except BenchError as exc:  # the bus failed (BusError): the page shows why
            self.data.bus_error = str(exc)
            LOG.error("%s", exc)
        except Exception as exc:  # a bug: shown on the page and logged, the server goes on
            self.data.bus_error = f"the bus thread failed: {type(exc).__name__}: {exc}"
            LOG.error("%s", self.data.bus_error, exc_info=LOG.isEnabledFor(logging.DEBUG))
        finally:
            self._close_recording()
            for _pending, future in self._waiting:
                if not future.done():
                    future.set_exception(NodeError("the dashboard stopped"))
            while not self._jobs.empty():
                _job, future = self._jobs.get_nowait()
                future.set_exception(NodeError(self.data.bus_error or "the dashboard stopped"))

    def _drain(self) -> int:
        """Wait up to RECV_S for a frame, then take every frame already waiting (at most
        DRAIN_MAX); how many were taken."""
        msg = self.client.recv(RECV_S)
        taken = 0
        while msg is not None:
            self.data.feed(msg)
            if self._sink is not None:
                self._record(msg)
            taken += 1
            if taken >= DRAIN_MAX:
                break
            msg = self.client.recv(0.0)
        return taken

    def _do_jobs(self) -> None:
        while not self._jobs.empty():
            job, future = self._jobs.get_nowait()
            try:
                future.set_result(job())
            except Exception as exc:  # handed to the page, which shows it
                future.set_exception(exc)

    def _record(self, msg: can.Message | None) -> None:
        sink = self._sink
        if sink is None:
            return
        try:
            if msg is None:
                sink.maybe_flush()
            else:
                sink(msg)
        except RecordingError as exc:
            self._sink = None
            self.recording_error = str(exc)

    def _settle(self) -> None:
        still = []
        for pending, future in self._waiting:
            if pending.page is not None:
                future.set_result((pending.request, pending.page))
            elif pending.expired or pending.cancelled:
                request = pending.request
                future.set_exception(
                    NodeError(
                        f"{request.unanswered} from {request.node} within "
                        f"{pending.timeout_s:g} s (is it up?)"
                    )
                )
            else:
                still.append((pending, future))
        self._waiting = still

    def _close_recording(self) -> None:
        sink, self._sink = self._sink, None
        if sink is not None:
            try:
                sink.close()
            except RecordingError as exc:
                LOG.error("%s", exc)
