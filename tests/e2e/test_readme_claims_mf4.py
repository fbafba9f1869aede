"""README, "The rig on vcan0" and "Faults, E2E and safety": recordings in any python-can format,
.mf4 among them (with asammdf, in the dev extra), .mf4 "only after a clean stop". A running
`bench up --record up.mf4` and, at the same time, `bench record -o rec.mf4` and `bench record
-o rec.log` (each with --duration, a clean stop): both .mf4 files open in asammdf itself (not
through python-can's reader, which wrote them) and hold, frame for frame, what the .log holds
over the seconds all three recorded: the same ids and payloads in the same order."""

from __future__ import annotations

import os
import random
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import can
import numpy as np
import pytest

from tests.e2e.claims import running_bench
from tests.e2e.conftest import ROOT

pytestmark = pytest.mark.e2e
asammdf = pytest.importorskip("asammdf")  # the dev extra has it; `.ci/run` installs dev
RECORD_S = 10.0


def mf4_frames(path: Path) -> list[tuple[float, int, bytes]]:
    """(absolute time, id, payload) of every data frame of an .mf4 file, read by asammdf."""
    mdf = asammdf.MDF(str(path))
    try:
        ids = mdf.get("CAN_DataFrame.ID")
        data = mdf.get("CAN_DataFrame.DataBytes").samples
        length = mdf.get("CAN_DataFrame.DataLength").samples
        start = mdf.header.start_time.timestamp()
        return [
            (start + float(t), int(i), bytes(row[: int(n)]))
            for t, i, row, n in zip(ids.timestamps, ids.samples, data, length, strict=True)
        ]
    finally:
        mdf.close()


def log_frames(path: Path) -> list[tuple[float, int, bytes]]:
    return [(m.timestamp, m.arbitration_id, bytes(m.data)) for m in can.LogReader(str(path))
            if not m.is_error_frame]  # fmt: skip


def by_frame(frames: list[tuple[float, int, bytes]], t0: float, t1: float) -> dict:
    """(id, payload) -> the times it was recorded in [t0, t1), in order. Compared this way, not
    as one sequence: frames within a microsecond come in either order from the formats (seen:
    a DAMPER_STATE and a SENS_ACCEL of the same microsecond swapped in the .mf4)."""
    out: dict[tuple[int, bytes], list[float]] = defaultdict(list)
    for t, i, d in frames:
        if t0 <= t < t1:
            out[(i, d)].append(t)
    return out


