"""What a person sees of `bench up` in a terminal 100 columns wide: run on a real
pseudo-terminal, its output rendered by a terminal emulator (pyte); and piped.

On the TTY: the start-up lines stay in view above the live block, the block is redrawn in
place (one header row on the screen, never a cleared screen), no row is longer than 100
columns, and a rate not yet measured reads "-" (not 0.0 Hz). Piped: every line within 100
characters, the compact line every 5 s by default."""

from __future__ import annotations

import fcntl
import os
import pty
import random
import re
import select
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import pyte
import pytest

from tests.e2e.conftest import ROOT

pytestmark = pytest.mark.e2e
COLUMNS, ROWS = 100, 40
ESCAPES = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")


def bus_args() -> list[str]:
    port = random.Random().randrange(40000, 60000)
    return ["--interface", "udp_multicast", "--channel", "239.192.77.1",
            "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip


def run_on_pty(args: list[str], timeout_s: float = 120.0) -> list[tuple[float, bytes]]:
    """`python -m bench ARGS` with stdin, stdout and stderr on a pseudo-terminal of
    COLUMNS x ROWS; returns the output as (time, chunk) until the process ends."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", ROWS, COLUMNS, 0, 0))
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1", TERM="xterm",
               COLUMNS=str(COLUMNS), LINES=str(ROWS))  # fmt: skip
    env.pop("MPLBACKEND", None)
    proc = subprocess.Popen(
        [sys.executable, "-m", "bench", *args], stdin=slave, stdout=slave, stderr=slave,
        cwd=str(ROOT), env=env, close_fds=True,
    )  # fmt: skip
    os.close(slave)
    chunks: list[tuple[float, bytes]] = []
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 0.5)
            if ready:
                try:
                    data = os.read(master, 65536)
                except OSError:  # EIO: the process closed the terminal
                    break
                if not data:
                    break
                chunks.append((time.monotonic(), data))
            elif proc.poll() is not None:
                break
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=30)
        os.close(master)
    assert proc.returncode == 0, b"".join(c for _, c in chunks).decode(errors="replace")
    return chunks


def rendered(data: bytes) -> list[str]:
    screen = pyte.Screen(COLUMNS, ROWS)
    pyte.ByteStream(screen).feed(data)
    return [line.rstrip() for line in screen.display]


def test_the_live_view_fits_100_columns_and_keeps_the_start_up_lines(tmp_path: Path) -> None:
    logs = Path("/tmp") / f"lv{os.getpid()}"  # a short path: its line is shown too
    chunks = run_on_pty(["up", "--duration", "6", "--view-every", "0.5", "--log-dir",
                         str(logs), *bus_args()])  # fmt: skip
    data = b"".join(c for _, c in chunks)
    text = data.decode()
    assert "\x1b[2J" not in text and "\x1b[3J" not in text and "\x1b[H" not in text  # no wipe
    for line in ESCAPES.sub("", text).replace("\r\n", "\n").split("\n"):
        assert len(line) <= COLUMNS, line
    # Mid-run (up to the last update before the summary): start-up lines on top, then one
    # live block.
    last_update = data.rindex(b"signals  a_B", 0, data.index(b"bench up summary"))
    screen = rendered(data[: data.index(b"\n", last_update) + 1])
    shown = [line for line in screen if line]
    assert shown[0].startswith("bench up: no vcan0 here") or shown[0].startswith("bench up: bus")
    assert any(line.startswith("bench up: nodes PLANT (pid") for line in shown), shown
    assert sum(line.startswith("node  process") for line in screen) == 1, screen
    rows = {line.split()[0]: line for line in shown if line.split()[0] in ("PLANT", "ECU", "CTRL")}
    assert set(rows) == {"PLANT", "ECU", "CTRL"}, shown
    for name, row in rows.items():
        assert re.search(r" RUN +\d+\.\d Hz ", row), (name, row)  # measured by now
    assert any(line.startswith("signals  a_B") for line in shown)
    # The first update comes before any rate is measured: "-", never "0.0 Hz".
    assert " 0.0 Hz" not in ESCAPES.sub("", text)
    # The end: the block gives way to the summary, which fits as well.
    final = rendered(data)
    assert any(line.startswith("bench up summary: duration 6 s reached") for line in final)
    assert not any(line.startswith("node  process") for line in final), final


def test_piped_every_line_fits_and_the_compact_line_comes_every_5_s(tmp_path: Path) -> None:
    logs = Path("/tmp") / f"lp{os.getpid()}"
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    result = subprocess.run(
        [sys.executable, "-m", "bench", "up", "--duration", "11", "--log-dir", str(logs),
         *bus_args()],
        capture_output=True, text=True, timeout=120, cwd=str(ROOT), env=env,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    for line in (result.stdout + result.stderr).splitlines():
        assert len(line) <= COLUMNS and "\x1b" not in line, line
    compact = [line for line in result.stdout.splitlines() if line.startswith("t=")]
    assert [line.split()[0] for line in compact] == ["t=5s", "t=10s"], result.stdout
    for line in compact:
        assert re.fullmatch(r"t=\d+s skyhook: PLANT RUN \d+Hz \d+ovr ECU RUN .*", line), line


def test_monitor_table_redraws_one_row_per_message_within_100_columns(tmp_path: Path) -> None:
    """`bench monitor --table` on the pty beside a running bench: the table is redrawn in
    place (one column-head row on the screen), a row per message of the bench with its rate
    near the DBC's (sensor frames 500 Hz) and its decoded values, every line within 100
    columns."""
    from bench.contract.dbc import load_database
    from tests.e2e.conftest import start_bench

    args = bus_args()
    bench = start_bench(["up", "--duration", "40", "--quiet", "--log-dir", str(tmp_path / "logs"),
                         *args], tmp_path / "up.out")  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while "nodes PLANT" not in (tmp_path / "up.out").read_text():
            assert time.monotonic() < deadline and bench.poll() is None
            time.sleep(0.2)
        time.sleep(2.0)  # the nodes import and start sending
        chunks = run_on_pty(["monitor", "--table", "--duration", "4", "--every", "0.5", *args])
    finally:
        bench.send_signal(2)
        bench.wait(timeout=60)
    data = b"".join(c for _, c in chunks)
    text = data.decode()
    assert "\x1b[2J" not in text and "\x1b[H" not in text  # redrawn in place, no wipe
    for line in ESCAPES.sub("", text).replace("\r\n", "\n").split("\n"):
        assert len(line) <= COLUMNS, line
    assert text.count("message") >= 4  # redrawn several times ...
    screen = rendered(data)
    assert sum(line.strip().startswith("id message") for line in screen) == 1, (
        screen
    )  # ... in place
    rows = {line.split()[1]: line for line in screen if len(line.split()) > 1}
    db = load_database()
    for name in ("SENS_ACCEL", "SENS_LOAD_TRAVEL", "DAMPER_CMD", "DAMPER_STATE", "PLANT_STATUS"):
        assert name in rows, screen
    hz = float(rows["SENS_ACCEL"].split()[4])
    want = 1.0 / db.cycle_time_s("SENS_ACCEL")
    assert hz == pytest.approx(want, rel=0.2), rows["SENS_ACCEL"]
    assert "BodyAccel=" in rows["SENS_ACCEL"]
    assert any(line.startswith("monitor: ") and "frames received" in line for line in screen)
