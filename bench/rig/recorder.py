"""Recording the bus to a log file in any format python-can writes (bench record, bench up
--record).

The format follows the file extension (python-can's can.Logger): .asc (Vector ASCII), .blf
(Vector binary), .csv, .db (SQLite), .log (candump -L), .trc (PEAK), .txt (can.Printer) and
.mf4 (ASAM MDF 4, needs the optional package asammdf); any of these but .blf/.db/.mf4 may be
gzip-compressed by appending .gz (e.g. run.asc.gz).

Losing nothing (`RecordSink`): the writer is flushed to the operating system at least every
FLUSH_S = 0.5 s, also while no frame arrives, so a SIGKILL of the recorder loses at most the
last half second and the file still opens in python-can. That holds for the formats that are
a plain sequence of records: .log, .asc, .csv, .trc, .txt, and .blf (at every flush the
recorder closes the open BLF container and rewrites the file header with the start time and
sizes in place). A clean stop finalizes every format. Not SIGKILL-safe: .gz (the gzip trailer
is written only at close), .mf4 (written at close) and .db (SQLite commits on its own
schedule). Flushing goes to the page cache: a SIGKILL or a crash of the process loses nothing
flushed; a power cut may (no fsync). A full disk or an unwritable file is a RecordingError of
one line (`run.log: writing failed: No space left on device`).
"""

from __future__ import annotations

import contextlib
import importlib.util
import time
from pathlib import Path
from typing import Any

from bench.contract.errors import BenchError, ConfigError
from bench.rig.listen import Listener, stop_on_signals
from bench.runtime import deferred_mf4

FLUSH_S = 0.5
"""Longest time a received frame stays in the recorder's buffers before reaching the OS."""

NOT_GZIP_COMPATIBLE = frozenset({".blf", ".db", ".mf4"})
CANNOT_STORE_ERROR_REMOTE = frozenset({".trc"})
"""Formats whose python-can writer drops error and remote frames (with a warning per frame):
the recorder skips those frames itself and counts them instead."""


class RecordingError(BenchError):
    """Writing or closing a recording failed (full disk, unwritable file)."""


def writable_formats() -> dict[str, str]:
    """Extension -> python-can writer class name, for every format this python-can can write."""
    from can.io.logger import MESSAGE_WRITERS, _update_writer_plugins

    _update_writer_plugins()
    return {suffix: cls.__name__ for suffix, cls in sorted(MESSAGE_WRITERS.items())}


def check_output_path(path: Path) -> str:
    """The log format of `path` from its extension; ConfigError when it cannot be written.

    Checks the extension (and .gz compound), the optional asammdf package for .mf4 and that the
    folder exists, before any bus is opened.
    """
    formats = writable_formats()
    suffixes = [s.lower() for s in path.suffixes]
    if not suffixes:
        raise ConfigError(
            f"{path}: no file extension; choose the format by one of {', '.join(formats)}"
        )
    suffix = suffixes[-1]
    if suffix == ".gz":
        if len(suffixes) < 2 or suffixes[-2] not in formats:
            raise ConfigError(
                f"{path}: .gz needs a log format before it, e.g. run.asc.gz "
                f"(formats: {', '.join(formats)})"
            )
        if suffixes[-2] in NOT_GZIP_COMPATIBLE:
            raise ConfigError(f"{path}: python-can cannot gzip the {suffixes[-2]} format")
        suffix = suffixes[-2]
    if suffix not in formats:
        raise ConfigError(
            f"{path}: unknown log format {suffix!r}; choose from {', '.join(formats)}"
        )
    if suffix == ".mf4" and importlib.util.find_spec("asammdf") is None:
        raise ConfigError(
            f"{path}: writing .mf4 needs the Python package asammdf, which is not installed "
            "(pip install asammdf), or choose .blf/.asc/.log"
        )
    if path.is_dir():
        raise ConfigError(f"{path}: is a directory")
    parent = path.parent
    if not parent.is_dir():
        raise ConfigError(f"{path}: cannot write: folder {parent} does not exist")
    return suffix


class RecordSink:
    """A python-can log writer that flushes at least every flush_s and turns I/O errors into
    one-line RecordingErrors (see the module docstring)."""

    def __init__(self, path: Path, flush_s: float = FLUSH_S) -> None:
        import can

        self.path = path
        self.flush_s = flush_s
        self.frames = 0
        deferred_mf4.enable_for(path)
        try:
            self.writer: Any = can.Logger(path)
            if type(self.writer).__name__ == "MF4Writer":
                self.writer = Mf4Batch(self.writer)
        except OSError as exc:
            raise RecordingError(f"{path}: cannot write: {exc.strerror or exc}") from exc
        except (ValueError, NotImplementedError, ImportError) as exc:
            raise RecordingError(f"{path}: {str(exc).strip() or type(exc).__name__}") from exc
        self._next_flush = time.monotonic() + flush_s
        self._dirty = False
        self._closed = False

    def __call__(self, msg: Any) -> None:
        """Write one frame (flushing when due)."""
        try:
            self.writer.on_message_received(msg)
        except (OSError, ValueError) as exc:  # ValueError: "I/O operation on closed file"
            self._fail(exc)
        self.frames += 1
        self._dirty = True
        if time.monotonic() >= self._next_flush:
            self.flush()

    def maybe_flush(self) -> None:
        """Flush when FLUSH_S has passed since the last flush (call while idle too)."""
        if self._dirty and time.monotonic() >= self._next_flush:
            self.flush()

    def flush(self) -> None:
        """Push everything written so far to the operating system."""
        self._next_flush = time.monotonic() + self.flush_s
        self._dirty = False
        writer = self.writer
        try:
            if isinstance(writer, Mf4Batch):
                writer.flush()
            if hasattr(writer, "_flush") and hasattr(writer, "max_container_size"):
                _flush_blf(writer)
            file = getattr(writer, "file", None)
            if file is not None and not file.closed:
                file.flush()
        except OSError as exc:
            self._fail(exc)

    def _fail(self, exc: Exception) -> None:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        self._closed = True
        with contextlib.suppress(Exception):  # the file is broken; closing may fail again
            self.writer.stop()
        raise RecordingError(f"{self.path}: writing failed: {reason}") from exc

    def close(self) -> None:
        """Finalize the file (BLF header, gzip trailer); RecordingError when that fails."""
        if self._closed:
            return
        self._closed = True
        try:
            self.writer.stop()
        except (OSError, ValueError) as exc:
            raise RecordingError(f"{self.path}: closing the log failed: {exc}") from exc


