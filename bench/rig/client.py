"""The one client for a running bench (cantools' tester style): send a request frame, expect the
answering node's status page, send the same frame again every RESEND_S until that page arrives
or the timeout ends. bench set, get, fault, params, the live scenario runner and the fault
campaign of bench up all talk to the nodes through it, so this rule exists once.

Requests: BENCH_CTRL SET_STRATEGY and SET_PARAM (acknowledged in status page 2, AckCounter =
the frame's counter), GET_PARAM (answered in page 4), BENCH_FAULT (acknowledged in page 6 by
the node that sends the faulted frame). A blocking caller uses :meth:`BenchClient.request`; a
loop that reads the bus itself (bench up) submits a request and calls :meth:`BenchClient.recv`
in place of bus.recv(), which matches answers and resends what is due.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import can

from bench.contract import signals
from bench.contract.codec import FrameCodec
from bench.contract.dbc import BenchDatabase
from bench.contract.e2e import COUNTER_MODULO
from bench.contract.errors import BusError, ConfigError, NodeError
from bench.contract.faults import ALL_FRAMES, FaultSpec, encode_fault, parse_fault_spec
from bench.contract.params import param_spec
from bench.contract.protocol import ACK_TEXT, Ack, Command, Page, param_owner
from bench.runtime.receive import Receiver

RESEND_S = 0.5
"""A request not answered within this time is sent again (a datagram bus may lose frames)."""
DEFAULT_TIMEOUT_S = 2.0
"""How long a request waits for its answer unless told otherwise."""
POLL_S = 0.05
"""Longest wait in one bus.recv() while a blocking request waits."""


@dataclass(frozen=True)
class Request:
    """A frame and the status page that answers it: a page of `node`'s status message whose
    signals equal `accept`."""

    frame: can.Message
    node: str
    status: FrameCodec
    accept: Mapping[str, int]
    what: str = ""
    """What is asked, for messages (e.g. the fault spec)."""
    unanswered: str = "no answer"
    """How a timeout is told: "<unanswered> from NODE within T s (is it up?)"."""

    def answer(self, msg: can.Message) -> dict[str, float] | None:
        """The decoded page when msg answers this request, else None."""
        if msg.arbitration_id != self.status.frame_id:
            return None
        page = self.status.decode(msg)
        if page is not None and all(int(page.get(k, -1)) == v for k, v in self.accept.items()):
            return page
        return None


@dataclass
class Pending:
    """A request on its way: answered (page), given up (expired) or still waiting."""

    request: Request
    timeout_s: float
    deadline_s: float
    resend_at_s: float
    page: dict[str, float] | None = None
    expired: bool = False
    cancelled: bool = False

    @property
    def waiting(self) -> bool:
        return self.page is None and not self.expired and not self.cancelled

    def cancel(self) -> None:
        """Stop sending it again (e.g. its node died)."""
        self.cancelled = True


@dataclass
class BenchClient:
    """Requests to the nodes of a running bench over `bus`.

    transmit: how a frame goes out, called with the frame and what it asks for (default
    bus.send, a failure raising BusError); bench up passes its own, which also records the
    frame and keeps going when a send fails.
    """

    bus: can.BusABC
    db: BenchDatabase
    transmit: Callable[[can.Message, str], None] | None = None
    _pending: list[Pending] = field(default_factory=list, init=False, repr=False)
    _counter: int = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # Start from the clock, so that two short-lived clients in a row use other counters.
        self._counter = int(time.monotonic() * 1000) % COUNTER_MODULO
        self._ctrl = FrameCodec(self.db, signals.BENCH_CTRL)
        self._status = {
            node: FrameCodec(self.db, message)
            for node, message in signals.STATUS_MESSAGE_OF_NODE.items()
        }
        self._sender = {
            m.frame_id: (m.senders[0] if m.senders else "") for m in self.db.db.messages
        }
        self._receiver = Receiver(self.bus, "bench")

    # -- the rule ------------------------------------------------------------------------

    def next_counter(self) -> int:
        """The alive counter of the next request frame."""
        counter = self._counter
        self._counter = (counter + 1) % COUNTER_MODULO
        return counter

    def send(self, frame: can.Message, what: str = "") -> None:
        """Put one frame on the bus (no answer expected); `what` names it in messages."""
        if self.transmit is not None:
            self.transmit(frame, what)
            return
        try:
            self.bus.send(frame)
        except can.CanError as exc:
            name = what or self.db.db.get_message_by_frame_id(frame.arbitration_id).name
            raise BusError(f"could not send {name}: {exc}") from exc

    def submit(self, request: Request, timeout_s: float = DEFAULT_TIMEOUT_S) -> Pending:
        """Send the request's frame and keep it pending until answered or timeout_s passed."""
        self.send(request.frame, request.what)
        now = time.monotonic()
        pending = Pending(request, timeout_s, now + timeout_s, now + RESEND_S)
        self._pending.append(pending)
        return pending

    @property
    def bad_frames(self) -> int:
        """Frames the interface could not deliver so far (skipped and counted)."""
        return self._receiver.bad

    def recv(self, timeout_s: float) -> can.Message | None:
        """bus.recv() that also matches the frame against pending requests and sends again
        those whose answer is overdue; the frame is returned either way."""
        msg = self._receiver.recv(timeout_s)
        if msg is not None:
            for p in self._pending:
                if p.waiting:
                    p.page = p.request.answer(msg)
        self.service(time.monotonic())
        return msg

    def service(self, now: float) -> None:
        """Give up requests past their deadline, send again those due; forget settled ones."""
        if not self._pending:
            return
        for p in self._pending:
            if not p.waiting:
                continue
            if now >= p.deadline_s:
                p.expired = True
            elif now >= p.resend_at_s:
                self.send(p.request.frame, p.request.what)
                p.resend_at_s = now + RESEND_S
        self._pending = [p for p in self._pending if p.waiting]

    def request(self, request: Request, timeout_s: float = DEFAULT_TIMEOUT_S) -> dict[str, float]:
        """Send the request and wait for its answer; NodeError when none comes in timeout_s."""
        pending = self.submit(request, timeout_s)
        while pending.waiting:
            self.recv(POLL_S)
        if pending.page is None:
            raise NodeError(
                f"{request.unanswered} from {request.node} within {timeout_s:g} s (is it up?)"
            )
        return pending.page

    # -- bench control -------------------------------------------------------------------

    def _param_id(self, name: str) -> int:
        if name not in self.db.param_ids:
            raise ConfigError(
                f"unknown parameter {name!r}; choose from {', '.join(self.db.param_ids)}"
            )
        return self.db.param_ids[name]

    def _control(self, what: str, node: str, values: Mapping[str, float], **accept: int) -> Request:
        """A BENCH_CTRL request to `node`, answered by its page whose signals equal accept;
        AckCounter (when asked for) is the frame's own counter."""
        counter = self.next_counter()
        if "AckCounter" in accept:
            accept["AckCounter"] = counter
        frame = self._ctrl.encode(dict(values), counter)
        return Request(frame, node, self._status[node], accept, what)

    def strategy_request(self, name: str) -> Request:
        """The SET_STRATEGY request of a strategy (answered in CTRL's page 2); ConfigError for
        a name the DBC does not know. Send it with :meth:`request` or :meth:`submit` and judge
        the answer with :func:`refusal`."""
        if name not in self.db.strategy_ids:
            raise ConfigError(
                f"unknown strategy {name!r}; choose from {', '.join(self.db.strategy_ids)}"
            )
        values = {"Command": Command.SET_STRATEGY, "Strategy": self.db.strategy_ids[name]}
        return self._control(f"strategy={name}", "CTRL", values, Page=Page.ACK, AckCounter=0)

    def param_request(self, name: str, value: float) -> Request:
        """The SET_PARAM request of a runtime parameter (answered in its owner's page 2);
        ConfigError, before anything is sent, for an unknown name or a value out of range."""
        param_id = self._param_id(name)
        if not math.isfinite(value):
            raise ConfigError(f"value of {name} must be finite, got {value}")
        # Refused here, before anything is sent, with the range (bench.contract.params); the
        # owning node checks it again, as any receiver must.
        try:
            value = param_spec(name).check(value)
        except ConfigError as exc:
            raise ConfigError(f"refused before sending: {exc}") from None
        values = {"Command": Command.SET_PARAM, "ParamId": param_id, "ParamValue": value}
        return self._control(
            f"{name}={value:g}", param_owner(name), values,
            Page=Page.ACK, AckCounter=0, AckParamId=param_id,
        )  # fmt: skip

    def set_strategy(self, name: str, timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
        """Switch the controller's strategy; ConfigError if refused, NodeError if unanswered."""
        request = self.strategy_request(name)
        refused = refusal(request, self.request(request, timeout_s))
        if refused:
            raise ConfigError(refused)

    def set_param(self, name: str, value: float, timeout_s: float = DEFAULT_TIMEOUT_S) -> str:
        """Set a runtime parameter on its owning node; returns the node's name."""
        request = self.param_request(name, value)
        refused = refusal(request, self.request(request, timeout_s))
        if refused:
            raise ConfigError(refused)
        return request.node

    def expect_page(
        self, node: str, page: int, timeout_s: float = DEFAULT_TIMEOUT_S
    ) -> dict[str, float]:
        """The next status page `page` of `node` that passes its CRC, without asking for it
        (cantools tester's expect); NodeError when none comes within timeout_s."""
        status = self._status[node]
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            msg = self.recv(min(POLL_S, left))
            if msg is None or msg.arbitration_id != status.frame_id or msg.is_extended_id:
                continue
            values = status.decode(msg)
            if values is not None and status.crc_ok(msg) and int(values["Page"]) == page:
                return values
        raise NodeError(f"no status page {page} from {node} within {timeout_s:g} s (is it up?)")

    def strategy(self, timeout_s: float = DEFAULT_TIMEOUT_S) -> str:
        """The controller's present strategy, from its next acknowledgement page (page 2)."""
        sid = int(self.expect_page("CTRL", Page.ACK, timeout_s)["Strategy"])
        names = {v: k for k, v in self.db.strategy_ids.items()}
        return names.get(sid, str(sid))

    def get_param(self, name: str, timeout_s: float = DEFAULT_TIMEOUT_S) -> float:
        """The present value of a runtime parameter (NaN when the node's model has none)."""
        param_id = self._param_id(name)
        values = {"Command": Command.GET_PARAM, "QueryParamId": param_id}
        request = self._control(
            f"get {name}", param_owner(name), values, Page=Page.PARAM, ParamId=param_id
        )
        return float(self.request(request, timeout_s)["ParamValue"])

    # -- faults --------------------------------------------------------------------------

    def fault_sender(self, spec: FaultSpec) -> str | None:
        """The DBC sender of the frame a frame fault names (None for `clear` of everything and
        for the markers kill/pause/resume/flood)."""
        if not spec.is_frame_fault or spec.frame_id == ALL_FRAMES:
            return None
        return self._sender.get(spec.frame_id)

    def fault_request(self, spec: FaultSpec) -> tuple[can.Message, Request | None]:
        """The BENCH_FAULT frame of a spec and, when a node with a status sends the faulted
        frame, the request that waits for its acknowledgement (page 6)."""
        counter = self.next_counter()
        frame = encode_fault(self.db, spec, counter)
        node = self.fault_sender(spec)
        if node not in self._status:
            return frame, None
        accept = {"Page": Page.FAULT, "FaultAckCounter": counter, "FaultAckFrameId": spec.frame_id}
        return frame, Request(
            frame, node, self._status[node], accept, spec.text, "no acknowledgement"
        )

    def inject_fault(self, spec: FaultSpec, timeout_s: float = DEFAULT_TIMEOUT_S) -> str | None:
        """Send a BENCH_FAULT; where a node with a status sends the faulted frame, wait for its
        acknowledgement and return that node's name (NodeError when none comes)."""
        frame, request = self.fault_request(spec)
        if request is None:
            self.send(frame, spec.text)
            return None
        self.request(request, timeout_s)
        return request.node


def refusal(request: Request, page: Mapping[str, float]) -> str:
    """ "" when the page acknowledges the request OK, else the one-line refusal
    ("CTRL refused strategy=bogus: bad value")."""
    result = int(page["AckResult"])
    if result == Ack.OK:
        return ""
    return f"{request.node} refused {request.what}: {ACK_TEXT.get(result, result)}"


def immediate_fault(text: str, db: BenchDatabase) -> FaultSpec:
    """A fault that acts now (`bench fault`, scenario faults): ACTION[+DURATION], the grammar of
    bench.contract.faults without the '@TIME' part; ConfigError otherwise."""
    if "@" in text:
        raise ConfigError(f"fault {text!r}: bench fault acts now; leave out '@TIME'")
    action, _, duration = text.partition("+")  # pause:NODE+2s, flood+1s: a duration, no start
    return parse_fault_spec(f"{action}@0" + (f"+{duration}" if duration else ""), db)


def add_client_arguments(parser: argparse.ArgumentParser, waits_for: str) -> None:
    """The options of a command that talks to a running bench through this client: --timeout
    (the wait for each answer, described as `waits_for`), --dbc and python-can's bus options."""
    from bench.runtime.args import positive_float
    from bench.runtime.bus import add_bus_arguments

    parser.add_argument(
        "--timeout",
        type=positive_float,
        default=DEFAULT_TIMEOUT_S,
        help=f"{waits_for}, s ({DEFAULT_TIMEOUT_S:g})",
    )
    parser.add_argument("--dbc", help="DBC file (default: dbc/suspension.dbc or $BENCH_DBC)")
    add_bus_arguments(parser)
