"""The E2E receive check (bench.contract.e2e.E2EChecker), the transmit-path faults
(bench.contract.faults), the fault grammar, and each node's documented deadline reaction counted in
cycles, in process on a python-can virtual bus with explicit times (no wall clock)."""

from __future__ import annotations

import itertools
import uuid

import can
import pytest

from bench.contract import signals
from bench.contract.codec import FrameCodec
from bench.contract.dbc import load_database
from bench.contract.e2e import E2EChecker, E2EState, frame_counter
from bench.contract.errors import ConfigError
from bench.contract.faults import ALL_FRAMES, FaultKind, encode_fault, parse_fault_spec
from bench.contract.signals import DamperState, NodeState
from bench.runtime.tx_faults import TxFaults
from controller.node import ControllerNode
from ecu_sim.node import EcuNode
from rt_plant.node import PlantNode
from rt_plant.road import make_road

DB = load_database()
MS = 1_000_000


class Codec(FrameCodec):
    """FrameCodec that fills every signal not given with 0."""

    def encode(self, values: dict[str, float], counter: int | None = None) -> can.Message:
        full = {s.name: 0.0 for s in self.message.signals if s.name not in ("Crc", "Counter")}
        return super().encode({**full, **values}, counter)


def frames(name: str, values: dict[str, float], counters: list[int]) -> list[can.Message]:
    codec = Codec(DB, name)
    return [codec.encode(values, c) for c in counters]


def checker(name: str = signals.DAMPER_CMD, timeout_ns: int = 20 * MS) -> E2EChecker:
    codec = FrameCodec(DB, name)
    return E2EChecker(name, codec.frame_id, codec.data_id, codec.dlc, timeout_ns)


def test_checker_states_in_order() -> None:
    c = checker()
    assert c.state is E2EState.INIT
    msgs = frames(signals.DAMPER_CMD, {"PwmDuty": 50.0}, [5, 6, 6, 8, 12, 13, 0])
    states = [c.check(m.data, i * 2 * MS) for i, m in enumerate(msgs)]
    assert states == [
        E2EState.OK,  # first frame: any counter
        E2EState.OK,
        E2EState.REPEATED,
        E2EState.OK,  # delta 2: one lost
        E2EState.WRONG_SEQUENCE,  # delta 4 > max delta 3
        E2EState.OK,  # resynchronized on 12
        E2EState.OK,  # 13 -> 0 wraps: delta 3, still OK (two lost)
    ]
    assert (c.ok, c.repeated, c.wrong_sequence, c.lost) == (5, 1, 1, 1 + 2)


def test_checker_crc_length_remote_and_timeout() -> None:
    c = checker()
    good = frames(signals.DAMPER_CMD, {"PwmDuty": 10.0}, [1, 2, 3])
    bad = bytearray(good[1].data)
    bad[2] ^= 0x40
    assert c.check(good[0].data, 0) is E2EState.OK
    assert c.check(bad, 1 * MS) is E2EState.CRC_ERROR
    assert c.check(good[0].data[:3], 2 * MS) is E2EState.CRC_ERROR
    assert c.check(good[1].data, 3 * MS, is_remote=True) is E2EState.CRC_ERROR
    assert (c.crc_errors, c.length_errors) == (1, 2)
    assert not c.poll(19 * MS)
    assert c.poll(20 * MS) and c.state is E2EState.TIMEOUT and c.timeouts == 1
    assert c.check(bad, 21 * MS) is E2EState.CRC_ERROR
    assert c.state is E2EState.TIMEOUT and c.poll(40 * MS) and c.timeouts == 1  # counted once
    # After a timeout any counter is accepted again.
    assert c.check(good[0].data, 41 * MS) is E2EState.OK and not c.timed_out


def test_checker_deadline_from_start_without_any_frame() -> None:
    c = checker()
    assert not c.poll(10 * MS)  # no reference: no deadline
    assert not c.poll(10 * MS, since_ns=0)
    assert c.poll(20 * MS, since_ns=0)


