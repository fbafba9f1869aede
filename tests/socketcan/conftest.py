"""The socketcan tier: the bench on a real SocketCAN bus (vcan0), natively or inside the VM of
scripts/vcan_vm.sh (scripts/test_socketcan.sh picks). Every test fails, never skips, when vcan0
or can-utils is missing: in CI a skipped tier would look like a passed one.

Python start-up inside the TCG guest takes 10-40 s per process, so the bench runs are shared:
one `bench up` run (three nodes, car at rest) serves the summary, candump/cantools, cansend and
`bench record` (.blf) tests; one run with the external controller serves the controller-alone
and `bench record` (.log) tests; one run at rest with hostile traffic on vcan0 (cansend of
remote and wrong-length frames, a raw CAN socket writing random ids and payloads) serves the
bus-boundary tests."""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DBC = ROOT / "dbc" / "suspension.dbc"
FULL_CAR_FD_DBC = ROOT / "dbc" / "full_car_fd.dbc"
CHANNEL = "vcan0"
BUS_ARGS = ["--interface", "socketcan", "--channel", CHANNEL]
STARTUP_S = float(os.environ.get("BENCH_SOCKETCAN_STARTUP_S", "240"))
"""Longest wait for node start-up (Python in the TCG guest is slow to start)."""
RUN_S = 20.0
"""Run time of each bench up run after all heartbeats, s. Under emulation the loop runs at a
third to a half of its rate (measured in 12 s runs: the controller made 311-468 of its 1200
steps, the plant 3101-4671 of 12000), and the counts the tests ask for (over 500 DAMPER_STATEs
after settling, over 1000 decoded frames in the second half) came within 10 % of that; 20 s
gives them room."""
SLOW_CYCLE_MS = 10
"""The VM runs the loop messages every 10 ms instead of 2 ms (a DBC profile made with
bench.contract.dbc.write_loop_profile): under software emulation Python is 10-30 times slower and
cannot keep five processes at 2,000 frames/s. The VM proves function on real SocketCAN; timing
figures belong to the host (README)."""
ECU_TIMEOUT_MS = 10 * SLOW_CYCLE_MS
"""The ECU's command timeout is a parameter in ms (not a DBC period): ten command cycles here."""
AT_REST_ROAD = "step:height=0,time=100"
"""A road that stays flat for the whole run: the car is at rest on its static wheel load."""
CTRL_STATUS_ID = 0x703


def vcan0_problem() -> str | None:
    """Why vcan0 cannot be used here, or None when it can."""
    if not hasattr(socket, "AF_CAN"):
        return "this Python has no socket.AF_CAN"
    try:
        sock = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except OSError as exc:
        return f"no SocketCAN in this kernel ({exc})"
    try:
        sock.bind((CHANNEL,))
    except OSError as exc:
        return f"cannot bind to {CHANNEL} ({exc}); run scripts/setup_vcan.sh"
    finally:
        sock.close()
    for tool in ("candump", "cansend"):
        if shutil.which(tool) is None:
            return f"{tool} is missing (apt-get install can-utils)"
    return None


@pytest.fixture(scope="session", autouse=True)
def require_vcan0() -> None:
    """Fail (not skip) every test of the tier when vcan0 or can-utils is missing."""
    problem = vcan0_problem()
    if problem:
        pytest.fail(
            f"socketcan tier cannot run: {problem}. Run it with scripts/test_socketcan.sh "
            "(boots a VM with vcan0 where the kernel has no SocketCAN).",
            pytrace=False,
        )


def child_env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")


def python_m(module: str, *args: str) -> list[str]:
    return [sys.executable, "-m", module, *args]


def start(argv: list[str], log: Path) -> subprocess.Popen[bytes]:
    """Start argv in the background in the checkout, stdout and stderr to log."""
    with log.open("wb") as fh:
        return subprocess.Popen(
            argv, stdout=fh, stderr=subprocess.STDOUT, cwd=str(ROOT), env=child_env()
        )


def stop(proc: subprocess.Popen[bytes], sig: int = signal.SIGINT, timeout_s: float = 60.0) -> int:
    """Send sig (if still running) and wait; kill after timeout_s. Returns the exit code."""
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def wait_until(what: str, check: Callable[[], bool], timeout_s: float, procs: list) -> None:
    """Poll check() until it is true; fail when timeout_s passes or a process died."""
    deadline = time.monotonic() + timeout_s
    while not check():
        for proc in procs:
            if proc.poll() is not None:
                raise AssertionError(f"while waiting for {what}: {proc.args} exited {proc.poll()}")
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(0.2)


CANDUMP_LINE = re.compile(r"^\((\d+\.\d+)\) (\S+) ([0-9A-F]{3,8})#([0-9A-F]*)\s*$")
CANDUMP_FD_LINE = re.compile(r"^\((\d+\.\d+)\) (\S+) ([0-9A-F]{3,8})##([0-9A-F])([0-9A-F]*)\s*$")
"""A CAN FD frame in `candump -L`: ID##F then the data, F the flags nibble (1: bit-rate
switch, 2: error state indicator)."""


