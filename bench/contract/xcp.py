"""XCP 1.x (ASAM MCD-1 XCP) on CAN: the numbers of the protocol in one place, for the slave
engine inside the nodes (bench.runtime.xcp_slave), the A2L writer and the tests.

Every code here was checked against pyxcp 0.29.20's own tables (``pyxcp.types``: ``Command``,
``XcpError``, the ``construct`` layouts of the responses) and against two open slave
implementations, Vector's XCPlite and Christoph Schueler's BlueParrot XCP (cxcp);
tests/unit/contract/test_xcp.py compares the enums with pyxcp's where pyxcp is installed.

Packets (XCP Part 2, all multi-byte fields in the slave's byte order, here Intel, LSB first):

- CTO, master -> slave (CMD): ``[command code][parameters]``, at most MAX_CTO bytes.
- CTO, slave -> master: RES ``[0xFF][data]``, ERR ``[0xFE][error code][...]``, EV ``[0xFD]``,
  SERV ``[0xFC]``.
- DTO, slave -> master (DAQ), identification field type "absolute ODT number":
  ``[PID][timestamp, first ODT of a DAQ list with timestamps only][ODT entries' bytes]``, at
  most MAX_DTO bytes; PIDs 0x00-0xFB are absolute ODT numbers (0xFC-0xFF are the CTO kinds).

XCP on CAN (Part 3): no header and no tail; one packet per frame, the frame's data is the
packet. Classic frames carry up to 8 bytes (MAX_CTO = MAX_DTO = 8); a CAN FD transport up to
64, and a payload longer than 8 bytes is padded to the next FD length (12, 16, 20, 24, 32,
48, 64). With MAX_DLC_REQUIRED the frames are padded to 8 bytes (classic).
"""

from __future__ import annotations

import struct
from enum import IntEnum, IntFlag

from bench.contract.frames import FD_LENGTHS

PROTOCOL_LAYER_VERSION = 0x01
"""Major version of the protocol layer in CONNECT's response (the A2L carries 0x0100)."""
TRANSPORT_LAYER_VERSION = 0x01
"""Major version of the CAN transport layer in CONNECT's response."""
DRIVER_VERSION = 0x10
"""GET_COMM_MODE_INFO's XCP driver version number: high nibble major, low nibble minor."""

MAX_CTO_CAN = 8
MAX_DTO_CAN = 8
MAX_CTO_CAN_FD = 64
MAX_DTO_CAN_FD = 64


class Cmd(IntEnum):
    """Command codes (the first byte of a CMD packet), XCP 1.x standard commands."""

    CONNECT = 0xFF
    DISCONNECT = 0xFE
    GET_STATUS = 0xFD
    SYNCH = 0xFC
    GET_COMM_MODE_INFO = 0xFB
    GET_ID = 0xFA
    SET_REQUEST = 0xF9
    GET_SEED = 0xF8
    UNLOCK = 0xF7
    SET_MTA = 0xF6
    UPLOAD = 0xF5
    SHORT_UPLOAD = 0xF4
    BUILD_CHECKSUM = 0xF3
    TRANSPORT_LAYER_CMD = 0xF2
    USER_CMD = 0xF1
    DOWNLOAD = 0xF0
    DOWNLOAD_NEXT = 0xEF
    DOWNLOAD_MAX = 0xEE
    SHORT_DOWNLOAD = 0xED
    MODIFY_BITS = 0xEC
    SET_CAL_PAGE = 0xEB
    GET_CAL_PAGE = 0xEA
    GET_PAG_PROCESSOR_INFO = 0xE9
    GET_SEGMENT_INFO = 0xE8
    GET_PAGE_INFO = 0xE7
    SET_SEGMENT_MODE = 0xE6
    GET_SEGMENT_MODE = 0xE5
    COPY_CAL_PAGE = 0xE4
    CLEAR_DAQ_LIST = 0xE3
    SET_DAQ_PTR = 0xE2
    WRITE_DAQ = 0xE1
    SET_DAQ_LIST_MODE = 0xE0
    GET_DAQ_LIST_MODE = 0xDF
    START_STOP_DAQ_LIST = 0xDE
    START_STOP_SYNCH = 0xDD
    GET_DAQ_CLOCK = 0xDC
    READ_DAQ = 0xDB
    GET_DAQ_PROCESSOR_INFO = 0xDA
    GET_DAQ_RESOLUTION_INFO = 0xD9
    GET_DAQ_LIST_INFO = 0xD8
    GET_DAQ_EVENT_INFO = 0xD7
    FREE_DAQ = 0xD6
    ALLOC_DAQ = 0xD5
    ALLOC_ODT = 0xD4
    ALLOC_ODT_ENTRY = 0xD3
    PROGRAM_START = 0xD2
    PROGRAM_CLEAR = 0xD1
    PROGRAM = 0xD0
    PROGRAM_RESET = 0xCF
    GET_PGM_PROCESSOR_INFO = 0xCE
    GET_SECTOR_INFO = 0xCD
    PROGRAM_PREPARE = 0xCC
    PROGRAM_FORMAT = 0xCB
    PROGRAM_NEXT = 0xCA
    PROGRAM_MAX = 0xC9
    PROGRAM_VERIFY = 0xC8
    WRITE_DAQ_MULTIPLE = 0xC7
    TIME_CORRELATION_PROPERTIES = 0xC6
    DTO_CTR_PROPERTIES = 0xC5


