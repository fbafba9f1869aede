"""Message and signal names of dbc/suspension.dbc, and the plain value types that cross between
the pure cores. Every name the code uses for the DBC lives here; tests check that they exist.

Sign conventions (shared/notes/domain.md): z positive upward; relative velocity
v_rel = dz_B/dt - dz_W/dt, > 0 rebound, < 0 compression; spring travel z_B - z_W from static
equilibrium (> 0 rebound); wheel load is the tire contact force, static load included, >= 0.
"""

from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple

# Messages
BENCH_CTRL = "BENCH_CTRL"
BENCH_FAULT = "BENCH_FAULT"
DAMPER_CMD = "DAMPER_CMD"
DAMPER_STATE = "DAMPER_STATE"
WHEEL_LOAD_REQUEST = "WHEEL_LOAD_REQUEST"
SENS_ACCEL = "SENS_ACCEL"
SENS_LOAD_TRAVEL = "SENS_LOAD_TRAVEL"
PLANT_STATUS = "PLANT_STATUS"
ECU_STATUS = "ECU_STATUS"
CTRL_STATUS = "CTRL_STATUS"
BENCH_STATUS = "BENCH_STATUS"
PLANT_TRUTH = "PLANT_TRUTH"
XCP_CTRL_REQUEST = "XCP_CTRL_REQUEST"
XCP_CTRL_RESPONSE = "XCP_CTRL_RESPONSE"
XCP_ECU_REQUEST = "XCP_ECU_REQUEST"
XCP_ECU_RESPONSE = "XCP_ECU_RESPONSE"
OPTIONAL_CYCLIC = (WHEEL_LOAD_REQUEST, PLANT_TRUTH)
"""Cyclic messages sent only on demand (GenMsgSendType IfActive): not in the default bus load."""

XCP_MESSAGES_OF_NODE = {
    "CTRL": (XCP_CTRL_REQUEST, XCP_CTRL_RESPONSE),
    "ECU": (XCP_ECU_REQUEST, XCP_ECU_RESPONSE),
}
"""The XCP-on-CAN slaves: node -> (request message, response message). The master sends on
the request id (pyxcp's can_id_master), the slave answers and sends DAQ on the response id
(can_id_slave); both ids come from the DBC. Sent on demand (GenMsgSendType IfActive), without
E2E protection (XCP has none of its own)."""
XCP_MESSAGES = frozenset(name for pair in XCP_MESSAGES_OF_NODE.values() for name in pair)

STATUS_MESSAGE_OF_NODE = {
    "PLANT": PLANT_STATUS,
    "ECU": ECU_STATUS,
    "CTRL": CTRL_STATUS,
    "BENCH": BENCH_STATUS,
}

RECEIVED_CYCLIC = {
    "PLANT": (DAMPER_STATE,),
    "ECU": (DAMPER_CMD,),
    "CTRL": (SENS_ACCEL, SENS_LOAD_TRAVEL, WHEEL_LOAD_REQUEST),
}
"""The cyclic messages each node reads, each with an E2E receive check (status page 5)."""

_NODE_STATUS = ("Crc", "Counter", "Page", "NodeState", "Flags", "StepCount", "Overruns")
_E2E_PAGES = (
    "E2EFrameId",
    "E2EState",
    "E2ECrcErrors",
    "E2EWrongSequence",
    "E2ERepeated",
    "E2ETimeouts",
    "FaultAckCounter",
    "FaultAckKind",
    "FaultAckFrameId",
    "FaultActiveFrames",
    "RxUnknown",
)

