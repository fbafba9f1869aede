#!/usr/bin/env python3
"""Soak test (not in CI): `bench up` for a long time with a fault injected every few seconds
and hostile traffic on the bus all along; no node may crash, the resident memory (RSS) of
every node must grow less than 10 % from after the warm-up to the end, and every injected
fault must be detected by its receiver and recovered from.

    python scripts/soak.py                          # 30 minutes, a fault every 5 s
    python scripts/soak.py --minutes 3 --json bench-results/soak.json
    chrt -f 10 python scripts/soak.py               # on a loaded machine: every process of
                                                    # the bench (they inherit it) SCHED_FIFO 10

Faults cycle through every frame fault (drop, delay, jitter, freeze, skip, corrupt,
substitute) on the loop frames, a pause of the controller and a flood, each for a second.
Hostile traffic (bench.rig.hostile: garbage datagrams, undecodable frames, remote and error
frames, the bench's own ids with random payloads, ...) runs at --hostile-rate the whole time.
The bus is udp_multicast on this host (hop limit 0) on a random port.

The script listens on the bus itself: each BENCH_FAULT that bench up sends marks a fault's
start (and its clear, its end); the receivers' status pages and DAMPER_STATE give the
evidence, all timed by the kernel's receive time of each frame. Detected: the receiver's
counter that the fault must move (FAULTS below) rose during the fault by at least the given
excess over what its rate before the fault (taken over at least BASELINE_S; the hostile
traffic moves some counters all the time) would give, or the state it must reach was seen.
Recovered: within RECOVERY_S after the end every node reports RUN, no input is stale and the
damper is not in fail-safe. Faults whose BENCH_FAULT frames came within 2 s of another's
(planned 5 s apart: bench up's campaign thread was starved and sent them together) overlap
and are counted apart, not judged.

Prints a table and writes JSON; exit 1 when a node grew by 10 % or more, a fault was not
detected or not recovered from, a node died, or bench up failed.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import random
import re
import statistics
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import can

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.contract import signals  # noqa: E402
from bench.contract.dbc import load_database  # noqa: E402
from bench.contract.faults import FaultKind  # noqa: E402
from bench.contract.screen import FrameScreen  # noqa: E402
from bench.rig.hostile import HostileTraffic  # noqa: E402
from bench.runtime.bus import BusConfig, open_bus  # noqa: E402
from bench.runtime.receive import Receiver  # noqa: E402

# (spec, receiver node, evidence, least excess): a counter of the receiver's status (page 5
# of the faulted message, page 6 RxUnknown) that must rise by at least that much more during
# the fault than its rate just before it, or a state that must be seen during the fault.
FAULTS = [
    ("drop:SENS_ACCEL:0.3", "CTRL", "E2EWrongSequence", 3),
    # 12 ms is 6 samples: with the turnaround the echo names no sample of the last four the
    # plant published, so it drops the late states, misses its deadline and goes DEGRADED.
    ("delay:DAMPER_STATE:12", "PLANT", "state:DEGRADED", 0),
    # 30 ms is 15 samples, 16-17 with the turnaround: the 4-bit echo names the newest sample
    # again (a whole counter period late), so only the 30 ms gap at the onset is seen: one
    # deadline miss (E2ETimeouts of DAMPER_STATE at the plant), one more than its background
    # (the 10 s baseline may hold the timeout of the 12 ms delay before it: about 0.1 a second).
    ("delay:DAMPER_STATE:30", "PLANT", "E2ETimeouts", 0.5),
    ("jitter:DAMPER_CMD:8", "ECU", "E2EWrongSequence", 3),
    ("freeze:DAMPER_CMD", "ECU", "state:FAILSAFE", 0),
    ("skip:SENS_LOAD_TRAVEL:5", "CTRL", "E2EWrongSequence", 50),
    ("corrupt:DAMPER_STATE:0.3", "PLANT", "E2ECrcErrors", 50),
    ("substitute:DAMPER_CMD.PwmDuty:102.3", "ECU", "fault:FaultDutyRange", 0),
    ("drop:DAMPER_CMD", "ECU", "state:FAILSAFE", 0),
    ("pause:controller", "ECU", "state:FAILSAFE", 0),
    ("flood:0x000:2000", "PLANT", "RxUnknown", 1000),
]
WRAP = {"E2ECrcErrors": 256, "E2EWrongSequence": 256, "E2ERepeated": 64, "E2ETimeouts": 16,
        "RxUnknown": 65536}  # fmt: skip
LIMIT = 0.10
RECOVERY_S = 3.0
FLOOD_WINDOW_S = 3.0
FLOOD_ID = 0x000
BASELINE_S = 10.0
"""A counter's rate before a fault is taken over at least this long (a rate over the fault's
own 1-2 s is too noisy with hostile traffic and a loaded machine)."""
BUSY_MARGIN_S = 0.5
"""An earlier fault's window, for the background rate, lasts this long past its end (its
counters move during it; a 12 ms delay's deadline misses come within it)."""
GROUP = "239.192.77.1"
XCP_REQUESTS = frozenset({"XCP_CTRL_REQUEST", "XCP_ECU_REQUEST"})


