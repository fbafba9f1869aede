"""One way to open a CAN bus for every node and command (python-can's own options).

Choice, in order:
1. --interface/--channel (and python-can's --bitrate, --bus-kwargs ...) given on the command line;
2. python-can's own configuration: $CAN_INTERFACE / $CAN_CHANNEL / $CAN_CONFIG, can.rc, ~/.canrc;
3. the embedded default: socketcan on vcan0 when the kernel has SocketCAN and vcan0 exists,
   otherwise python-can's udp_multicast between the processes of this host, with a one-line
   notice. The multicast default uses hop limit 0, so its datagrams never leave this host.
Tests pass explicit options (and python-can's config is then ignored).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import socket
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can
import can.cli

from bench.contract.errors import BusError

DEFAULT_SOCKETCAN_CHANNEL = "vcan0"
DEFAULT_MULTICAST_GROUP = "239.192.77.1"
"""An organization-local IPv4 group; with hop limit 0 the kernel delivers it on this host only."""
DEFAULT_MULTICAST_PORT = 43113
VIRTUAL_INTERFACES = frozenset({"virtual", "udp_multicast"})
"""Interfaces that can never reach a real vehicle bus."""


@dataclass(frozen=True)
class BusConfig:
    """What can.Bus() gets, and where the choice came from (for notices and --help)."""

    interface: str
    channel: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    source: str = "command line"
    fell_back: bool = False
    """True when nothing named a bus and this host has no vcan0: the embedded default fell
    back to udp_multicast between the processes of this host."""

    @property
    def is_virtual(self) -> bool:
        """True for buses that cannot be a real vehicle bus (virtual, udp_multicast, vcan*)."""
        if self.interface in VIRTUAL_INTERFACES:
            return True
        return self.interface == "socketcan" and self.channel.startswith("vcan")

    def describe(self) -> str:
        """One line for logs and notices."""
        return f"{self.name()} ({self.source})"

    def name(self) -> str:
        """Interface, channel and options, without where they came from (short lines)."""
        extra = "".join(f" {k}={v}" for k, v in sorted(self.kwargs.items()))
        return f"{self.interface} {self.channel}{extra}"

    def to_argv(self) -> list[str]:
        """Command-line options that make a child process open the same bus."""
        argv = ["--interface", self.interface, "--channel", self.channel]
        if self.kwargs:
            argv += ["--bus-kwargs", *(f"{k}={v}" for k, v in sorted(self.kwargs.items()))]
        return argv

    def to_json(self) -> str:
        return json.dumps(
            {"interface": self.interface, "channel": self.channel, "kwargs": self.kwargs}
        )


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """python-can's own bus flags: -i/--interface, -c/--channel, -b/--bitrate, --bus-kwargs ..."""
    can.cli.add_bus_arguments(parser, group_title="CAN bus (python-can options)")


def socketcan_available(channel: str = DEFAULT_SOCKETCAN_CHANNEL) -> bool:
    """True when the kernel has AF_CAN and the network device `channel` exists."""
    if not hasattr(socket, "AF_CAN"):
        return False
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except OSError:
        return False
    return Path("/sys/class/net", channel).exists()


def default_bus_config() -> BusConfig:
    """The embedded default: vcan0 where SocketCAN works, else udp_multicast on this host."""
    if socketcan_available():
        return BusConfig("socketcan", DEFAULT_SOCKETCAN_CHANNEL, source="default: vcan0")
    return BusConfig(
        "udp_multicast",
        DEFAULT_MULTICAST_GROUP,
        {"port": DEFAULT_MULTICAST_PORT, "hop_limit": 0},
        source="default: no vcan0",
        fell_back=True,
    )


def _python_can_config() -> dict[str, Any]:
    """python-can's configuration from environment and files, or {} when it names no interface."""
    if not (
        os.environ.get("CAN_INTERFACE")
        or os.environ.get("CAN_CONFIG")
        or any(Path(p).expanduser().exists() for p in can.util.CONFIG_FILES if p)
    ):
        return {}
    try:
        config = can.util.load_config()
    except Exception as exc:  # python-can raises CanInterfaceNotImplementedError and others
        raise BusError(f"python-can configuration is invalid: {exc}") from None
    return dict(config) if config.get("interface") else {}


