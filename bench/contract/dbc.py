"""The DBC contract: load dbc/suspension.dbc once with strict checks, refuse a file that lacks what
the code needs, and derive quantizers, cycle times and value tables from it.

A DBC names its vehicle in the database attribute BenchVehicle ("quarter" when absent, as in
dbc/suspension.dbc; "full" in dbc/full_car_fd.dbc and dbc/full_car_classic.dbc), and the
signals required are that vehicle's (bench.contract.signals). Messages with VFrameFormat
StandardCAN_FD / ExtendedCAN_FD are CAN FD frames, with a bit-rate switch unless CANFD_BRS is
"0"; their bus load counts the FD frame (bench.contract.frames.fd_frame_bits) with its data
phase at the DBC's BaudrateCANFD (2 Mbit/s when absent).

Nothing here hand-writes a bit layout; every scale, range and period comes from cantools.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import cantools
from cantools.database.can import Database, Message, Signal

from bench.contract import signals
from bench.contract.errors import DbcError
from bench.contract.frames import fd_frame_bits, frame_bits
from bench.contract.quantize import Quantizer

DBC_ENV_VAR = "BENCH_DBC"
DEFAULT_BAUDRATE_BPS = 500_000
DEFAULT_DBC_PATH = Path(__file__).resolve().parent / "suspension.dbc"
"""The DBC installed with the package: bench/contract/suspension.dbc, a link to dbc/suspension.dbc
in a checkout and a copy of it in a wheel (setuptools follows the link)."""
FULL_CAR_DBC_PATHS = {
    "fd": Path(__file__).resolve().parent / "full_car_fd.dbc",
    "classic": Path(__file__).resolve().parent / "full_car_classic.dbc",
}
"""The full car's two profiles, installed the same way (links to dbc/full_car_*.dbc)."""
VEHICLES = ("quarter", "full")
DEFAULT_DATA_BITRATE_BPS = 2_000_000
"""The CAN FD data-phase bitrate when the DBC has no BaudrateCANFD attribute."""


def default_dbc_path() -> Path:
    """The DBC the bench uses: $BENCH_DBC if set, else the one installed with the package."""
    return Path(os.environ.get(DBC_ENV_VAR, DEFAULT_DBC_PATH))


def _signal_range(signal: Signal) -> tuple[float, float]:
    """Physical range of a signal: the DBC [min|max] where given, else the raw range."""
    if signal.is_signed:
        raw_lo, raw_hi = -(2 ** (signal.length - 1)), 2 ** (signal.length - 1) - 1
    else:
        raw_lo, raw_hi = 0, 2**signal.length - 1
    scale, offset = float(signal.scale), float(signal.offset)
    lo = signal.minimum if signal.minimum is not None else raw_lo * scale + offset
    hi = signal.maximum if signal.maximum is not None else raw_hi * scale + offset
    # Never beyond what the raw field can carry.
    lo = max(float(lo), min(raw_lo * scale + offset, raw_hi * scale + offset))
    hi = min(float(hi), max(raw_lo * scale + offset, raw_hi * scale + offset))
    return lo, hi


@dataclass(frozen=True, slots=True)
class MessageLoad:
    """Rate and bus load of one cyclic message.

    bits_nominal / bits_worst: every bit of one frame (without / with worst-case stuffing),
    interframe space included; of those, data_bits_* go at the data bitrate (a CAN FD frame
    with bit-rate switch: ESI .. CRC delimiter; 0 for any other frame).
    """

    name: str
    frame_id: int
    dlc: int
    optional: bool
    """Sent only on demand (GenMsgSendType IfActive): not in the default profile's load."""
    cycle_time_s: float
    rate_hz: float
    bits_nominal: int
    bits_worst: int
    fd: bool = False
    brs: bool = False
    data_bits_nominal: int = 0
    data_bits_worst: int = 0

    def frame_time_s(
        self, bitrate_bps: float, data_bitrate_bps: float, stuffing: str = "worst"
    ) -> float:
        """Seconds one frame occupies the bus (its data phase at data_bitrate_bps)."""
        bits = self.bits_worst if stuffing == "worst" else self.bits_nominal
        data = self.data_bits_worst if stuffing == "worst" else self.data_bits_nominal
        return (bits - data) / bitrate_bps + data / data_bitrate_bps

    def load(self, bitrate_bps: float, data_bitrate_bps: float, stuffing: str = "worst") -> float:
        """Share of the bus (0..1) this message takes."""
        return self.rate_hz * self.frame_time_s(bitrate_bps, data_bitrate_bps, stuffing)


