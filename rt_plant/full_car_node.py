"""The plant node for the full car: PlantNode (rt_plant.node) with the 7-DOF car, its roads per
wheel and fifteen sensors in place of the quarter car. Loop, deadlines, fail-safe damping,
lockstep, turnaround and status are the quarter car's, unchanged; what differs is the vehicle:

* the sensors go out as the frames of the DBC profile that carry them (the FD profile's
  SENS_CAR, the classic one's SENS_BODY and SENS_FL .. SENS_RR), all with the sample counter;
* the damper state comes in as the profile's state frames (DAMPER_STATE4, or DAMPER_STATE_F
  and _R); each passes its E2E and plausibility check, and the four currents are applied when
  every frame of the state has arrived with the same EchoSensorCounter;
* fail-safe damping is 0 A on all four corners.

The road and the sensors are sampled as `bench sil --vehicle full` does (bench.sim.full_car_loop:
the half-step grid t = i h / 2, the same sensor bank, the DBC's quantization on the bus), so a
lockstep run equals the SIL run bit for bit. --trace writes the plant state (14 floats) and the
four currents of every step. The road.* runtime parameters apply to every wheel's road that is
not flat (WheelRoads.with_param; a road that does not take one, an ISO 8608 road's amplitude,
is acknowledged as a bad value). --publish-truth sends the true outputs of every corner at each
sample (body acceleration over the corner, wheel load, spring travel, lift-off) in the
profile's PLANT_TRUTH frames with the sample's counter. Not there yet for the full car: an FMU
plant.
"""

from __future__ import annotations

from typing import Any, cast

import can

from bench.contract import signals
from bench.contract.errors import ConfigError
from bench.contract.frame_group import FrameGroup
from bench.contract.plausibility import PlausibilityCheck
from bench.contract.schedule import steps_per_period
from rt_plant.fmu_plant import FmuPlant
from rt_plant.full_car import N_STATES, FullCarParams
from rt_plant.full_car_sensors import BODY_SENSOR_CORNERS, FullCarSensorBank
from rt_plant.full_car_zoh import FullCar
from rt_plant.node import PlantNode
from rt_plant.road_wheels import WheelRoads, make_wheel_roads
from rt_plant.sensors import sensor_profile

DEFAULT_WHEEL_ROAD = "sine:amp=0.01,freq=1.3"
"""The paper's 1 cm sine at 1.3 Hz, under all four wheels at once (bench sil --vehicle full)."""
TRACE_HEADER = (
    "step,time_s,"
    + ",".join(f"x{i}" for i in range(N_STATES))
    + ","
    + ",".join(f"current_{c.lower()}_a" for c in signals.FULL_CAR_CORNERS)
    + "\n"
)


def wheel_roads(spec: str | None) -> WheelRoads:
    """The four wheels' roads of --road (default DEFAULT_WHEEL_ROAD) for the default car."""
    return make_wheel_roads(spec or DEFAULT_WHEEL_ROAD, FullCarParams().wheelbase_m)


