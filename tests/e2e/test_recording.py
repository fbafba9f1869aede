"""Recording that loses nothing: `bench record` killed by SIGKILL in every format the README
calls durable (.log, .asc, .csv, .trc, .blf) keeps every frame but those of the last half second
(the claim: flushed at least every 0.5 s), checked at that bound plus a measured margin, and the
file still opens in python-can; so does `bench up --record`. A full disk (/dev/full) or an
unwritable path is one line and exit code 2."""

from __future__ import annotations

import contextlib
import itertools
import os
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

import can
import pytest

from bench.contract.codec import FrameCodec
from bench.contract.dbc import load_database
from bench.rig.recorder import FLUSH_S
from tests.e2e.conftest import one_line_error, run_bench, start_bench

pytestmark = pytest.mark.e2e
DB = load_database()

DURABLE = [".log", ".asc", ".csv", ".trc", ".blf"]
"""The formats the README says survive a SIGKILL (bench/rig/recorder.py's RecordSink)."""
SEQ_ID = 0x555
"""Id of the numbered frames of the slow sender (no bench message: the recorder keeps any)."""
SLOW_HZ = 50.0
"""The slow sender's rate. Slow on purpose: at 1 kHz the text writers' 8 KiB buffers fill
within a few hundred ms and reach the file on their own, so a late flush would not show; at
50 Hz only the recorder's flush brings frames to the file (0.5 s is 25 frames, 1-2 KiB)."""
LOSS_MARGIN_S = 0.15
"""Margin over the claimed FLUSH_S = 0.5 s, for both bounds below (a frame's time in the
recorder's buffers, and what a SIGKILL loses); the old test allowed 1.0 s and only for .log and
.blf. Measured, 3 runs per format (15 runs) on 2 loaded cores: longest time in the buffers
0.503-0.509 s, loss at the SIGKILL 0.451-0.456 s, no frame missing in between, in every
format. The margin (0.14 s over the worst run) covers a frame's way to the recorder, the 20 ms
between slow frames (the flush is checked when a frame arrives or a 0.1 s receive wait ends),
this test's 5 ms polling and a stall of the loaded host; a recorder flushing every 1 s or 2 s
exceeds it by far."""
BOUND_S = FLUSH_S + LOSS_MARGIN_S


def bus_kwargs(bus_args: list[str]) -> dict[str, object]:
    port = int(next(a for a in bus_args if a.startswith("port=")).split("=")[1])
    return {"interface": "udp_multicast", "channel": "239.192.77.1", "port": port,
            "hop_limit": 0}  # fmt: skip


class Sender(threading.Thread):
    """Sends SENS_ACCEL frames at about 1 kHz until stopped."""

    def __init__(self, bus_args: list[str]) -> None:
        super().__init__(daemon=True)
        self.bus = can.Bus(**bus_kwargs(bus_args))  # type: ignore[arg-type]
        self.stop = threading.Event()
        self.codec = FrameCodec(DB, "SENS_ACCEL")

    def run(self) -> None:
        while not self.stop.is_set():
            self.bus.send(self.codec.encode({"BodyAccel": 0.5, "WheelAccel": 1.0}))
            time.sleep(0.001)
        self.bus.shutdown()


class NumberedSender(threading.Thread):
    """Sends frames SEQ_ID numbered 0, 1, 2, ... (8-byte big-endian payload) at rate_hz until
    stopped; sent[n] is the wall time (time.time()) just before frame n went out."""

    def __init__(self, bus_args: list[str], rate_hz: float) -> None:
        super().__init__(daemon=True)
        self.bus = can.Bus(**bus_kwargs(bus_args))  # type: ignore[arg-type]
        self.stop = threading.Event()
        self.period_s = 1.0 / rate_hz
        self.sent: list[float] = []

    def run(self) -> None:
        next_s = time.monotonic()
        while not self.stop.is_set():
            seq = len(self.sent)
            self.sent.append(time.time())
            msg = can.Message(arbitration_id=SEQ_ID, data=seq.to_bytes(8, "big"),
                              is_extended_id=False)  # fmt: skip
            self.bus.send(msg)
            next_s += self.period_s
            time.sleep(max(0.0, next_s - time.monotonic()))
        self.bus.shutdown()

    def first_after(self, t: float) -> float | None:
        """Send time of the first frame sent after wall time t."""
        return next((s for s in self.sent if s > t), None)


def kill_children(text: str) -> None:
    for pid in re.findall(r"\(pid (\d+)\)", text):
        with contextlib.suppress(ProcessLookupError):
            os.kill(int(pid), signal.SIGKILL)


def next_growth(path: Path, timeout_s: float = 30.0) -> float:
    """Wall time at which path next changes size (polled every 5 ms)."""
    deadline = time.monotonic() + timeout_s
    size = path.stat().st_size if path.exists() else -1
    while time.monotonic() < deadline:
        now_size = path.stat().st_size if path.exists() else -1
        if now_size != size:
            return time.time()
        time.sleep(0.005)
    raise AssertionError(f"{path} did not grow for {timeout_s} s")


