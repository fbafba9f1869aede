"""End-to-end protection of the cyclic frames: a 4-bit alive counter and a CRC-8 in byte 0.

CRC-8 SAE J1850 as in AUTOSAR E2E profile 1 (polynomial 0x1D, initial value 0xFF, final XOR
0xFF; check value 0x4B for b"123456789"), computed over the message's data id (DBC attribute
E2EDataId, low byte then high byte) followed by the payload bytes 1..DLC-1.

Receive side: one `E2EChecker` per received message, in the style of AUTOSAR profile 1. Every
frame is classified, in this order:

* CRC_ERROR: wrong length (DLC other than the DBC's), a remote or error frame, or a CRC byte
  that does not match (``length_errors`` and ``crc_errors`` count them apart);
* OK: the first frame (state INIT) or the first frame after a timeout, whatever its counter;
  else a counter delta (new - last, mod 16) of 1..max_delta (``lost`` adds delta - 1);
* REPEATED: delta 0 (no new data; the frame is not used);
* WRONG_SEQUENCE: delta > max_delta (a jump back or too far forward); the frame is not used
  and its counter becomes the new reference, so the next frame in sequence is OK again
  (resynchronization after one frame).

Deadline: `E2EChecker.poll` turns the state into TIMEOUT when no OK frame has arrived for
timeout_ns (a number of DBC cycle times chosen by the receiver); each entry into TIMEOUT is
counted once. The checker only reports; each node applies its own documented reaction.
"""

from __future__ import annotations

from enum import IntEnum

COUNTER_MODULO = 16
DEFAULT_MAX_DELTA = 3
"""Counter delta still accepted as OK: up to two frames lost in a row (6 ms at 2 ms)."""


def _table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_TABLE = _table()


def crc8_sae_j1850(data: bytes | bytearray, initial: int = 0xFF) -> int:
    """CRC-8 SAE J1850 of data (poly 0x1D, init 0xFF, xorout 0xFF)."""
    crc = initial
    table = _TABLE
    for byte in data:
        crc = table[crc ^ byte]
    return crc ^ 0xFF


def frame_crc(data_id: int, payload: bytes | bytearray) -> int:
    """The CRC byte of a frame: over the data id (2 bytes, little endian) and payload[1:]."""
    crc = 0xFF
    table = _TABLE
    crc = table[crc ^ (data_id & 0xFF)]
    crc = table[crc ^ ((data_id >> 8) & 0xFF)]
    for byte in payload[1:]:
        crc = table[crc ^ byte]
    return crc ^ 0xFF


def protect(data_id: int, payload: bytearray) -> bytearray:
    """Write the CRC into byte 0 of an encoded payload (in place) and return it."""
    payload[0] = frame_crc(data_id, payload)
    return payload


def crc_ok(data_id: int, payload: bytes | bytearray) -> bool:
    """True when byte 0 holds the CRC of the rest of the frame."""
    return len(payload) > 0 and payload[0] == frame_crc(data_id, payload)


def next_counter(counter: int) -> int:
    """The alive counter after `counter` (wraps 15 -> 0)."""
    return (counter + 1) % COUNTER_MODULO


def frame_counter(payload: bytes | bytearray) -> int:
    """The alive counter of a frame: the low nibble of byte 1 (DBC: Counter 8|4@1+)."""
    return payload[1] & 0x0F if len(payload) > 1 else 0


class E2EState(IntEnum):
    """State of one received message (*_STATUS page 5, E2EState)."""

    INIT = 0
    """No frame received yet."""
    OK = 1
    REPEATED = 2
    WRONG_SEQUENCE = 3
    CRC_ERROR = 4
    TIMEOUT = 5


