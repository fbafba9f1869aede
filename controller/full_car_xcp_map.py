"""The full car's controller node's XCP memory map (the slave itself: bench.runtime; the quarter
car's map: controller/xcp_map.py, whose rules this follows).

Calibration objects: the controller's runtime parameters at 0x0001_0000 + 4 x their DBC
ParamId (bench.runtime.xcp_node); a DOWNLOAD goes through NodeBase.change_param like a
BENCH_CTRL SET_PARAM and so reaches every corner's law (and the modal skyhook's dead band and
body high-pass), as `bench set` does.

Measurement objects, each in its own 4-byte slot from 0x0002_0000, in a fixed order (tests pin
the addresses; new ones are appended): the node's common figures, then per corner (FL, FR, RL,
RR) the estimates and request of its law and the duty it produced, then the heave, pitch and
roll velocities the modal skyhook acts on, then the fifteen inputs of the last sample as
received.

Event channel 0 is the control step, sampled after that step's DAMPER_CMD4 went out; nominal
cycle DAMPER_CMD4's (DBC).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from bench.contract import signals
from bench.contract.dbc import BenchDatabase
from bench.runtime.xcp_memory import MEASUREMENT_BASE, DataType, Variable
from bench.runtime.xcp_node import SlaveSpec
from bench.runtime.xcp_slave import EventChannel
from controller.full_car import FULL_CAR_STRATEGIES
from controller.strategies import STRATEGY_NAMES
from controller.xcp_map import EVENT_CONTROL_STEP

if TYPE_CHECKING:
    from controller.full_car_node import FullCarControllerNode

F32, U8, U32 = DataType.FLOAT32, DataType.UINT8, DataType.UINT32
STRATEGY_STATES = dict(enumerate(FULL_CAR_STRATEGIES))
CORNERS = signals.FULL_CAR_CORNERS
SENSOR_UNITS = {"BodyAccel": ("m/s^2", 65.536), "WheelAccel": ("m/s^2", 327.68),
                "SpringTravel": ("m", 0.32768), "WheelLoad": ("N", 32767.5)}  # fmt: skip
"""Per sensor kind: unit and the magnitude of its DBC range (the quarter car's scales)."""


def _table() -> tuple[Variable[FullCarControllerNode], ...]:
    rows: list[tuple[str, DataType, Any, str, str, dict[str, Any]]] = [
        ("step_count", U32, lambda n: n.step_count,
         "control steps since start (one per complete sample)", "", {}),
        ("sensor_counter", U8, lambda n: n.last_counter,
         "alive counter of the sample the last step answered (DAMPER_CMD4.EchoSensorCounter)",
         "", {"maximum": 15.0}),
        ("strategy", U8, lambda n: FULL_CAR_STRATEGIES.index(n.strategies[0]),
         "strategy of the front-left corner (all four after a SET_STRATEGY; DAMPER_CMD4.Strategy)",
         "", {"states": STRATEGY_STATES}),
        ("degraded", U8, lambda n: int(n.degraded),
         "a sensor frame missed its deadline: safe commands (0 %, hard) on all four", "",
         {"states": {0: "RUN", 1: "DEGRADED"}}),
        ("hop_us", F32, lambda n: n.last_hop_ns / 1e3,
         "last step: last sensor frame in -> DAMPER_CMD4 out", "us",
         {"minimum": 0.0, "maximum": 1e6}),
    ]  # fmt: skip
    for i, c in enumerate(CORNERS):
        rows += [
            (f"body_velocity_{c.lower()}_mps", F32, lambda n, i=i: n.car.cores[i].body_velocity_mps,
             f"{c}: body velocity estimate over the corner (positive upward)", "m/s",
             {"minimum": -10.0, "maximum": 10.0}),
            (f"relative_velocity_{c.lower()}_mps", F32,
             lambda n, i=i: n.car.cores[i].relative_velocity_mps,
             f"{c}: relative velocity estimate (> 0 rebound)", "m/s",
             {"minimum": -10.0, "maximum": 10.0}),
            (f"wheel_velocity_{c.lower()}_mps", F32,
             lambda n, i=i: n.car.cores[i].wheel_velocity_mps,
             f"{c}: wheel velocity estimate", "m/s", {"minimum": -10.0, "maximum": 10.0}),
            (f"wheel_load_lead_{c.lower()}_n", F32, lambda n, i=i: n.car.cores[i].load_lead_n,
             f"{c}: lead-compensated wheel load F + tau dF/dt (MiniMax)", "N",
             {"minimum": -100_000.0, "maximum": 100_000.0}),
            (f"wheel_load_request_{c.lower()}", F32, lambda n, i=i: n.car.cores[i].request,
             f"{c}: wheel-load request the law used: +1 raise, -1 lower, 0 none", "",
             {"minimum": -1.0, "maximum": 1.0}),
            (f"external_request_{c.lower()}", F32, lambda n, i=i: n.requests[i],
             f"{c}: request from WHEEL_LOAD_REQUEST4 (0 when none or lapsed)", "",
             {"minimum": -1.0, "maximum": 1.0}),
            (f"duty_{c.lower()}_pct", F32, lambda n, i=i: n.duties[i],
             f"{c}: PWM duty of the last step before DBC quantization (0 % hard, 100 % soft)",
             "%", {"minimum": 0.0, "maximum": 100.0}),
            (f"active_law_{c.lower()}", U8, lambda n, i=i: n.car.cores[i].active_law_id,
             f"{c}: law that produced the last duty (the corner's core)", "",
             {"states": dict(enumerate(STRATEGY_NAMES))}),
        ]  # fmt: skip
    for j, mode in enumerate(("heave", "pitch", "roll")):
        unit = "m/s" if mode == "heave" else "rad/s"
        rows.append(
            (f"modal_{mode}_velocity", F32, lambda n, j=j: n.car.modal_velocity[j],
             f"{mode} velocity estimate at the CG from the three body accelerometers "
             "(estimated whatever the law; skyhook_modal acts on it)", unit,
             {"minimum": -10.0, "maximum": 10.0})
        )  # fmt: skip
    for k, name in enumerate(signals.FULL_CAR_SENSOR_SIGNALS):
        kind = name[:-2]
        unit, span = SENSOR_UNITS[kind]
        low = 0.0 if kind == "WheelLoad" else -span
        rows.append(
            (_snake(name), F32, lambda n, k=k: n.sample[k] if len(n.sample) > k else 0.0,
             f"{name} of the last sample as received (0 before the first)", unit,
             {"minimum": low, "maximum": span})
        )  # fmt: skip
    return tuple(
        Variable(name, MEASUREMENT_BASE + 4 * slot, dtype, get, text, unit, **kw)
        for slot, (name, dtype, get, text, unit, kw) in enumerate(rows)
    )


def _snake(signal_name: str) -> str:
    """BodyAccelFL -> body_accel_fl."""
    out = "".join(f"_{ch.lower()}" if ch.isupper() else ch for ch in signal_name[:-2])
    return f"{out.lstrip('_')}_{signal_name[-2:].lower()}"


VARIABLES = _table()
"""The full car's controller's measurement objects (slot i at 0x0002_0000 + 4 i)."""


def events(db: BenchDatabase) -> list[EventChannel]:
    """Event channel 0: the control step, nominally every DAMPER_CMD4 cycle."""
    cycle_ns = round(db.cycle_time_s(signals.DAMPER_CMD4) * 1e9)
    return [EventChannel(EVENT_CONTROL_STEP, "control step", cycle_ns, short_name="ctrl")]


SLAVE = SlaveSpec(
    module="CTRL",
    a2l_name="full_car_ctrl",
    text="suspension-hil-bench full car controller node",
    variables=VARIABLES,
    events=events,
)