def test_a_refused_frame_does_not_feed_the_deadline() -> None:
    c = checker()
    msgs = frames(signals.DAMPER_CMD, {"PwmDuty": 10.0}, list(range(12)))
    assert c.check(msgs[0].data, 0) is E2EState.OK
    for i in range(1, 11):  # OK by E2E, every one dropped by its receiver for its content
        assert c.check(msgs[i].data, i * 2 * MS) is E2EState.OK
        c.refuse()
    assert c.poll(20 * MS) and c.timeouts == 1  # 20 ms after the last frame acted on
    assert c.check(msgs[11].data, 22 * MS) is E2EState.OK  # ends the timeout ...
    c.refuse()
    assert c.timed_out and c.poll(23 * MS) and c.timeouts == 1  # ... unless refused
    assert c.check(msgs[11].data, 24 * MS) is E2EState.OK and not c.timed_out
    assert c.check(msgs[11].data, 26 * MS) is E2EState.REPEATED
    c.refuse()  # nothing to take back after REPEATED: the deadline runs from 24 ms
    assert not c.poll(43 * MS) and c.poll(44 * MS) and c.timeouts == 2


def test_grammar() -> None:
    spec = parse_fault_spec("drop:SENS_ACCEL:0.3@5s", DB)
    assert (spec.kind, spec.message, spec.amount, spec.at_s, spec.duration_s) == (
        FaultKind.DROP, "SENS_ACCEL", 0.3, 5.0, None,
    )  # fmt: skip
    spec = parse_fault_spec("substitute:DAMPER_CMD.PwmDuty:102.3@3s+500ms", DB)
    assert spec.signal == "PwmDuty" and spec.duration_s == pytest.approx(0.5)
    assert DB.message("DAMPER_CMD").signals[spec.signal_index].name == "PwmDuty"
    assert parse_fault_spec("pause:ecu@1s", DB).duration_s == 1.0
    assert parse_fault_spec("kill:controller@1s", DB).node == "CTRL"
    flood = parse_fault_spec("flood:0x010@1s+2s", DB)
    assert flood.frame_id == 0x010 and flood.rate_hz == pytest.approx(500_000 / 111)
    assert parse_fault_spec("clear", DB, timed=False).frame_id == ALL_FRAMES
    for bad, needle in [
        ("drop:SENS_ACCEL", "needs a time"),
        ("drop:NOPE@1s", "unknown message 'NOPE'"),
        ("drop:SENS_ACCEL:1.5@1s", "share"),
        ("delay:DAMPER_CMD@1s", "needs a time in ms"),
        ("skip:DAMPER_CMD:0@1s", "skip"),
        ("substitute:DAMPER_CMD:3@1s", "MESSAGE.SIGNAL"),
        ("wobble:DAMPER_CMD@1s", "unknown kind 'wobble'"),
        ("kill:brakes@1s", "needs a node"),
        ("flood@1s+60s", "at most"),
        ("drop:SENS_ACCEL@soon", "not a time"),
    ]:
        with pytest.raises(ConfigError, match=needle) as info:
            parse_fault_spec(bad, DB)
        assert "\n" not in str(info.value)


