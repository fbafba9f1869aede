"""Faults on DAMPER_CMD4 and on the sensor frames in the full car's SIL
(bench.sim.full_car_link): each kind does to the four channels what the ECU node does with such
a command frame, and to the controller what its node does with such a sensor frame (no step,
then after its 20 ms deadline safe commands); a fault after the end leaves the run bit for bit;
faults on frames the SIL does not model, on the other vehicle's or the other profile's frame,
are refused in one line."""

from __future__ import annotations

import numpy as np
import pytest

from bench.contract.dbc import FULL_CAR_DBC_PATHS, load_database
from bench.contract.errors import ConfigError
from bench.contract.signals import DamperState
from bench.sim.config import SilConfig
from bench.sim.events import SilFault
from bench.sim.full_car_config import FullCarSilConfig
from bench.sim.full_car_link import FullCarLink
from bench.sim.full_car_loop import FullCarSilResult, run_full_car_sil
from bench.sim.loop import run_sil
from ecu_sim.driver import EcuParams

CONFIG = FullCarSilConfig(road="sine:amp=0.01,freq=1.3", duration_s=4.0, settle_s=1.0)
FAILSAFE = int(DamperState.FAILSAFE)
TIMEOUT_S = EcuParams().cmd_timeout_s  # 20 ms
RECOVER = EcuParams().recover_good_cmds  # 5 good commands
PERIOD_S = CONFIG.schedule(load_database(vehicle="full")).sensor_period_s  # 2 ms


def cmd_fault(kind: str, at_s: float = 2.0, duration_s: float = 0.2, **kw: object) -> SilFault:
    return SilFault(at_s=at_s, message="DAMPER_CMD4", kind=kind, duration_s=duration_s, **kw)  # type: ignore[arg-type]


def failsafe(result: FullCarSilResult) -> np.ndarray:
    """(4, n) True where a channel is in FAILSAFE."""
    assert result.damper_state is not None
    return result.damper_state == FAILSAFE


@pytest.fixture(scope="module")
def clean() -> FullCarSilResult:
    return run_full_car_sil(CONFIG, "skyhook", events=[cmd_fault("DROP", at_s=99.0)])


def test_a_fault_after_the_end_leaves_the_run_bit_for_bit(clean: FullCarSilResult) -> None:
    plain = run_full_car_sil(CONFIG, "skyhook")
    assert np.array_equal(plain.states, clean.states)
    assert np.array_equal(plain.current_a, clean.current_a)
    t = clean.time_s
    assert not failsafe(clean)[:, t > 0.5].any()  # past the start-up fail-safe: never


@pytest.mark.parametrize("kind", ["DROP", "CORRUPT_CRC", "FREEZE_COUNTER"])
def test_a_lost_or_invalid_frame_fails_every_channel_safe_and_they_recover(
    clean: FullCarSilResult, kind: str
) -> None:
    """0.2 s without a good DAMPER_CMD4: every channel times out after cmd_timeout_s and holds
    FAILSAFE to the end of the fault, then recovers after its good commands."""
    result = run_full_car_sil(CONFIG, "skyhook", events=[cmd_fault(kind)])
    fs, t = failsafe(result), result.time_s
    assert np.array_equal(result.states[t < 2.0], clean.states[t < 2.0])  # before: untouched
    period = PERIOD_S
    held = (t > 2.0 + TIMEOUT_S + period) & (t < 2.2)
    assert fs[:, held].all(), kind
    assert not fs[:, (t > 0.5) & (t < 2.0)].any()
    back = t > 2.2 + (RECOVER + 2) * period
    assert not fs[:, back].any(), kind
    # time in FAILSAFE: the fault's 0.2 s less the timeout plus the recovery, at every corner
    failsafe_s = fs[:, t > 0.5].sum(axis=1) * CONFIG.plant_step_s
    expected_s = 0.2 - TIMEOUT_S + RECOVER * period
    assert np.allclose(failsafe_s, expected_s, atol=1.5 * period), failsafe_s