def bus_config_from_args(args: argparse.Namespace) -> BusConfig:
    """Resolve the bus from parsed python-can flags, python-can config, then the default."""
    interface = getattr(args, "interface", None)
    channel = getattr(args, "channel", None)
    kwargs: dict[str, Any] = dict(getattr(args, "bus_kwargs", None) or {})
    for key in ("bitrate", "fd", "data_bitrate", "timing"):
        value = getattr(args, key, None)
        if value not in (None, False):
            kwargs[key] = value
    if interface:
        if channel is None and interface == "udp_multicast":
            channel = DEFAULT_MULTICAST_GROUP
            kwargs.setdefault("hop_limit", 0)
        if channel is None and interface == "socketcan":
            channel = DEFAULT_SOCKETCAN_CHANNEL
        if channel is None:
            raise BusError(f"interface {interface} needs --channel")
        return BusConfig(interface, str(channel), kwargs, "command line")
    config = _python_can_config()
    if config:
        conf_kwargs = {k: v for k, v in config.items() if k not in ("interface", "channel")}
        return BusConfig(
            str(config["interface"]),
            str(config.get("channel", "")),
            {**conf_kwargs, **kwargs},
            "python-can configuration",
        )
    default = default_bus_config()
    return BusConfig(
        default.interface,
        default.channel if channel is None else str(channel),
        {**default.kwargs, **kwargs},
        default.source,
        default.fell_back,
    )


RECEIVE_BUFFER_BYTES = 4 * 1024 * 1024
"""Receive buffer asked for udp_multicast and socketcan sockets: the kernel default (~200 kB,
a few hundred frames) overflows within a fraction of a second if a reader stalls at 2,000
frames/s (a recorder under load, or any process in a software-emulated VM)."""


SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33)


def _receive_socket(bus: can.BusABC) -> socket.socket | None:
    sock = getattr(getattr(bus, "_multicast", None), "_socket", None)  # udp_multicast
    if sock is None:
        sock = getattr(bus, "socket", None)  # socketcan
    return sock if isinstance(sock, socket.socket) else None


def limit_receive_buffer(bus: can.BusABC, nbytes: int) -> None:
    """Ask for a receive buffer of at most nbytes (udp_multicast, socketcan; best effort): a
    reader that wants fresh frames more than every frame (a dashboard) then loses frames
    while it is starved (the kernel drops what arrives at a full buffer), instead of falling
    seconds behind the bus."""
    sock = _receive_socket(bus)
    if sock is not None:
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, nbytes)


def _enlarge_receive_buffer(bus: can.BusABC) -> None:
    sock = _receive_socket(bus)
    if sock is None:
        return
    # Best effort: the default buffer still works at the bench's rates. SO_RCVBUFFORCE (root)
    # passes the net.core.rmem_max cap that limits SO_RCVBUF.
    try:
        sock.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, RECEIVE_BUFFER_BYTES)
    except OSError:
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)


IP_MULTICAST_ALL = getattr(socket, "IP_MULTICAST_ALL", 49)
IPV6_MULTICAST_ALL = getattr(socket, "IPV6_MULTICAST_ALL", 29)
"""Linux socket options (values of linux/in.h and linux/in6.h): with 0, a socket bound to the
wildcard address receives only the groups it joined itself."""


def _isolate_multicast_group(bus: can.BusABC) -> None:
    """Make a udp_multicast bus hear its own group only.

    python-can binds its socket to the wildcard address and the bus port, and Linux then
    delivers every multicast datagram for that port to it, whatever group it was sent to, as
    long as some socket of the host joined that group (IP_MULTICAST_ALL is 1 by default): two
    benches on 239.192.77.1 and 239.192.77.2 with the same port heard each other. With the
    option at 0 the channel (group) separates benches; the port does as well."""
    multicast = getattr(bus, "_multicast", None)
    sock = getattr(multicast, "_socket", None)
    if not isinstance(sock, socket.socket):
        return
    if sock.family == socket.AF_INET6:
        sock.setsockopt(socket.IPPROTO_IPV6, IPV6_MULTICAST_ALL, 0)
    else:
        sock.setsockopt(socket.IPPROTO_IP, IP_MULTICAST_ALL, 0)


