"""Fault injection on a running bench: one `bench up` run with a schedule of faults (one at a
time, each 1 s, with time to recover in between), recorded; then, per fault, from the recording:
detection (the receiver's E2E counter in its status page 5, or its flag), reaction (the
documented state within the stated cycles) and recovery.

The controller runs passive_soft, so a healthy loop commands 100 % (SOFT, 1.6 A) and every
reaction stands out: ECU fail-safe (DamperState FAILSAFE), the controller's safe command (0 %,
HARD), the plant's fail-safe damping (0 A in its trace).

Reaction times are counted in frames of the recording, not in wall time: the ECU publishes a
DAMPER_STATE every second tick of its own clock, so "fail-safe on the 20th tick without a good
command" is at most the 11th DAMPER_STATE after the last good DAMPER_CMD (plus SLACK frames for
when the ECU receives that command). The controller's deadline runs on wall time; its reaction
is counted in SENS_LOAD_TRAVEL frames (the plant keeps sending them), within CTRL_SLACK_CYCLES
of the 10 the deadline takes (set from measured runs, below)."""

from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import dataclass

import can
import numpy as np
import pytest

from bench.contract import signals
from bench.contract.dbc import load_database
from bench.contract.e2e import E2EChecker, E2EState, crc_ok
from bench.contract.faults import FaultKind
from bench.runtime.node import RX_TIMEOUT_CYCLES
from tests.e2e.claims import recovered
from tests.e2e.conftest import one_line_error, private_bus_args, run_bench

pytestmark = pytest.mark.e2e
DB = load_database()
ID = {m.name: m.frame_id for m in DB.db.messages}
SLACK = 2
CTRL_SLACK_CYCLES = 9
"""The controller's reaction, in SENS_LOAD_TRAVEL frames from the last good sensor frame to
the first safe command, may exceed the deadline's 10 cycles by this many (was 40, or more from
an environment variable). Measured, 3 runs x 2 faults on 2 loaded cores: 11, 11, 11, 10, 11
and 17 cycles (20.3-21.4 ms; the 17: 29.3 ms, a stall of the loaded host). Bound 19: 2 cycles
over the worst run, and below the 21 of a deadline 10 cycles late (40 ms), which fails. (The
ECU's reaction, SLACK above: measured 9-11 DAMPER_STATE frames in the same runs, bound 13.)"""
FAILSAFE, HARD, SOFT = 3, 0, 1

# (spec, what it is about); 1 s each, 2.5 s apart, from 2 s after every node is up.
SCHEDULE = [
    "drop:DAMPER_CMD",
    "corrupt:DAMPER_CMD",
    "freeze:DAMPER_CMD",
    "skip:DAMPER_CMD:5",
    "substitute:DAMPER_CMD.PwmDuty:102.3",
    "delay:DAMPER_CMD:60",
    "jitter:DAMPER_CMD:8",
    "drop:SENS_ACCEL",
    "corrupt:SENS_LOAD_TRAVEL",
    "drop:DAMPER_STATE",
    "pause:controller",
    "flood:0x000",
]
START_S, EVERY_S, LENGTH_S = 2.0, 2.5, 1.0


@dataclass
class Frame:
    t: float
    msg: can.Message
    values: dict[str, float]