def rss_kib(pid: int) -> int | None:
    """Resident set size of a process in KiB (None when it has gone)."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    found = re.search(r"^VmRSS:\s+(\d+) kB", text, re.M)
    return int(found.group(1)) if found else None


@dataclass
class Observation:
    """What the watcher saw: per node the (time, page values) of its checked status frames;
    DAMPER_STATE (time, state, duty-range bit); BENCH_FAULT (time, kind, frame id). Times are
    the kernel's receive times of the frames (wall clock), not when the watcher got to them: a
    watcher thread starved of CPU for seconds must not move what it saw."""

    status: dict[str, list[tuple[float, dict[str, float]]]] = field(default_factory=dict)
    damper: list[tuple[float, int, int]] = field(default_factory=list)
    faults: list[tuple[float, int, int, float]] = field(default_factory=list)
    flood: list[float] = field(default_factory=list)
    """Receive times of frames with the flood fault's id (0x000)."""


class Watcher(threading.Thread):
    """Listens on the bus for the whole run (checked frames only, as any observer must)."""

    def __init__(self, port: int) -> None:
        super().__init__(daemon=True)
        self.db = load_database()
        self.port = port
        self.stop = threading.Event()
        self.seen = Observation()
        names = [signals.STATUS_MESSAGE_OF_NODE[n] for n in ("PLANT", "ECU", "CTRL")]
        self.screen = FrameScreen(self.db, [*names, signals.DAMPER_STATE])
        self._node_of = {self.db.message(m).frame_id: n for n, m in zip(
            ("PLANT", "ECU", "CTRL"), names, strict=True)}  # fmt: skip
        self._state_id = self.db.message(signals.DAMPER_STATE).frame_id
        from bench.contract.codec import FrameCodec

        self._fault = FrameCodec(self.db, signals.BENCH_FAULT)

    def run(self) -> None:
        bus = open_bus(BusConfig("udp_multicast", GROUP, {"port": self.port, "hop_limit": 0}))
        rx = Receiver(bus, "soak watcher")
        try:
            while not self.stop.is_set():
                msg = rx.recv(0.1)
                if msg is None:
                    continue
                now = msg.timestamp or time.time()
                fid = msg.arbitration_id
                if fid == FLOOD_ID and not msg.is_extended_id:
                    self.seen.flood.append(now)
                if fid == self._fault.frame_id and not msg.is_extended_id:
                    values = self._fault.decode(msg) if self._fault.crc_ok(msg) else None
                    if values is not None:
                        self.seen.faults.append(
                            (
                                now,
                                int(values["FaultKind"]),
                                int(values["FaultFrameId"]),
                                round(float(values["FaultAmount"]), 3),
                            )
                        )
                    continue
                if not self.screen.screens(msg):
                    continue
                values = self.screen.check(msg, msg.timestamp or time.time())
                if values is None:
                    continue
                if fid == self._state_id:
                    self.seen.damper.append(
                        (now, int(values["DamperState"]), int(values["FaultDutyRange"]))
                    )
                else:
                    self.seen.status.setdefault(self._node_of[fid], []).append((now, values))
        finally:
            bus.shutdown()


