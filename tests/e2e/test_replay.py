"""`bench replay`: record a live bench, replay the recording onto another bus while recording
that one: the same frames in the same order, each at its recorded time relative to the first
(p99 of the timing error within 1 ms on this host); speed, filters and the real-bus guard."""

from __future__ import annotations

import random
import re
import time
from pathlib import Path

import can
import numpy as np
import pytest

from bench.contract.dbc import load_database
from tests.e2e.conftest import one_line_error, run_bench, start_bench

pytestmark = pytest.mark.e2e
DB = load_database()
TIMING_P99_S = 1e-3
"""The issue's bound for the replayed timing error at p99 on the host (the replay runs with
--rt-priority 10, as root does here and in CI). Measured on 2 cores at load 4-5 with other
jobs: p99 0.106 and 0.116 ms (max 0.2 and 7.8 ms); without SCHED_FIFO p99 5.3-6.2 ms; with
python-can's MessageSync every frame after the first was 17-19 ms early."""


def udp_bus() -> list[str]:
    port = random.Random().randrange(40000, 60000)
    return ["--interface", "udp_multicast", "--channel", "239.192.77.1",
            "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("replay")
    log = tmp / "original.log"
    result = run_bench(["up", "--duration", "3", "--quiet", "--record", str(log), "--log-dir",
                        str(tmp / "logs"), *udp_bus()], timeout_s=120)  # fmt: skip
    assert result.returncode == 0, result.stderr
    return log


def replay_and_record(
    recording: Path, tmp_path: Path, *options: str
) -> tuple[list[can.Message], str]:
    bus = udp_bus()
    again = tmp_path / "again.log"
    recorder = start_bench(["record", "-o", str(again), *bus], tmp_path / "record.out")
    deadline = time.monotonic() + 30
    while "record: " not in (tmp_path / "record.out").read_text():
        assert time.monotonic() < deadline and recorder.poll() is None
        time.sleep(0.05)
    time.sleep(0.3)  # the recorder's socket is open
    played = run_bench(
        ["replay", str(recording), *options, *bus, "--rt-priority", "10"], timeout_s=120
    )
    time.sleep(0.3)
    recorder.send_signal(2)
    assert recorder.wait(timeout=30) == 0
    assert played.returncode == 0, played.stderr
    return list(can.LogReader(str(again))), played.stderr


def timing_error(
    original: list[can.Message], replayed: list[can.Message], speed: float
) -> np.ndarray:
    o = np.array([m.timestamp for m in original])
    r = np.array([m.timestamp for m in replayed])
    return (r - r[0]) - (o - o[0]) / speed


def test_replayed_frames_are_the_recorded_ones_at_their_times(
    recording: Path, tmp_path: Path
) -> None:
    original = list(can.LogReader(str(recording)))
    replayed, stderr = replay_and_record(recording, tmp_path)
    assert len(original) > 3000
    assert [(m.arbitration_id, bytes(m.data)) for m in replayed] == [
        (m.arbitration_id, bytes(m.data)) for m in original
    ]
    error = np.abs(timing_error(original, replayed, 1.0))
    print("timing error p50/p99/max ms", np.percentile(error, [50, 99]) * 1e3, error.max() * 1e3)
    assert np.percentile(error, 99) <= TIMING_P99_S, np.percentile(error, 99)
    assert f"replay: {len(original)} frames sent in 1 pass, 0 filtered out" in stderr


def test_speed_and_a_node_filter(recording: Path, tmp_path: Path) -> None:
    ctrl = {DB.message(name).frame_id for name in ("DAMPER_CMD", "CTRL_STATUS")}
    original = [m for m in can.LogReader(str(recording)) if m.arbitration_id in ctrl]
    replayed, stderr = replay_and_record(recording, tmp_path, "--speed", "2", "--node", "CTRL")
    assert f"replay: {len(original)} frames sent in 1 pass" in stderr
    assert [(m.arbitration_id, bytes(m.data)) for m in replayed] == [
        (m.arbitration_id, bytes(m.data)) for m in original
    ]
    span_o = original[-1].timestamp - original[0].timestamp
    span_r = replayed[-1].timestamp - replayed[0].timestamp
    assert span_r == pytest.approx(span_o / 2, abs=0.005), (span_o, span_r)


@pytest.mark.no_timing
@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--speed", "0"], "--speed"),
        (["--message", "NOPE"], "unknown message NOPE"),
        (["--node", "NOBODY"], "unknown node NOBODY"),
        (["--interface", "socketcan", "--channel", "can0"], "not a virtual bus"),
    ],
)
def test_bad_input_is_one_line(recording: Path, args: list[str], needle: str) -> None:
    one_line_error(run_bench(["replay", str(recording), *args], timeout_s=30), needle)


@pytest.mark.no_timing
def test_a_missing_or_broken_file_is_one_line(tmp_path: Path) -> None:
    one_line_error(run_bench(["replay", str(tmp_path / "none.log"), *udp_bus()]), "no such log")
    broken = tmp_path / "broken.blf"
    broken.write_bytes(b"LOGG" + bytes(100))
    one_line_error(run_bench(["replay", str(broken), *udp_bus()]), "broken.blf")


def test_loop_plays_the_file_again_until_the_duration(recording: Path, tmp_path: Path) -> None:
    short = tmp_path / "short.log"
    frames = list(can.LogReader(str(recording)))
    span = [m for m in frames if m.timestamp - frames[0].timestamp < 0.5]
    with can.Logger(str(short)) as log:
        for m in span:
            log(m)
    replayed, stderr = replay_and_record(short, tmp_path, "--loop", "--duration", "1.8")
    passes = int(re.search(r"frames sent in (\d+) passes", stderr)[1])  # type: ignore[index]
    assert passes == 4, stderr  # 0.5 s a pass: the fourth is cut by the duration
    assert 3 * len(span) < len(replayed) < 4 * len(span)
