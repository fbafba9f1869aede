"""An XCP 1.x slave engine for a node process: no I/O, no clock, no thread.

``XcpSlave.handle(request) -> response | None`` answers one command packet;
``XcpSlave.event(channel, timestamp_ns) -> [packet, ...]`` samples the DAQ lists of one event
channel and returns their DAQ packets. The node calls both from its own loop (handle between
ticks, when a request frame arrived; event at the point of the tick the channel stands for) and
puts the bytes on the bus (bench.runtime.xcp_can does that for CAN). So every getter and setter
of the memory map runs on the node's thread at a tick boundary, and a DAQ sample is taken at
the instant the event is called: all lists of one event see the same values (event-channel
consistency).

Supported (everything else answers ERR_CMD_UNKNOWN):

- standard: CONNECT, DISCONNECT, GET_STATUS, SYNCH, GET_COMM_MODE_INFO, GET_ID (0 ASCII text,
  1 A2L file name, 5 EPK; the text is read with UPLOAD), SET_MTA, UPLOAD, SHORT_UPLOAD;
- calibration: DOWNLOAD (whole calibration objects, range-checked, applied by the node's setter);
- dynamic DAQ: FREE_DAQ, ALLOC_DAQ, ALLOC_ODT, ALLOC_ODT_ENTRY, SET_DAQ_PTR, WRITE_DAQ,
  SET_DAQ_LIST_MODE, START_STOP_DAQ_LIST, START_STOP_SYNCH, GET_DAQ_PROCESSOR_INFO,
  GET_DAQ_RESOLUTION_INFO, GET_DAQ_EVENT_INFO, and the two commands XCP calls mandatory for any
  DAQ slave, GET_DAQ_LIST_MODE and CLEAR_DAQ_LIST. Absolute ODT numbers as PIDs, 4-byte
  timestamps (1 us by default) on request per list, prescaler, event-channel consistency.

Not supported: seed and key (nothing is locked), calibration pages and segments, block modes
(UPLOAD moves at most MAX_CTO - 1 bytes), DOWNLOAD_NEXT/MAX, SHORT_DOWNLOAD, MODIFY_BITS,
checksums, STIM, bit-wise ODT entries, PID_OFF, ALTERNATING, DTO counters, resume, overload
indication, GET_DAQ_CLOCK and time correlation, static (predefined) DAQ lists, programming,
transport-layer commands (GET_SLAVE_ID, GET_DAQ_ID, SET_DAQ_ID), address extensions other
than 0, Motorola byte order.

Errors (cross-checked with XCPlite and cxcp, see bench.contract.xcp):

- before CONNECT every command but CONNECT is ignored: no response at all (XCP's state machine;
  a master sees a timeout);
- a request shorter than its command's layout, or longer than MAX_CTO: ERR_CMD_SYNTAX;
- an address extension other than 0, a count or size the slave cannot take, an unknown
  event channel, DAQ list, ODT or entry, an unknown GET_ID type, an unsupported DAQ list mode
  bit: ERR_OUT_OF_RANGE; an unknown START_STOP mode: ERR_MODE_NOT_VALID;
- reading or writing bytes outside every object: ERR_ACCESS_DENIED (also writing only part of
  a calibration object); writing a measurement: ERR_WRITE_PROTECTED; a DOWNLOAD value outside
  the object's range (or refused by the node): ERR_OUT_OF_RANGE, nothing applied;
- dynamic DAQ out of order (ALLOC_DAQ after ALLOC_ODT, ALLOC_ODT before ALLOC_DAQ or after
  ALLOC_ODT_ENTRY, ALLOC_ODT_ENTRY before ALLOC_ODT, WRITE_DAQ before SET_DAQ_PTR):
  ERR_SEQUENCE; more lists, ODTs or entries than the slave holds: ERR_MEMORY_OVERFLOW;
  an ODT whose entries do not fit one DAQ packet, or starting a list without an event channel
  or with entries never written: ERR_DAQ_CONFIG; changing a running list: ERR_DAQ_ACTIVE.

A request never raises out of ``handle``: anything unexpected answers ERR_GENERIC and is logged.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Callable, Iterable, Sequence

from bench.contract import xcp
from bench.contract.xcp import (
    Cmd,
    DaqListMode,
    DaqListState,
    DaqProperties,
    Err,
    EventProperties,
    GetIdType,
    Pid,
    Resource,
    SessionStatus,
    StartStopDaqListMode,
    StartStopSynchMode,
)
from bench.runtime.xcp_daq import EMPTY as _EMPTY
from bench.runtime.xcp_daq import (
    INFO_ALIGN,
    TIMESTAMP_SIZE,
    EventChannel,
    SlaveConfig,
    XcpRequestError,
    compile_plan,
)
from bench.runtime.xcp_daq import Alloc as _Alloc
from bench.runtime.xcp_daq import DaqList as _DaqList
from bench.runtime.xcp_daq import Odt as _Odt
from bench.runtime.xcp_daq import Plan as _Plan
from bench.runtime.xcp_memory import RESERVED_END, MemoryMap

LOG = logging.getLogger(__name__)

__all__ = ["TIMESTAMP_SIZE", "EventChannel", "SlaveConfig", "XcpRequestError", "XcpSlave"]


class XcpSlave:
    """One XCP slave: a memory map, event channels, identification texts and the session.

    ``a2l_name`` is the A2L file name without path and extension (GET_ID type 1), ``text`` a
    free ASCII description (GET_ID type 0); the EPK (type 5) comes from the memory map.
    """

    def __init__(
        self,
        memory: MemoryMap,
        events: Iterable[EventChannel],
        *,
        a2l_name: str,
        text: str = "",
        config: SlaveConfig | None = None,
    ) -> None:
        self.memory = memory
        self.config = config or SlaveConfig()
        self.events: dict[int, EventChannel] = {}
        for ev in events:
            if ev.number in self.events:
                raise ValueError(f"two event channels numbered {ev.number}")
            self.events[ev.number] = ev
        self.a2l_name = a2l_name
        self.text = text or f"{memory.module} XCP slave"
        self._ts_unit_ns = self.config.timestamp_unit_ns
        # The slave's read-only texts, at fixed places of the reserved range: EPK first (A2L
        # ADDR_EPK 0), then the GET_ID texts, then the event channel names.
        self._ids: dict[int, tuple[int, int]] = {}
        self._event_names: dict[int, tuple[int, int]] = {}
        blob = bytearray()

        def place(text: str) -> tuple[int, int]:
            raw = text.encode("ascii")
            address = len(blob)
            blob.extend(raw)
            blob.extend(b"\0" * (-len(blob) % INFO_ALIGN))
            return address, len(raw)

        self._ids[GetIdType.EPK] = place(memory.epk)
        self._ids[GetIdType.ASCII_TEXT] = place(self.text)
        self._ids[GetIdType.FILENAME] = place(a2l_name)
        for number in sorted(self.events):
            self._event_names[number] = place(self.events[number].name)
        if len(blob) > RESERVED_END:
            raise ValueError("the slave's texts do not fit the reserved address range")
        self._info = bytes(blob)
        self.connected = False
        self._mta = 0
        self._lists: list[_DaqList] = []
        self._alloc = _Alloc.FREED
        self._ptr: list[int] | None = None
        self._by_event: dict[int, tuple[_DaqList, ...]] = {}
        self.requests = 0
        self.errors = 0
        self.dtos = 0
        self.daq_errors = 0
        self._handlers: dict[int, Callable[[bytes], bytes]] = {
            Cmd.CONNECT: self._connect,
            Cmd.DISCONNECT: self._disconnect,
            Cmd.GET_STATUS: self._get_status,
            Cmd.SYNCH: self._synch,
            Cmd.GET_COMM_MODE_INFO: self._get_comm_mode_info,
            Cmd.GET_ID: self._get_id,
            Cmd.SET_MTA: self._set_mta,
            Cmd.UPLOAD: self._upload,
            Cmd.SHORT_UPLOAD: self._short_upload,
            Cmd.DOWNLOAD: self._download,
            Cmd.FREE_DAQ: self._free_daq,
            Cmd.ALLOC_DAQ: self._alloc_daq,
            Cmd.ALLOC_ODT: self._alloc_odt,
            Cmd.ALLOC_ODT_ENTRY: self._alloc_odt_entry,
            Cmd.SET_DAQ_PTR: self._set_daq_ptr,
            Cmd.WRITE_DAQ: self._write_daq,
            Cmd.SET_DAQ_LIST_MODE: self._set_daq_list_mode,
            Cmd.GET_DAQ_LIST_MODE: self._get_daq_list_mode,
            Cmd.CLEAR_DAQ_LIST: self._clear_daq_list,
            Cmd.START_STOP_DAQ_LIST: self._start_stop_daq_list,
            Cmd.START_STOP_SYNCH: self._start_stop_synch,
            Cmd.GET_DAQ_PROCESSOR_INFO: self._get_daq_processor_info,
            Cmd.GET_DAQ_RESOLUTION_INFO: self._get_daq_resolution_info,
            Cmd.GET_DAQ_EVENT_INFO: self._get_daq_event_info,
        }

    # -- the two entry points ----------------------------------------------------------------

    @property
    def daq_running(self) -> bool:
        return bool(self._by_event)

    def handle(self, request: bytes) -> bytes | None:
        """The response to one command packet; None when no response is due (any command but
        CONNECT before CONNECT)."""
        if not request:
            if not self.connected:
                return None
            self.errors += 1
            return xcp.error_packet(Err.CMD_SYNTAX)
        cmd = request[0]
        if not self.connected and cmd != Cmd.CONNECT:
            return None
        self.requests += 1
        handler = self._handlers.get(cmd)
        try:
            if handler is None:
                raise XcpRequestError(Err.CMD_UNKNOWN)
            if len(request) > self.config.max_cto:
                raise XcpRequestError(Err.CMD_SYNTAX)
            return handler(bytes(request))
        except XcpRequestError as exc:
            self.errors += 1
            LOG.debug("%s: XCP 0x%02X -> %s", self.memory.module, cmd, exc.code.name)
            return xcp.error_packet(exc.code)
        except struct.error:  # the request is shorter than its command's layout
            self.errors += 1
            return xcp.error_packet(Err.CMD_SYNTAX)
        except Exception:  # the node must outlive any request
            self.errors += 1
            LOG.exception("%s: XCP command 0x%02X failed", self.memory.module, cmd)
            return xcp.error_packet(Err.GENERIC)

    def event(self, channel: int, timestamp_ns: int) -> Sequence[bytes]:
        """The DAQ packets of every running list on ``channel`` for one occurrence at
        ``timestamp_ns`` (the node's clock; the DAQ timestamp is it in timestamp units, modulo
        2**32). Empty when nothing is measured on the channel."""
        lists = self._by_event.get(channel)
        if not lists:
            return _EMPTY
        ts = xcp.TIMESTAMP_DWORD.pack((timestamp_ns // self._ts_unit_ns) & 0xFFFFFFFF)
        out: list[bytes] = []
        for dl in lists:
            if dl.prescaler > 1:
                if dl.countdown:
                    dl.countdown -= 1
                    continue
                dl.countdown = dl.prescaler - 1
            plan = dl.plan
            if plan is None:
                continue
            try:
                plan.emit(ts, out)
            except Exception:  # a node's getter; the sample is lost, not the node
                self.daq_errors += 1
                if self.daq_errors == 1 or self.daq_errors % 1000 == 0:
                    LOG.warning(
                        "%s: DAQ sample failed (%d so far)", self.memory.module, self.daq_errors,
                        exc_info=True,
                    )  # fmt: skip
        self.dtos += len(out)
        return out

    # -- session ---------------------------------------------------------------------------

    def _reset_daq(self) -> None:
        self._lists = []
        self._alloc = _Alloc.FREED
        self._ptr = None
        self._by_event = {}

    def _connect(self, req: bytes) -> bytes:
        _, mode = xcp.REQ_CONNECT.unpack_from(req)
        if mode not in (0, 1):  # 0 normal, 1 user defined
            raise XcpRequestError(Err.OUT_OF_RANGE)
        self.connected = True
        self._mta = 0
        self._reset_daq()
        return xcp.RES_CONNECT.pack(
            Pid.RES,
            Resource.CAL_PAG | Resource.DAQ,
            xcp.CommModeBasic.OPTIONAL,  # Intel, byte granularity, no slave block mode
            self.config.max_cto,
            self.config.max_dto,
            xcp.PROTOCOL_LAYER_VERSION,
            xcp.TRANSPORT_LAYER_VERSION,
        )

    def _disconnect(self, _req: bytes) -> bytes:
        self._reset_daq()
        self.connected = False
        return bytes((Pid.RES,))

    def _get_status(self, _req: bytes) -> bytes:
        status = SessionStatus.DAQ_RUNNING if self.daq_running else 0
        return xcp.RES_GET_STATUS.pack(Pid.RES, int(status), 0, 0, 0)

    def _synch(self, _req: bytes) -> bytes:
        return xcp.error_packet(Err.CMD_SYNCH)

    def _get_comm_mode_info(self, _req: bytes) -> bytes:
        return xcp.RES_GET_COMM_MODE_INFO.pack(Pid.RES, 0, 0, 0, 0, xcp.DRIVER_VERSION)

    def _get_id(self, req: bytes) -> bytes:
        _, kind = xcp.REQ_GET_ID.unpack_from(req)
        place = self._ids.get(kind)
        if place is None:
            raise XcpRequestError(Err.OUT_OF_RANGE)
        address, length = place
        self._mta = address
        return xcp.RES_GET_ID.pack(Pid.RES, 0, length)  # mode 0: read it with UPLOAD

    # -- memory ------------------------------------------------------------------------------

    def _read(self, address: int, size: int) -> bytes:
        if size == 0:
            return b""
        if address < RESERVED_END:
            if address + size > len(self._info):
                raise XcpRequestError(Err.ACCESS_DENIED)
            return self._info[address : address + size]
        data = self.memory.read(address, size)
        if isinstance(data, Err):
            raise XcpRequestError(data)
        return data

    def _check_size(self, size: int) -> None:
        if size > self.config.max_cto - 1:  # no slave block mode
            raise XcpRequestError(Err.OUT_OF_RANGE)

    def _set_mta(self, req: bytes) -> bytes:
        _, ext, address = xcp.REQ_SET_MTA.unpack_from(req)
        if ext != 0:
            raise XcpRequestError(Err.OUT_OF_RANGE)
        self._mta = address
        return bytes((Pid.RES,))

    def _upload(self, req: bytes) -> bytes:
        _, size = xcp.REQ_UPLOAD.unpack_from(req)
        self._check_size(size)
        data = self._read(self._mta, size)
        self._mta += size
        return bytes((Pid.RES,)) + data

    def _short_upload(self, req: bytes) -> bytes:
        _, size, ext, address = xcp.REQ_SHORT_UPLOAD.unpack_from(req)
        if ext != 0:
            raise XcpRequestError(Err.OUT_OF_RANGE)
        self._check_size(size)
        data = self._read(address, size)
        self._mta = address + size
        return bytes((Pid.RES,)) + data

    def _download(self, req: bytes) -> bytes:
        _, size = xcp.REQ_DOWNLOAD.unpack_from(req)
        if size > self.config.max_cto - 2:
            raise XcpRequestError(Err.OUT_OF_RANGE)
        if len(req) < 2 + size:
            raise XcpRequestError(Err.CMD_SYNTAX)
        if self._mta < RESERVED_END and size:
            raise XcpRequestError(
                Err.WRITE_PROTECTED if self._mta < len(self._info) else Err.ACCESS_DENIED
            )
        err = self.memory.write(self._mta, req[2 : 2 + size])
        if err is not None:
            raise XcpRequestError(err)
        self._mta += size
        return bytes((Pid.RES,))

    # -- dynamic DAQ configuration ----------------------------------------------------------

    def _list(self, number: int) -> _DaqList:
        if number >= len(self._lists):
            raise XcpRequestError(Err.OUT_OF_RANGE)
        return self._lists[number]

    def _not_running(self) -> None:
        if self.daq_running:
            raise XcpRequestError(Err.DAQ_ACTIVE)

    def _free_daq(self, _req: bytes) -> bytes:
        self._reset_daq()
        return bytes((Pid.RES,))

    def _alloc_daq(self, req: bytes) -> bytes:
        _, count = xcp.REQ_ALLOC_DAQ.unpack_from(req)
        self._not_running()
        if self._alloc not in (_Alloc.FREED, _Alloc.DAQ):
            raise XcpRequestError(Err.SEQUENCE)
        if count > self.config.max_daq_lists:
            raise XcpRequestError(Err.MEMORY_OVERFLOW)
        self._lists = [_DaqList() for _ in range(count)]
        self._alloc = _Alloc.DAQ
        return bytes((Pid.RES,))

    def _alloc_odt(self, req: bytes) -> bytes:
        _, number, count = xcp.REQ_ALLOC_ODT.unpack_from(req)
        self._not_running()
        if self._alloc not in (_Alloc.DAQ, _Alloc.ODT):
            raise XcpRequestError(Err.SEQUENCE)
        dl = self._list(number)
        if sum(len(x.odts) for x in self._lists) + count > xcp.MAX_DAQ_PID + 1:
            raise XcpRequestError(Err.MEMORY_OVERFLOW)
        dl.odts.extend(_Odt() for _ in range(count))
        self._alloc = _Alloc.ODT
        return bytes((Pid.RES,))

    def _alloc_odt_entry(self, req: bytes) -> bytes:
        _, number, odt_number, count = xcp.REQ_ALLOC_ODT_ENTRY.unpack_from(req)
        self._not_running()
        if self._alloc not in (_Alloc.ODT, _Alloc.ENTRY):
            raise XcpRequestError(Err.SEQUENCE)
        dl = self._list(number)
        if odt_number >= len(dl.odts):
            raise XcpRequestError(Err.OUT_OF_RANGE)
        odt = dl.odts[odt_number]
        total = sum(len(o.entries) for x in self._lists for o in x.odts) - len(odt.entries)
        if total + count > self.config.max_odt_entries:
            raise XcpRequestError(Err.MEMORY_OVERFLOW)
        odt.entries = [None] * count
        self._alloc = _Alloc.ENTRY
        return bytes((Pid.RES,))

    def _set_daq_ptr(self, req: bytes) -> bytes:
        _, number, odt_number, entry = xcp.REQ_SET_DAQ_PTR.unpack_from(req)
        dl = self._list(number)
        if odt_number >= len(dl.odts) or entry >= len(dl.odts[odt_number].entries):
            raise XcpRequestError(Err.OUT_OF_RANGE)
        if dl.running:
            raise XcpRequestError(Err.DAQ_ACTIVE)
        self._ptr = [number, odt_number, entry]
        return bytes((Pid.RES,))

    def _odt_capacity(self, dl: _DaqList, odt_number: int) -> int:
        """Bytes of entries one ODT can carry in one DAQ packet."""
        capacity = self.config.max_dto - 1
        if odt_number == 0 and dl.timestamped:
            capacity -= TIMESTAMP_SIZE
        return capacity

    def _write_daq(self, req: bytes) -> bytes:
        _, bit_offset, size, ext, address = xcp.REQ_WRITE_DAQ.unpack_from(req)
        if self._ptr is None:
            raise XcpRequestError(Err.SEQUENCE)
        number, odt_number, index = self._ptr
        dl = self._lists[number]
        if dl.running:
            raise XcpRequestError(Err.DAQ_ACTIVE)
        odt = dl.odts[odt_number]
        if index >= len(odt.entries):
            raise XcpRequestError(Err.OUT_OF_RANGE)
        if bit_offset != xcp.NO_BIT_OFFSET or ext != 0:
            raise XcpRequestError(Err.OUT_OF_RANGE)
        if not 1 <= size <= self.config.max_entry_size:
            raise XcpRequestError(Err.OUT_OF_RANGE)
        if address < RESERVED_END or self.memory.span(address, size) is None:
            raise XcpRequestError(Err.ACCESS_DENIED)
        old = odt.entries[index]
        if odt.payload() - (old[1] if old else 0) + size > self._odt_capacity(dl, odt_number):
            raise XcpRequestError(Err.DAQ_CONFIG)
        odt.entries[index] = (address, size)
        self._ptr[2] += 1
        return bytes((Pid.RES,))

    def _set_daq_list_mode(self, req: bytes) -> bytes:
        _, mode, number, event, prescaler, priority = xcp.REQ_SET_DAQ_LIST_MODE.unpack_from(req)
        dl = self._list(number)
        if dl.running:
            raise XcpRequestError(Err.DAQ_ACTIVE)
        if mode & ~int(DaqListMode.TIMESTAMP):  # STIM, alternating, PID_OFF, DTO_CTR
            raise XcpRequestError(Err.OUT_OF_RANGE)
        if event not in self.events or prescaler == 0:
            raise XcpRequestError(Err.OUT_OF_RANGE)
        dl.mode, dl.event, dl.prescaler, dl.priority = mode, event, prescaler, priority
        return bytes((Pid.RES,))

    def _get_daq_list_mode(self, req: bytes) -> bytes:
        _, number = xcp.REQ_GET_DAQ_LIST_MODE.unpack_from(req)
        dl = self._list(number)
        current = DaqListState(0)
        if dl.selected:
            current |= DaqListState.SELECTED
        if dl.timestamped:
            current |= DaqListState.TIMESTAMP
        if dl.running:
            current |= DaqListState.RUNNING
        event = dl.event if dl.event is not None else 0
        return xcp.RES_GET_DAQ_LIST_MODE.pack(
            Pid.RES, int(current), event, dl.prescaler, dl.priority
        )

    def _clear_daq_list(self, req: bytes) -> bytes:
        _, number = xcp.REQ_CLEAR_DAQ_LIST.unpack_from(req)
        dl = self._list(number)
        dl.running = dl.selected = False
        dl.plan = None
        for odt in dl.odts:
            odt.entries = [None] * len(odt.entries)
        self._index_events()
        return bytes((Pid.RES,))

    # -- start and stop ---------------------------------------------------------------------

    def _first_pid(self, number: int) -> int:
        return sum(len(x.odts) for x in self._lists[:number])

    def _compile(self, number: int) -> _Plan:
        dl = self._lists[number]
        capacities = [self._odt_capacity(dl, j) for j in range(len(dl.odts))]
        return compile_plan(dl, self.memory, self._first_pid(number), capacities)

    def _start(self, number: int) -> None:
        dl = self._lists[number]
        dl.plan = self._compile(number)
        dl.countdown = 0
        dl.running = True

    def _index_events(self) -> None:
        by_event: dict[int, list[_DaqList]] = {}
        for dl in self._lists:
            if dl.running and dl.event is not None:
                by_event.setdefault(dl.event, []).append(dl)
        self._by_event = {k: tuple(v) for k, v in by_event.items()}

    def _start_stop_daq_list(self, req: bytes) -> bytes:
        _, mode, number = xcp.REQ_START_STOP_DAQ_LIST.unpack_from(req)
        if mode not in tuple(StartStopDaqListMode):
            raise XcpRequestError(Err.MODE_NOT_VALID)
        dl = self._list(number)
        if mode == StartStopDaqListMode.STOP:
            dl.running = False
        elif mode == StartStopDaqListMode.SELECT:
            self._compile(number)  # refuse a list that could not start
            dl.selected = True
        else:
            self._start(number)
        self._index_events()
        return xcp.RES_START_STOP_DAQ_LIST.pack(Pid.RES, self._first_pid(number))

    def _start_stop_synch(self, req: bytes) -> bytes:
        _, mode = xcp.REQ_START_STOP_SYNCH.unpack_from(req)
        if mode not in tuple(StartStopSynchMode):
            raise XcpRequestError(Err.MODE_NOT_VALID)
        if mode == StartStopSynchMode.STOP_ALL:
            for dl in self._lists:
                dl.running = dl.selected = False
        elif mode == StartStopSynchMode.START_SELECTED:
            if not self._lists:
                raise XcpRequestError(Err.DAQ_CONFIG)
            selected = [i for i, dl in enumerate(self._lists) if dl.selected]
            plans = [self._compile(i) for i in selected]  # all or none
            for i, plan in zip(selected, plans, strict=True):
                dl = self._lists[i]
                dl.plan, dl.countdown, dl.running, dl.selected = plan, 0, True, False
        else:
            for dl in self._lists:
                if dl.selected:
                    dl.running = dl.selected = False
        self._index_events()
        return bytes((Pid.RES,))

    # -- DAQ information --------------------------------------------------------------------

    def _get_daq_processor_info(self, _req: bytes) -> bytes:
        properties = (
            DaqProperties.CONFIG_TYPE_DYNAMIC
            | DaqProperties.PRESCALER_SUPPORTED
            | DaqProperties.TIMESTAMP_SUPPORTED
        )
        return xcp.RES_GET_DAQ_PROCESSOR_INFO.pack(
            Pid.RES,
            int(properties),
            len(self._lists),  # dynamic: MAX_DAQ = MIN_DAQ + the lists allocated now
            len(self.events),
            0,  # MIN_DAQ: no predefined lists
            xcp.daq_key_byte(),
        )

    def _get_daq_resolution_info(self, _req: bytes) -> bytes:
        cfg = self.config
        return xcp.RES_GET_DAQ_RESOLUTION_INFO.pack(
            Pid.RES,
            1,
            cfg.max_entry_size,
            1,
            0,  # no STIM
            xcp.timestamp_mode(TIMESTAMP_SIZE, cfg.timestamp_unit),
            cfg.timestamp_ticks,
        )

    def _get_daq_event_info(self, req: bytes) -> bytes:
        _, number = xcp.REQ_GET_DAQ_EVENT_INFO.unpack_from(req)
        ev = self.events.get(number)
        if ev is None:
            raise XcpRequestError(Err.OUT_OF_RANGE)
        cycle, unit = xcp.event_cycle_code(ev.cycle_ns)
        address, length = self._event_names[number]
        self._mta = address  # the master reads the name with UPLOAD
        return xcp.RES_GET_DAQ_EVENT_INFO.pack(
            Pid.RES,
            int(EventProperties.DAQ | EventProperties.CONSISTENCY_EVENT),
            0xFF,
            length,
            cycle,
            int(unit),
            ev.priority,
        )
