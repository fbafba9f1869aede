"""The ECU node's XCP memory map and event channel (the slave itself: bench.runtime).

Calibration objects: the ECU's runtime parameters (bench.contract.params, owner ECU: valve lag,
dead time, command timeout) at 0x0001_0000 + 4 x their DBC ParamId, float32; a DOWNLOAD goes
through NodeBase.change_param like a BENCH_CTRL SET_PARAM.

Measurement objects (below): the drive unit's state after its last tick (current before the
DBC quantization, target, damper state, fault bits) and its counters, each in its own 4-byte
slot from 0x0002_0000, in a fixed order (tests pin the addresses; new ones are appended).

Event channel 0 is the DAMPER_STATE publication: sampled right after the frame is sent, so a
DAQ sample is what that frame says, unquantized; nominal cycle DAMPER_STATE's (DBC).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from bench.contract import signals
from bench.contract.dbc import BenchDatabase
from bench.contract.signals import DamperState
from bench.runtime.xcp_memory import MEASUREMENT_BASE, DataType, Variable
from bench.runtime.xcp_node import SlaveSpec
from bench.runtime.xcp_slave import EventChannel

if TYPE_CHECKING:
    from ecu_sim.node import EcuNode

EVENT_STATE_PUBLISHED = 0
F32, U8, U32 = DataType.FLOAT32, DataType.UINT8, DataType.UINT32


def _v(
    i: int, name: str, dtype: DataType, get: Any, description: str, unit: str = "", **kw: Any
) -> Variable[EcuNode]:
    return Variable(name, MEASUREMENT_BASE + 4 * i, dtype, get, description, unit, **kw)


VARIABLES: tuple[Variable[EcuNode], ...] = (
    _v(0, "current_a", F32, lambda n: n.driver.current_a,
       "valve current after the last tick (DAMPER_STATE.Current before quantization); 0 A hard, "
       "1.6 A soft", "A", minimum=0.0, maximum=4.095),
    _v(1, "target_current_a", F32, lambda n: n.driver.target_current_a,
       "target current before dead time and lag (DAMPER_STATE.TargetCurrent)", "A",
       minimum=0.0, maximum=4.095),
    _v(2, "duty_pct", F32, lambda n: n.duty_pct,
       "PwmDuty of the last DAMPER_CMD that passed its E2E check", "%",
       minimum=0.0, maximum=102.3),
    _v(3, "damper_state", U8, lambda n: int(n.driver.state),
       "DAMPER_STATE.DamperState", states={int(s): s.name for s in DamperState}),
    _v(4, "fault_bits", U8, lambda n: n.driver.fault_bits,
       "bit 0 command timeout, 1 invalid command, 2 duty out of range, 3 current deviation",
       maximum=15.0),
    _v(5, "echo_cmd_counter", U8, lambda n: n.echo_cmd,
       "Counter of the last DAMPER_CMD applied (DAMPER_STATE.EchoCmdCounter)", maximum=15.0),
    _v(6, "echo_sensor_counter", U8, lambda n: n.echo_sensor,
       "that command's EchoSensorCounter (DAMPER_STATE.EchoSensorCounter)", maximum=15.0),
    _v(7, "step_count", U32, lambda n: n.step_count, "driver ticks since start"),
    _v(8, "commands_ok", U32, lambda n: n.driver.commands_ok,
       "commands with a good E2E check and an in-range duty"),
    _v(9, "commands_invalid", U32, lambda n: n.driver.commands_invalid,
       "commands that failed their E2E check"),
    _v(10, "duty_range_errors", U32, lambda n: n.driver.duty_range_errors,
       "E2E-valid commands with a duty outside 0..100 %"),
    _v(11, "timeouts", U32, lambda n: n.driver.timeouts,
       "entries into fail-safe by the command timeout"),
)  # fmt: skip
"""The ECU's measurement objects (slot i at 0x0002_0000 + 4 i)."""


def events(db: BenchDatabase) -> list[EventChannel]:
    """Event channel 0: each DAMPER_STATE publication (nominally its DBC cycle)."""
    cycle_ns = round(db.cycle_time_s(signals.DAMPER_STATE) * 1e9)
    return [EventChannel(EVENT_STATE_PUBLISHED, "DAMPER_STATE published", cycle_ns, "state")]


SLAVE = SlaveSpec(
    module="ECU",
    a2l_name="suspension_ecu",
    text="suspension-hil-bench damper ECU node",
    variables=VARIABLES,
    events=events,
)
