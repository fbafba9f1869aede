"""Faults on the quarter car's sensor frames in its SIL (bench.sim.events.FaultedLink): a lost
frame (drop, corrupt CRC, frozen counter) or a substitute the plausibility check refuses loses
the sample, so the controller sends nothing; past its 20 ms deadline it sends the safe command
(0 %, hard) every period, as the controller node does (controller.node.check_deadline), which
keeps the ECU out of FAILSAFE; a loss shorter than the deadline only holds the last command."""

from __future__ import annotations

import numpy as np
import pytest

from bench.contract.signals import DamperState, SensorSample
from bench.sim.config import SilConfig
from bench.sim.events import FaultedLink, SilFault
from bench.sim.loop import SilResult, run_sil

CONFIG = SilConfig(duration_s=4.0, settle_s=1.0)
PERIOD_S = 0.002
DEADLINE_PERIODS = 10
FAILSAFE = int(DamperState.FAILSAFE)
SAMPLE = SensorSample(0.1, 0.2, 0.001, 3500.0)


def sensor_fault(message: str, kind: str, duration_s: float = 0.2, **kw: object) -> SilFault:
    return SilFault(at_s=2.0, message=message, kind=kind, duration_s=duration_s, **kw)  # type: ignore[arg-type]


def failsafe(result: SilResult) -> np.ndarray:
    assert result.damper_state is not None
    return result.damper_state == FAILSAFE


@pytest.fixture(scope="module")
def clean() -> SilResult:
    return run_sil(CONFIG, "skyhook", events=[SilFault(99.0, "SENS_ACCEL", "DROP")])


@pytest.mark.parametrize("message", ["SENS_ACCEL", "SENS_LOAD_TRAVEL"])
@pytest.mark.parametrize("kind", ["DROP", "CORRUPT_CRC", "FREEZE_COUNTER"])
def test_a_lost_sensor_frame_gives_safe_commands_after_the_deadline(
    clean: SilResult, message: str, kind: str
) -> None:
    result = run_sil(CONFIG, "skyhook", events=[sensor_fault(message, kind)])
    t = result.time_s
    assert np.array_equal(result.current_a[t < 2.0], clean.current_a[t < 2.0])
    assert not failsafe(result)[t > 0.5].any(), (message, kind)  # safe commands come in time
    held = (t > 2.0 + DEADLINE_PERIODS * PERIOD_S + 0.04) & (t < 2.2)
    assert np.all(result.current_a[held] < 0.05), (message, kind)  # hard
    assert np.ptp(clean.current_a[held]) > 1.0  # skyhook switches there otherwise
    assert np.ptp(result.current_a[(t > 2.3) & (t < 3.5)]) > 1.0  # the law again


def test_the_link_holds_until_the_deadline_then_sends_the_safe_command() -> None:
    link = FaultedLink(PERIOD_S)
    drop = [sensor_fault("SENS_ACCEL", "DROP")]
    got = [link.command(k, SAMPLE, drop, lambda s: 70.0) for k in range(11)]
    assert [d for d, _ in got[:9]] == [None] * 9  # lost for 1 .. 9 periods: nothing sent
    assert got[9] == (0.0, True) and got[10] == (0.0, True) and link.active
    assert link.command(11, SAMPLE, [], lambda s: 70.0) == (70.0, True)  # a whole sample
    assert not link.active
    # the safe command goes through the command frame's faults too
    cmd_drop = [*drop, SilFault(at_s=2.0, message="DAMPER_CMD", kind="DROP")]
    got = [link.command(k, SAMPLE, cmd_drop, lambda s: 70.0) for k in range(20, 31)]
    assert got[-1] == (None, True) and link.active


def test_a_refused_substitute_is_lost_like_a_dropped_frame() -> None:
    """SpringTravel = 0.2 m in one step from a few mm (the DBC's rate limit: 10 m/s, 20 mm a
    period): the plausibility check refuses it (the node counts it implausible); the run
    equals the same window's DROP bit for bit. A value within the limit is taken."""
    substitute = sensor_fault("SENS_LOAD_TRAVEL", "SUBSTITUTE", signal="SpringTravel", amount=0.2)
    refused = run_sil(CONFIG, "skyhook", events=[substitute])
    dropped = run_sil(CONFIG, "skyhook", events=[sensor_fault("SENS_LOAD_TRAVEL", "DROP")])
    assert np.array_equal(refused.current_a, dropped.current_a)
    assert np.array_equal(refused.body_accel_mps2, dropped.body_accel_mps2)
    taken = sensor_fault("SENS_LOAD_TRAVEL", "SUBSTITUTE", signal="WheelLoad", amount=3000.0)
    moved = run_sil(CONFIG, "skyhook", events=[taken])
    assert not np.array_equal(moved.current_a, dropped.current_a)
    assert not failsafe(moved)[moved.time_s > 0.5].any()