class FullCarPlantNode(PlantNode):
    """The full car + roads per wheel + its sensors behind the bus."""

    trace_header = TRACE_HEADER

    def init_vehicle(  # type: ignore[override]
        self,
        road: WheelRoads,
        sensors: str,
        seed: int,
        publish_truth: bool,
        plant: FmuPlant | None,
    ) -> WheelRoads:
        if plant is not None:
            raise ConfigError("--fmu is a quarter-car plant; it does not apply to the full car")
        db = self.db
        self.car = FullCar(FullCarParams(), self.step_s)
        sensor_period_s = db.cycle_time_s(db.signal_message("BodyAccelFL"))
        self.div = steps_per_period(sensor_period_s, self.step_s, "sensor period")
        self.car_sensors = FullCarSensorBank(sensor_profile(sensors), sensor_period_s, seed)
        self.sensor_frames = FrameGroup(db, signals.FULL_CAR_SENSOR_SIGNALS, key="Counter")
        self.state_frames = FrameGroup(db, signals.FULL_CAR_STATE_SIGNALS, key="EchoSensorCounter")
        self.state_frame_ids = self.state_frames.frame_ids
        self._plausibility = {
            c.frame_id: PlausibilityCheck(db, c.name) for c in self.state_frames.codecs
        }
        self.truth = None  # the quarter car's one frame; the full car's are truth_group
        self.truth_group: FrameGroup | None = None
        if publish_truth:
            names = db.truth_messages()
            if not names:
                raise ConfigError(f"--publish-truth: {db.path.name} has no PLANT_TRUTH frame")
            self.truth_group = FrameGroup(
                db, signals.FULL_CAR_TRUTH_SIGNALS, key="Counter", messages=names
            )
        return road

    @property
    def roads(self) -> WheelRoads:
        return cast(WheelRoads, self.road)

    def no_current(self) -> Any:
        return [0.0, 0.0, 0.0, 0.0]

    # -- receive --------------------------------------------------------------------------

    def _on_damper_state(self, msg: can.Message, now_ns: int) -> None:
        if not self.usable_state(msg, now_ns):
            return
        frame_id = msg.arbitration_id
        values = self.state_frames.codec(frame_id).decode(msg)
        if values is None:
            self.refuse_state(msg, implausible=False)
            return
        if not self._plausibility[frame_id].check(values, now_ns * 1e-9):
            self.refuse_state(msg, implausible=True)
            return
        state = self.state_frames.feed(frame_id, values)
        if state is None:
            return  # the other frames of this state have not arrived yet
        echo = int(state["EchoSensorCounter"])
        if not self.plausible_echo(echo):
            self.refuse_state(msg, implausible=True)
            return
        self.current_a = [state[f"Current{c}"] for c in signals.FULL_CAR_CORNERS]
        self.damper_state = int(state["DamperStateFL"])
        self.accept_state(echo, now_ns)

    def apply_param(self, name: str, value: float) -> None:
        roads = self.roads.with_param(name, value, at_s=self.step_count * self.step_s)
        self.road = cast(Any, roads)  # the base class types it as one road

    def get_param(self, name: str) -> float:
        return self.roads.param(name)

    # -- one step -------------------------------------------------------------------------

    def publish_sample(self, now_ns: int) -> None:
        """Sample the fifteen sensors at the present step and send the sensor frames."""
        half_s = self.step_s * 0.5
        z0, v0 = self.roads.sample((2 * self.step_count) * half_s)
        out = self.car.outputs(self.current_a, z0, v0)
        corner = out.corner_accel
        s0, s1, s2 = BODY_SENSOR_CORNERS
        measured = self.car_sensors.measure(
            [
                corner[s0],
                corner[s1],
                corner[s2],
                *out.wheel_accel,
                *out.spring_travel,
                *out.wheel_load,
            ]
        )
        counter = self.sample_counter
        self.sample_counter = (counter + 1) % 16
        self._published.append(counter)
        self._sent_ns[counter] = now_ns
        self._last_sample = (counter, measured)  # type: ignore[assignment]
        self._send_sample(counter, measured)
        if self.truth_group is not None:
            truth: dict[str, float] = {}
            for i, c in enumerate(signals.FULL_CAR_CORNERS):
                truth[f"LiftedOff{c}"] = int(out.lifted_off[i])
                truth[f"BodyAccel{c}"] = corner[i]
                truth[f"WheelLoad{c}"] = out.wheel_load[i]
                truth[f"SpringTravel{c}"] = out.spring_travel[i]
            for frame in self.truth_group.encode(truth, counter):
                self.send(frame)

    def _send_sample(self, counter: int, s: Any) -> None:
        values = dict(zip(signals.FULL_CAR_SENSOR_SIGNALS, s, strict=True))
        for frame in self.sensor_frames.encode(values, counter):
            self.send(frame)

    def advance(self) -> None:
        """One plant step with the latest currents (and a trace line)."""
        n = self.step_count
        half_s = self.step_s * 0.5
        road = self.roads
        z0, v0 = road.sample((2 * n) * half_s)
        zm, vm = road.sample((2 * n + 1) * half_s)
        current = self.current_a
        if self.trace is not None:
            self.trace.write(
                f"{n},{(2 * n) * half_s!r},"
                + ",".join(repr(x) for x in self.car.x)
                + ","
                + ",".join(repr(c) for c in current)
                + "\n"
            )
        self.car.step(current, zm, vm, z0, v0)
        self.step_count = n + 1

    def close(self) -> None:
        """Nothing to free: the full car is pure Python and numpy."""