def _state_name(value: int) -> str:
    """A NodeState by name; a value outside the enum by number (a hostile frame with a status
    id passes the CRC-8 and the counter check about once in 4096: a residual the judge must
    survive, as every receiver does)."""
    from bench.contract.signals import NodeState

    return NodeState(value).name if value in NodeState._value2member_map_ else str(value)


def _reading(pages: list[tuple[float, dict[str, float]]], name: str, frame_id: int | None,
             at: float, after: bool) -> tuple[float, float] | None:  # fmt: skip
    """(time, value) of the counter in the first page after (or last page before) ``at``."""
    found = [(t, v[name]) for t, v in pages
             if name in v and (frame_id is None or int(v.get("E2EFrameId", -1)) == frame_id)
             and (t >= at if after else t <= at)]  # fmt: skip
    if not found:
        return None
    return found[0] if after else found[-1]


def _readings(pages: list[tuple[float, dict[str, float]]], name: str,
              frame_id: int | None) -> list[tuple[float, float]]:  # fmt: skip
    """(time, value) of the counter in every page that carries it, in time order."""
    return [(t, v[name]) for t, v in pages if name in v
            and (frame_id is None or int(v.get("E2EFrameId", -1)) == frame_id)]  # fmt: skip


def _clean_rate(readings: list[tuple[float, float]], name: str, until: float,
                busy: list[tuple[float, float]]) -> float | None:  # fmt: skip
    """The counter's background rate (per s) over the BASELINE_S of fault-free time before
    ``until``: the rises between consecutive readings whose interval touches no fault window
    in ``busy`` (an earlier fault's own rise is no background; a 12 ms delay just before a
    30 ms one made the latter's single deadline miss look like background). None without."""
    wrap = WRAP[name]
    rise = span = 0.0
    earlier = [r for r in readings if r[0] <= until]
    for (t0, v0), (t1, v1) in reversed(list(itertools.pairwise(earlier))):
        if span >= BASELINE_S or until - t0 > 6 * BASELINE_S:
            break
        if any(a <= t1 and t0 <= b for a, b in busy):
            continue
        rise += (v1 - v0) % wrap
        span += t1 - t0
    return rise / span if span > 0 else None


def _rise(pages: list[tuple[float, dict[str, float]]], name: str, frame_id: int | None,
          t0: float, t1: float,
          busy: list[tuple[float, float]] | None = None) -> tuple[float, float] | None:  # fmt: skip
    """How much more the counter rose over the fault [t0, t1] than its rate before would give:
    its change over the span before (at least BASELINE_S), scaled; with ``busy`` (the windows
    of earlier faults) the rate over fault-free time only (see _clean_rate). None without
    readings."""
    before = _reading(pages, name, frame_id, t0, after=False)
    after = _reading(pages, name, frame_id, t1, after=True)
    if before is None or after is None:
        return None
    span = after[0] - before[0]
    wrap = WRAP[name]
    during = (after[1] - before[1]) % wrap
    if busy is not None:
        clean = _clean_rate(_readings(pages, name, frame_id), name, before[0], busy)
        return (during, during) if clean is None else (during, during - clean * span)
    earlier = _reading(pages, name, frame_id, before[0] - max(span, BASELINE_S), after=False)
    if earlier is None or before[0] - earlier[0] <= 0:
        return during, during
    rate = ((before[1] - earlier[1]) % wrap) / (before[0] - earlier[0])
    return during, during - rate * span


FaultKey = tuple[int, int, float]


def _fault_keys(db: object) -> dict[FaultKey, tuple[str, str, str, float]]:
    """(FaultKind, FaultFrameId, FaultAmount) of each soak fault's BENCH_FAULT frame -> its
    entry (the amount tells a delay of 12 ms from one of 30 ms)."""
    from bench.contract.faults import encode_fault, parse_fault_spec

    keys = {}
    for entry in FAULTS:
        spec = parse_fault_spec(entry[0], db, timed=False)  # type: ignore[arg-type]
        frame = encode_fault(db, spec, 0)  # type: ignore[arg-type]
        values = db.db.decode_message(  # type: ignore[attr-defined]
            frame.arbitration_id, frame.data, decode_choices=False
        )
        key = (int(values["FaultKind"]), int(values["FaultFrameId"]))
        keys[(*key, round(float(values["FaultAmount"]), 3))] = entry
    return keys


