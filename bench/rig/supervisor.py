"""Starting, watching, restarting and stopping the node processes of `bench up`.

Each node is a real child process (`python -m rt_plant ...`) with its output in a log file of
the run folder (appended to on a restart). Stopping is graceful: SIGINT, then SIGTERM after
stop_timeout_s, then SIGKILL.

Restart policy (`bench up --restart on-failure`): a node that ends while the run goes on (a
crash, or a kill the bench injected) is started again after a backoff of
RESTART_BACKOFF_S * 2**k s (k = restarts so far: 0.5, 1, 2 s ...), at most max_restarts times;
the other nodes keep running meanwhile. A node that pauses (SIGSTOP) is continued (SIGCONT)
when its pause ends and always before the bench stops.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

MODULE_OF_NODE = {"PLANT": "rt_plant", "ECU": "ecu_sim", "CTRL": "controller"}
RESTART_POLICIES = ("never", "on-failure")
RESTART_BACKOFF_S = 0.5
"""Backoff before the first restart of a node; it doubles with every restart."""
DEFAULT_MAX_RESTARTS = 3


@dataclass(frozen=True)
class RestartPolicy:
    """Whether and when a node that ended during the run is started again (module docstring)."""

    mode: str = "never"
    """One of RESTART_POLICIES."""
    max_restarts: int = DEFAULT_MAX_RESTARTS
    backoff_s: float = RESTART_BACKOFF_S

    def delay_s(self, restarts: int) -> float | None:
        """Seconds to wait before starting a node again that has been restarted `restarts`
        times so far, or None when it stays down."""
        if self.mode != "on-failure" or restarts >= self.max_restarts:
            return None
        return self.backoff_s * 2**restarts


@dataclass
class NodeProcess:
    """One node child process."""

    name: str
    argv: list[str]
    log_path: Path
    process: subprocess.Popen[bytes] | None = None
    exit_code: int | None = None
    restarts: int = 0
    killed_by_bench: bool = False
    """The present run was ended by a kill the bench injected (fault kill:NODE): not a failure."""
    paused: bool = False
    deaths: list[str] = field(default_factory=list)
    """How each earlier run of this node ended (before a restart)."""
    failures: int = 0
    """Earlier runs that ended by themselves (not by a kill the bench injected)."""
    env: dict[str, str] | None = None
    end_handled: bool = False
    """The watch loop has dealt with the end of the present run of this process."""

    def start(self, env: dict[str, str] | None = None) -> None:
        """Start the process (again, after a restart: the log is appended to)."""
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        if env is not None:
            self.env = env
        mode = "ab" if self.process is not None else "wb"
        self.exit_code = None
        self.killed_by_bench = False
        self.paused = False
        self.end_handled = False
        with self.log_path.open(mode) as log:
            self.process = subprocess.Popen(
                self.argv,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                env=self.env,
                start_new_session=True,  # Ctrl-C in the terminal reaches bench up only
                preexec_fn=_die_with_parent,
            )

    def poll(self) -> int | None:
        """Exit code once the process has ended, else None."""
        if self.process is None:
            return None
        if self.exit_code is None:
            self.exit_code = self.process.poll()
        return self.exit_code

    @property
    def pid(self) -> int | None:
        """The process id of the present run (None before the start)."""
        return None if self.process is None else self.process.pid

    @property
    def alive(self) -> bool:
        return self.process is not None and self.poll() is None

    def send_signal(self, signum: int) -> None:
        if self.alive and self.process is not None:
            with contextlib.suppress(ProcessLookupError):
                self.process.send_signal(signum)

    def kill(self) -> None:
        """SIGKILL, injected by the bench (fault kill:NODE)."""
        if self.alive:
            self.killed_by_bench = True
            self.send_signal(signal.SIGCONT)  # a paused process dies as well, but be explicit
            self.send_signal(signal.SIGKILL)

    def pause(self) -> None:
        """SIGSTOP (fault pause:NODE)."""
        if self.alive and not self.paused:
            self.send_signal(signal.SIGSTOP)
            self.paused = True

    def resume(self) -> None:
        """SIGCONT after a pause."""
        if self.paused:
            self.send_signal(signal.SIGCONT)
            self.paused = False

    def restart(self) -> None:
        """Start again after the process ended (the caller keeps to the restart policy)."""
        self.deaths.append(self.describe_exit() + (" (bench)" if self.killed_by_bench else ""))
        self.failures += not self.killed_by_bench
        self.restarts += 1
        self.start()

    @property
    def failed(self) -> bool:
        """True when this node ended by itself, now or in an earlier run (a crash, a bad exit
        code), rather than being stopped or killed by the bench."""
        code = self.poll()
        return (code is not None and code != 0 and not self.killed_by_bench) or self.failures > 0

    def last_log_line(self) -> str:
        try:
            lines = self.log_path.read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        return lines[-1] if lines else ""

    def describe_exit(self) -> str:
        code = self.poll()
        if code is None:
            return "running"
        if code < 0:
            try:
                return f"killed by {signal.Signals(-code).name}"
            except ValueError:
                return f"killed by signal {-code}"
        return f"exit {code}"


_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """In the child, before exec: get SIGTERM when bench up dies, even by SIGKILL, so that no
    node outlives its supervisor (Linux prctl; elsewhere nodes must be stopped by hand)."""
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)


def node_argv(name: str, bus_argv: list[str], options: list[str]) -> list[str]:
    """Command line of a node child: the same interpreter, `-m module`, bus and node options."""
    return [sys.executable, "-m", MODULE_OF_NODE[name], *bus_argv, *options]


KILL_WAIT_S = 5.0
"""How long stop_all waits for a node to end after its SIGKILL before it gives up on it."""


def stop_all(
    nodes: list[NodeProcess],
    stop_timeout_s: float = 3.0,
    while_waiting: Callable[[], None] | None = None,
    note: Callable[[str], None] | None = None,
) -> None:
    """SIGINT every live node, then SIGTERM, then SIGKILL, each after stop_timeout_s.
    while_waiting runs between checks (bench up keeps reading the bus there). ``note`` gets a
    line for every node that needed more than SIGINT, and for one still not ended
    KILL_WAIT_S after its SIGKILL (counted as failed; never an exception)."""
    signals_ = (signal.SIGINT, signal.SIGTERM, signal.SIGKILL)
    for node in nodes:
        node.resume()
    for k, signum in enumerate(signals_):
        live = [n for n in nodes if n.alive]
        if not live:
            return
        if k > 0 and note is not None:
            for n in live:
                note(
                    f"{n.name} (pid {n.pid}) still running {stop_timeout_s:g} s after "
                    f"{signals_[k - 1].name}: sending {signum.name}"
                )
        for n in live:
            n.send_signal(signum)
        deadline = time.monotonic() + stop_timeout_s
        while time.monotonic() < deadline and any(n.alive for n in live):
            if while_waiting is not None:
                while_waiting()
            else:
                time.sleep(0.02)
    for n in nodes:
        if n.process is None:
            continue
        try:
            n.process.wait(timeout=KILL_WAIT_S)
        except subprocess.TimeoutExpired:
            n.failures += 1
            if note is not None:
                note(
                    f"{n.name} (pid {n.pid}) has not ended {KILL_WAIT_S:g} s after SIGKILL"
                    f"{kernel_state(n.pid)}"
                )
            continue
        n.poll()


def kernel_state(pid: int | None) -> str:
    """Where the kernel holds a process that outlives its SIGKILL, for the note of stop_all:
    ``" (kernel: D (disk sleep), in <wchan>)"`` from /proc/PID/status and /proc/PID/wchan
    (a process in uninterruptible sleep ends only when its system call returns), or ""
    when /proc cannot tell."""
    if pid is None:
        return ""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return ""
    state = next((ln.split(":", 1)[1].strip() for ln in status.splitlines()
                  if ln.startswith("State:")), "?")  # fmt: skip
    try:
        wchan = Path(f"/proc/{pid}/wchan").read_text().strip()
    except OSError:
        wchan = ""
    where = f", in {wchan}" if wchan and wchan != "0" else ""
    return f" (kernel: {state}{where})"


def child_env() -> dict[str, str]:
    """Environment of the children: ours, with the checkout on PYTHONPATH and unbuffered output."""
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
    env["PYTHONUNBUFFERED"] = "1"
    return env