def test_an_out_of_range_duty_fails_its_own_channel_only(clean: FullCarSilResult) -> None:
    """SUBSTITUTE PwmDutyRR = 102.3 % (within the DBC's raw range, above 100 %): RR takes a
    range fault every tick, times out and holds FAILSAFE; FL, FR and RL never do."""
    fault = cmd_fault("SUBSTITUTE", duration_s=1.0, signal="PwmDutyRR", amount=102.3)
    result = run_full_car_sil(CONFIG, "skyhook", events=[fault])
    fs, t = failsafe(result), result.time_s
    assert not fs[:3, t > 0.5].any()
    assert fs[3, (t > 2.0 + TIMEOUT_S + PERIOD_S) & (t < 3.0)].all()
    assert not fs[3, t > 3.0 + (RECOVER + 2) * PERIOD_S].any()
    assert not np.array_equal(result.states, clean.states)


def test_a_substituted_duty_in_range_moves_that_damper(clean: FullCarSilResult) -> None:
    """PwmDutyFL = 0 % (hard, by the two-level map's threshold) for 1 s: FL's current sits at
    the hard end while the others keep switching; nobody fails safe."""
    fault = cmd_fault("SUBSTITUTE", duration_s=1.0, signal="PwmDutyFL", amount=0.0)
    result = run_full_car_sil(CONFIG, "skyhook", events=[fault])
    t = result.time_s
    window = (t > 2.1) & (t < 3.0)
    assert np.all(result.current_a[0, window] < 0.05)
    assert np.ptp(clean.current_a[0, window]) > 1.0  # skyhook switches FL there otherwise
    assert np.ptp(result.current_a[1, window]) > 1.0
    assert not failsafe(result)[:, t > 0.5].any()


def test_a_delay_shorter_than_the_timeout_delays_without_a_fail_safe(
    clean: FullCarSilResult,
) -> None:
    result = run_full_car_sil(CONFIG, "skyhook", events=[cmd_fault("DELAY", amount=10.0)])
    t = result.time_s
    assert not failsafe(result)[:, t > 0.5].any()
    assert not np.array_equal(result.current_a, clean.current_a)


def test_the_link_delivers_delayed_commands_in_order_and_drops_lose_them() -> None:
    link = FullCarLink(load_database(vehicle="full"), 0.002, quantize=False)
    delay = [cmd_fault("DELAY", amount=4.0)]  # two periods
    sent = [[float(k)] * 4 for k in range(6)]
    got = [link.command(k, sent[k], delay if k < 3 else []) for k in range(6)]
    # at 3 the delay has ended: sent[3] queues behind sent[2] (due 4); at 4 sent[2], [3] and
    # [4] arrive in one tick, and the ECU takes the newest
    assert [d for d, _ in got] == [None, None, sent[0], sent[1], sent[4], sent[5]]
    assert all(valid for _, valid in got) and not link.active
    assert link.command(6, sent[0], [cmd_fault("DROP")]) == (None, True)
    assert link.command(7, sent[1], [cmd_fault("CORRUPT_CRC")]) == (sent[1], False)
    substituted, valid = link.command(
        8, sent[2], [cmd_fault("SUBSTITUTE", signal="PwmDutyRL", amount=55.5)]
    )
    assert substituted == [2.0, 2.0, 55.5, 2.0] and valid and sent[2] == [2.0] * 4


@pytest.mark.parametrize(
    ("fault", "words"),
    [
        (dict(message="DAMPER_CMD4", kind="SUBSTITUTE", signal="PwmDuty"), "PwmDutyFL or"),
        (dict(message="DAMPER_CMD4", kind="SUBSTITUTE", signal="CurrentRR"), "PwmDutyRR"),
        (dict(message="PLANT_TRUTH4", kind="DROP"), "not 'PLANT_TRUTH4'"),
        (dict(message="SENS_CAR", kind="DELAY", amount=4.0), "choose from DROP, CORRUPT_CRC"),
        (dict(message="SENS_CAR", kind="SUBSTITUTE", signal="PwmDutyFL"), "BodyAccelFL or"),
        (dict(message="DAMPER_CMD4", kind="DELAY", amount=-1.0), "amount >= 0 ms"),
    ],
)
def test_a_malformed_full_car_fault_is_one_line(fault: dict[str, object], words: str) -> None:
    with pytest.raises(ConfigError) as info:
        SilFault(at_s=1.0, **fault)  # type: ignore[arg-type]
    assert words in str(info.value) and "\n" not in str(info.value)