@dataclass(frozen=True)
class Frame:
    timestamp: float
    arbitration_id: int
    data: bytes
    fd_flags: int | None = None
    """None for a classic frame; the CAN FD flags of an FD frame."""


def read_candump(path: Path) -> list[Frame]:
    """Frames of a `candump -L` capture (complete lines only), classic and CAN FD."""
    frames = []
    for line in path.read_text().splitlines():
        m = CANDUMP_LINE.match(line)
        if m:
            frames.append(Frame(float(m[1]), int(m[3], 16), bytes.fromhex(m[4])))
            continue
        m = CANDUMP_FD_LINE.match(line)
        if m:
            frames.append(Frame(float(m[1]), int(m[3], 16), bytes.fromhex(m[5]), int(m[4], 16)))
    return frames


def capture_has_id(path: Path, frame_id: int) -> bool:
    return path.exists() and f" {frame_id:03X}#" in path.read_text()


@dataclass
class Run:
    """One bench run on vcan0 and what was captured alongside it."""

    folder: Path
    bench: subprocess.CompletedProcess[str] | None = None
    bench_log: str = ""
    capture: Path = Path()
    record: Path = Path()
    record_log: str = ""
    record_rc: int | None = None
    extras: dict[str, object] = field(default_factory=dict)

    def frames(self) -> list[Frame]:
        return read_candump(self.capture)


def bench_run(
    folder: Path,
    up_args: list[str],
    record_name: str,
    during: Callable[[Run, list[subprocess.Popen[bytes]]], None] | None = None,
    extra_procs: dict[str, list[str]] | None = None,
    bus_args: list[str] = BUS_ARGS,
    dbc: Path = DBC,
) -> Run:
    """candump -L + `bench record -o record_name` + extra processes + `bench up up_args`, both
    on bus_args (none: the embedded default, which must find vcan0 by itself).

    `during(run, procs)` is called once the bench's status frames are on the bus and the
    recorder is ready."""
    folder.mkdir(parents=True, exist_ok=True)
    run = Run(folder, capture=folder / "candump.log", record=folder / record_name)
    with run.capture.open("wb") as fh:
        # A large socket buffer: in the emulated guest candump may wait for a CPU for a while.
        candump = subprocess.Popen(
            ["candump", "-L", "-r", "4194304", CHANNEL], stdout=fh, stderr=subprocess.PIPE
        )
    others = {
        name: start(argv, folder / f"{name}.out") for name, argv in (extra_procs or {}).items()
    }
    recorder = start(
        python_m("bench", "record", "-o", str(run.record), *bus_args), folder / "record.out"
    )
    up_argv = python_m(
        "bench", "up", "--quiet", "--duration", f"{RUN_S:g}", "--startup-timeout",
        f"{STARTUP_S:g}", "--log-dir", str(folder / "logs"), "--dbc", str(slow_dbc(folder, dbc)),
        f"--ecu-arg=--timeout-ms={ECU_TIMEOUT_MS}", *bus_args, *up_args,
    )  # fmt: skip
    up = start(up_argv, folder / "up.out")
    procs = [candump, recorder, up, *others.values()]
    try:
        if during is not None:
            wait_until(
                "the recorder and the bench's status frames",
                lambda: (
                    "record: " in (folder / "record.out").read_text()
                    and capture_has_id(run.capture, CTRL_STATUS_ID)
                ),
                STARTUP_S,
                procs,
            )
            during(run, procs)
        up.wait(STARTUP_S + RUN_S + 60)
        time.sleep(0.5)  # the last frames reach the recorder and candump
    finally:
        run.record_rc = stop(recorder, signal.SIGTERM)
        for proc in [up, *others.values()]:
            stop(proc)
        stop(candump)
    run.bench_log = (folder / "up.out").read_text()
    run.bench = subprocess.CompletedProcess(up_argv, up.returncode, run.bench_log, "")
    run.record_log = (folder / "record.out").read_text()
    for name in others:
        run.extras[f"{name}.out"] = (folder / f"{name}.out").read_text()
        run.extras[f"{name}.rc"] = others[name].returncode
    return run


def slow_dbc(folder: Path, dbc: Path = DBC) -> Path:
    """The slow profile of a DBC for this run (see SLOW_CYCLE_MS)."""
    from bench.contract.dbc import write_loop_profile

    return write_loop_profile(dbc, folder / f"{dbc.stem}-slow.dbc", SLOW_CYCLE_MS)


