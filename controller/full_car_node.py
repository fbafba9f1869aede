"""The controller node for the full car: ControllerNode (controller.node) with the full car's
controller (controller.full_car: a law per corner, or the modal skyhook) in place of the quarter
car's core. Event loop, E2E checks, deadline and safe commands, lockstep, hop time and status
are the quarter car's; what differs is the vehicle:

* a sample is complete when every sensor frame of the DBC profile (the FD profile's SENS_CAR,
  the classic one's SENS_BODY and SENS_FL .. SENS_RR) has arrived with the same counter, each
  through its E2E and plausibility check;
* the command is DAMPER_CMD4, four duties, with the front-left law's strategy id; the safe
  command is 0 % (hard) on all four;
* the calibration (geometry, static loads) is the default car's, as `bench sil --vehicle full`
  has it, so a lockstep run equals the SIL run bit for bit.

Runtime parameters (`bench set`, the controller's PARAM_FIELDS) apply to every corner alike;
a strategy change sets one law on all four corners. WHEEL_LOAD_REQUEST4 sets each corner's
external MiniMax request (0 = none) and lapses, all four, after 10 of its cycle times without
a frame, as the quarter car's WHEEL_LOAD_REQUEST. --trace adds the request each corner's law
used. XCP: the slave of controller/full_car_xcp_map.py on the profile's XCP_CTRL_REQUEST /
_RESPONSE.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import can

from bench.contract import signals
from bench.contract.codec import FrameCodec
from bench.contract.dbc import BenchDatabase
from bench.contract.e2e import E2EState, SampleIndex
from bench.contract.errors import ConfigError
from bench.contract.frame_group import FrameGroup
from bench.contract.plausibility import PlausibilityCheck
from controller import full_car_xcp_map
from controller.core import ControllerParams
from controller.full_car import FULL_CAR_STRATEGIES, FullCarController, FullCarControllerParams
from controller.node import REQUEST_LAPSE_CYCLES, ControllerNode

DUTY_SIGNALS = signals.FULL_CAR_DUTY_SIGNALS
REQUEST_SIGNALS = tuple(f"Request{c}" for c in signals.FULL_CAR_CORNERS)
TRACE_HEADER = (
    "step,counter,rx_ns,"
    + ",".join(s.lower() for s in signals.FULL_CAR_SENSOR_SIGNALS)
    + ","
    + ",".join(f"duty_{c.lower()}_pct" for c in signals.FULL_CAR_CORNERS)
    + ","
    + ",".join(f"request_{c.lower()}" for c in signals.FULL_CAR_CORNERS)
    + "\n"
)


def corner_strategies(text: str, db: BenchDatabase) -> tuple[str, ...]:
    """--strategy of the full car: one law for all corners, or four (FL/FR/RL/RR), each of
    FULL_CAR_STRATEGIES and of the DBC's Strategy values; ConfigError in one line."""
    names = tuple(n.strip() for n in text.split("/"))
    if len(names) not in (1, 4):
        raise ConfigError(f"one strategy or four (FL/FR/RL/RR), got {text!r}")
    for name in names:
        if name not in FULL_CAR_STRATEGIES or name not in db.strategy_ids:
            raise ConfigError(
                f"unknown strategy {name!r}; choose from {', '.join(FULL_CAR_STRATEGIES)}"
            )
    return names if len(names) == 4 else names * 4