class _HeldRecords(logging.Handler):
    """Keeps python-can's log records while a bus opens: its interfaces warn at import about
    optional libraries (uptime, filelock, serial); when the bus then fails to open, the one
    error line says why, and the warnings would only bury it."""

    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


def open_bus(config: BusConfig, **extra: Any) -> can.BusABC:
    """can.Bus for a BusConfig; BusError with a one-line reason when it cannot be opened.

    Anything an interface raises while opening (a missing vendor library, a NameError inside
    python-can's Kvaser binding, a bad keyword) becomes that one line; python-can's own
    warnings from the attempt are shown only when the bus did open."""
    can_log = logging.getLogger("can")
    held = _HeldRecords()
    was_propagating = can_log.propagate
    can_log.addHandler(held)
    can_log.propagate = False
    try:
        bus = can.Bus(
            interface=config.interface, channel=config.channel, **{**config.kwargs, **extra}
        )
        if config.interface in ("udp_multicast", "socketcan"):
            _enlarge_receive_buffer(bus)
        if config.interface == "udp_multicast":
            _isolate_multicast_group(bus)
    except Exception as exc:  # third-party interface code raises anything at all here
        text = str(exc).strip()
        reason = text.splitlines()[0] if text else type(exc).__name__
        if not isinstance(exc, can.CanError | OSError | ValueError | ImportError | TypeError):
            kind = type(exc).__name__
            reason = (
                f"{reason} ({kind} in python-can's interface: is its vendor library installed?)"
            )
        cause = exc.__cause__
        if cause is not None and str(cause):
            reason = f"{reason}: {cause}"
        raise BusError(f"cannot open CAN bus {config.describe()}: {reason}") from exc
    finally:
        can_log.removeHandler(held)
        can_log.propagate = was_propagating
    for record in held.records:
        can_log.handle(record)
    return bus


FD_MTU = 72
"""The MTU of a SocketCAN device that carries CAN FD frames (CANFD_MTU; classic: 16)."""


def for_fd(config: BusConfig, fd: bool) -> BusConfig:
    """The config a DBC with CAN FD frames (``fd``) needs: socketcan opened with fd=True
    (python-can then sets CAN_RAW_FD_FRAMES) unless the options say otherwise; udp_multicast
    carries FD by default; other interfaces as given (require_fd judges them)."""
    if not fd or config.interface != "socketcan" or "fd" in config.kwargs:
        return config
    return BusConfig(
        config.interface, config.channel, {**config.kwargs, "fd": True}, config.source,
        config.fell_back,
    )  # fmt: skip


def require_fd(bus: can.BusABC, config: BusConfig, dbc_name: str) -> None:
    """BusError in one line when an opened bus cannot carry the CAN FD frames of ``dbc_name``:
    a SocketCAN device with a classic MTU, or an interface that python-can opened for
    classic CAN only (its ``protocol`` CAN_20: the virtual interface, udp_multicast with
    fd=False, ...)."""
    if config.interface == "socketcan":
        try:
            mtu = int(Path("/sys/class/net", config.channel, "mtu").read_text())
        except (OSError, ValueError):
            mtu = None
        if mtu is not None and mtu < FD_MTU:
            raise BusError(
                f"{config.channel} carries classic CAN only (MTU {mtu}) and {dbc_name} has CAN "
                f"FD frames: ip link set {config.channel} mtu {FD_MTU} (scripts/setup_vcan.sh)"
            )
    if getattr(bus, "protocol", None) == can.CanProtocol.CAN_20:
        raise BusError(
            f"{config.describe()} carries classic CAN only and {dbc_name} has CAN FD frames; "
            "use an FD interface (udp_multicast, socketcan with MTU 72) or a classic-CAN DBC"
        )
