"""A DBC with CAN FD frames on a bus that carries classic CAN only: refused in one line."""

from __future__ import annotations

import can
import pytest

from bench.contract.errors import BusError
from bench.runtime.bus import BusConfig, for_fd, require_fd


def test_a_classic_only_bus_is_refused() -> None:
    config = BusConfig("virtual", "fd-test")
    bus = can.Bus(interface="virtual", channel="fd-test")  # python-can: CAN_20 by default
    try:
        with pytest.raises(BusError, match=r"classic CAN only and full_car_fd\.dbc has CAN FD"):
            require_fd(bus, config, "full_car_fd.dbc")
    finally:
        bus.shutdown()


def test_an_fd_bus_passes() -> None:
    config = BusConfig("virtual", "fd-test")
    bus = can.Bus(interface="virtual", channel="fd-test", protocol=can.CanProtocol.CAN_FD)
    try:
        require_fd(bus, config, "full_car_fd.dbc")
    finally:
        bus.shutdown()


def test_socketcan_is_opened_for_fd_frames_only_when_the_dbc_has_them() -> None:
    config = BusConfig("socketcan", "vcan0")
    assert for_fd(config, True).kwargs == {"fd": True}
    assert for_fd(config, False) is config
    assert for_fd(BusConfig("socketcan", "vcan0", {"fd": False}), True).kwargs == {"fd": False}
    assert for_fd(BusConfig("udp_multicast", "239.192.77.1"), True).kwargs == {}
