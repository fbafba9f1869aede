"""bench.sim.command_faults: the faults of one period on the command frame, as both SIL links
read them."""

from __future__ import annotations

from bench.contract.signals import DAMPER_CMD, DAMPER_CMD4, SENS_ACCEL
from bench.sim.command_faults import CommandFaults, command_faults
from bench.sim.events import SilFault

PERIOD_S = 0.002


def test_no_fault_on_the_command_frame_leaves_it_whole() -> None:
    sensor_drop = SilFault(0.0, SENS_ACCEL, "DROP")
    assert command_faults([], DAMPER_CMD, PERIOD_S) == CommandFaults()
    assert command_faults([sensor_drop], DAMPER_CMD, PERIOD_S) == CommandFaults()


def test_each_kind_has_its_effect_and_the_longest_delay_counts() -> None:
    faults = [
        SilFault(0.0, DAMPER_CMD, "DELAY", amount=5.0),  # 2.5 periods: rounds to 2
        SilFault(0.0, DAMPER_CMD, "DELAY", amount=9.0),  # 4.5 periods: rounds to 4
        SilFault(0.0, DAMPER_CMD, "CORRUPT_CRC"),
    ]
    assert command_faults(faults, DAMPER_CMD, PERIOD_S) == CommandFaults(
        lost=False, valid=False, delay_periods=4
    )
    dropped = command_faults([SilFault(0.0, DAMPER_CMD, "DROP")], DAMPER_CMD, PERIOD_S)
    assert dropped.lost and dropped.valid


def test_a_duty_substitute_is_kept_and_other_frames_faults_are_not() -> None:
    sub = SilFault(0.0, DAMPER_CMD4, "SUBSTITUTE", amount=102.3, signal="PwmDutyRR")
    frozen = SilFault(0.0, DAMPER_CMD4, "FREEZE_COUNTER")
    quarter = SilFault(0.0, DAMPER_CMD, "DROP")
    got = command_faults([sub, frozen, quarter], DAMPER_CMD4, PERIOD_S)
    assert got == CommandFaults(lost=False, valid=False, delay_periods=0, substitutes=(sub,))