class BenchDatabase:
    """The loaded DBC with the look-ups the bench needs, all checked at load time."""

    def __init__(self, db: Database, path: Path) -> None:
        self.db = db
        self.path = path
        self.vehicle = self._vehicle()
        required = (
            signals.REQUIRED_SIGNALS
            if self.vehicle == "quarter"
            else signals.FULL_CAR_REQUIRED_MESSAGES
        )
        missing: list[str] = []
        for message_name, signal_names in required.items():
            try:
                message = db.get_message_by_name(message_name)
            except KeyError:
                missing.append(message_name)
                continue
            names = {s.name for s in message.signals}
            missing.extend(f"{message_name}.{s}" for s in signal_names if s not in names)
        self._signal_message: dict[str, str] = {}
        if self.vehicle == "full":
            wanted = set(signals.FULL_CAR_SIGNALS)
            for m in self.cyclic_messages():
                if self.is_optional(m.name):
                    continue  # PLANT_TRUTH*: the same names, for the recording
                for sig in m.signals:
                    if sig.name in wanted and sig.name in self._signal_message:
                        raise DbcError(
                            f"{path}: {sig.name} is in both {self._signal_message[sig.name]} "
                            f"and {m.name}"
                        )
                    self._signal_message[sig.name] = m.name
            missing.extend(s for s in signals.FULL_CAR_SIGNALS if s not in self._signal_message)
        if missing:
            raise DbcError(f"{path}: lacks {', '.join(missing)} that the bench needs")
        for m in db.messages:
            if m.length > 8 and not m.is_fd:
                raise DbcError(f"{path}: {m.name} has {m.length} bytes but is not a CAN FD frame")

    def _vehicle(self) -> str:
        attrs = self.db.dbc.attributes if self.db.dbc is not None else {}
        attr = attrs.get("BenchVehicle")
        vehicle = str(attr.value) if attr is not None else "quarter"
        if vehicle not in VEHICLES:
            raise DbcError(
                f"{self.path}: BenchVehicle {vehicle!r} is not one of {', '.join(VEHICLES)}"
            )
        return vehicle

    def require_vehicle(self, vehicle: str) -> BenchDatabase:
        """Itself when it describes ``vehicle``; DbcError in one line otherwise."""
        if self.vehicle != vehicle:
            raise DbcError(
                f"{self.path} describes the {self.vehicle} car, not the {vehicle} car "
                f"(quarter: dbc/suspension.dbc; full: dbc/full_car_fd.dbc or "
                f"dbc/full_car_classic.dbc)"
            )
        return self

    def signal_message(self, signal_name: str) -> str:
        """The cyclic message of the default profile that carries a full-car signal (each of
        signals.FULL_CAR_SIGNALS is in exactly one: BodyAccelFL, PwmDutyRR, ...)."""
        try:
            return self._signal_message[signal_name]
        except KeyError:
            raise DbcError(f"{self.path}: no cyclic message carries {signal_name}") from None

    def loop_messages(self) -> tuple[str, ...]:
        """The messages of the closed loop, whose cycle time makes a rate profile: the quarter
        car's LOOP_MESSAGES, or the frames of a full-car profile that carry its loop signals
        (SENS_CAR, DAMPER_CMD4, DAMPER_STATE4; the classic profile's seven)."""
        if self.vehicle == "quarter":
            return LOOP_MESSAGES
        return tuple(dict.fromkeys(self.signal_message(s) for s in signals.FULL_CAR_SIGNALS))

    def truth_messages(self) -> tuple[str, ...]:
        """The full car's PLANT_TRUTH frames (PLANT_TRUTH4, or PLANT_TRUTH_FL .. _RR): the
        frames with a corner's LiftedOff flag, which no sensor frame has."""
        return tuple(
            m.name
            for m in self.db.messages
            if any(s.name.startswith("LiftedOff") for s in m.signals)
        )

    def received_cyclic(self, node: str) -> tuple[str, ...]:
        """The cyclic messages ``node`` reads, each with an E2E receive check: the quarter
        car's signals.RECEIVED_CYCLIC, or the frames of a full-car profile that carry the
        node's signals.FULL_CAR_RECEIVED_SIGNALS."""
        if self.vehicle == "quarter":
            return signals.RECEIVED_CYCLIC.get(node, ())
        names: list[str] = []
        for signal_name in signals.FULL_CAR_RECEIVED_SIGNALS.get(node, ()):
            message = self.signal_message(signal_name)
            if message not in names:
                names.append(message)
        present = {m.name for m in self.db.messages}
        names.extend(n for n in signals.FULL_CAR_OPTIONAL_RECEIVED.get(node, ()) if n in present)
        return tuple(names)

    @property
    def is_fd(self) -> bool:
        """True when any message is a CAN FD frame: the bus must carry FD."""
        return any(m.is_fd for m in self.db.messages)

    @property
    def data_bitrate_bps(self) -> int:
        """The CAN FD data-phase bitrate: the BaudrateCANFD attribute, else 2 Mbit/s."""
        attrs = self.db.dbc.attributes if self.db.dbc is not None else {}
        attr = attrs.get("BaudrateCANFD")
        if attr is not None and isinstance(attr.value, int) and attr.value > 0:
            return attr.value
        return DEFAULT_DATA_BITRATE_BPS

    def is_brs(self, message: Message) -> bool:
        """A CAN FD message with bit-rate switch (CANFD_BRS "1", the default)."""
        if not message.is_fd:
            return False
        attrs = message.dbc.attributes if message.dbc is not None else {}
        attr = attrs.get("CANFD_BRS")
        if attr is None:
            return True
        choices = list(attr.definition.choices or [])
        value = attr.value
        name = choices[value] if isinstance(value, int) and value < len(choices) else value
        return str(name) != "0"

    def message(self, name: str) -> Message:
        """A message by name; DbcError naming it when the DBC has none."""
        try:
            return self.db.get_message_by_name(name)
        except KeyError:
            raise DbcError(f"{self.path}: no message {name!r}") from None

    def signal(self, message_name: str, signal_name: str) -> Signal:
        """A signal of a message; DbcError when absent."""
        try:
            return self.message(message_name).get_signal_by_name(signal_name)
        except KeyError:
            raise DbcError(f"{self.path}: no signal {message_name}.{signal_name}") from None

    def quantizer(self, message_name: str, signal_name: str) -> Quantizer:
        """The bus quantization of one signal."""
        signal = self.signal(message_name, signal_name)
        lo, hi = _signal_range(signal)
        return Quantizer(float(signal.scale), float(signal.offset), lo, hi)

    def raw_quantizer(self, message_name: str, signal_name: str) -> Quantizer:
        """The value a frame carries when the signal's raw field is written directly, as a
        fault injector's SUBSTITUTE does (bench.runtime.tx_faults): rounded to the scale and
        saturated to what the raw field holds, not to the DBC's [min|max]."""
        signal = self.signal(message_name, signal_name)
        bits = signal.length
        lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signal.is_signed else (
            0, (1 << bits) - 1)  # fmt: skip
        scale, offset = float(signal.scale), float(signal.offset)
        ends = sorted((lo * scale + offset, hi * scale + offset))
        return Quantizer(scale, offset, ends[0], ends[1])

    def cycle_time_s(self, message_name: str) -> float:
        """GenMsgCycleTime of a cyclic message in seconds; DbcError when it has none."""
        cycle_ms = self.message(message_name).cycle_time
        if not cycle_ms:
            raise DbcError(f"{self.path}: message {message_name} has no GenMsgCycleTime")
        return cycle_ms / 1000.0

    def value_table(self, message_name: str, signal_name: str) -> dict[str, int]:
        """Name -> value of a signal's VAL_ table."""
        choices = self.signal(message_name, signal_name).choices
        if not choices:
            return {}
        return {str(name): int(value) for value, name in choices.items()}

    @cached_property
    def strategy_ids(self) -> dict[str, int]:
        """Strategy name -> id from BENCH_CTRL.Strategy."""
        return self.value_table(signals.BENCH_CTRL, "Strategy")

    @cached_property
    def param_ids(self) -> dict[str, int]:
        """Runtime parameter name -> id from BENCH_CTRL.ParamId."""
        return self.value_table(signals.BENCH_CTRL, "ParamId")

    @cached_property
    def baudrate_bps(self) -> int:
        """The nominal bit rate: the DBC's Baudrate attribute, else 500000."""
        attrs = self.db.dbc.attributes if self.db.dbc is not None else {}
        attr = attrs.get("Baudrate")
        if attr is not None and isinstance(attr.value, int) and attr.value > 0:
            return attr.value
        return DEFAULT_BAUDRATE_BPS

    def e2e_data_id(self, message_name: str) -> int:
        """The E2EDataId attribute of a message (its frame id when the attribute is absent)."""
        message = self.message(message_name)
        attrs = message.dbc.attributes if message.dbc is not None else {}
        attr = attrs.get("E2EDataId")
        return int(attr.value) if attr is not None else int(message.frame_id)

    def cyclic_messages(self) -> list[Message]:
        """Messages with a GenMsgCycleTime, in frame-id order."""
        return sorted((m for m in self.db.messages if m.cycle_time), key=lambda m: m.frame_id)

    def message_loads(self) -> list[MessageLoad]:
        """Rate and frame size of every cyclic message: classic frames by frame_bits, CAN FD
        frames by fd_frame_bits (their data phase apart when they switch bitrate)."""
        loads = []
        for m in self.cyclic_messages():
            cycle_s = (m.cycle_time or 0) / 1000.0
            ext = m.is_extended_frame
            fd_fields: dict[str, int | bool] = {}
            if m.is_fd:
                brs = self.is_brs(m)
                nominal = fd_frame_bits(m.length, extended=ext, stuffing="none")
                worst = fd_frame_bits(m.length, extended=ext, stuffing="worst")
                bits = (sum(nominal), sum(worst))
                fd_fields = {
                    "fd": True,
                    "brs": brs,
                    "data_bits_nominal": nominal[1] if brs else 0,
                    "data_bits_worst": worst[1] if brs else 0,
                }
            else:
                bits = (
                    frame_bits(m.length, extended=ext, stuffing="none"),
                    frame_bits(m.length, extended=ext, stuffing="worst"),
                )
            loads.append(
                MessageLoad(
                    name=m.name,
                    frame_id=m.frame_id,
                    dlc=m.length,
                    optional=self.is_optional(m.name),
                    cycle_time_s=cycle_s,
                    rate_hz=1.0 / cycle_s,
                    bits_nominal=bits[0],
                    bits_worst=bits[1],
                    **fd_fields,  # type: ignore[arg-type]
                )
            )
        return loads

    def is_optional(self, message_name: str) -> bool:
        """True for a cyclic message sent only on demand (GenMsgSendType IfActive)."""
        message = self.message(message_name)
        attrs = message.dbc.attributes if message.dbc is not None else {}
        attr = attrs.get("GenMsgSendType")
        if attr is None:
            return False
        choices = list(attr.definition.choices or [])
        value = attr.value
        name = choices[value] if isinstance(value, int) and value < len(choices) else value
        return name == "IfActive"

    def bus_load(
        self,
        bitrate_bps: float,
        *,
        stuffing: str = "worst",
        include_optional: bool = False,
        data_bitrate_bps: float | None = None,
    ) -> float:
        """Share of the bus (0..1) the cyclic messages take at their DBC cycle times: those of
        the default profile, plus the on-demand ones (IfActive) with include_optional. CAN FD
        frames with bit-rate switch send their data phase at data_bitrate_bps (default the
        DBC's BaudrateCANFD)."""
        data_bps = data_bitrate_bps if data_bitrate_bps is not None else self.data_bitrate_bps
        for rate in (bitrate_bps, data_bps):
            if not rate > 0 or math.isinf(rate):
                raise DbcError(f"bitrate must be a positive number of bit/s, not {rate}")
        return sum(
            ml.load(bitrate_bps, data_bps, stuffing)
            for ml in self.message_loads()
            if include_optional or not ml.optional
        )