class Pid(IntEnum):
    """Packet identifiers of slave -> master CTOs (the first byte)."""

    RES = 0xFF
    ERR = 0xFE
    EV = 0xFD
    SERV = 0xFC


MAX_DAQ_PID = 0xFB
"""Highest absolute ODT number a DAQ packet can carry (0xFC-0xFF are CTO identifiers)."""


class Err(IntEnum):
    """Error codes of an ERR packet ``[0xFE][code]``."""

    CMD_SYNCH = 0x00
    CMD_BUSY = 0x10
    DAQ_ACTIVE = 0x11
    PGM_ACTIVE = 0x12
    CMD_UNKNOWN = 0x20
    CMD_SYNTAX = 0x21
    OUT_OF_RANGE = 0x22
    WRITE_PROTECTED = 0x23
    ACCESS_DENIED = 0x24
    ACCESS_LOCKED = 0x25
    PAGE_NOT_VALID = 0x26
    MODE_NOT_VALID = 0x27
    SEGMENT_NOT_VALID = 0x28
    SEQUENCE = 0x29
    DAQ_CONFIG = 0x2A
    MEMORY_OVERFLOW = 0x30
    GENERIC = 0x31
    VERIFY = 0x32
    RESOURCE_TEMPORARY_NOT_ACCESSIBLE = 0x33


class Resource(IntFlag):
    """RESOURCE byte of CONNECT (and the protection byte of GET_STATUS)."""

    CAL_PAG = 0x01
    DAQ = 0x04
    STIM = 0x08
    PGM = 0x10
    DBG = 0x20


class CommModeBasic(IntFlag):
    """COMM_MODE_BASIC of CONNECT: byte order bit 0 (0 Intel), address granularity bits 1-2
    (0 byte), slave block mode bit 6, optional (GET_COMM_MODE_INFO available) bit 7."""

    BYTE_ORDER_MOTOROLA = 0x01
    ADDRESS_GRANULARITY_0 = 0x02
    ADDRESS_GRANULARITY_1 = 0x04
    SLAVE_BLOCK_MODE = 0x40
    OPTIONAL = 0x80


class CommModeOptional(IntFlag):
    """COMM_MODE_OPTIONAL of GET_COMM_MODE_INFO."""

    MASTER_BLOCK_MODE = 0x01
    INTERLEAVED_MODE = 0x02


class SessionStatus(IntFlag):
    """SESSION_STATUS of GET_STATUS."""

    STORE_CAL_REQ = 0x01
    STORE_DAQ_REQ = 0x04
    CLEAR_DAQ_REQ = 0x08
    DAQ_RUNNING = 0x40
    RESUME = 0x80


class GetIdType(IntEnum):
    """GET_ID's requested identification type."""

    ASCII_TEXT = 0
    FILENAME = 1
    """ASAM-MC2 (A2L) file name without path and extension."""
    FILE_AND_PATH = 2
    URL = 3
    FILE_TO_UPLOAD = 4
    EPK = 5
    ECU = 6
    SYSID = 7


GET_ID_MODE_IN_RESPONSE = 0x01
"""GET_ID response MODE bit 0: the identification follows in the response itself (otherwise
the slave has set the MTA to it and the master reads it with UPLOAD)."""


class DaqListMode(IntFlag):
    """MODE of SET_DAQ_LIST_MODE (bits the master sets)."""

    ALTERNATING = 0x01
    DIRECTION_STIM = 0x02
    DTO_CTR = 0x08
    TIMESTAMP = 0x10
    PID_OFF = 0x20


class DaqListState(IntFlag):
    """CURRENT_MODE of GET_DAQ_LIST_MODE (the list's state as the slave reports it)."""

    SELECTED = 0x01
    DIRECTION_STIM = 0x02
    TIMESTAMP = 0x10
    PID_OFF = 0x20
    RUNNING = 0x40
    RESUME = 0x80


