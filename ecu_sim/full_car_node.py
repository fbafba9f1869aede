"""The ECU node for the full car: EcuNode (ecu_sim.node) with the four-channel unit
(ecu_sim.four_channel) in place of the one-channel driver. Tick, E2E check, command timeout,
fail-safe, lockstep and status are the quarter car's; what differs is the vehicle:

* the command is DAMPER_CMD4, four duties in one frame; a command that fails its E2E check is
  an invalid command on every channel;
* the state goes out as the frames of the DBC profile that carry the four channels
  (DAMPER_STATE4, or DAMPER_STATE_F and _R), every channel with its current, target current
  (where the profile has it), state and fault bits, all with the same echoes;
* the node is in FAILSAFE while any channel is.

Each channel has the same parameters (the node's options). XCP: the slave of
ecu_sim/full_car_xcp_map.py on the profile's XCP_ECU_REQUEST / _RESPONSE. Not there yet:
parameters per channel.
"""

from __future__ import annotations

from typing import Any

import can

from bench.contract import signals
from bench.contract.codec import FrameCodec
from bench.contract.frame_group import FrameGroup
from ecu_sim import full_car_xcp_map
from ecu_sim.driver import EcuParams
from ecu_sim.four_channel import FourChannelEcu
from ecu_sim.node import FAULT_SIGNALS, EcuNode

DUTY_SIGNALS = signals.FULL_CAR_DUTY_SIGNALS


class FourChannelDriver:
    """FourChannelEcu with the one-channel driver's face, as EcuNode drives it."""

    def __init__(self, params: EcuParams) -> None:
        self.unit = FourChannelEcu(params)

    @property
    def params(self) -> EcuParams:
        return self.unit.channels[0].params

    @property
    def in_failsafe(self) -> bool:
        return any(c.in_failsafe for c in self.unit.channels)

    def step_current_a(self, duties_pct: list[float] | None, valid: bool = True) -> list[float]:
        return self.unit.step_currents_a(duties_pct, valid)

    def reset_counters(self) -> None:
        for c in self.unit.channels:
            c.reset_counters()

    def set_param(self, name: str, value: float) -> None:
        self.unit.set_param(name, value)


class FullCarEcuNode(EcuNode):
    """FourChannelEcu behind the bus."""

    xcp_spec = full_car_xcp_map.SLAVE

    invalid_duty = [float("nan")] * 4
    duty_signal = "PwmDutyFL"

    def init_vehicle(self, params: EcuParams) -> None:
        db = self.db
        self.driver: Any = FourChannelDriver(params)
        self.cmd_codec = FrameCodec(db, signals.DAMPER_CMD4)
        self.state_group = FrameGroup(db, signals.FULL_CAR_STATE_SIGNALS, key="EchoSensorCounter")
        self.state_message = self.state_group.names[0]
        self.duties = [0.0, 0.0, 0.0, 0.0]
        """The four duties of the last DAMPER_CMD4 that passed its E2E check (%)."""

    def command_duty(self, values: dict[str, float]) -> Any:
        self.duties = [values[name] for name in DUTY_SIGNALS]
        return self.duties

    def state_frames(self) -> list[can.Message]:
        values: dict[str, float] = {
            "EchoCmdCounter": self.echo_cmd,
            "EchoSensorCounter": self.echo_sensor,
        }
        for corner, status in zip(signals.FULL_CAR_CORNERS, self.driver.unit.status(), strict=True):
            values[f"Current{corner}"] = status.current_a
            values[f"TargetCurrent{corner}"] = status.target_current_a
            values[f"DamperState{corner}"] = int(status.state)
            for bit, name in FAULT_SIGNALS.items():
                values[f"{name}{corner}"] = (status.fault_bits >> bit) & 1
        return self.state_group.encode(values)