def test_tx_faults_each_kind() -> None:
    codec = Codec(DB, signals.DAMPER_CMD)
    fid = codec.frame_id
    now = [0]
    tx = TxFaults(DB, {fid}, clock_ns=lambda: now[0])
    send = [codec.encode({"PwmDuty": 60.0}, c % 16) for c in range(40)]
    check = checker()

    def run(kind: FaultKind, amount: float = 0.0, index: int = 0) -> list[can.Message]:
        tx.frames.clear()
        assert tx.set_fault(kind, fid, index, amount)
        out: list[can.Message] = []
        for msg in send:
            out += tx.apply(msg)
        return out

    assert run(FaultKind.DROP, 1.0) == []
    assert 5 < len(run(FaultKind.DROP, 0.5)) < 35
    assert {frame_counter(m.data) for m in run(FaultKind.FREEZE_COUNTER)} == {0}
    skipped = [frame_counter(m.data) for m in run(FaultKind.SKIP_COUNTER, 4)]
    assert all((b - a) % 16 == 5 for a, b in itertools.pairwise(skipped))
    for m in run(FaultKind.SKIP_COUNTER, 4):
        assert codec.crc_ok(m)  # counter faults keep a valid CRC
    assert not any(codec.crc_ok(m) for m in run(FaultKind.CORRUPT_CRC, 1.0))
    subst = run(FaultKind.SUBSTITUTE, 102.3, DB.message("DAMPER_CMD").signals.index(
        DB.signal("DAMPER_CMD", "PwmDuty")))  # fmt: skip
    assert all(
        codec.crc_ok(m) and codec.decode(m)["PwmDuty"] == pytest.approx(102.3) for m in subst
    )
    assert run(FaultKind.DELAY, 5.0) == [] and tx.held == 40
    now[0] = 4 * MS
    assert tx.due() == []
    now[0] = 5 * MS
    assert len(tx.due()) == 40
    assert run(FaultKind.JITTER, 10.0) == []
    now[0] += 10 * MS
    released = tx.due()
    assert len(released) == 40
    states = {check.check(m.data, 0) for m in released}
    assert E2EState.WRONG_SEQUENCE in states or E2EState.REPEATED in states  # overtaking
    assert tx.set_fault(FaultKind.CLEAR, fid, 0, 0.0) and not tx.active
    assert not tx.set_fault(FaultKind.DROP, 0x120, 0, 1.0)  # not an own frame
    assert not tx.set_fault(FaultKind.DELAY, fid, 0, float("nan"))
    assert not tx.set_fault(FaultKind.DELAY, fid, 0, 1e9)


def test_a_changed_fd_frame_stays_an_fd_frame() -> None:
    """Corrupting (or substituting in) a CAN FD frame keeps its FD and bit-rate-switch flags:
    a 12-byte payload is no classic frame."""
    fid = DB.message(signals.DAMPER_CMD).frame_id
    tx = TxFaults(DB, {fid}, clock_ns=lambda: 0)
    assert tx.set_fault(FaultKind.CORRUPT_CRC, fid, 0, 1.0)
    fd = can.Message(arbitration_id=fid, data=bytes(range(12)), is_extended_id=False,
                     is_fd=True, bitrate_switch=True)  # fmt: skip
    classic = can.Message(arbitration_id=fid, data=bytes(8), is_extended_id=False)
    (out,) = tx.apply(fd)
    assert out.is_fd and out.bitrate_switch and out.data[0] == 0xFF and len(out.data) == 12
    (out,) = tx.apply(classic)
    assert not out.is_fd and not out.bitrate_switch and out.data[0] == 0xFF


def virtual_pair() -> tuple[can.BusABC, can.BusABC]:
    channel = f"e2e-{uuid.uuid4()}"
    return (
        can.Bus(interface="virtual", channel=channel, ignore_config=True),
        can.Bus(interface="virtual", channel=channel, ignore_config=True),
    )


def test_ecu_fails_safe_on_the_10th_command_cycle_and_recovers_after_5_good() -> None:
    bus, other = virtual_pair()
    try:
        ecu = EcuNode(DB, bus)
        cmd = Codec(DB, signals.DAMPER_CMD)
        t = 0
        for i in range(20):  # good commands every 2 ms (2 ticks): out of the start fail-safe
            ecu.on_frame(cmd.encode({"PwmDuty": 100.0}, i % 16), t)
            for _ in range(2):
                ecu.check_deadline(t)
                ecu._step_driver(t)
                t += MS
        assert ecu.state is NodeState.RUN
        ticks = 1  # ticks since the one that applied the last command
        while ecu.state is not NodeState.FAILSAFE:  # commands stop
            ecu.check_deadline(t)
            ecu._step_driver(t)
            t += MS
            ticks += 1
        assert ticks == 20  # the 20th tick without a command: 10 DAMPER_CMD cycles
        assert ecu.driver.status().target_current_a == 0.0
        assert ecu._cmd_check.state is E2EState.TIMEOUT
        # Recovery: a bad frame in the run restarts the count; then 5 good in a row.
        counter = 0
        for n in range(1, 5):
            ecu.on_frame(cmd.encode({"PwmDuty": 100.0}, counter), t)
            counter += 1
            ecu._step_driver(t)
            assert ecu.state is NodeState.FAILSAFE, n
        bad = cmd.encode({"PwmDuty": 100.0}, counter)
        bad.data[0] ^= 1
        ecu.on_frame(bad, t)
        ecu._step_driver(t)
        for n in range(1, 6):
            ecu.on_frame(cmd.encode({"PwmDuty": 100.0}, counter), t)
            counter += 1
            ecu._step_driver(t)
            assert (ecu.state is NodeState.RUN) == (n == 5), n
    finally:
        bus.shutdown()
        other.shutdown()


