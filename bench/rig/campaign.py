"""The timed fault campaign of `bench up --fault SPEC` (grammar in bench.contract.faults).

At its time (seconds after every heartbeat was seen) a frame fault goes out as a BENCH_FAULT
frame through bench.rig.client, sent again until the node that transmits the frame
acknowledges it (status page 6), and is cleared by a CLEAR frame after its duration.
kill/pause/flood act on processes: SIGKILL, SIGSTOP then SIGCONT, a babbling process
(`python -m bench.rig.flood`); each is marked by a BENCH_FAULT frame of kind
KILL/PAUSE/RESUME/FLOOD on the bus. bench up hears none of its own frames on some buses and
all of them on others, so every BENCH_FAULT it sends goes to the recording as it is sent, and
the echo of an own frame is recognised and left out. BENCH_FAULT frames of kind KILL or PAUSE
from another sender (`bench fault kill:ecu`) are requests: the campaign carries them out.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

import can

from bench.contract import signals
from bench.contract.codec import FrameCodec
from bench.contract.dbc import BenchDatabase
from bench.contract.faults import DEFAULT_PAUSE_S, FaultKind, FaultSpec
from bench.contract.protocol import NODES
from bench.rig.client import BenchClient, Pending
from bench.rig.supervisor import NodeProcess, child_env

OWN_ECHO_S = 1.0
"""How long a sent BENCH_FAULT is remembered to recognise its echo on the bus."""
MAX_REQUESTED_PAUSE_S = 60.0
"""A pause requested by another sender lasts its FaultAmount if in (0, this], else 1 s."""


class FaultCampaign:
    """The fault schedule of one run, the processes it acts on and the floods it started.

    record: writes a frame into the run's recording (the frames this campaign sends);
    say: prints one line of the run's log.
    """

    def __init__(
        self,
        db: BenchDatabase,
        bus: can.BusABC,
        nodes: dict[str, NodeProcess],
        schedule: list[FaultSpec],
        *,
        bus_argv: list[str],
        log_dir: Path,
        record: Callable[[can.Message], None],
        say: Callable[[str], None],
    ) -> None:
        self.db = db
        self.bus = bus
        self.nodes = nodes
        self.pending = sorted(schedule, key=lambda f: f.at_s or 0.0)
        """Faults still to start, by time."""
        self.timers: list[tuple[float, str, FaultSpec]] = []
        """(time s, action, spec): clear a frame fault, resume a pause."""
        self.acks: list[Pending] = []
        """Frame faults waiting for their acknowledgement."""
        self.bus_argv = bus_argv
        self.log_dir = log_dir
        self.record = record
        self.say = say
        self.client = BenchClient(bus, db, transmit=self._transmit)
        self.fault_id = db.message(signals.BENCH_FAULT).frame_id
        self._fault_codec = FrameCodec(db, signals.BENCH_FAULT)
        self._status_node = {
            db.message(signals.STATUS_MESSAGE_OF_NODE[n]).frame_id: n for n in NODES
        }
        self._own_sent: deque[tuple[float, bytes]] = deque()
        self.injected: list[str] = []
        """What was done, with its time from t0, for the summary."""
        self.floods: list[subprocess.Popen[bytes]] = []
        self.t0 = time.monotonic()
        """When the run started (every heartbeat seen): fault times count from here."""

    # -- sending -------------------------------------------------------------------------

    def _transmit(self, frame: can.Message, what: str) -> None:
        frame.timestamp = time.time()
        try:
            self.bus.send(frame)
        except can.CanError as exc:
            self.say(f"could not send BENCH_FAULT for {what}: {exc}")
        self.record(frame)  # on record at once, whether or not this bus hears itself
        self._own_sent.append((time.monotonic(), bytes(frame.data)))

    def _send(self, spec: FaultSpec) -> None:
        """The BENCH_FAULT of a spec, once (a marker, or a fault nobody acknowledges)."""
        frame, _ = self.client.fault_request(spec)
        self.client.send(frame, spec.text)

    def recv(self, timeout_s: float) -> can.Message | None:
        """The next frame of the bus (bus.recv()), with the acknowledgements it brings matched
        and overdue faults sent again."""
        for pending in self.acks:
            if pending.waiting and not self.nodes[pending.request.node].alive:
                pending.cancel()  # a dead node acknowledges nothing; its restart starts clean
        self.acks = [p for p in self.acks if p.waiting]
        return self.client.recv(timeout_s)

    def heard_own(self, msg: can.Message) -> bool:
        """True for a BENCH_FAULT this bench sent itself in the last OWN_ECHO_S (some buses,
        such as udp_multicast, deliver a sender's own frames)."""
        now = time.monotonic()
        while self._own_sent and now - self._own_sent[0][0] > OWN_ECHO_S:
            self._own_sent.popleft()
        data = bytes(msg.data)
        for i, (_, sent) in enumerate(self._own_sent):
            if sent == data:
                del self._own_sent[i]
                return True
        return False

    def note(self, now: float, text: str) -> None:
        """Log what was done (also for the summary)."""
        self.injected.append(f"{now - self.t0:.2f} s {text}")
        self.say(f"t={now - self.t0:.2f} s fault {text}")

    # -- the schedule --------------------------------------------------------------------

    def start_fault(self, spec: FaultSpec, now: float) -> None:
        """Inject one fault now."""
        kind = spec.kind
        if spec.is_frame_fault:
            frame, request = self.client.fault_request(spec)
            if request is not None and kind != FaultKind.CLEAR and request.node in self.nodes:
                self.acks.append(self.client.submit(request))
            else:
                self.client.send(frame, spec.text)
            if spec.duration_s is not None:
                self.timers.append((now + spec.duration_s, "clear", spec))
            self.note(now, spec.text)
            return
        node = self.nodes.get(spec.node or "")
        if kind == FaultKind.KILL and node is not None:
            self._send(spec)
            node.kill()
            self.note(now, f"{spec.text}: SIGKILL {node.name}")
        elif kind == FaultKind.PAUSE and node is not None:
            self._send(spec)
            node.pause()
            self.timers.append((now + (spec.duration_s or DEFAULT_PAUSE_S), "resume", spec))
            self.note(now, f"{spec.text}: SIGSTOP {node.name}")
        elif kind == FaultKind.FLOOD:
            self._send(spec)
            argv = [
                sys.executable, "-m", "bench.rig.flood", "--id", str(spec.frame_id),
                "--rate", str(spec.rate_hz), "--duration", str(spec.duration_s), *self.bus_argv,
            ]  # fmt: skip
            with (self.log_dir / "flood.log").open("ab") as log:
                self.floods.append(
                    subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env=child_env())
                )
            self.note(now, f"{spec.text}: babbling node on 0x{spec.frame_id:03X}")

    def on_request(self, msg: can.Message) -> None:
        """A BENCH_FAULT from another sender: carry out KILL and PAUSE requests."""
        values = self._fault_codec.decode(msg)
        if values is None or not self._fault_codec.crc_ok(msg):
            return
        kind = int(values["FaultKind"])
        node = self._status_node.get(int(values["FaultFrameId"]))
        if node is None or kind not in (FaultKind.KILL, FaultKind.PAUSE):
            return
        proc = self.nodes.get(node)
        if proc is None:
            return
        now = time.monotonic()
        amount = float(values["FaultAmount"])
        if kind == FaultKind.KILL:
            proc.kill()
            self.note(now, f"kill:{node} (requested on the bus): SIGKILL {node}")
        else:
            duration = amount if 0 < amount <= MAX_REQUESTED_PAUSE_S else DEFAULT_PAUSE_S
            proc.pause()
            spec = FaultSpec(
                FaultKind.PAUSE, f"pause:{node}", frame_id=int(values["FaultFrameId"]),
                node=node, duration_s=duration,
            )  # fmt: skip
            self.timers.append((now + duration, "resume", spec))  # RESUME names the node too
            self.note(now, f"pause:{node}+{duration:g}s (requested on the bus): SIGSTOP {node}")

    def service(self, now: float) -> None:
        """Start the faults that are due and end those whose duration is over."""
        while self.pending and (self.pending[0].at_s or 0.0) <= now - self.t0:
            self.start_fault(self.pending.pop(0), now)
        due = [t for t in self.timers if t[0] <= now]
        self.timers = [t for t in self.timers if t[0] > now]
        for _, action, spec in due:
            if action == "clear":
                clear = FaultSpec(
                    FaultKind.CLEAR, f"clear:{spec.message}", spec.message, spec.frame_id
                )
                self._send(clear)
                self.note(now, f"clear:{spec.message} (end of {spec.text})")
            elif action == "resume":
                node = self.nodes.get(spec.node or "")
                if node is not None:
                    resume = FaultSpec(
                        FaultKind.RESUME, f"resume:{spec.node}", frame_id=spec.frame_id,
                        node=spec.node, duration_s=spec.duration_s,
                    )  # fmt: skip
                    self._send(resume)
                    node.resume()
                    self.note(now, f"resume:{node.name}: SIGCONT")

    def stop_floods(self) -> None:
        """End the babbling processes still running."""
        for proc in self.floods:
            if proc.poll() is None:
                proc.terminate()
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=5)