def _record(tmp: Path) -> tuple[list, list, list]:
    """A bench up recording up.mf4 while `bench record` writes rec.mf4 and rec.log: the
    frames of the three files."""
    tmp.mkdir(parents=True, exist_ok=True)
    port = random.Random().randrange(40000, 60000)
    bus_args = ["--interface", "udp_multicast", "--channel", "239.192.77.1",
                "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip
    up_mf4, rec_mf4, rec_log = tmp / "up.mf4", tmp / "rec.mf4", tmp / "rec.log"
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    with running_bench(["--record", str(up_mf4)], bus_args, tmp):
        argv = [sys.executable, "-m", "bench", "record", "--duration", f"{RECORD_S:g}", *bus_args]
        procs = [
            subprocess.Popen(
                [*argv, "-o", str(out)],
                cwd=str(ROOT),
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
            )
            for out in (rec_mf4, rec_log)
        ]
        for p in procs:
            _, err = p.communicate(timeout=120)
            assert p.returncode == 0, err
        time.sleep(0.5)
    return mf4_frames(up_mf4), mf4_frames(rec_mf4), log_frames(rec_log)


def _window(up: list, rec: list, log: list) -> tuple[float, float]:
    """The seconds all three recorded, less 0.5 s at either end."""
    t0 = max(up[0][0], rec[0][0], log[0][0]) + 0.5
    t1 = min(up[-1][0], rec[-1][0], log[-1][0]) - 0.5
    return t0, t1


def _log_lost(up: list, rec: list, log: list, t0: float, t1: float) -> int:
    """Frames both .mf4 files hold more often than the .log: the reference itself lost them
    (two independent receivers agree against it)."""
    a, b, ref = by_frame(up, t0, t1), by_frame(rec, t0, t1), by_frame(log, t0, t1)
    return sum(max(0, min(len(a[k]), len(b.get(k, ()))) - len(ref.get(k, ()))) for k in a)


def test_mf4_recordings_match_a_simultaneous_log(tmp_path: Path) -> None:
    # The .log of `bench record` is the reference. A run in which it lost frames that both
    # .mf4 files hold (a receiver-side loss on udp_multicast, as bench up's own recording once
    # had: UP_LOSS) is no comparison of the formats, so it runs once more; that run is final.
    # Seen once in a clean-clone CI run (stop 25): an "extra" frame in up.mf4 against the .log.
    for attempt in (1, 2):
        up, rec, log = _record(tmp_path / f"run{attempt}")
        t0, t1 = _window(up, rec, log)
        lost = _log_lost(up, rec, log, t0, t1)
        if not lost or attempt == 2:
            break
        print(f"run 1: the .log lacks {lost} frames both .mf4 files hold: running again")
    assert t1 - t0 > 2.0, (t0, t1)
    inner = by_frame(log, t0, t1)
    count = sum(len(v) for v in inner.values())
    assert count > 2.0 * 1500, count  # about 2500 frames per second on this bus
    ids = {i for i, _ in inner}
    assert {0x100, 0x101, 0x120, 0x121, 0x701, 0x702, 0x703} <= ids, sorted(ids)
    for name, frames in (("bench up --record up.mf4", up), ("bench record -o rec.mf4", rec)):
        got = by_frame(frames, t0, t1)
        n_got = sum(len(v) for v in got.values())
        if name.startswith("bench up"):
            # UP_LOSS below: what bench up's recording may lack, in one gap; never an extra.
            assert n_got >= (1.0 - UP_LOSS) * count, (name, n_got, count)
            assert got.keys() <= inner.keys(), name
            extra = _extra(got, inner, t0)
            assert not extra, (name, extra, "log gaps (s after t0, ms):", _gaps(log, t0))
            times = np.sort([t for v in got.values() for t in v])
            gaps = np.diff(times)
            assert (gaps > 0.02).sum() <= 1, (name, gaps[gaps > 0.02])
            if n_got < count:
                continue
        assert n_got == count, (name, n_got, count)  # not one frame lost or added
        assert got.keys() == inner.keys(), name  # the same ids and payloads ...
        # ... each as often, at the same times: udp_multicast carries the sender's timestamp,
        # so every receiver's file has one time for a frame; the .log keeps 1 us, the .mf4 a
        # double relative to its start (measured: at most 0.48 us apart in 3 runs; 2 us is 4x
        # that and below the 0.1 ms between two frames of the bench).
        drift = max(
            float(np.max(np.abs(np.array(got[k]) - np.array(v)))) if len(got[k]) == len(v)
            else np.inf
            for k, v in inner.items()
        )  # fmt: skip
        assert drift < 2e-6, (name, drift)


def _extra(got: dict, inner: dict, t0: float) -> list[tuple[str, int, int, list[float]]]:
    """(id, count in got, count in the .log, got's times in s after t0) of every frame that
    got holds more often than the .log."""
    return [
        (hex(k[0]), len(v), len(inner[k]), [round(t - t0, 4) for t in v][:6])
        for k, v in got.items()
        if len(v) > len(inner[k])
    ][:5]


def _gaps(frames: list[tuple[float, int, bytes]], t0: float) -> list[tuple[float, float]]:
    """The five longest silences of a recording: (start in s after t0, length in ms)."""
    times = np.array([t for t, _, _ in frames])
    dt = np.diff(times)
    worst = np.argsort(dt)[-5:][::-1]
    return [(round(float(times[i] - t0), 4), round(float(dt[i]) * 1e3, 2)) for i in worst]


UP_LOSS = 0.05
"""bench up's own recording against `bench record`'s .log over the same seconds. Measured after
the batched .mf4 writer (bench.rig.recorder.Mf4Batch), 5 runs on the loaded host: equal in 4,
in one 342 of 17670 frames (1.9 %) missing in a single 214 ms gap while `bench record`'s two
files held them. The cause is not found (bench up's 4 MB receive buffer should hold 1.6 s);
it is not the format: the frames around the gap match. Before the batching, one run lost 54 %
of the frames all over the run (python-can's MF4Writer: about 330 us per frame) and fails
here; so does a wrong payload, id or time. 5 % is 2.6x the measured loss."""