def test_ecu_fails_safe_on_wrong_sequence_and_repeated_commands() -> None:
    bus, other = virtual_pair()
    try:
        ecu = EcuNode(DB, bus)
        cmd = Codec(DB, signals.DAMPER_CMD)
        for i in range(10):
            ecu.on_frame(cmd.encode({"PwmDuty": 0.0}, i), 0)
            ecu._step_driver(0)
        assert ecu.state is NodeState.RUN
        for kind_counter in (lambda i: 3, lambda i: (i * 6) % 16):  # frozen, then skipping
            ticks = 0
            i = 0
            while ecu.state is not NodeState.FAILSAFE:
                ecu.on_frame(cmd.encode({"PwmDuty": 0.0}, kind_counter(i)), 0)
                ecu._step_driver(0)
                ticks += 1
                i += 1
                assert ticks <= 21
            ecu.driver.reset()
            for i in range(10):
                ecu.on_frame(cmd.encode({"PwmDuty": 0.0}, i), 0)
                ecu._step_driver(0)
        assert ecu._cmd_check.repeated > 0 and ecu._cmd_check.wrong_sequence > 0
    finally:
        bus.shutdown()
        other.shutdown()


def test_controller_degrades_on_the_10th_sensor_cycle_and_commands_hard() -> None:
    bus, listener = virtual_pair()
    try:
        ctrl = ControllerNode(DB, bus, lockstep=False)
        accel = Codec(DB, signals.SENS_ACCEL)
        load = Codec(DB, signals.SENS_LOAD_TRAVEL)
        cmd = Codec(DB, signals.DAMPER_CMD)
        t = 0
        for i in range(50):
            ctrl.check_deadline(t)
            ctrl.on_frame(accel.encode({"BodyAccel": 0.1, "WheelAccel": 0.0}, i % 16), t)
            ctrl.on_frame(load.encode({"WheelLoad": 4000.0, "SpringTravel": 0.0}, i % 16), t)
            t += 2 * MS
        assert ctrl.samples == 50 and not ctrl.degraded
        cycles = 0
        while not ctrl.degraded:  # SENS_ACCEL stops, SENS_LOAD_TRAVEL goes on
            values = {"WheelLoad": 4000.0, "SpringTravel": 0.0}
            ctrl.on_frame(load.encode(values, (50 + cycles) % 16), t)
            ctrl.check_deadline(t)
            cycles += 1
            t += 2 * MS
        assert cycles == 10
        assert ctrl.state is NodeState.DEGRADED and ctrl.stale_input
        for _ in range(5):
            t += 2 * MS
            ctrl.check_deadline(t)
        assert ctrl.safe_commands == 6  # at once, then every DAMPER_CMD cycle
        duties = []
        while (msg := listener.recv(0.0)) is not None:
            if msg.arbitration_id == cmd.frame_id:
                duties.append(cmd.decode(msg)["PwmDuty"])
        assert duties[-6:] == [0.0] * 6
        # Recovery: the next complete sample (SENS_LOAD_TRAVEL's counter goes on in sequence).
        nxt = (50 + cycles) % 16
        ctrl.on_frame(accel.encode({"BodyAccel": 0.1, "WheelAccel": 0.0}, nxt), t)
        ctrl.on_frame(load.encode({"WheelLoad": 4000.0, "SpringTravel": 0.0}, nxt), t)
        assert ctrl.state is NodeState.RUN and not ctrl.degraded and ctrl.samples == 51
    finally:
        bus.shutdown()
        listener.shutdown()