class StartStopDaqListMode(IntEnum):
    STOP = 0
    START = 1
    SELECT = 2


class StartStopSynchMode(IntEnum):
    STOP_ALL = 0
    START_SELECTED = 1
    STOP_SELECTED = 2


class DaqProperties(IntFlag):
    """DAQ_PROPERTIES of GET_DAQ_PROCESSOR_INFO."""

    CONFIG_TYPE_DYNAMIC = 0x01
    PRESCALER_SUPPORTED = 0x02
    RESUME_SUPPORTED = 0x04
    BIT_STIM_SUPPORTED = 0x08
    TIMESTAMP_SUPPORTED = 0x10
    PID_OFF_SUPPORTED = 0x20
    OVERLOAD_MSB = 0x40
    OVERLOAD_EVENT = 0x80


class AddressExtensionKind(IntEnum):
    """DAQ_KEY_BYTE bits 4-5: how far one address extension must hold."""

    FREE = 0
    SAME_WITHIN_ODT = 1
    SAME_WITHIN_DAQ = 3


class IdentificationField(IntEnum):
    """DAQ_KEY_BYTE bits 6-7: the DTO identification field type."""

    ABSOLUTE = 0
    RELATIVE_BYTE = 1
    RELATIVE_WORD = 2
    RELATIVE_WORD_ALIGNED = 3


def daq_key_byte(
    optimisation: int = 0,
    address_extension: AddressExtensionKind = AddressExtensionKind.SAME_WITHIN_DAQ,
    identification: IdentificationField = IdentificationField.ABSOLUTE,
) -> int:
    """DAQ_KEY_BYTE: optimisation type bits 0-3, address extension bits 4-5, id field 6-7."""
    return (optimisation & 0x0F) | (int(address_extension) << 4) | (int(identification) << 6)


class TimeUnit(IntEnum):
    """Time units of DAQ timestamps (TIMESTAMP_MODE bits 4-7) and of event channel cycles
    (EVENT_CHANNEL_TIME_UNIT): 10**(value - 9) s for 0-9."""

    UNIT_1NS = 0
    UNIT_10NS = 1
    UNIT_100NS = 2
    UNIT_1US = 3
    UNIT_10US = 4
    UNIT_100US = 5
    UNIT_1MS = 6
    UNIT_10MS = 7
    UNIT_100MS = 8
    UNIT_1S = 9

    @property
    def ns(self) -> int:
        """The unit in nanoseconds."""
        return 10 ** int(self)


TIMESTAMP_FIXED = 0x08
"""TIMESTAMP_MODE bit 3: every DAQ list carries a timestamp (cannot be switched off)."""


def timestamp_mode(size: int, unit: TimeUnit, fixed: bool = False) -> int:
    """TIMESTAMP_MODE of GET_DAQ_RESOLUTION_INFO: size (0, 1, 2, 4 bytes) in bits 0-2."""
    if size not in (0, 1, 2, 4):
        raise ValueError(f"DAQ timestamps are 0, 1, 2 or 4 bytes, not {size}")
    return size | (TIMESTAMP_FIXED if fixed else 0) | (int(unit) << 4)


class EventProperties(IntFlag):
    """DAQ_EVENT_PROPERTIES of GET_DAQ_EVENT_INFO: DAQ bit 2, STIM bit 3; consistency in bits
    6-7 (00 ODT, 01 DAQ list, 10 event channel)."""

    DAQ = 0x04
    STIM = 0x08
    CONSISTENCY_DAQ = 0x40
    CONSISTENCY_EVENT = 0x80


NO_BIT_OFFSET = 0xFF
"""WRITE_DAQ's BIT_OFFSET for a whole-element entry (0-31 select one bit)."""

# -- request layouts (after the command byte they begin with) ------------------------------
# name: (struct of the whole request, Intel byte order, command byte included)