# Signals (message -> signal names the code reads or writes)
REQUIRED_SIGNALS: dict[str, tuple[str, ...]] = {
    BENCH_CTRL: ("Crc", "Counter", "Command", "Strategy", "ParamId", "ParamValue"),
    BENCH_FAULT: ("Crc", "Counter", "FaultKind", "FaultFrameId", "FaultSignal", "FaultAmount"),
    DAMPER_CMD: ("Crc", "Counter", "EchoSensorCounter", "PwmDuty", "Strategy"),
    DAMPER_STATE: (
        "Crc",
        "Counter",
        "EchoCmdCounter",
        "Current",
        "DamperState",
        "EchoSensorCounter",
        "FaultCmdTimeout",
        "FaultCmdInvalid",
        "FaultDutyRange",
        "FaultCurrentDeviation",
        "TargetCurrent",
    ),
    WHEEL_LOAD_REQUEST: ("Crc", "Counter", "Request"),
    SENS_ACCEL: ("Crc", "Counter", "BodyAccel", "WheelAccel"),
    SENS_LOAD_TRAVEL: ("Crc", "Counter", "WheelLoad", "SpringTravel"),
    PLANT_STATUS: (*_NODE_STATUS, *_E2E_PAGES),
    ECU_STATUS: (*_NODE_STATUS, *_E2E_PAGES),
    CTRL_STATUS: (*_NODE_STATUS, "Strategy", *_E2E_PAGES),
    BENCH_STATUS: ("Crc", "Counter", "Page", "NodeState", "StepCount", "Overruns"),
    PLANT_TRUTH: ("Crc", "Counter", "LiftedOff", "BodyAccel", "WheelLoad", "SpringTravel"),
    XCP_CTRL_REQUEST: (),
    XCP_CTRL_RESPONSE: (),
    XCP_ECU_REQUEST: (),
    XCP_ECU_RESPONSE: (),
}


