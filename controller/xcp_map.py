"""The controller node's XCP memory map and event channel (the slave itself: bench.runtime).

Calibration objects: the controller's runtime parameters (bench.contract.params, owner CTRL) at
0x0001_0000 + 4 x their DBC ParamId, float32, with the table's range; a DOWNLOAD goes through
NodeBase.change_param like a BENCH_CTRL SET_PARAM.

Measurement objects (below): the estimators' and the law's state after the last control step,
its inputs as received, the command it produced. Each has its own 4-byte slot from
0x0002_0000; a new variable takes the next free slot and none ever moves (tests pin them), so
an A2L written for an older map still reads the right variables (its EPK tells it is older).

Event channel 0 is the control step: the controller samples it after it has sent that step's
DAMPER_CMD, so a DAQ list never delays a command; its nominal cycle is DAMPER_CMD's (DBC).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from bench.contract import signals
from bench.contract.dbc import BenchDatabase
from bench.runtime.xcp_memory import MEASUREMENT_BASE, DataType, Variable
from bench.runtime.xcp_node import SlaveSpec
from bench.runtime.xcp_slave import EventChannel
from controller.strategies import STRATEGY_NAMES

if TYPE_CHECKING:
    from controller.node import ControllerNode

EVENT_CONTROL_STEP = 0
F32, U8, U32 = DataType.FLOAT32, DataType.UINT8, DataType.UINT32
STRATEGY_STATES = dict(enumerate(STRATEGY_NAMES))


def _slot(i: int) -> int:
    return MEASUREMENT_BASE + 4 * i


def _v(
    i: int,
    name: str,
    dtype: DataType,
    get: Any,
    description: str,
    unit: str = "",
    **kw: Any,
) -> Variable[ControllerNode]:
    return Variable(name, _slot(i), dtype, get, description, unit, **kw)


VARIABLES: tuple[Variable[ControllerNode], ...] = (
    _v(0, "body_velocity_mps", F32, lambda n: n.core.body_velocity_mps,
       "body velocity estimate: body accelerometer through the integrator with the 2nd-order "
       "high-pass (positive upward)", "m/s", minimum=-10.0, maximum=10.0),
    _v(1, "relative_velocity_mps", F32, lambda n: n.core.relative_velocity_mps,
       "relative velocity estimate v_rel = dz_B/dt - dz_W/dt, filtered derivative of the "
       "spring travel (> 0 rebound)", "m/s", minimum=-10.0, maximum=10.0),
    _v(2, "wheel_velocity_mps", F32, lambda n: n.core.wheel_velocity_mps,
       "wheel velocity estimate: body velocity - relative velocity", "m/s",
       minimum=-10.0, maximum=10.0),
    _v(3, "wheel_load_lead_n", F32, lambda n: n.core.load_lead_n,
       "lead-compensated wheel load F + tau dF/dt (MiniMax)", "N",
       minimum=-100_000.0, maximum=100_000.0),
    _v(4, "wheel_load_request", F32, lambda n: n.core.request,
       "wheel-load request the law used: +1 raise, -1 lower, 0 none", minimum=-1.0, maximum=1.0),
    _v(5, "internal_request", F32, lambda n: n.core.internal_request,
       "MiniMax's own request (held inside its dead band)", minimum=-1.0, maximum=1.0),
    _v(6, "external_request", F32, lambda n: n.external_request,
       "request from WHEEL_LOAD_REQUEST (0 when none or lapsed)", minimum=-1.0, maximum=1.0),
    _v(7, "duty_pct", F32, lambda n: n.duty_pct,
       "PWM duty of the last step before DBC quantization (0 % hard, 100 % soft)", "%",
       minimum=0.0, maximum=100.0),
    _v(8, "body_accel_mps2", F32, lambda n: n.sample.body_accel_mps2,
       "body acceleration of the last sample (SENS_ACCEL.BodyAccel)", "m/s^2",
       minimum=-65.536, maximum=65.534),
    _v(9, "wheel_accel_mps2", F32, lambda n: n.sample.wheel_accel_mps2,
       "wheel acceleration of the last sample (SENS_ACCEL.WheelAccel)", "m/s^2",
       minimum=-327.68, maximum=327.67),
    _v(10, "wheel_load_n", F32, lambda n: n.sample.wheel_load_n,
       "wheel load of the last sample (SENS_LOAD_TRAVEL.WheelLoad)", "N",
       minimum=0.0, maximum=32767.5),
    _v(11, "spring_travel_m", F32, lambda n: n.sample.spring_travel_m,
       "spring travel z_B - z_W of the last sample (SENS_LOAD_TRAVEL.SpringTravel)", "m",
       minimum=-0.32768, maximum=0.32767),
    _v(12, "step_count", U32, lambda n: n.step_count,
       "control steps since start (one per sensor sample computed)"),
    _v(13, "sensor_counter", U8, lambda n: n.last_counter,
       "alive counter of the sample the last step answered (DAMPER_CMD.EchoSensorCounter)",
       maximum=15.0),
    _v(14, "strategy", U8, lambda n: n.core.strategy_id,
       "selected strategy (BENCH_CTRL.Strategy)", states=STRATEGY_STATES),
    _v(15, "active_law", U8, lambda n: n.core.active_law_id,
       "law that produced the last duty (switching: the one active now)", states=STRATEGY_STATES),
    _v(16, "degraded", U8, lambda n: int(n.degraded),
       "a sensor frame missed its deadline: safe commands (0 %, hard)",
       states={0: "RUN", 1: "DEGRADED"}),
    _v(17, "hop_us", F32, lambda n: n.last_hop_ns / 1e3,
       "last step: second sensor frame in -> DAMPER_CMD out", "us",
       minimum=0.0, maximum=1e6),
)  # fmt: skip
"""The controller's measurement objects (slot i at 0x0002_0000 + 4 i)."""


def events(db: BenchDatabase) -> list[EventChannel]:
    """Event channel 0: the control step, nominally every DAMPER_CMD cycle."""
    cycle_ns = round(db.cycle_time_s(signals.DAMPER_CMD) * 1e9)
    return [EventChannel(EVENT_CONTROL_STEP, "control step", cycle_ns, short_name="ctrl")]


SLAVE = SlaveSpec(
    module="CTRL",
    a2l_name="suspension_ctrl",
    text="suspension-hil-bench controller node",
    variables=VARIABLES,
    events=events,
)
