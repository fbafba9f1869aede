"""The A2L file (ASAM MCD-2 MC, ASAP2 1.7) of one XCP slave, written from the slave itself:
its memory map (CHARACTERISTIC per calibration object, MEASUREMENT per measurement object),
its event channels, DAQ limits and identification (MOD_PAR EPK, the same string GET_ID
type 5 returns), and the CAN side (IF_DATA XCP, XCP_ON_CAN with both ids and the bit rate).

So the file describes exactly what the node answers: nothing is listed twice by hand.

Conversions: IDENTICAL for every number (the value on the bus is the physical value, float32
or an integer, unit in PHYS_UNIT); a verbal table (TAB_VERB with a COMPU_VTAB) for an
enumeration such as the damper state. One RECORD_LAYOUT, a single FLOAT32_IEEE value, serves
every calibration object.

The file embeds its A2ML: the part of ASAM's XCP 1.4 A2ML (the XCP_104.aml that calibration
tools ship) that this file uses, with the same block names, member order and enumerations; an
A2ML tag set may leave optional tags out, so every IF_DATA this subset accepts is one the full
A2ML accepts. Strings are ASCII.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from bench.contract.xcp import event_cycle_code
from bench.runtime.xcp_can import XcpCanConfig
from bench.runtime.xcp_memory import Calibration, DataType, Measurement, MemoryObject
from bench.runtime.xcp_slave import TIMESTAMP_SIZE, XcpSlave

ASAP2_VERSION = "1 71"
XCP_PROTOCOL_VERSION = 0x0100
XCP_ON_CAN_VERSION = 0x0100
XCP_ON_CAN_FD_VERSION = 0x0102
"""CAN FD frames came with XCP on CAN 1.2."""
IDENTICAL = "CM_IDENTICAL"
RECORD_LAYOUT = "RL_FLOAT32"
OPTIONAL_COMMANDS = (
    "GET_COMM_MODE_INFO",
    "GET_ID",
    "SET_MTA",
    "UPLOAD",
    "SHORT_UPLOAD",
    "DOWNLOAD",
    "CLEAR_DAQ_LIST",
    "SET_DAQ_PTR",
    "WRITE_DAQ",
    "SET_DAQ_LIST_MODE",
    "GET_DAQ_LIST_MODE",
    "START_STOP_DAQ_LIST",
    "START_STOP_SYNCH",
    "GET_DAQ_PROCESSOR_INFO",
    "GET_DAQ_RESOLUTION_INFO",
    "GET_DAQ_EVENT_INFO",
    "FREE_DAQ",
    "ALLOC_DAQ",
    "ALLOC_ODT",
    "ALLOC_ODT_ENTRY",
)
"""The commands the slave answers beyond the mandatory four, by their A2ML names."""

_TIME_UNIT_NAMES = {
    0: "UNIT_1NS",
    1: "UNIT_10NS",
    2: "UNIT_100NS",
    3: "UNIT_1US",
    4: "UNIT_10US",
    5: "UNIT_100US",
    6: "UNIT_1MS",
    7: "UNIT_10MS",
    8: "UNIT_100MS",
    9: "UNIT_1S",
}

A2ML = """\
  /begin A2ML
    /* The part of ASAM's XCP 1.4 A2ML (XCP_104.aml) this file uses. */
    struct Protocol_Layer {
      uint; uint; uint; uint; uint; uint; uint; uint;  /* version, T1..T7 [ms] */
      uchar;  /* MAX_CTO */
      uint;   /* MAX_DTO */
      enum { "BYTE_ORDER_MSB_LAST" = 0, "BYTE_ORDER_MSB_FIRST" = 1 };
      enum {
        "ADDRESS_GRANULARITY_BYTE" = 1,
        "ADDRESS_GRANULARITY_WORD" = 2,
        "ADDRESS_GRANULARITY_DWORD" = 4
      };
      taggedstruct {
        ("OPTIONAL_CMD" enum {
          "GET_COMM_MODE_INFO" = 0xFB, "GET_ID" = 0xFA, "SET_REQUEST" = 0xF9,
          "GET_SEED" = 0xF8, "UNLOCK" = 0xF7, "SET_MTA" = 0xF6, "UPLOAD" = 0xF5,
          "SHORT_UPLOAD" = 0xF4, "BUILD_CHECKSUM" = 0xF3, "TRANSPORT_LAYER_CMD" = 0xF2,
          "USER_CMD" = 0xF1, "DOWNLOAD" = 0xF0, "DOWNLOAD_NEXT" = 0xEF,
          "DOWNLOAD_MAX" = 0xEE, "SHORT_DOWNLOAD" = 0xED, "MODIFY_BITS" = 0xEC,
          "SET_CAL_PAGE" = 0xEB, "GET_CAL_PAGE" = 0xEA, "GET_PAG_PROCESSOR_INFO" = 0xE9,
          "GET_SEGMENT_INFO" = 0xE8, "GET_PAGE_INFO" = 0xE7, "SET_SEGMENT_MODE" = 0xE6,
          "GET_SEGMENT_MODE" = 0xE5, "COPY_CAL_PAGE" = 0xE4, "CLEAR_DAQ_LIST" = 0xE3,
          "SET_DAQ_PTR" = 0xE2, "WRITE_DAQ" = 0xE1, "SET_DAQ_LIST_MODE" = 0xE0,
          "GET_DAQ_LIST_MODE" = 0xDF, "START_STOP_DAQ_LIST" = 0xDE,
          "START_STOP_SYNCH" = 0xDD, "GET_DAQ_CLOCK" = 0xDC, "READ_DAQ" = 0xDB,
          "GET_DAQ_PROCESSOR_INFO" = 0xDA, "GET_DAQ_RESOLUTION_INFO" = 0xD9,
          "GET_DAQ_LIST_INFO" = 0xD8, "GET_DAQ_EVENT_INFO" = 0xD7, "FREE_DAQ" = 0xD6,
          "ALLOC_DAQ" = 0xD5, "ALLOC_ODT" = 0xD4, "ALLOC_ODT_ENTRY" = 0xD3,
          "PROGRAM_START" = 0xD2, "PROGRAM_CLEAR" = 0xD1, "PROGRAM" = 0xD0,
          "PROGRAM_RESET" = 0xCF, "GET_PGM_PROCESSOR_INFO" = 0xCE,
          "GET_SECTOR_INFO" = 0xCD, "PROGRAM_PREPARE" = 0xCC, "PROGRAM_FORMAT" = 0xCB,
          "PROGRAM_NEXT" = 0xCA, "PROGRAM_MAX" = 0xC9, "PROGRAM_VERIFY" = 0xC8,
          "WRITE_DAQ_MULTIPLE" = 0xC7, "TIME_CORRELATION_PROPERTIES" = 0xC6,
          "DTO_CTR_PROPERTIES" = 0xC5
        })*;
      };
    };
    struct Daq {
      enum { "STATIC" = 0, "DYNAMIC" = 1 };
      uint;   /* MAX_DAQ */
      uint;   /* MAX_EVENT_CHANNEL */
      uchar;  /* MIN_DAQ */
      enum {
        "OPTIMISATION_TYPE_DEFAULT" = 0, "OPTIMISATION_TYPE_ODT_TYPE_16" = 1,
        "OPTIMISATION_TYPE_ODT_TYPE_32" = 2, "OPTIMISATION_TYPE_ODT_TYPE_64" = 3,
        "OPTIMISATION_TYPE_ODT_TYPE_ALIGNMENT" = 4, "OPTIMISATION_TYPE_MAX_ENTRY_SIZE" = 5
      };
      enum {
        "ADDRESS_EXTENSION_FREE" = 0, "ADDRESS_EXTENSION_ODT" = 1,
        "ADDRESS_EXTENSION_DAQ" = 3
      };
      enum {
        "IDENTIFICATION_FIELD_TYPE_ABSOLUTE" = 0,
        "IDENTIFICATION_FIELD_TYPE_RELATIVE_BYTE" = 1,
        "IDENTIFICATION_FIELD_TYPE_RELATIVE_WORD" = 2,
        "IDENTIFICATION_FIELD_TYPE_RELATIVE_WORD_ALIGNED" = 3
      };
      enum {
        "GRANULARITY_ODT_ENTRY_SIZE_DAQ_BYTE" = 1, "GRANULARITY_ODT_ENTRY_SIZE_DAQ_WORD" = 2,
        "GRANULARITY_ODT_ENTRY_SIZE_DAQ_DWORD" = 4, "GRANULARITY_ODT_ENTRY_SIZE_DAQ_DLONG" = 8
      };
      uchar;  /* MAX_ODT_ENTRY_SIZE_DAQ */
      enum {
        "NO_OVERLOAD_INDICATION" = 0, "OVERLOAD_INDICATION_PID" = 1,
        "OVERLOAD_INDICATION_EVENT" = 2
      };
      taggedstruct {
        "PRESCALER_SUPPORTED";
        block "TIMESTAMP_SUPPORTED" struct {
          uint;  /* TIMESTAMP_TICKS */
          enum { "NO_TIME_STAMP" = 0, "SIZE_BYTE" = 1, "SIZE_WORD" = 2, "SIZE_DWORD" = 4 };
          enum {
            "UNIT_1NS" = 0, "UNIT_10NS" = 1, "UNIT_100NS" = 2, "UNIT_1US" = 3,
            "UNIT_10US" = 4, "UNIT_100US" = 5, "UNIT_1MS" = 6, "UNIT_10MS" = 7,
            "UNIT_100MS" = 8, "UNIT_1S" = 9, "UNIT_1PS" = 10, "UNIT_10PS" = 11,
            "UNIT_100PS" = 12
          };
          taggedstruct { "TIMESTAMP_FIXED"; };
        };
        "MAX_DAQ_TOTAL" uint;
        "MAX_ODT_TOTAL" uint;
        "MAX_ODT_ENTRIES_TOTAL" uint;
        (block "EVENT" struct {
          char[101];  /* EVENT_CHANNEL_NAME */
          char[9];    /* EVENT_CHANNEL_SHORT_NAME */
          uint;       /* EVENT_CHANNEL_NUMBER */
          enum { "DAQ" = 1, "STIM" = 2, "DAQ_STIM" = 3 };
          uchar;      /* MAX_DAQ_LIST */
          uchar;      /* EVENT_CHANNEL_TIME_CYCLE */
          uchar;      /* EVENT_CHANNEL_TIME_UNIT */
          uchar;      /* EVENT_CHANNEL_PRIORITY */
          taggedstruct {
            "CONSISTENCY" enum { "DAQ" = 0, "EVENT" = 1, "ODT" = 2, "NONE" = 3 };
          };
        })*;
      };
    };
    taggedstruct Common_Parameters {
      block "PROTOCOL_LAYER" struct Protocol_Layer;
      block "DAQ" struct Daq;
    };
    struct CAN_Parameters {
      uint;  /* XCP on CAN version */
      taggedstruct {
        "CAN_ID_MASTER" ulong;
        "CAN_ID_SLAVE" ulong;
        "BAUDRATE" ulong;
        "MAX_DLC_REQUIRED";
        block "CAN_FD" struct {
          taggedstruct {
            "MAX_DLC" uint;
            "CAN_FD_DATA_TRANSFER_BAUDRATE" ulong;
          };
        };
      };
    };
    block "IF_DATA" taggedunion if_data {
      "XCP" struct {
        taggedstruct Common_Parameters;
        taggedstruct {
          block "XCP_ON_CAN" struct {
            struct CAN_Parameters;
            taggedstruct Common_Parameters;
          };
        };
      };
    };
  /end A2ML