def bench_ctrl_frame_hex(command: int, strategy: int, counter: int) -> str:
    """BENCH_CTRL payload (8 bytes, hex) with its CRC: byte1 = counter | command << 4."""
    from bench.contract.e2e import frame_crc

    payload = bytearray(8)
    payload[1] = (counter & 0xF) | ((command & 0xF) << 4)
    payload[2] = strategy
    payload[0] = frame_crc(0x080, payload)
    return payload.hex().upper()


def switch_strategy(run: Run, procs: list[subprocess.Popen[bytes]]) -> None:
    """cansend a SET_STRATEGY minimax frame (another tool, not the bench, sends it)."""
    time.sleep(1.0)
    frame = f"080#{bench_ctrl_frame_hex(command=1, strategy=3, counter=5)}"
    run.extras["cansend_frame"] = frame
    run.extras["cansend_time"] = time.time()
    subprocess.run(["cansend", CHANNEL, frame], check=True, timeout=30)
    time.sleep(2.0)


@pytest.fixture(scope="session")
def rest_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Run]:
    """Three nodes, car at rest, SET_STRATEGY sent by cansend, `bench record -o rec.blf`; bench
    up and bench record are given no bus (the README's Quickstart): the default finds vcan0."""
    folder = tmp_path_factory.mktemp("rest_run")
    yield bench_run(
        folder, ["--road", AT_REST_ROAD], "rec.blf", during=switch_strategy, bus_args=[]
    )


@pytest.fixture(scope="session")
def external_controller_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Run]:
    """bench up --without controller + python -m controller, `bench record -o rec.log`."""
    folder = tmp_path_factory.mktemp("external_controller_run")
    controller = python_m("controller", "--dbc", str(slow_dbc(folder)), *BUS_ARGS)
    yield bench_run(
        folder,
        ["--without", "controller"],
        "rec.log",
        during=lambda run, procs: None,
        extra_procs={"controller": controller},
    )


@pytest.fixture(scope="session")
def full_car_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Run]:
    """bench up --vehicle full over the CAN FD profile (slow), car at rest, `bench record --fd
    -o rec.log`: the full car's FD frames on a real vcan0 with the FD MTU."""
    folder = tmp_path_factory.mktemp("full_car_run")
    yield bench_run(
        folder,
        ["--vehicle", "full", "--road", AT_REST_ROAD],
        "rec.log",
        during=lambda run, procs: None,
        bus_args=[*BUS_ARGS, "--fd"],
        dbc=FULL_CAR_FD_DBC,
    )


HOSTILE_RAW_FRAMES = 6000
"""Random frames a raw CAN socket writes during the hostile run (half with the bench's ids)."""


def hostile_traffic(run: Run, procs: list[subprocess.Popen[bytes]]) -> None:
    """Another tool on the bus: cansend of remote frames and frames of the wrong length with
    the bench's ids, then a raw CAN_RAW socket writing random ids (half of them the bench's)
    with random lengths and payloads, spread over a few seconds of the run."""
    import random
    import struct

    from bench.contract.dbc import load_database

    # BENCH_CTRL and BENCH_FAULT are commands with a CRC only (1 random frame in 256 passes),
    # XCP requests commands with none: a sender that forges them is a bench controller or a
    # calibration master, not hostile traffic.
    commands = {"BENCH_CTRL", "BENCH_FAULT", "XCP_CTRL_REQUEST", "XCP_ECU_REQUEST"}
    bench_ids = [m.frame_id for m in load_database().db.messages if m.name not in commands]
    sent: dict[str, int] = {"cansend": 0, "raw": 0}
    for fid in bench_ids:
        for frame in (f"{fid:03X}#R", f"{fid:03X}#R8", f"{fid:03X}#01", f"{fid:03X}#0102030405"):
            subprocess.run(["cansend", CHANNEL, frame], check=True, timeout=30)
            sent["cansend"] += 1
    rng = random.Random(11)
    sock = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    sock.bind((CHANNEL,))
    try:
        for k in range(HOSTILE_RAW_FRAMES):
            fid = rng.choice(bench_ids) if k % 2 else rng.randrange(0x800)
            length = rng.randrange(9)
            payload = rng.randbytes(length).ljust(8, b"\0")
            # struct can_frame: id, dlc, 3 pad bytes, 8 data bytes
            frame = struct.pack("=IB3x8s", fid, length, payload)
            for _ in range(100):
                try:
                    sock.send(frame)
                    break
                except OSError:  # ENOBUFS: the queue is full, wait for it to drain
                    time.sleep(0.001)
            sent["raw"] += 1
            if k % 200 == 199:
                time.sleep(0.05)
    finally:
        sock.close()
    run.extras["hostile_sent"] = sent
    time.sleep(1.0)


@pytest.fixture(scope="session")
def hostile_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Run]:
    """Three nodes, car at rest, hostile frames on vcan0 from can-utils and a raw socket."""
    folder = tmp_path_factory.mktemp("hostile_run")
    yield bench_run(folder, ["--road", AT_REST_ROAD], "rec.log", during=hostile_traffic)