LOOP_MESSAGES = (
    signals.SENS_ACCEL,
    signals.SENS_LOAD_TRAVEL,
    signals.DAMPER_CMD,
    signals.DAMPER_STATE,
)
"""The four messages of the closed loop, whose cycle time makes a rate profile."""


def write_loop_profile(source: Path, target: Path, cycle_ms: int) -> Path:
    """A copy of a DBC with GenMsgCycleTime cycle_ms for the loop messages (BenchDatabase.
    loop_messages, the quarter car's four or a full-car profile's): the 1 kHz profile (1 ms)
    of the benchmarks, or a slow profile for software-emulated machines. The nodes take every
    period from the DBC, so such a copy is all a profile needs."""
    db = load_database(source)
    text = source.read_text()
    for name in db.loop_messages():
        frame_id = db.message(name).frame_id
        text, n = re.subn(
            rf'(BA_ "GenMsgCycleTime" BO_ {frame_id} )\d+;', rf"\g<1>{cycle_ms};", text, count=1
        )
        if n != 1:
            raise DbcError(f"{source}: no GenMsgCycleTime for {name}")
    target.write_text(text)
    load_database(target)  # the copy must still be a valid DBC
    return target


def load_database(
    path: str | os.PathLike[str] | None = None, *, vehicle: str | None = None
) -> BenchDatabase:
    """Load and check the DBC (strict cantools load); DbcError with a one-line reason otherwise.

    With ``vehicle`` the DBC must describe that vehicle; without a path the full car's default
    is its CAN FD profile (FULL_CAR_DBC_PATHS["fd"]), the quarter car's default_dbc_path().
    """
    if path is not None:
        dbc_path = Path(path)
    else:
        dbc_path = FULL_CAR_DBC_PATHS["fd"] if vehicle == "full" else default_dbc_path()
    try:
        db = cantools.database.load_file(str(dbc_path), database_format="dbc", strict=True)
    except FileNotFoundError:
        raise DbcError(f"{dbc_path}: no such DBC file") from None
    except OSError as exc:
        raise DbcError(f"{dbc_path}: cannot read: {exc.strerror or exc}") from exc
    except Exception as exc:  # cantools raises many parser error types
        first_line = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise DbcError(f"{dbc_path}: not a valid DBC: {first_line}") from exc
    if not isinstance(db, Database):
        raise DbcError(f"{dbc_path}: not a CAN database")
    loaded = BenchDatabase(db, dbc_path)
    return loaded.require_vehicle(vehicle) if vehicle is not None else loaded