def watch_growth(path: Path, seconds: float) -> list[float]:
    """Wall times at which path grew, from its first growth with frames for seconds."""
    deadline = time.monotonic() + 60
    while not (path.exists() and path.stat().st_size > 0):  # created (a header, perhaps)
        assert time.monotonic() < deadline, f"{path} was not created"
        time.sleep(0.005)
    growth = [next_growth(path)]
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        growth.append(next_growth(path))
    return growth


def sigkill_once_grown(
    proc: subprocess.Popen[bytes], path: Path, size: int, after_s: float
) -> float:
    """SIGKILL proc after_s seconds after path has grown past size bytes; returns when."""
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (path.exists() and path.stat().st_size > size):
        time.sleep(0.1)
    time.sleep(after_s)
    killed_at = time.time()
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    return killed_at


KILL_PHASE_S = 0.45
"""The SIGKILL comes this long after the file last grew: just before the next flush is due,
where a recorder that keeps its promise loses the most (about 0.45 s of frames)."""


@pytest.mark.parametrize("suffix", DURABLE)
def test_bench_record_survives_sigkill(tmp_path: Path, bus_args: list[str], suffix: str) -> None:
    path = tmp_path / f"rec{suffix}"
    sender = NumberedSender(bus_args, SLOW_HZ)
    sender.start()
    rec = start_bench(["record", "-o", str(path), *bus_args], tmp_path / "rec.out")
    try:
        growth = watch_growth(path, 4.0)
        grew_at = next_growth(path)  # the next flush
        time.sleep(max(0.0, grew_at + KILL_PHASE_S - time.time()))
        killed_at = time.time()
        rec.send_signal(signal.SIGKILL)
        rec.wait(timeout=30)
    finally:
        sender.stop.set()
        sender.join(timeout=10)
        if rec.poll() is None:
            rec.kill()
    # Flushed at least every 0.5 s: from the first frame sent after one growth of the file
    # to the next growth, no frame stayed in the recorder longer than the bound (measured at
    # most 0.509 s; a recorder flushing every 2 s holds them about 2 s).
    residence = []
    for a, b in itertools.pairwise(growth):
        first = sender.first_after(a)
        if first is not None and first < b:
            residence.append(b - first)
    assert residence and max(residence) <= BOUND_S, (suffix, max(residence), residence)
    frames = list(can.LogReader(str(path)))  # opens and reads to the end
    seqs = [int.from_bytes(f.data, "big") for f in frames if f.arbitration_id == SEQ_ID]
    assert len(seqs) > 4.0 * SLOW_HZ * 0.8, len(seqs)
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), "a frame is missing in between"
    # All but the last half second: the newest frame in the file went out at most BOUND_S
    # before the SIGKILL (the kill came KILL_PHASE_S after a flush: measured 0.451-0.456 s).
    lost_s = killed_at - sender.sent[seqs[-1]]
    assert lost_s <= BOUND_S, (suffix, lost_s)


def test_bench_up_record_survives_sigkill(tmp_path: Path, bus_args: list[str]) -> None:
    path, out = tmp_path / "up.log", tmp_path / "up.out"
    bench = start_bench(
        ["up", "--duration", "60", "--quiet", "--record", str(path), "--log-dir", str(tmp_path),
         "--plant-arg=--duration=40", "--ecu-arg=--duration=40", "--ctrl-arg=--duration=40",
         *bus_args],
        out,
    )  # fmt: skip
    try:
        killed_at = sigkill_once_grown(bench, path, 50_000, 2.0)
    finally:
        if bench.poll() is None:
            bench.kill()
        kill_children(out.read_text())
    frames = list(can.LogReader(str(path)))
    assert len(frames) > 2000
    # The frames' times are their receive times on this host: the newest in the file came at
    # most BOUND_S before the SIGKILL (was 1.0 s). Measured, 3 runs: 0.05-0.10 s; at 2 ms the
    # file also grows whenever a writer buffer fills, so this is the claim at a full bus rather
    # than a test of the flush (test_bench_record_survives_sigkill is that).
    assert frames[-1].timestamp >= killed_at - BOUND_S, killed_at - frames[-1].timestamp


@pytest.mark.no_timing
def test_full_disk_is_one_line(tmp_path: Path, bus_args: list[str]) -> None:
    full = tmp_path / "full.log"
    full.symlink_to("/dev/full")
    sender = Sender(bus_args)
    sender.start()
    try:
        result = run_bench(["record", "-o", str(full), "--duration", "20", *bus_args])
    finally:
        sender.stop.set()
    one_line_error(result, "writing failed: No space left on device")
    up = run_bench(
        ["up", "--duration", "30", "--quiet", "--record", str(full), "--log-dir", str(tmp_path),
         *bus_args]
    )  # fmt: skip
    one_line_error(up, "writing failed: No space left on device")
    assert "bench up summary: recording failed" in up.stdout
    assert re.search(r"PLANT\s+exit 0", up.stdout)  # the nodes were stopped gracefully


@pytest.mark.no_timing
@pytest.mark.parametrize("command", ["record", "up"])
def test_unwritable_path_is_one_line(tmp_path: Path, bus_args: list[str], command: str) -> None:
    path = "/proc/bench-test.log"
    args = ["record", "-o", path] if command == "record" else [
        "up", "--duration", "5", "--record", path, "--log-dir", str(tmp_path)]  # fmt: skip
    one_line_error(run_bench([*args, *bus_args], timeout_s=60), "/proc/bench-test.log")