class FullCarControllerNode(ControllerNode):
    """FullCarController behind the bus; ``strategies`` one law or four (FL, FR, RL, RR)."""

    trace_header = TRACE_HEADER
    xcp_spec = full_car_xcp_map.SLAVE

    def __init__(
        self,
        db: BenchDatabase,
        bus: can.BusABC,
        strategies: tuple[str, ...] = ("skyhook",) * 4,
        lockstep: bool = False,
        trace: Any = None,
    ) -> None:
        self.strategies = strategies
        super().__init__(db, bus, None, lockstep=lockstep, trace=trace)

    def init_vehicle(self, params: ControllerParams | None) -> None:
        db = self.db
        period_s = db.cycle_time_s(db.signal_message("BodyAccelFL"))
        names = self.strategies
        self.car = FullCarController(
            FullCarControllerParams(
                base=replace(ControllerParams(strategy="skyhook"), sample_period_s=period_s),
                strategy=names[0],
                corner_strategies=names if len(set(names)) > 1 else None,
            )
        )
        self.strategy_id = db.strategy_ids[names[0]]
        self.sensor_frames = FrameGroup(db, signals.FULL_CAR_SENSOR_SIGNALS, key="Counter")
        self.cmd = FrameCodec(db, signals.DAMPER_CMD4)
        self._plausible = {
            codec.frame_id: (
                PlausibilityCheck(db, codec.name),
                SampleIndex(db.cycle_time_s(codec.name)),
            )
            for codec in self.sensor_frames.codecs
        }
        for frame_id in self.sensor_frames.frame_ids:
            self.handlers[frame_id] = self._on_sensor_frame
        self._sensor_checks = tuple(self.checkers[i] for i in self.sensor_frames.frame_ids)
        self._request_check = None
        self.requests = [0, 0, 0, 0]
        """The external wheel-load request of each corner (WHEEL_LOAD_REQUEST4; 0: none)."""
        if signals.WHEEL_LOAD_REQUEST4 in {m.name for m in db.db.messages}:
            self.request_codec = FrameCodec(db, signals.WHEEL_LOAD_REQUEST4)
            self.handlers[self.request_codec.frame_id] = self._on_request4
            self._request_check = self.checkers[self.request_codec.frame_id]
            self._request_lapse_ns = round(
                REQUEST_LAPSE_CYCLES * db.cycle_time_s(signals.WHEEL_LOAD_REQUEST4) * 1e9
            )
        self._last_sample = None
        self.duties = [0.0, 0.0, 0.0, 0.0]

    def _on_sensor_frame(self, msg: can.Message, now_ns: int) -> None:
        codec = self.sensor_frames.codec(msg.arbitration_id)
        values = self._sensor_values(codec, msg, now_ns)
        if values is None:
            return
        sample = self.sensor_frames.feed(codec.frame_id, values)
        if sample is not None:
            measured = [sample[name] for name in signals.FULL_CAR_SENSOR_SIGNALS]
            self.sample_complete(int(sample["Counter"]), measured, now_ns)

    def _on_request4(self, msg: can.Message, now_ns: int) -> None:
        """WHEEL_LOAD_REQUEST4: the four corners' requests, as the quarter car's one (a frame
        with a value outside -1/0/+1 is counted as bad and changes nothing)."""
        if self.check_e2e(msg, now_ns) is not E2EState.OK:
            return
        values = self.request_codec.decode(msg)
        requests = None if values is None else [int(values[n]) for n in REQUEST_SIGNALS]
        if requests is None or any(r not in (-1, 0, 1) for r in requests):
            self.count_bad()
            return
        self.requests = requests
        self.external_request = requests[0]
        self._request_deadline_ns = now_ns + self._request_lapse_ns

    def control(self, counter: int, sample: Any, rx_ns: int) -> dict[str, float]:
        if any(self.requests) and rx_ns > self._request_deadline_ns:
            self.requests = [0, 0, 0, 0]  # lapsed: no frame for 10 of its cycles
            self.external_request = 0
        duties = self.car.step(sample, None, self.requests)
        self.duties = duties
        self.duty_pct = duties[0]
        return {
            "EchoSensorCounter": counter,
            "Strategy": self.strategy_id,
            **dict(zip(DUTY_SIGNALS, duties, strict=True)),
        }

    def safe_command(self) -> dict[str, float]:
        return {
            "EchoSensorCounter": self.last_counter,
            "Strategy": self.strategy_id,
            **dict.fromkeys(DUTY_SIGNALS, 0.0),
        }

    def trace_line(self, counter: int, sample: Any, rx_ns: int) -> str:
        return (
            f"{self.step_count},{counter},{rx_ns},"
            + ",".join(repr(v) for v in sample)
            + ","
            + ",".join(repr(d) for d in self.duties)
            + ","
            + ",".join(repr(c.request) for c in self.car.cores)
            + "\n"
        )

    def apply_strategy(self, name: str) -> None:
        """BENCH_CTRL SET_STRATEGY: one law on all four corners (a four-law --strategy ends)."""
        self.car.set_strategy(name)
        self.strategies = (name,) * 4
        self.strategy_id = self.db.strategy_ids[name]

    def apply_param(self, name: str, value: float) -> None:
        self.car.set_param(name, value)

    def get_param(self, name: str) -> float:
        return self.car.get_param(name)