# The full car (dbc/full_car_fd.dbc, dbc/full_car_classic.dbc; BenchVehicle "full"). The two
# profiles pack the loop's signals into different frames, so the code names the signals, unique
# across a full-car DBC's cyclic messages, and finds their message in the DBC
# (BenchDatabase.signal_message); only the messages both profiles share are named.
FULL_CAR_CORNERS = ("FL", "FR", "RL", "RR")
FULL_CAR_BODY_SENSOR_CORNERS = ("FL", "FR", "RL")
"""The corners the three body accelerometers sit over."""
DAMPER_CMD4 = "DAMPER_CMD4"
FULL_CAR_DUTY_SIGNALS = tuple(f"PwmDuty{c}" for c in FULL_CAR_CORNERS)
"""DAMPER_CMD4's four duties (%), FL FR RL RR."""
FULL_CAR_REQUIRED_MESSAGES: dict[str, tuple[str, ...]] = {
    BENCH_CTRL: REQUIRED_SIGNALS[BENCH_CTRL],
    BENCH_FAULT: REQUIRED_SIGNALS[BENCH_FAULT],
    DAMPER_CMD4: (
        "Crc",
        "Counter",
        "EchoSensorCounter",
        "Strategy",
        *FULL_CAR_DUTY_SIGNALS,
    ),
    PLANT_STATUS: REQUIRED_SIGNALS[PLANT_STATUS],
    ECU_STATUS: REQUIRED_SIGNALS[ECU_STATUS],
    CTRL_STATUS: REQUIRED_SIGNALS[CTRL_STATUS],
    BENCH_STATUS: REQUIRED_SIGNALS[BENCH_STATUS],
}
FULL_CAR_SENSOR_SIGNALS: tuple[str, ...] = (
    *(f"BodyAccel{c}" for c in FULL_CAR_BODY_SENSOR_CORNERS),
    *(f"WheelAccel{c}" for c in FULL_CAR_CORNERS),
    *(f"SpringTravel{c}" for c in FULL_CAR_CORNERS),
    *(f"WheelLoad{c}" for c in FULL_CAR_CORNERS),
)
"""The fifteen sensors, in the order of rt_plant.full_car_sensors.FULL_CAR_SENSOR_CHANNELS."""
FULL_CAR_SENSOR_FRAMES: tuple[str, ...] = (
    "SENS_CAR",
    "SENS_BODY",
    *(f"SENS_{c}" for c in FULL_CAR_CORNERS),
)
"""The frames carrying those sensors in the two built-in profiles: the FD profile's SENS_CAR,
the classic one's SENS_BODY and SENS_FL .. SENS_RR (the SILs' faults name them; the nodes find
a profile's frames from its signals)."""
FULL_CAR_CHANNEL_SIGNALS: tuple[str, ...] = (
    "Current",
    "DamperState",
    "FaultCmdTimeout",
    "FaultCmdInvalid",
    "FaultDutyRange",
    "FaultCurrentDeviation",
)
"""Each damper channel's state signals, <name><corner> in the DBC."""
FULL_CAR_SIGNALS: tuple[str, ...] = (
    *FULL_CAR_SENSOR_SIGNALS,
    *FULL_CAR_DUTY_SIGNALS,
    *(f"{s}{c}" for c in FULL_CAR_CORNERS for s in FULL_CAR_CHANNEL_SIGNALS),
)
"""Every signal of the full car's loop, each in exactly one cyclic message of a full-car DBC."""
FULL_CAR_STATE_SIGNALS: tuple[str, ...] = tuple(
    f"{s}{c}" for c in FULL_CAR_CORNERS for s in FULL_CAR_CHANNEL_SIGNALS
)
"""The four damper channels' state signals, channel by channel."""
FULL_CAR_RECEIVED_SIGNALS: dict[str, tuple[str, ...]] = {
    "PLANT": FULL_CAR_STATE_SIGNALS,
    "ECU": FULL_CAR_DUTY_SIGNALS,
    "CTRL": FULL_CAR_SENSOR_SIGNALS,
}
"""The full car's RECEIVED_CYCLIC, by signal: each node reads (with an E2E receive check) the
frames of its profile that carry these."""
FULL_CAR_TRUTH_SIGNALS: tuple[str, ...] = tuple(
    f"{s}{c}"
    for c in FULL_CAR_CORNERS
    for s in ("LiftedOff", "BodyAccel", "WheelLoad", "SpringTravel")
)
"""What `--publish-truth` sends per corner of the full car (the PLANT_TRUTH frames): the plant's
true lift-off, body acceleration over the corner, wheel load and spring travel at a sample."""
WHEEL_LOAD_REQUEST4 = "WHEEL_LOAD_REQUEST4"
FULL_CAR_OPTIONAL_RECEIVED: dict[str, tuple[str, ...]] = {"CTRL": (WHEEL_LOAD_REQUEST4,)}
"""On-demand frames a full-car node reads with an E2E receive check where its DBC has them
(the controller: the external wheel-load request per corner)."""


class DamperState(IntEnum):
    """DAMPER_STATE.DamperState."""

    HARD = 0
    SOFT = 1
    TRANSITION = 2
    FAILSAFE = 3


class EcuFault(IntEnum):
    """Bit positions of the ECU fault bits (DAMPER_STATE.Fault*)."""

    CMD_TIMEOUT = 0
    CMD_INVALID = 1
    DUTY_RANGE = 2
    CURRENT_DEVIATION = 3


class NodeState(IntEnum):
    """*_STATUS.NodeState."""

    INIT = 0
    RUN = 1
    DEGRADED = 2
    FAILSAFE = 3
    STOPPING = 4
    WAIT_LOCKSTEP = 5


class SensorSample(NamedTuple):
    """One sample of the four sensors, in SI units, as the controller sees it."""

    body_accel_mps2: float
    wheel_accel_mps2: float
    wheel_load_n: float
    spring_travel_m: float


class IdealState(NamedTuple):
    """True plant states for the labelled ideal-state reference mode (SIL only)."""

    body_velocity_mps: float
    wheel_velocity_mps: float
    relative_velocity_mps: float
    body_accel_mps2: float
    wheel_load_n: float


class DamperStatus(NamedTuple):
    """Output of the ECU driver for one tick."""

    current_a: float
    target_current_a: float
    state: DamperState
    fault_bits: int