def test_lockstep_ecu_answers_the_controller_after_a_foreign_command_took_its_counter() -> None:
    """A foreign DAMPER_CMD that passes E2E with the counter the controller sends next (1 in
    1365 random frames pass) must not hold the lockstep run: the controller's own command,
    REPEATED by counter but with another echo, is answered with its echo."""
    bus, listener = virtual_pair()
    try:
        ecu = EcuNode(DB, bus, lockstep=True)
        cmd = Codec(DB, signals.DAMPER_CMD)
        state = FrameCodec(DB, signals.DAMPER_STATE)

        def answers() -> list[int]:
            out = []
            while (msg := listener.recv(0.0)) is not None:
                if msg.arbitration_id == state.frame_id:
                    out.append(int(state.decode(msg)["EchoSensorCounter"]))
            return out

        for i in range(3):
            ecu.lockstep_frame(cmd.encode({"PwmDuty": 0.0, "EchoSensorCounter": i}, i), i)
        assert answers() == [0, 1, 2]
        foreign = cmd.encode({"PwmDuty": 77.0, "EchoSensorCounter": 9}, 3)
        ecu.lockstep_frame(foreign, 3)
        assert answers() == [9]
        steps = ecu.step_count
        own = cmd.encode({"PwmDuty": 0.0, "EchoSensorCounter": 3}, 3)
        ecu.lockstep_frame(own, 4)
        assert answers() == [3] and ecu.step_count > steps  # its command, applied
        steps = ecu.step_count
        ecu.lockstep_frame(own, 5)  # the plant re-sent its sample: answered, no step
        assert answers() == [3] and ecu.step_count == steps
    finally:
        bus.shutdown()
        listener.shutdown()


def test_controller_degrades_when_its_sensor_frames_are_implausible() -> None:
    """Frames that pass E2E but not the plausibility check (BodyAccel 65 m/s2, beyond its
    60 m/s2 limit) are dropped and do not meet the deadline."""
    bus, listener = virtual_pair()
    try:
        ctrl = ControllerNode(DB, bus, lockstep=False)
        accel = Codec(DB, signals.SENS_ACCEL)
        load = Codec(DB, signals.SENS_LOAD_TRAVEL)
        degraded_at = None
        for i in range(70):
            t = i * 2 * MS
            body = 0.1 if i < 50 else 65.0
            ctrl.check_deadline(t)
            if ctrl.degraded and degraded_at is None:
                degraded_at = i
            ctrl.on_frame(accel.encode({"BodyAccel": body, "WheelAccel": 0.0}, i % 16), t)
            ctrl.on_frame(load.encode({"WheelLoad": 4000.0, "SpringTravel": 0.0}, i % 16), t)
        assert ctrl.samples == 50 and ctrl.implausible == 20
        assert degraded_at == 49 + 10 and ctrl.state is NodeState.DEGRADED
    finally:
        bus.shutdown()
        listener.shutdown()


def test_plant_applies_failsafe_damping_on_the_10th_state_cycle() -> None:
    bus, other = virtual_pair()
    try:
        plant = PlantNode(DB, bus, make_road("sine:amp=0.01,freq=1.3"), sensors="ideal")
        plant.state = NodeState.RUN
        state = Codec(DB, signals.DAMPER_STATE)
        soft = {"Current": 1.6, "TargetCurrent": 1.6, "DamperState": int(DamperState.SOFT)}
        t = 0
        for i in range(20):
            plant.dispatch(state.encode(soft, i % 16), t)
            plant.check_deadline(t)
            t += MS
        assert plant.current_a == pytest.approx(1.6)
        steps = 0
        while not plant.failsafe_damping:
            plant.check_deadline(t)
            t += MS
            steps += 1
        assert steps == 20  # 1 ms steps: 10 DAMPER_STATE cycles after the last one
        assert plant.current_a == 0.0 and plant.state is NodeState.DEGRADED
        plant.dispatch(state.encode(soft, 3), t)
        assert plant.current_a == pytest.approx(1.6) and plant.state is NodeState.RUN
    finally:
        bus.shutdown()
        other.shutdown()