@dataclass
class Run:
    frames: dict[int, list[Frame]]
    faults: list[Frame]
    trace: np.ndarray
    stdout: str
    totals: dict[str, dict]  # type: ignore[type-arg]
    """Each node's counters in full at exit (its --exit-report, NODE-totals.json)."""

    def of(self, name: str, t0: float = -1e18, t1: float = 1e18) -> list[Frame]:
        return [f for f in self.frames[ID[name]] if t0 <= f.t < t1]

    def status(self, node: str, page: int, t0: float, t1: float, **match: int) -> list[Frame]:
        name = signals.STATUS_MESSAGE_OF_NODE[node]
        return [
            f for f in self.of(name, t0, t1)
            if int(f.values.get("Page", -1)) == page
            and all(int(f.values.get(k, -1)) == v for k, v in match.items())
        ]  # fmt: skip

    def window(self, index: int) -> tuple[float, float]:
        """Wall-clock onset and clear of the index-th scheduled frame fault (from its
        BENCH_FAULT frames; a frame sent again because its acknowledgement was late is the
        same fault)."""
        windows: list[list[float]] = []
        active: tuple[int, int] | None = None
        for f in self.faults:
            kind, fid = int(f.values["FaultKind"]), int(f.values["FaultFrameId"])
            if kind > FaultKind.SUBSTITUTE:
                continue
            if kind == FaultKind.CLEAR:
                if active is not None:
                    windows[-1].append(f.t)
                active = None
            elif active != (kind, fid):
                active = (kind, fid)
                windows.append([f.t])
        onset, clear = windows[index][:2]
        return onset, clear

    def recovery(self, index: int) -> tuple[float, float]:
        """From 1 s after the clear of a fault to the next injection."""
        _, clear = self.window(index)
        later = [f.t for f in self.faults if f.t > clear + 0.01]
        return clear + 1.0, (later[0] if later else clear + EVERY_S)

    def marker(self, kind: FaultKind) -> float:
        return next(f.t for f in self.faults if int(f.values["FaultKind"]) == kind)


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Run:
    tmp = tmp_path_factory.mktemp("faults")
    bus_args = private_bus_args()
    log, trace = tmp / "run.log", tmp / "trace.csv"
    faults: list[str] = []
    for i, spec in enumerate(SCHEDULE):
        at = START_S + i * EVERY_S
        faults += ["--fault", f"{spec}@{at:g}s+{LENGTH_S:g}s"]
    # The flood, last, starts late: its process imports python-can first. In a clean-clone
    # CI run (no bytecode written, PYTHONDONTWRITEBYTECODE=1) it came up 3.6 s after its
    # marker, and a 2 s tail cut it off before the status pages after it: 7 s of tail.
    duration = START_S + len(SCHEDULE) * EVERY_S + 7.0
    result = run_bench(
        ["up", "--duration", f"{duration:g}", "--quiet", "--strategy", "passive_soft",
         "--record", str(log), "--trace", str(trace), "--log-dir", str(tmp), *faults,
         *bus_args],
        timeout_s=240,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr + result.stdout
    frames: dict[int, list[Frame]] = defaultdict(list)
    known = {m.frame_id for m in DB.db.messages}
    for msg in can.LogReader(str(log)):
        values: dict[str, float] = {}
        if msg.arbitration_id in known and not msg.is_error_frame:
            try:
                values = DB.db.decode_message(msg.arbitration_id, msg.data, decode_choices=False)  # type: ignore[assignment]
            except Exception:  # a corrupted or substituted frame may not decode
                values = {}
        frames[msg.arbitration_id].append(Frame(msg.timestamp, msg, values))
    fault_frames = frames[ID["BENCH_FAULT"]]
    totals = {node: json.loads((tmp / f"{node.lower()}-totals.json").read_text())
              for node in ("PLANT", "ECU", "CTRL")}  # fmt: skip
    return Run(frames, fault_frames, np.genfromtxt(trace, delimiter=",", names=True),
               result.stdout + result.stderr, totals)  # fmt: skip


def test_every_injection_is_on_record(run: Run) -> None:
    kinds = [int(f.values["FaultKind"]) for f in run.faults]
    # Ten frame faults, each set and cleared; the flood and pause markers; the resume.
    assert kinds.count(FaultKind.CLEAR) >= 10
    for kind in (1, 6, 4, 5, 7, 2, 3, FaultKind.FLOOD, FaultKind.PAUSE, FaultKind.RESUME):
        assert kind in kinds, kind
    assert "faults injected" in run.stdout


def soft(values: dict[str, float]) -> bool:
    return int(values["DamperState"]) == SOFT and int(values["FaultCmdTimeout"]) == 0


def last_good_before(run: Run, name: str, t: float, good=None) -> float:  # type: ignore[no-untyped-def]
    """Time of the last frame of `name` before t that its receiver accepted (E2E OK and
    `good(values)`), replaying the receiver's E2E check over the recording."""
    codec_msg = DB.message(name)
    check = E2EChecker(name, ID[name], DB.e2e_data_id(name), codec_msg.length, 10**18)
    last = None
    for f in run.of(name, -1e18, t):
        ok = check.check(f.msg.data, 0) is E2EState.OK
        if ok and (good is None or good(f.values)):
            last = f.t
    assert last is not None
    return last


def ecu_reaction(run: Run, index: int, good=None) -> None:  # type: ignore[no-untyped-def]
    """FAILSAFE at the latest on the 11th DAMPER_STATE after the last good command, and SOFT
    again (not fail-safe) before the next fault."""
    t_on, t_off = run.window(index)
    states = run.of("DAMPER_STATE", t_on - 0.2, t_off + 0.5)
    first_fs = next(f for f in states if int(f.values["DamperState"]) == FAILSAFE)
    assert int(first_fs.values["FaultCmdTimeout"]) == 1
    last_good = last_good_before(run, "DAMPER_CMD", first_fs.t, good)
    between = run.of("DAMPER_STATE", last_good, first_fs.t + 1e-9)
    assert len(between) <= 11 + SLACK, (index, len(between))
    assert recovered(run.of("DAMPER_STATE", *run.recovery(index)), soft)


FIELD_OF_STATUS = {"E2ECrcErrors": ("crc_errors", "length_errors"),
                   "E2EWrongSequence": ("wrong_sequence",), "E2ERepeated": ("repeated",),
                   "E2ETimeouts": ("timeouts",)}  # fmt: skip
REFUSED = {"DAMPER_CMD": lambda v: v.get("PwmDuty", 0.0) > 100.0}
"""What a receiver drops for its values after E2E passed (so it does not feed the deadline):
the ECU a duty above 100 %."""


def replay(run: Run, node: str, message: str, t_end: float = 1e18) -> E2EChecker:
    """The receiver's E2E check replayed over the recording up to t_end: each frame is checked
    at its recorded time after the deadline is applied there; the deadline is the receiver's
    (RX_TIMEOUT_CYCLES cycles of the message)."""
    codec_msg = DB.message(message)
    timeout_ns = round(RX_TIMEOUT_CYCLES * DB.cycle_time_s(message) * 1e9)
    check = E2EChecker(message, ID[message], DB.e2e_data_id(message), codec_msg.length,
                       timeout_ns)  # fmt: skip
    refused = REFUSED.get(message)
    for f in run.of(message, -1e18, t_end):
        now = round(f.t * 1e9)
        check.poll(now)
        ok = check.check(f.msg.data, now) is E2EState.OK
        if ok and refused is not None and f.values and refused(f.values):
            check.refuse()
    if t_end < 1e18:
        check.poll(round(t_end * 1e9))
    return check


def replayed(check: E2EChecker, field: str) -> int:
    return sum(getattr(check, name) for name in FIELD_OF_STATUS[field])


IN_FLIGHT = 2
"""A status frame's counters may lag or lead the recording by the frames in flight at its
snapshot (the receiver and the recorder are two sockets): at most this many either way.
Measured in CRC windows (no deadline involved): 0, 0, 0, 0 off."""


def unwrapped(counter_rise: int, expected: int, modulo: int) -> int:
    """A status field's rise (modulo its width) as the count nearest the expected one."""
    return expected + (counter_rise - expected + modulo // 2) % modulo - modulo // 2


def counter_rises(run: Run, node: str, message: str, field: str, index: int) -> None:
    """The receiver's counter (status page 5) rose over the fault by the number of frames of
    that kind in the recording (its check replayed over it), and by at least one. (Was: any
    change.) The frames in flight at the two status frames may differ; and each TIMEOUT the
    receiver entered and the replay did not (or the reverse: receiver and recorder stall
    apart on a loaded host) takes the next frame as OK whatever its counter, so it moves one
    frame between OK and REPEATED or WRONG_SEQUENCE. A timeout rises by one per outage:
    within 2 of the replay (measured 0, 0, 0, 0 and 2 off)."""
    t_on, t_off = run.window(index)
    before = run.status(node, 5, t_on - 2.0, t_on, E2EFrameId=ID[message])
    after = run.status(node, 5, t_off + 0.2, t_off + 1.4, E2EFrameId=ID[message])
    assert before and after, (node, message)
    start = replay(run, node, message, before[-1].t)
    end = replay(run, node, message, after[-1].t)

    def rise(name: str) -> tuple[int, int]:
        modulo = int(DB.signal(signals.STATUS_MESSAGE_OF_NODE[node], name).maximum) + 1
        rose = (int(after[-1].values[name]) - int(before[-1].values[name])) % modulo
        expected = replayed(end, name) - replayed(start, name)
        return unwrapped(rose, expected, modulo), expected

    got, expected = rise(field)
    timeouts_got, timeouts_expected = rise("E2ETimeouts")
    slack = 2 if field == "E2ETimeouts" else IN_FLIGHT + abs(timeouts_got - timeouts_expected)
    assert got >= 1 and abs(got - expected) <= slack, (node, message, field, got, expected)


EVERY_FRAME_ONCE = 2
"""Every frame on the bus from the receiver's first status frame on is classified once (none
lost, none twice), but for a frame or two at its exit (it stops a moment before the recorder:
measured 1 and 1). Frames before it was up (the plant starts last) are not counted."""
SEQUENCE_SHARE = 0.03
"""Repeated and wrong-sequence totals against the replay, relative (measured 0.4-1.7 %: the
TIMEOUTs that differ move frames between the classes, above)."""
TIMEOUT_EXCESS = 30
"""Timeouts in full at most the replay's plus this (measured excess: ECU -8 and -24, CTRL 0,
-2 and -14, PLANT +10, +1 and, in a clean-clone CI run of stop 23, +14: the plant drops late
states, which the replay does not know, and under load the recorder's stalls read as gaps;
was 12). A timeout counted for every missed cycle instead of once per entry into TIMEOUT
gives hundreds, which this still fails."""


@pytest.mark.parametrize(
    ("node", "message", "sender"),
    [("ECU", "DAMPER_CMD", "CTRL"), ("CTRL", "SENS_ACCEL", "PLANT"),
     ("CTRL", "SENS_LOAD_TRAVEL", "PLANT"), ("PLANT", "DAMPER_STATE", "ECU")],
)  # fmt: skip
def test_exit_totals_count_what_the_recording_shows(
    run: Run, node: str, message: str, sender: str
) -> None:
    """Over the whole run, in full (the exit report; the status fields wrap): the receiver's
    CRC errors are the frames with a bad CRC on the bus, which are the frames its sender
    says it corrupted; its repeated, wrong-sequence and timeout counts are its check replayed
    over the recording."""
    got = run.totals[node]["e2e"][message]
    check = replay(run, node, message)
    bad_crc = sum(not crc_ok(DB.e2e_data_id(message), f.msg.data) for f in run.of(message))
    corrupted = run.totals[sender]["injected"]["corrupted"]
    if message in ("DAMPER_CMD", "SENS_LOAD_TRAVEL"):  # the schedule corrupts these
        assert bad_crc == corrupted > 100
    assert got["crc_errors"] == bad_crc and got["length_errors"] == 0
    classified = sum(got[k] for k in ("ok", "repeated", "wrong_sequence", "crc_errors"))
    first_status = run.of(signals.STATUS_MESSAGE_OF_NODE[node])[0].t
    while_up = len(run.of(message, first_status))
    assert while_up - EVERY_FRAME_ONCE <= classified <= len(run.of(message)), (got, while_up)
    for field in ("repeated", "wrong_sequence"):
        want = getattr(check, field)
        assert abs(got[field] - want) <= SEQUENCE_SHARE * want, (field, got, check.counts())
    assert 1 <= got["timeouts"] <= check.timeouts + TIMEOUT_EXCESS, (got, check.counts())


@pytest.mark.parametrize(
    ("index", "field"),
    [(0, "E2ETimeouts"), (1, "E2ECrcErrors"), (2, "E2ERepeated"), (3, "E2EWrongSequence"),
     (5, "E2ETimeouts")],
)  # fmt: skip
def test_ecu_detects_fails_safe_and_recovers(run: Run, index: int, field: str) -> None:
    counter_rises(run, "ECU", "DAMPER_CMD", field, index)
    ecu_reaction(run, index)


def test_substituted_duty_out_of_range(run: Run) -> None:
    t_on, t_off = run.window(4)
    cmds = run.of("DAMPER_CMD", t_on, t_off)
    assert any(f.values.get("PwmDuty", 0) == pytest.approx(102.3) for f in cmds)
    states = run.of("DAMPER_STATE", t_on, t_off + 0.2)
    assert any(int(f.values["FaultDutyRange"]) == 1 for f in states)  # detection
    ecu_reaction(run, 4, good=lambda v: v["PwmDuty"] <= 100.0)


def test_jitter_reorders_and_is_flagged(run: Run) -> None:
    t_on, t_off = run.window(6)
    counter_rises(run, "ECU", "DAMPER_CMD", "E2EWrongSequence", 6)
    states = run.of("DAMPER_STATE", t_on, t_off + 0.1)
    assert any(int(f.values["FaultCmdInvalid"]) == 1 for f in states)  # reaction
    assert recovered(run.of("DAMPER_STATE", *run.recovery(6)), soft)


@pytest.mark.parametrize(
    ("index", "message", "field"),
    [(7, "SENS_ACCEL", "E2ETimeouts"), (8, "SENS_LOAD_TRAVEL", "E2ECrcErrors")],
)
def test_controller_flags_missing_sensors_and_commands_hard(
    run: Run, index: int, message: str, field: str
) -> None:
    t_on, t_off = run.window(index)
    counter_rises(run, "CTRL", message, field, index)
    degraded = [f for f in run.of("CTRL_STATUS", t_on, t_off + 0.05)
                if int(f.values["NodeState"]) == 2]  # fmt: skip
    assert degraded and all(int(f.values["Flags"]) & 2 for f in degraded)
    cmds = run.of("DAMPER_CMD", t_on, t_off)
    first_safe = next(f for f in cmds if f.values["PwmDuty"] == 0.0)
    last_good = last_good_before(run, message, first_safe.t)
    cycles = len(run.of("SENS_LOAD_TRAVEL", last_good, first_safe.t))
    assert cycles <= 10 + CTRL_SLACK_CYCLES, (message, cycles)
    late = [f for f in cmds if f.t > first_safe.t + 0.1]
    assert late and all(f.values["PwmDuty"] == 0.0 for f in late)  # holds hard
    hard = run.of("DAMPER_STATE", t_on + 0.3, t_off)
    assert np.mean([int(f.values["DamperState"]) == HARD for f in hard]) > 0.8
    after = run.of("DAMPER_CMD", *run.recovery(index))
    assert recovered(after, lambda v: v["PwmDuty"] == 100.0)
    ctrl = run.of("CTRL_STATUS", *run.recovery(index))
    assert ctrl and int(ctrl[-1].values["NodeState"]) == 1


def test_plant_flags_missing_state_and_damps_hard(run: Run) -> None:
    t_on, t_off = run.window(9)
    counter_rises(run, "PLANT", "DAMPER_STATE", "E2ETimeouts", 9)
    status = run.of("PLANT_STATUS", t_on, t_off + 0.05)
    assert any(int(f.values["NodeState"]) == 2 and int(f.values["Flags"]) & 2 for f in status)
    current = run.trace["current_a"]
    zero = np.flatnonzero(current[1000:] == 0.0) + 1000  # after the start-up
    runs = np.split(zero, np.flatnonzero(np.diff(zero) != 1) + 1)
    longest = max(runs, key=len)
    assert len(longest) >= 800  # about 1 s of 1 ms steps at 0 A: fail-safe damping
    after = current[longest[-1] + 50 : longest[-1] + 550]
    assert np.mean(after > 1.5) > 0.95  # the ECU's SOFT current applied again
    after = run.of("PLANT_STATUS", *run.recovery(9))
    assert after and int(after[-1].values["NodeState"]) == 1


def test_flood_is_counted_and_survived(run: Run) -> None:
    t_on = run.marker(FaultKind.FLOOD)
    flood = [f for f in run.frames[0x000] if t_on <= f.t < t_on + 8]  # may start 4 s late
    assert len(flood) > 1000
    for node in ("PLANT", "ECU", "CTRL"):
        before = run.status(node, 6, t_on - 3, t_on)
        after = run.status(node, 6, flood[-1].t + 0.1, flood[-1].t + 2.0)
        assert before and after, node
        grown = (int(after[-1].values["RxUnknown"]) - int(before[-1].values["RxUnknown"])) % 65536
        assert grown > 500, node
    end = flood[-1].t
    assert recovered(run.of("DAMPER_STATE", end + 0.3, end + 1.3), soft)


def test_paused_controller_ecu_fails_safe_then_recovers(run: Run) -> None:
    t_pause = run.marker(FaultKind.PAUSE)
    states = run.of("DAMPER_STATE", t_pause, t_pause + LENGTH_S)
    first_fs = next(f for f in states if int(f.values["DamperState"]) == FAILSAFE)
    last_cmd = run.of("DAMPER_CMD", t_pause - 1, first_fs.t)[-1].t
    assert len(run.of("DAMPER_STATE", last_cmd, first_fs.t + 1e-9)) <= 11 + SLACK
    assert any(int(f.values["FaultKind"]) == FaultKind.RESUME for f in run.faults)
    resumed = run.marker(FaultKind.RESUME)
    assert recovered(run.of("DAMPER_STATE", resumed + 1.0, run.marker(FaultKind.FLOOD)), soft)


@pytest.mark.no_timing
@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["up", "--fault", "drop:SENS_ACCEL"], "needs a time"),
        (["up", "--fault", "wobble:SENS_ACCEL@1s"], "unknown kind 'wobble'"),
        (["up", "--fault", "drop:NOPE@1s"], "unknown message 'NOPE'"),
        (["up", "--fault", "kill:controller@1s", "--without", "controller"], "left out"),
        (["up", "--restart", "always"], "invalid choice: 'always'"),
        (["up", "--max-restarts", "-1"], "--max-restarts must be >= 0"),
        (["up", "--record", "run.xyz"], "unknown log format"),
        (["fault", "drop:SENS_ACCEL@1s"], "leave out '@TIME'"),
        (["fault", "delay:DAMPER_CMD:-5"], "ms must be in"),
        (["fault", "drop:DAMPER_CMD", "--interface", "nonexistent_iface"], "invalid choice"),
        (["fault", "drop:DAMPER_CMD", "--interface", "socketcan", "--channel", "nonexistent0"],
         "cannot open CAN bus"),
        (["record", "-o", "x.log", "--interface", "socketcan", "--channel", "nonexistent0"],
         "cannot open CAN bus"),
    ],
)  # fmt: skip
def test_bad_fault_and_supervision_input(args: list[str], needle: str, tmp_path) -> None:  # type: ignore[no-untyped-def]
    extra = ["--log-dir", str(tmp_path)] if args[0] == "up" else []
    args = [str(tmp_path / a) if a.endswith((".log", ".xyz")) else a for a in args]
    one_line_error(run_bench([*args, *extra], timeout_s=60), needle)


@pytest.mark.no_timing
def test_dbc_without_bench_fault_is_refused(tmp_path) -> None:  # type: ignore[no-untyped-def]
    text = DB.path.read_text()
    start, end = text.index("BO_ 129 BENCH_FAULT"), text.index("BO_ 256 DAMPER_CMD")
    lines = (text[:start] + text[end:]).splitlines()
    broken = tmp_path / "no_fault.dbc"
    broken.write_text("\n".join(line for line in lines if " 129 " not in line) + "\n")
    one_line_error(run_bench(["fault", "clear", "--dbc", str(broken)], timeout_s=60),
                   "lacks BENCH_FAULT")  # fmt: skip
    one_line_error(run_bench(["up", "--dbc", str(broken), "--log-dir", str(tmp_path)],
                             timeout_s=60), "lacks BENCH_FAULT")  # fmt: skip


@pytest.mark.no_timing
def test_bench_fault_without_a_bench_is_one_line(bus_args: list[str]) -> None:
    result = run_bench(["fault", "drop:DAMPER_CMD", "--timeout", "0.5", *bus_args], timeout_s=60)
    one_line_error(result, "no acknowledgement from CTRL")