def test_each_vehicles_sil_refuses_the_other_vehicles_frame() -> None:
    quarter = SilFault(at_s=1.0, message="DAMPER_CMD", kind="DROP", duration_s=0.1)
    with pytest.raises(ConfigError, match=r"not modelled in the full car's SIL .*DAMPER_CMD4"):
        run_full_car_sil(CONFIG, "skyhook", events=[quarter])
    full = cmd_fault("DROP")
    with pytest.raises(ConfigError, match="DAMPER_CMD4 is the full car's frame"):
        run_sil(SilConfig(duration_s=1.0, settle_s=0.5), "skyhook", events=[full])


def sensor_fault(kind: str, at_s: float = 2.0, duration_s: float = 0.2, **kw: object) -> SilFault:
    return SilFault(at_s=at_s, message="SENS_CAR", kind=kind, duration_s=duration_s, **kw)  # type: ignore[arg-type]


DEADLINE_PERIODS = 10  # the controller's RX_TIMEOUT_CYCLES: 20 ms of sensor periods


@pytest.mark.parametrize("kind", ["DROP", "CORRUPT_CRC", "FREEZE_COUNTER"])
def test_a_lost_sensor_frame_degrades_the_controller_to_safe_commands(
    clean: FullCarSilResult, kind: str
) -> None:
    """0.2 s without a usable SENS_CAR: the controller sends nothing for its deadline's 10
    periods, then the safe command (0 %, 0 A, hard) every period, which keeps every channel out
    of FAILSAFE (a good command each period); the dampers go hard at every corner and come
    back to the law after the fault."""
    result = run_full_car_sil(CONFIG, "skyhook", events=[sensor_fault(kind)])
    t = result.time_s
    assert np.array_equal(result.states[t < 2.0], clean.states[t < 2.0])
    assert not failsafe(result)[:, t > 0.5].any(), kind
    held = (t > 2.0 + (DEADLINE_PERIODS + 5) * PERIOD_S + 0.03) & (t < 2.2)
    assert np.all(result.current_a[:, held] < 0.05), kind  # hard at every corner, after the lag
    assert np.ptp(clean.current_a[:, held], axis=1).min() > 1.0  # skyhook switches them there
    back = (t > 2.3) & (t < 3.0)
    assert np.ptp(result.current_a[:, back], axis=1).min() > 1.0  # the law again
    assert not np.array_equal(result.states, clean.states)


def test_a_loss_shorter_than_the_deadline_holds_the_last_command() -> None:
    """9 periods without SENS_CAR (18 ms): no step, no command, no safe command yet; the ECU
    holds the duties it has (its own 20 ms timeout not reached) and nothing fails safe."""
    fault = sensor_fault("DROP", duration_s=(DEADLINE_PERIODS - 1) * PERIOD_S)
    result = run_full_car_sil(CONFIG, "skyhook", events=[fault])
    t = result.time_s
    assert not failsafe(result)[:, t > 0.5].any()
    link = FullCarLink(load_database(vehicle="full"), PERIOD_S, quantize=False)
    lost = [sensor_fault("DROP")]
    sent = [link.period(k, [1.0] * 15, lost, lambda s: [50.0] * 4) for k in range(11)]
    assert [d for d, _ in sent[:9]] == [None] * 9  # lost for 1 .. 9 periods: nothing sent
    assert sent[9] == ([0.0] * 4, True) and link.degraded  # the 10th: the deadline
    assert link.period(11, [1.0] * 15, [], lambda s: [50.0] * 4) == ([50.0] * 4, True)
    assert not link.degraded and not link.active