class E2EChecker:
    """Receive-side E2E check and deadline of one message (see the module docstring).

    Counters (never reset, so a reader can take differences): ``ok``, ``repeated``,
    ``wrong_sequence``, ``crc_errors``, ``length_errors``, ``lost`` (frames missing inside an
    accepted counter gap), ``timeouts`` (entries into TIMEOUT).
    """

    __slots__ = (
        "_before_ok",
        "_in_timeout",
        "_last_counter",
        "_last_ok_ns",
        "_last_state",
        "crc_errors",
        "data_id",
        "dlc",
        "frame_id",
        "length_errors",
        "lost",
        "max_delta",
        "name",
        "ok",
        "repeated",
        "timeout_ns",
        "timeouts",
        "wrong_sequence",
    )

    def __init__(
        self,
        name: str,
        frame_id: int,
        data_id: int,
        dlc: int,
        timeout_ns: int,
        max_delta: int = DEFAULT_MAX_DELTA,
    ) -> None:
        if not 1 <= max_delta < COUNTER_MODULO:
            raise ValueError(f"max_delta must be in 1..{COUNTER_MODULO - 1}, got {max_delta}")
        if timeout_ns <= 0:
            raise ValueError(f"timeout must be > 0 ns, got {timeout_ns}")
        self.name = name
        self.frame_id = frame_id
        self.data_id = data_id
        self.dlc = dlc
        self.timeout_ns = timeout_ns
        self.max_delta = max_delta
        self._last_state = E2EState.INIT
        self._in_timeout = False
        self._last_counter: int | None = None
        self._last_ok_ns: int | None = None
        self._before_ok: tuple[int | None, bool] = (None, False)
        self.ok = 0
        self.repeated = 0
        self.wrong_sequence = 0
        self.crc_errors = 0
        self.length_errors = 0
        self.lost = 0
        self.timeouts = 0

    @property
    def state(self) -> E2EState:
        """TIMEOUT while the deadline is missed, else the state of the last frame checked."""
        return E2EState.TIMEOUT if self._in_timeout else self._last_state

    @property
    def errors(self) -> int:
        """Frames that failed the check: CRC (including length) errors and wrong sequence."""
        return self.crc_errors + self.length_errors + self.wrong_sequence

    @property
    def frames(self) -> int:
        """Every frame checked."""
        return self.ok + self.repeated + self.errors

    @property
    def last_ok_ns(self) -> int | None:
        """Time of the last OK frame (ns), None before the first."""
        return self._last_ok_ns

    def check(
        self,
        payload: bytes | bytearray,
        now_ns: int,
        *,
        dlc: int | None = None,
        is_remote: bool = False,
        is_error: bool = False,
    ) -> E2EState:
        """Classify one received frame of this message at now_ns; returns its state."""
        length = len(payload) if dlc is None else dlc
        if is_remote or is_error or length != self.dlc or len(payload) != self.dlc:
            self.length_errors += 1
            self._last_state = E2EState.CRC_ERROR
            return E2EState.CRC_ERROR
        if payload[0] != frame_crc(self.data_id, payload):
            self.crc_errors += 1
            self._last_state = E2EState.CRC_ERROR
            return E2EState.CRC_ERROR
        counter = payload[1] & 0x0F
        last = self._last_counter
        if last is not None and not self._in_timeout:
            delta = (counter - last) % COUNTER_MODULO
            if delta == 0:
                self.repeated += 1
                self._last_state = E2EState.REPEATED
                return E2EState.REPEATED
            if delta > self.max_delta:
                self.wrong_sequence += 1
                self._last_counter = counter
                self._last_state = E2EState.WRONG_SEQUENCE
                return E2EState.WRONG_SEQUENCE
            self.lost += delta - 1
        self._last_counter = counter
        self._before_ok = (self._last_ok_ns, self._in_timeout)
        self._last_ok_ns = now_ns
        self.ok += 1
        self._in_timeout = False
        self._last_state = E2EState.OK
        return E2EState.OK

    def refuse(self) -> None:
        """The receiver dropped the frame just checked OK for its content (a value out of its
        plausible range, an echo of no recent sample): it does not feed the deadline. The
        deadline runs on from the OK frame before it, and a TIMEOUT that frame ended holds.
        Counters and the alive-counter sequence stay as checked. Only after an OK frame
        (after any other state there is nothing to take back)."""
        if self._last_state is E2EState.OK:
            self._last_ok_ns, self._in_timeout = self._before_ok

    def poll(self, now_ns: int, since_ns: int | None = None) -> bool:
        """Apply the deadline at now_ns; True while in TIMEOUT.

        Before the first OK frame the deadline runs from since_ns (the receiver's start; None:
        no deadline until a first frame arrives).
        """
        if self._in_timeout:
            return True
        ref = self._last_ok_ns if self._last_ok_ns is not None else since_ns
        if ref is not None and now_ns - ref >= self.timeout_ns:
            self._in_timeout = True
            self.timeouts += 1
            return True
        return False

    @property
    def timed_out(self) -> bool:
        """True while the message is in TIMEOUT."""
        return self._in_timeout

    def counts(self) -> dict[str, int]:
        """Every counter by name (for summaries and tests)."""
        return {
            "ok": self.ok,
            "repeated": self.repeated,
            "wrong_sequence": self.wrong_sequence,
            "crc_errors": self.crc_errors,
            "length_errors": self.length_errors,
            "lost": self.lost,
            "timeouts": self.timeouts,
        }


class SampleIndex:
    """The whole sample index of a cyclic stream from its 4-bit alive counter and receive
    timestamps: the counter step modulo 16, plus the whole wraps that the time since the last
    new sample says were lost (a gap longer than 16 periods). A frame with an unchanged
    counter within 8 periods is the same sample again (a lockstep re-send)."""

    __slots__ = ("_counter", "_period_s", "_stamp_s", "index")

    def __init__(self, period_s: float) -> None:
        self._period_s = period_s
        self._counter = 0
        self._stamp_s = 0.0
        self.index = -1
        """The index of the last new sample (-1 before the first frame)."""

    @property
    def last_stamp_s(self) -> float:
        """Receive time (s) of the last new sample."""
        return self._stamp_s

    def feed(self, counter: int, stamp_s: float) -> int | None:
        """The index of a frame with alive counter ``counter`` received at ``stamp_s`` (s), or
        None when it repeats the last sample."""
        if self.index < 0:
            self.index = 0
        else:
            delta = (counter - self._counter) % COUNTER_MODULO
            periods = (stamp_s - self._stamp_s) / self._period_s
            if delta == 0 and periods < 8:
                return None
            wraps = max(0, round((periods - delta) / COUNTER_MODULO))
            step = delta + COUNTER_MODULO * wraps
            self.index += step if step > 0 else COUNTER_MODULO
        self._counter = counter
        self._stamp_s = stamp_s
        return self.index