class Mf4Batch:
    """python-can's MF4Writer with its data frames appended in batches.

    The writer makes one asammdf ``extend`` per frame, about 330 us each here: at the bench's
    2,500 frames/s that is most of a core, and `bench up --record run.mf4` lost half the
    frames of a loaded host (its receive socket overflowed). Data frames are collected and
    appended in one ``extend`` per flush (RecordSink flushes at least every FLUSH_S, and at
    close), into the writer's own data-frame group, with its own record layout and time base;
    error and remote frames go through the writer itself after the batch, so the order holds.
    """

    BATCH = 4096

    def __init__(self, writer: Any) -> None:
        from can.io import mf4

        self.writer = writer
        self._dtype = mf4.STD_DTYPE
        self._rows: list[Any] = []

    def on_message_received(self, msg: Any) -> None:
        if msg.is_remote_frame or msg.is_error_frame:
            self.flush()
            self.writer.on_message_received(msg)
            return
        self._rows.append(msg)
        if len(self._rows) >= self.BATCH:
            self.flush()

    def flush(self) -> None:
        """Append the collected data frames to the file's data-frame group."""
        if not self._rows:
            return
        import numpy as np
        from can.util import channel2int, len2dlc

        rows, self._rows = self._rows, []
        w = self.writer
        n = len(rows)
        rec = np.zeros(n, dtype=self._dtype)
        times = np.empty(n)
        data = rec["CAN_DataFrame.DataBytes"]
        for k, msg in enumerate(rows):
            t = msg.timestamp
            if t is None:
                t = w.last_timestamp
            else:
                w.last_timestamp = max(w.last_timestamp, t)
            times[k] = t - w._start_time
            channel = channel2int(msg.channel)
            r = rec[k]
            if channel is not None:
                r["CAN_DataFrame.BusChannel"] = channel
            r["CAN_DataFrame.ID"] = msg.arbitration_id
            r["CAN_DataFrame.IDE"] = int(msg.is_extended_id)
            r["CAN_DataFrame.Dir"] = 0 if msg.is_rx else 1
            size = len(msg.data)
            r["CAN_DataFrame.DataLength"] = size
            data[k, :size] = np.frombuffer(bytes(msg.data), dtype=np.uint8)
            if msg.is_fd:
                r["CAN_DataFrame.DLC"] = len2dlc(msg.dlc)
                r["CAN_DataFrame.ESI"] = int(msg.error_state_indicator)
                r["CAN_DataFrame.BRS"] = int(msg.bitrate_switch)
                r["CAN_DataFrame.EDL"] = 1
            else:
                r["CAN_DataFrame.DLC"] = msg.dlc
        w._mdf.extend(0, [(times, None), (rec, None)])

    def stop(self) -> None:
        self.flush()
        self.writer.stop()


def _flush_blf(writer: Any) -> None:
    """BLF: close the open container and rewrite the file header (start time, sizes) in
    place, so a reader sees every frame so far with its absolute time, even after a SIGKILL.
    Uses python-can's BLFWriter internals (_flush, _write_header), checked by the tests."""
    writer._flush()
    file = writer.file
    if getattr(writer, "start_timestamp", None) is None or not file.seekable():
        return
    end = file.tell()
    file.seek(0)
    writer._write_header(end)
    file.seek(end)


def record(
    bus: Any,
    sink: RecordSink,
    count: int | None,
    duration_s: float | None,
    bus_name: str,
    *,
    skip_error_remote: bool = False,
) -> tuple[int, int, str]:
    """Receive into `sink` until `count` frames are written, duration_s passes or a stop
    signal arrives. With skip_error_remote, error and remote frames are counted, not written.

    Returns (frames written, frames skipped, why it stopped).
    """
    written = 0
    skipped = 0
    with stop_on_signals() as stop:
        listener = Listener(bus, stop, duration_s, bus_name)
        while True:
            reason = listener.why_stopped()
            if reason:
                return written, skipped, reason
            msg = listener.recv(listener.timeout_s())
            if msg is None:
                sink.maybe_flush()
                continue
            if skip_error_remote and (msg.is_error_frame or msg.is_remote_frame):
                skipped += 1
                continue
            sink(msg)
            written += 1
            if count is not None and written >= count:
                return written, skipped, f"{count} frames"