"""


@dataclass(frozen=True, slots=True)
class A2lBus:
    """The CAN bus the A2L describes: the slave's ids, the nominal bit rate and, on CAN FD,
    the data-phase bit rate."""

    can: XcpCanConfig
    baudrate: int = 500_000
    data_baudrate: int = 2_000_000


def _text(value: str) -> str:
    """An A2L string literal: ASCII, no double quotes inside."""
    clean = value.encode("ascii", "replace").decode("ascii").replace('"', "'")
    return f'"{clean}"'


def _num(value: float) -> str:
    if math.isinf(value):
        raise ValueError("A2L limits must be finite")
    return f"{value:.10g}"


def _compu_name(obj: MemoryObject) -> str:
    return f"CM_{obj.name}" if isinstance(obj, Measurement) and obj.states else IDENTICAL


def _format(obj: MemoryObject) -> str:
    return '"%.6"' if obj.dtype is DataType.FLOAT32 else '"%.0"'


def _characteristic(obj: Calibration) -> str:
    lo, hi = obj.limits()
    note = " (minimum excluded)" if obj.minimum_open else ""
    return (
        f"    /begin CHARACTERISTIC {obj.name} {_text(obj.description + note)}\n"
        f"      VALUE 0x{obj.address:08X} {RECORD_LAYOUT} 0 {IDENTICAL} {_num(lo)} {_num(hi)}\n"
        f"      FORMAT {_format(obj)}\n"
        f"      PHYS_UNIT {_text(obj.unit)}\n"
        f"    /end CHARACTERISTIC\n"
    )


def _measurement(obj: Measurement) -> str:
    lo, hi = obj.limits()
    return (
        f"    /begin MEASUREMENT {obj.name} {_text(obj.description)}\n"
        f"      {obj.dtype.asap2} {_compu_name(obj)} 0 0 {_num(lo)} {_num(hi)}\n"
        f"      ECU_ADDRESS 0x{obj.address:08X}\n"
        f"      FORMAT {_format(obj)}\n"
        f"      PHYS_UNIT {_text(obj.unit)}\n"
        f"    /end MEASUREMENT\n"
    )


def _verbal(obj: Measurement) -> str:
    assert obj.states
    pairs = " ".join(f"{k} {_text(v)}" for k, v in sorted(obj.states.items()))
    return (
        f"    /begin COMPU_METHOD CM_{obj.name} {_text(obj.description or obj.name)}\n"
        f'      TAB_VERB "%.0" "" COMPU_TAB_REF VT_{obj.name}\n'
        f"    /end COMPU_METHOD\n"
        f"    /begin COMPU_VTAB VT_{obj.name} {_text(obj.name + ' states')}\n"
        f"      TAB_VERB {len(obj.states)} {pairs}\n"
        f"    /end COMPU_VTAB\n"
    )


def _if_data(slave: XcpSlave, bus: A2lBus) -> str:
    cfg = slave.config
    lines = [
        "    /begin IF_DATA XCP",
        "      /begin PROTOCOL_LAYER",
        f"        0x{XCP_PROTOCOL_VERSION:04X} 1000 2000 0 0 0 0 0"
        f" 0x{cfg.max_cto:02X} 0x{cfg.max_dto:04X} BYTE_ORDER_MSB_LAST ADDRESS_GRANULARITY_BYTE",
        *(f"        OPTIONAL_CMD {name}" for name in OPTIONAL_COMMANDS),
        "      /end PROTOCOL_LAYER",
        "      /begin DAQ",
        f"        DYNAMIC 0x{cfg.max_daq_lists:04X} 0x{len(slave.events):04X} 0x00"
        " OPTIMISATION_TYPE_DEFAULT ADDRESS_EXTENSION_DAQ IDENTIFICATION_FIELD_TYPE_ABSOLUTE"
        f" GRANULARITY_ODT_ENTRY_SIZE_DAQ_BYTE 0x{cfg.max_entry_size:02X} NO_OVERLOAD_INDICATION",
        "        PRESCALER_SUPPORTED",
        f"        /begin TIMESTAMP_SUPPORTED 0x{cfg.timestamp_ticks:04X}"
        f" SIZE_{'DWORD' if TIMESTAMP_SIZE == 4 else 'WORD'}"
        f" {_TIME_UNIT_NAMES[int(cfg.timestamp_unit)]} /end TIMESTAMP_SUPPORTED",
        f"        MAX_DAQ_TOTAL 0x{cfg.max_daq_lists:04X}",
        "        MAX_ODT_TOTAL 0x00FC",
        f"        MAX_ODT_ENTRIES_TOTAL 0x{cfg.max_odt_entries:04X}",
    ]
    for number in sorted(slave.events):
        ev = slave.events[number]
        cycle, unit = event_cycle_code(ev.cycle_ns)
        lines.append(
            f"        /begin EVENT {_text(ev.name)} {_text(ev.short)} 0x{ev.number:04X} DAQ 0xFF"
            f" {cycle} {int(unit)} {ev.priority} CONSISTENCY EVENT /end EVENT"
        )
    can = bus.can
    flag = 0x80000000 if can.extended_id else 0
    lines += [
        "      /end DAQ",
        "      /begin XCP_ON_CAN",
        f"        0x{XCP_ON_CAN_FD_VERSION if can.fd else XCP_ON_CAN_VERSION:04X}",
        f"        CAN_ID_MASTER 0x{can.request_id | flag:X}",
        f"        CAN_ID_SLAVE 0x{can.response_id | flag:X}",
        f"        BAUDRATE {bus.baudrate}",
    ]
    if can.max_dlc_required:
        lines.append("        MAX_DLC_REQUIRED")
    if can.fd:
        lines.append(
            f"        /begin CAN_FD MAX_DLC {max(cfg.max_cto, cfg.max_dto)}"
            f" CAN_FD_DATA_TRANSFER_BAUDRATE {bus.data_baudrate} /end CAN_FD"
        )
    lines += ["      /end XCP_ON_CAN", "    /end IF_DATA", ""]
    return "\n".join(lines)


def a2l_text(
    slave: XcpSlave,
    bus: A2lBus,
    *,
    project: str = "suspension_hil_bench",
    description: str = "",
    version: str = "",
) -> str:
    """The A2L file of one slave on one CAN bus, as text (write it as ASCII or Latin-1)."""
    memory = slave.memory
    module = memory.module
    parts = [
        f"ASAP2_VERSION {ASAP2_VERSION}\n",
        f"/begin PROJECT {project} {_text(description or 'Suspension HIL bench')}\n",
        "  /begin HEADER " + _text(f"{module} XCP slave, generated from its memory map"),
        (f" VERSION {_text(version)}" if version else "") + " /end HEADER\n",
        f"  /begin MODULE {module} {_text(slave.text)}\n",
        A2ML,
        '    /begin MOD_COMMON ""\n'
        "      BYTE_ORDER MSB_LAST\n"
        "      ALIGNMENT_BYTE 1 ALIGNMENT_WORD 1 ALIGNMENT_LONG 1\n"
        "      ALIGNMENT_FLOAT32_IEEE 1 ALIGNMENT_FLOAT64_IEEE 1\n"
        "    /end MOD_COMMON\n",
        f"    /begin MOD_PAR {_text(slave.a2l_name)}\n",
        *([f"      VERSION {_text(version)}\n"] if version else []),
        "      ADDR_EPK 0x00000000\n",
        f"      EPK {_text(memory.epk)}\n",
        f"      ECU {_text(module)}\n",
        "    /end MOD_PAR\n",
        _if_data(slave, bus),
        f'    /begin COMPU_METHOD {IDENTICAL} "the value is the physical value"\n'
        '      IDENTICAL "%.6" ""\n'
        "    /end COMPU_METHOD\n",
        *(_verbal(m) for m in memory.measurements if m.states),
        f"    /begin RECORD_LAYOUT {RECORD_LAYOUT}\n"
        "      FNC_VALUES 1 FLOAT32_IEEE ROW_DIR DIRECT\n"
        "    /end RECORD_LAYOUT\n",
        *(_characteristic(c) for c in memory.calibrations),
        *(_measurement(m) for m in memory.measurements),
        "  /end MODULE\n",
        "/end PROJECT\n",
    ]
    return "".join(parts)