def test_a_substituted_sensor_the_controller_takes_moves_only_that_corner(
    clean: FullCarSilResult,
) -> None:
    """SpringTravelRR substituted by a constant within its rate limit takes over RR's relative
    velocity estimate (zero: skyhook's on-off product stops switching RR); the frame passes
    the plausibility check, so the other corners keep their law and nothing is lost."""
    start = float(clean.spring_travel_m[3, np.searchsorted(clean.time_s, 2.0)])
    fault = sensor_fault("SUBSTITUTE", duration_s=1.0, signal="SpringTravelRR", amount=start)
    result = run_full_car_sil(CONFIG, "skyhook", events=[fault])
    t = result.time_s
    window = (t > 2.3) & (t < 3.0)
    assert not failsafe(result)[:, t > 0.5].any()
    assert np.ptp(result.current_a[0, window]) > 1.0  # FL still switches
    assert not np.array_equal(result.current_a[3, window], clean.current_a[3, window])


def test_an_implausible_substitute_is_dropped_as_the_node_drops_it(
    clean: FullCarSilResult,
) -> None:
    """WheelLoadFL = 0 N in one step from about 3.5 kN: the rate check drops the frame (the
    node counts it implausible), so the sample is lost as under a DROP, and the controller
    degrades to safe commands after its deadline."""
    fault = sensor_fault("SUBSTITUTE", signal="WheelLoadFL", amount=0.0)
    dropped = run_full_car_sil(CONFIG, "skyhook", events=[fault])
    lost = run_full_car_sil(CONFIG, "skyhook", events=[sensor_fault("DROP")])
    assert np.array_equal(dropped.states, lost.states)
    assert np.array_equal(dropped.current_a, lost.current_a)


def test_the_classic_profile_loses_a_sample_with_any_one_of_its_frames() -> None:
    """On the classic profile (4 ms cycles) a DROP of SENS_RL alone loses the whole sample (it
    is whole only with all five frames). There the ECU's 20 ms command timeout comes before the
    controller's deadline of 10 cycles (40 ms): every channel fails safe first, then the safe
    commands bring them out of FAILSAFE after their 5 good commands, hard, while the fault
    lasts."""
    classic = load_database(FULL_CAR_DBC_PATHS["classic"], vehicle="full")
    period = CONFIG.schedule(classic).sensor_period_s
    frame = SilFault(at_s=2.0, message="SENS_RL", kind="DROP", duration_s=0.2)
    result = run_full_car_sil(CONFIG, "skyhook", classic, events=[frame])
    fs, t = failsafe(result), result.time_s
    deadline_s = DEADLINE_PERIODS * period
    assert fs[:, (t > 2.0 + TIMEOUT_S + period) & (t < 2.0 + deadline_s)].all()
    out = t > 2.0 + deadline_s + (RECOVER + 2) * period
    assert not fs[:, out].any()
    held = out & (t < 2.2)
    assert np.all(result.current_a[:, held] < 0.05)


@pytest.mark.parametrize(
    ("profile", "fault", "words"),
    [
        ("fd", dict(message="SENS_FL", kind="DROP"), "not a sensor frame of this profile"),
        ("classic", dict(message="SENS_CAR", kind="DROP"), "SENS_BODY, SENS_FL"),
        (
            "classic",
            dict(message="SENS_FL", kind="SUBSTITUTE", signal="WheelLoadFR"),
            "WheelAccelFL, SpringTravelFL, WheelLoadFL",
        ),
    ],
)
def test_a_fault_on_a_frame_the_profile_lacks_is_one_line(
    profile: str, fault: dict[str, object], words: str
) -> None:
    db = load_database(FULL_CAR_DBC_PATHS[profile], vehicle="full")
    event = SilFault(at_s=1.0, duration_s=0.1, **fault)  # type: ignore[arg-type]
    with pytest.raises(ConfigError) as info:
        run_full_car_sil(CONFIG, "skyhook", db, events=[event])
    assert words in str(info.value) and "\n" not in str(info.value)