REQ_CONNECT = struct.Struct("<BB")  # cmd, mode
REQ_GET_ID = struct.Struct("<BB")  # cmd, type
REQ_SET_MTA = struct.Struct("<BxxBI")  # cmd, reserved x2, address extension, address
REQ_UPLOAD = struct.Struct("<BB")  # cmd, number of elements
REQ_SHORT_UPLOAD = struct.Struct("<BBxBI")  # cmd, elements, reserved, extension, address
REQ_DOWNLOAD = struct.Struct("<BB")  # cmd, number of elements; the data follows
REQ_ALLOC_DAQ = struct.Struct("<BxH")  # cmd, reserved, DAQ_COUNT
REQ_ALLOC_ODT = struct.Struct("<BxHB")  # cmd, reserved, DAQ list, ODT_COUNT
REQ_ALLOC_ODT_ENTRY = struct.Struct("<BxHBB")  # cmd, reserved, DAQ list, ODT, entries count
REQ_SET_DAQ_PTR = struct.Struct("<BxHBB")  # cmd, reserved, DAQ list, ODT, ODT entry
REQ_WRITE_DAQ = struct.Struct("<BBBBI")  # cmd, bit offset, size, address extension, address
REQ_SET_DAQ_LIST_MODE = struct.Struct("<BBHHBB")  # cmd, mode, DAQ list, event, prescaler, prio
REQ_GET_DAQ_LIST_MODE = struct.Struct("<BxH")  # cmd, reserved, DAQ list
REQ_CLEAR_DAQ_LIST = struct.Struct("<BxH")  # cmd, reserved, DAQ list
REQ_START_STOP_DAQ_LIST = struct.Struct("<BBH")  # cmd, mode, DAQ list
REQ_START_STOP_SYNCH = struct.Struct("<BB")  # cmd, mode
REQ_GET_DAQ_EVENT_INFO = struct.Struct("<BxH")  # cmd, reserved, event channel

# -- response layouts (PID byte included) ---------------------------------------------------

RES_CONNECT = struct.Struct("<BBBBHBB")
"""0xFF, RESOURCE, COMM_MODE_BASIC, MAX_CTO, MAX_DTO, protocol layer, transport layer."""
RES_GET_STATUS = struct.Struct("<BBBBH")
"""0xFF, SESSION_STATUS, resource protection, reserved (state number in 1.5), session
configuration id."""
RES_GET_COMM_MODE_INFO = struct.Struct("<BxBxBBBB")
"""0xFF, reserved, COMM_MODE_OPTIONAL, reserved, MAX_BS, MIN_ST, QUEUE_SIZE, driver version."""
RES_GET_ID = struct.Struct("<BBxxI")
"""0xFF, MODE, reserved x2, LENGTH (bytes of the identification)."""
RES_GET_DAQ_LIST_MODE = struct.Struct("<BBxxHBB")
"""0xFF, CURRENT_MODE, reserved x2, event channel, prescaler, priority."""
RES_START_STOP_DAQ_LIST = struct.Struct("<BB")
"""0xFF, FIRST_PID."""
RES_GET_DAQ_PROCESSOR_INFO = struct.Struct("<BBHHBB")
"""0xFF, DAQ_PROPERTIES, MAX_DAQ, MAX_EVENT_CHANNEL, MIN_DAQ, DAQ_KEY_BYTE."""
RES_GET_DAQ_RESOLUTION_INFO = struct.Struct("<BBBBBBH")
"""0xFF, granularity DAQ, max ODT entry size DAQ, granularity STIM, max entry size STIM,
TIMESTAMP_MODE, TIMESTAMP_TICKS."""
RES_GET_DAQ_EVENT_INFO = struct.Struct("<BBBBBBB")
"""0xFF, DAQ_EVENT_PROPERTIES, MAX_DAQ_LIST, name length, time cycle, time unit, priority."""

TIMESTAMP_DWORD = struct.Struct("<I")
"""A 4-byte DAQ timestamp as it follows the PID in the first ODT of a list."""


def error_packet(code: Err) -> bytes:
    """The ERR packet for an error code."""
    return bytes((Pid.ERR, int(code)))


def can_payload_length(length: int, *, fd: bool, max_dlc_required: bool = False) -> int:
    """Length of the CAN frame that carries an XCP packet of ``length`` bytes: the packet
    itself, padded to 8 with MAX_DLC_REQUIRED, and padded to the next CAN FD length when it
    does not fit a classic frame (FD transports only)."""
    if length < 0 or length > (64 if fd else 8):
        raise ValueError(f"an XCP packet of {length} bytes does not fit one CAN frame")
    if length <= 8:
        return 8 if max_dlc_required else length
    return next(n for n in FD_LENGTHS if n >= length)


def event_cycle_code(cycle_ns: int) -> tuple[int, TimeUnit]:
    """(EVENT_CHANNEL_TIME_CYCLE, EVENT_CHANNEL_TIME_UNIT) for a cycle in ns: the finest unit
    in which the cycle is a whole number of at most 255 units (2 ms: 200 x 10 us, as XCPlite
    encodes it); (0, UNIT_1NS) for a sporadic event; ValueError when no unit from 1 ns to 1 s
    represents the cycle exactly."""
    if cycle_ns == 0:
        return 0, TimeUnit.UNIT_1NS
    for unit in TimeUnit:
        count, rest = divmod(cycle_ns, unit.ns)
        if rest == 0 and count <= 255:
            return count, unit
    raise ValueError(f"an event cycle of {cycle_ns} ns has no exact XCP encoding")