def run_plant_with_late_states(delay_samples: int, samples: int = 80) -> tuple[PlantNode, list]:
    """A plant at its 1 ms step publishing a sample every 2 ms, answered 1 sample later by a
    DAMPER_STATE (soft) echoing that sample; from sample 20 on the states come delay_samples
    samples late (the delay fault on DAMPER_STATE). Returns the plant and per step its
    (state, failsafe_damping)."""
    bus, other = virtual_pair()
    plant = PlantNode(DB, bus, make_road("sine:amp=0.01,freq=1.3"), sensors="ideal")
    plant.state = NodeState.RUN
    codec = Codec(DB, signals.DAMPER_STATE)
    soft = {"Current": 1.6, "TargetCurrent": 1.6, "DamperState": int(DamperState.SOFT)}
    due: dict[int, list[can.Message]] = {}
    seen = []
    try:
        for step in range(2 * samples):
            t = step * MS
            if step % 2 == 0:
                sample = step // 2
                plant.publish_sample(t)
                late = delay_samples if sample >= 20 else 0
                state = codec.encode({**soft, "EchoSensorCounter": sample % 16}, sample % 16)
                due.setdefault(step + 2 * (1 + late), []).append(state)
            for msg in due.pop(step, []):
                plant.dispatch(msg, t)
            plant.check_deadline(t)
            seen.append((plant.state, plant.failsafe_damping))
    finally:
        bus.shutdown()
        other.shutdown()
    return plant, seen


def test_plant_drops_late_states_and_fails_safe_on_their_deadline() -> None:
    plant, seen = run_plant_with_late_states(6)  # 12 ms: the echo is 7 samples old
    first = next(i for i, (_s, fs) in enumerate(seen) if fs)
    assert first == 2 * 19 + 2 + 20  # sample 19 answered at step 40, + 10 state cycles
    assert all(fs for _s, fs in seen[first:])
    assert seen[-1][0] is NodeState.DEGRADED and plant.current_a == 0.0
    assert plant.implausible > 0 and plant._state_check.timeouts == 1


def test_a_delay_of_one_counter_period_is_seen_only_at_its_onset() -> None:
    """16 samples late, the 4-bit echo names the newest sample again (the counter's alias,
    as with any 4-bit alive counter): only the 32 ms gap at the onset trips the deadline."""
    plant, seen = run_plant_with_late_states(15)  # 30 ms: with the turnaround, 16 samples
    degraded = [i for i, (_s, fs) in enumerate(seen) if fs]
    assert degraded and degraded[0] == 2 * 19 + 2 + 20
    assert seen[-1] == (NodeState.RUN, False) and plant._state_check.timeouts == 1


def test_bench_fault_frame_is_applied_and_acknowledged() -> None:
    bus, listener = virtual_pair()
    try:
        ctrl = ControllerNode(DB, bus)
        spec = parse_fault_spec("corrupt:DAMPER_CMD", DB, timed=False)
        ctrl.dispatch(encode_fault(DB, spec, 7), 0)
        assert ctrl.tx_faults.active
        status = Codec(DB, signals.CTRL_STATUS)
        pages = [status.decode(m) for m in iter(lambda: listener.recv(0.0), None)]
        ack = [p for p in pages if p and int(p["Page"]) == 6]
        assert ack and int(ack[0]["FaultAckCounter"]) == 7
        assert int(ack[0]["FaultAckFrameId"]) == DB.message("DAMPER_CMD").frame_id
        assert int(ack[0]["Flags"]) & 4  # fault injected on the own transmit path
        # A fault for another node's frame is ignored.
        ctrl.dispatch(encode_fault(DB, parse_fault_spec("drop:SENS_ACCEL", DB, timed=False), 8), 0)
        assert set(ctrl.tx_faults.frames) == {DB.message("DAMPER_CMD").frame_id}
        ctrl.dispatch(encode_fault(DB, parse_fault_spec("clear", DB, timed=False), 9), 0)
        assert not ctrl.tx_faults.active
    finally:
        bus.shutdown()
        listener.shutdown()
