"""The full car's ECU node's XCP memory map (the slave itself: bench.runtime; the quarter car's
map: ecu_sim/xcp_map.py, whose rules this follows).

Calibration objects: the ECU's runtime parameters (valve lag, dead time, command timeout) at
0x0001_0000 + 4 x their DBC ParamId; a DOWNLOAD goes through NodeBase.change_param like a
BENCH_CTRL SET_PARAM and so reaches all four channels.

Measurement objects, each in its own 4-byte slot from 0x0002_0000, in a fixed order (tests pin
the addresses; new ones are appended): the node's echoes and tick count, then per channel (FL,
FR, RL, RR) the drive unit's state after its last tick (current before the DBC quantization,
target, damper state, fault bits), the duty of the last command and the channel's counters.

Event channel 0 is the publication of the channels' state frames (DAMPER_STATE4, or the
classic profile's DAMPER_STATE_F and _R): sampled right after they are sent; nominal cycle
theirs (DBC).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from bench.contract import signals
from bench.contract.dbc import BenchDatabase
from bench.contract.signals import DamperState
from bench.runtime.xcp_memory import MEASUREMENT_BASE, DataType, Variable
from bench.runtime.xcp_node import SlaveSpec
from bench.runtime.xcp_slave import EventChannel
from ecu_sim.xcp_map import EVENT_STATE_PUBLISHED

if TYPE_CHECKING:
    from ecu_sim.full_car_node import FullCarEcuNode

F32, U8, U32 = DataType.FLOAT32, DataType.UINT8, DataType.UINT32
DAMPER_STATES = {int(s): s.name for s in DamperState}


def _table() -> tuple[Variable[FullCarEcuNode], ...]:
    rows: list[tuple[str, DataType, Any, str, str, dict[str, Any]]] = [
        ("step_count", U32, lambda n: n.step_count, "driver ticks since start", "", {}),
        ("echo_cmd_counter", U8, lambda n: n.echo_cmd,
         "Counter of the last DAMPER_CMD4 applied (EchoCmdCounter)", "", {"maximum": 15.0}),
        ("echo_sensor_counter", U8, lambda n: n.echo_sensor,
         "that command's EchoSensorCounter", "", {"maximum": 15.0}),
    ]  # fmt: skip
    for i, c in enumerate(signals.FULL_CAR_CORNERS):
        ch = c.lower()
        rows += [
            (f"current_{ch}_a", F32, lambda n, i=i: n.driver.unit.channels[i].current_a,
             f"{c}: valve current after the last tick (before quantization); 0 A hard, 1.6 A soft",
             "A", {"minimum": 0.0, "maximum": 4.095}),
            (f"target_current_{ch}_a", F32,
             lambda n, i=i: n.driver.unit.channels[i].target_current_a,
             f"{c}: target current before dead time and lag", "A",
             {"minimum": 0.0, "maximum": 4.095}),
            (f"damper_state_{ch}", U8, lambda n, i=i: int(n.driver.unit.channels[i].state),
             f"{c}: DamperState{c}", "", {"states": DAMPER_STATES}),
            (f"fault_bits_{ch}", U8, lambda n, i=i: n.driver.unit.channels[i].fault_bits,
             f"{c}: bit 0 command timeout, 1 invalid command, 2 duty out of range, 3 current "
             "deviation", "", {"maximum": 15.0}),
            (f"duty_{ch}_pct", F32, lambda n, i=i: n.duties[i],
             f"{c}: PwmDuty{c} of the last DAMPER_CMD4 that passed its E2E check", "%",
             {"minimum": 0.0, "maximum": 102.3}),
            (f"commands_ok_{ch}", U32, lambda n, i=i: n.driver.unit.channels[i].commands_ok,
             f"{c}: commands with a good E2E check and an in-range duty", "", {}),
            (f"commands_invalid_{ch}", U32,
             lambda n, i=i: n.driver.unit.channels[i].commands_invalid,
             f"{c}: commands that failed their E2E check", "", {}),
            (f"duty_range_errors_{ch}", U32,
             lambda n, i=i: n.driver.unit.channels[i].duty_range_errors,
             f"{c}: E2E-valid commands with a duty outside 0..100 %", "", {}),
            (f"timeouts_{ch}", U32, lambda n, i=i: n.driver.unit.channels[i].timeouts,
             f"{c}: entries into fail-safe by the command timeout", "", {}),
        ]  # fmt: skip
    return tuple(
        Variable(name, MEASUREMENT_BASE + 4 * slot, dtype, get, text, unit, **kw)
        for slot, (name, dtype, get, text, unit, kw) in enumerate(rows)
    )


VARIABLES = _table()
"""The full car's ECU's measurement objects (slot i at 0x0002_0000 + 4 i)."""


def events(db: BenchDatabase) -> list[EventChannel]:
    """Event channel 0: each publication of the state frames (nominally their DBC cycle)."""
    state_message = db.signal_message("CurrentFL")
    cycle_ns = round(db.cycle_time_s(state_message) * 1e9)
    return [EventChannel(EVENT_STATE_PUBLISHED, "damper states published", cycle_ns, "state")]


SLAVE = SlaveSpec(
    module="ECU",
    a2l_name="full_car_ecu",
    text="suspension-hil-bench full car four-channel damper ECU node",
    variables=VARIABLES,
    events=events,
)