def judge_faults(seen: Observation, db: object, end_s: float) -> list[dict[str, object]]:
    """Detection and recovery of every fault bench up injected, found by its BENCH_FAULT
    frames (kind and frame id; resends of one injection within 2 s count once)."""
    from bench.contract.signals import DamperState, NodeState

    keys = _fault_keys(db)
    injections: list[tuple[float, float, tuple[str, str, str, float], int]] = []
    last: dict[FaultKey, float] = {}
    for t, kind, frame_id, amount in seen.faults:
        entry = keys.get((kind, frame_id, amount))
        if entry is None or t - last.get((kind, frame_id, amount), -10.0) < 2.0:
            continue
        last[(kind, frame_id, amount)] = t
        ends = [u for u, k, f, _a in seen.faults if u > t + 0.2 and (
            (k == FaultKind.CLEAR and f in (frame_id, 0x7FF)) or
            (k == FaultKind.RESUME and kind == FaultKind.PAUSE and f == frame_id))]  # fmt: skip
        if kind == FaultKind.FLOOD:
            # No end marker: the babbler sends for 1 s once its process is up (it imports
            # python-can first, so its frames start up to a second or two after the marker).
            t_end = t + FLOOD_WINDOW_S
        else:
            t_end = min(ends[0] if ends else t + 1.0, t + 2.0)
        injections.append((t, t_end, entry, frame_id))
    results = []
    starts = sorted(t for t, *_ in injections)
    for t_start, t_end, (spec, node, evidence, least), frame_id in injections:
        if t_end + RECOVERY_S + 1.0 > end_s:
            continue  # too close to the end to judge its recovery
        if any(0 < abs(u - t_start) < 2.0 for u in starts):
            # bench up's campaign sent this fault's BENCH_FAULT within 2 s of another (planned
            # 5 s apart): its thread was starved and injected them together, so their effects
            # overlap and neither can be judged alone. Counted apart, not as detected.
            results.append({"t_s": round(t_start, 2), "fault": spec, "overlapped": True})
            continue
        pages = seen.status.get(node, [])
        if evidence.startswith("state:"):
            wanted = NodeState[evidence.split(":")[1]]
            detected = any(t_start <= t <= t_end + 0.3 and int(v["NodeState"]) == wanted
                           for t, v in pages)  # fmt: skip
            how = f"{node} {wanted.name} {'seen' if detected else 'not seen'}"
        elif evidence.startswith("fault:"):
            detected = any(t_start <= t <= t_end + 0.3 and bit for t, _s, bit in seen.damper)
            how = f"ECU FaultDutyRange {'seen' if detected else 'not seen'}"
        else:
            fid = None if evidence == "RxUnknown" else frame_id
            # A deadline miss is judged against fault-free time only: its threshold is half a
            # miss, and a 12 ms delay just before a 30 ms one made the latter's single miss
            # look like background (1 of 2 missed in a 90 s run on a quiet machine).
            busy = ([(a, b + BUSY_MARGIN_S) for a, b, *_ in injections if b < t_start]
                    if evidence == "E2ETimeouts" else None)  # fmt: skip
            rise = _rise(pages, evidence, fid, t_start, t_end, busy)
            if evidence == "RxUnknown":
                # The babbler is a process of its own: on a loaded machine it sends fewer than
                # its 2000 frames in its second. The plant must have counted at least half of
                # the flood frames the watcher saw (and at least 100).
                sent = sum(t_start <= t <= t_end for t in seen.flood)
                least = max(100.0, 0.5 * sent)
            detected = rise is not None and rise[1] >= least
            how = (f"{node} {evidence}: no readings" if rise is None else
                   f"{node} {evidence} +{rise[0]:g}, {rise[1]:+.0f} above its rate, "
                   f"needed {least:g}")  # fmt: skip
        recovered_at: float | None = None
        late: list[str] = []
        for node_name in ("PLANT", "ECU", "CTRL"):
            pages_of = seen.status.get(node_name, [])
            clean = [t for t, v in pages_of if t > t_end and int(v["NodeState"]) == NodeState.RUN
                     and not int(v["Flags"]) & 2]  # fmt: skip
            if not clean:
                recovered_at = None
                late.append(f"{node_name}: no clean page")
                break
            recovered_at = max(recovered_at or clean[0], clean[0])
            if clean[0] - t_end > RECOVERY_S:
                seen_pages = sorted({
                    (_state_name(int(v["NodeState"])), int(v["Flags"]))
                    for t, v in seen.status.get(node_name, []) if t_end < t < clean[0]
                })  # fmt: skip
                late.append(f"{node_name} until {clean[0] - t_end:.1f} s: {seen_pages}")
        damper_ok = any(t > t_end and s != DamperState.FAILSAFE for t, s, _ in seen.damper)
        recovered = (recovered_at is not None and recovered_at - t_end <= RECOVERY_S
                     and damper_ok)  # fmt: skip
        results.append({"t_s": round(t_start, 2), "fault": spec, "detected": detected,
                        "evidence": how, "recovered": recovered,
                        "recovery_s": None if recovered_at is None else
                        round(recovered_at - t_end, 2), "late": late})  # fmt: skip
    return results


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=30.0, help="run length (30)")
    p.add_argument("--every", type=float, default=5.0, help="seconds between faults (5)")
    p.add_argument("--warmup", type=float, default=None, help="s before the baseline (10 %%)")
    p.add_argument("--sample", type=float, default=5.0, help="s between RSS samples (5)")
    p.add_argument("--hostile-rate", type=float, default=1000.0, help="hostile items/s (1000)")
    p.add_argument("--log-dir", type=Path, default=ROOT / "bench-results" / "soak")
    p.add_argument("--json", type=Path, default=ROOT / "bench-results" / "soak.json")
    args = p.parse_args()
    duration = args.minutes * 60.0
    warmup = args.warmup if args.warmup is not None else max(30.0, 0.1 * duration)
    faults = []
    t = args.every
    i = 0
    while t < duration - 5:
        faults += ["--fault", f"{FAULTS[i % len(FAULTS)][0]}@{t:g}s+1s"]
        t += args.every
        i += 1
    port = random.randrange(40000, 60000)
    args.log_dir.mkdir(parents=True, exist_ok=True)
    out_path = args.log_dir / "up.out"
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    cmd = [
        sys.executable, "-m", "bench", "up", "--duration", f"{duration:g}", "--quiet",
        "--log-dir", str(args.log_dir), *faults, "--interface", "udp_multicast",
        "--channel", GROUP, "--bus-kwargs", f"port={port}", "hop_limit=0",
    ]  # fmt: skip
    print(f"soak: {args.minutes:g} min, {len(faults) // 2} faults, hostile "
          f"{args.hostile_rate:g}/s, log {out_path}", flush=True)  # fmt: skip
    watcher = Watcher(port)
    watcher.start()
    with out_path.open("wb") as out:
        bench = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT, env=env)
    hostile_stop = threading.Event()
    hostile_sent: list[int] = []

    def _hostile() -> None:
        db = watcher.db
        # Not the XCP request ids: a frame there is a calibration master's command (no CRC,
        # no seed and key), and 1 random frame in 256 is a CONNECT.
        frames = {m.frame_id: m.length for m in db.db.messages if m.name not in XCP_REQUESTS}
        traffic = HostileTraffic(frames, seed=1)
        bus = can.Bus(interface="udp_multicast", channel=GROUP, port=port, hop_limit=0)
        try:
            while not hostile_stop.is_set():
                stats = traffic.send(bus, int(args.hostile_rate), rate_hz=args.hostile_rate,
                                     multicast=(GROUP, port), stop=hostile_stop.is_set)  # fmt: skip
                hostile_sent.append(stats.total)
        finally:
            bus.shutdown()

    pids: dict[str, int] = {}
    samples: dict[str, list[tuple[float, int]]] = {}
    start = time.monotonic()
    hostile = threading.Thread(target=_hostile, daemon=True)
    try:
        while bench.poll() is None:
            if not pids:
                found = re.findall(r"(PLANT|ECU|CTRL) \(pid (\d+)\)", out_path.read_text())
                pids = {name: int(pid) for name, pid in found}
                if pids and not hostile.is_alive():
                    hostile.start()
            for name, pid in pids.items():
                kib = rss_kib(pid)
                if kib is not None:
                    samples.setdefault(name, []).append((time.monotonic() - start, kib))
            time.sleep(args.sample)
    except KeyboardInterrupt:
        bench.terminate()
    code = bench.wait()
    end_s = time.time()
    hostile_stop.set()
    if hostile.is_alive():
        hostile.join(timeout=10)
    watcher.stop.set()
    watcher.join(timeout=10)
    text = out_path.read_text()
    summary = [line for line in text.splitlines() if line.startswith(("bench up summary", "  "))]
    print("\n".join(summary))
    print(f"\n{'node':<6}{'baseline MiB':>14}{'end MiB':>10}{'max MiB':>10}{'growth':>9}")
    failed = code != 0
    rss = {}
    for name in ("PLANT", "ECU", "CTRL"):
        series = samples.get(name, [])
        base = [k for t, k in series if warmup <= t < warmup + 60.0]
        tail = [k for t, k in series if t >= (series[-1][0] - 30.0)] if series else []
        if not base or not tail:
            print(f"{name:<6}  not enough samples (run longer than the warm-up + 1 min)")
            failed = True
            continue
        b, e = statistics.median(base), statistics.median(tail)
        growth = (e - b) / b
        failed |= growth >= LIMIT
        peak = max(k for _, k in series)
        rss[name] = {"baseline_mib": b / 1024, "end_mib": e / 1024, "max_mib": peak / 1024,
                     "growth": growth}  # fmt: skip
        print(f"{name:<6}{b / 1024:>14.1f}{e / 1024:>10.1f}{peak / 1024:>10.1f}{growth:>+9.1%}")
    all_results = judge_faults(watcher.seen, watcher.db, end_s)
    overlapped = [r for r in all_results if r.get("overlapped")]
    judged = [r for r in all_results if not r.get("overlapped")]
    missed = [r for r in judged if not r["detected"]]
    stuck = [r for r in judged if not r["recovered"]]
    failed |= bool(missed or stuck) or not judged
    by_fault: dict[str, list[int]] = {}
    for r in judged:
        entry = by_fault.setdefault(str(r["fault"]), [0, 0, 0])
        entry[0] += 1
        entry[1] += bool(r["detected"])
        entry[2] += bool(r["recovered"])
    print(f"\n{'fault':<38}{'injected':>9}{'detected':>9}{'recovered':>10}")
    for spec, (n, d, r) in by_fault.items():
        print(f"{spec:<38}{n:>9}{d:>9}{r:>10}")
    for r in (missed + stuck)[:10]:
        print(f"  at {r['t_s']} s {r['fault']}: detected {r['detected']} ({r['evidence']}), "
              f"recovered {r['recovered']} ({r['recovery_s']} s{'; ' if r['late'] else ''}"
              f"{'; '.join(r['late'])})")  # type: ignore[arg-type]  # fmt: skip
    result = {
        "minutes": args.minutes,
        "fault_every_s": args.every,
        "hostile_rate_hz": args.hostile_rate,
        "hostile_sent": sum(hostile_sent),
        "bench_up_exit": code,
        "summary": summary,
        "rss": rss,
        "faults": {
            spec: {"injected": n, "detected": d, "recovered": r}
            for spec, (n, d, r) in by_fault.items()
        },
        "overlapped": overlapped,
        "not_detected": missed,
        "not_recovered": stuck,
        "ok": not failed,
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=1, default=str) + "\n")
    grew = [n for n, r in rss.items() if r["growth"] >= LIMIT]
    why = [w for w, bad in ((f"bench up exit {code}", code != 0), ("RSS +10 % or more: " +
           ", ".join(grew), bool(grew)), (f"{len(missed)} faults not detected", bool(missed)),
           (f"{len(stuck)} not recovered", bool(stuck)), ("no fault judged", not judged),
           ("a node without RSS samples", len(rss) < 3)) if bad]  # fmt: skip
    print(f"soak: bench up exit {code}; {len(judged)} faults judged, {len(missed)} not detected,"
          f" {len(stuck)} not recovered, {len(overlapped)} injected together (campaign starved),"
          f" not judged; hostile items sent {sum(hostile_sent)}; "
          f"{'FAIL: ' + '; '.join(why) if failed else 'OK'}; {args.json}")  # fmt: skip
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
