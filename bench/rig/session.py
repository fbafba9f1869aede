"""One run of the HIL rig (`bench up`): start the plant, ECU and controller as processes on one
bus, wait for each heartbeat, watch them with a live status view, carry out the fault campaign
and the restart policy, stop them gracefully, print a summary.

Supervision (bench.rig.supervisor): with the on-failure restart policy a node that ended is
started again (bounded, with backoff) while the others keep running. The exit code is 1 when a
node died that the bench did not kill itself (even if it was restarted), 0 otherwise; bad input
and a failed recording are BenchErrors (exit 2 in the CLI).

Recording (options.record): through bench.rig.recorder.RecordSink, flushed at least every
0.5 s, so a SIGKILL of bench up loses at most that much; a write error (full disk) stops the
run, the summary is printed, then the RecordingError is raised.
"""

from __future__ import annotations

import contextlib
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from bench.contract.protocol import NODES
from bench.rig.live_view import PIPED_EVERY_S, TTY_EVERY_S, TerminalView, enum_name
from bench.rig.supervisor import RestartPolicy
from bench.runtime.stop_signal import stop_on_signals

if TYPE_CHECKING:
    import can

    from bench.contract.dbc import BenchDatabase
    from bench.contract.faults import FaultSpec
    from bench.rig.campaign import FaultCampaign
    from bench.rig.recorder import RecordSink
    from bench.rig.supervisor import NodeProcess
    from bench.runtime.bus import BusConfig

DEFAULT_ROAD = "sine:amp=0.01,freq=1.3"
"""The road of the rig unless told otherwise: the paper's 1 cm sine at 1.3 Hz."""
HEARTBEAT_S = 0.1
"""Period of bench up's own BENCH_STATUS heartbeat."""
AFTER_DEATH_S = 0.5
"""After a node died, the bus is still read this long, so the others' reaction is on record."""
PUMP_BUDGET_S = 0.05
"""Longest time one pass of bench up's loop takes frames off the bus before it looks at the
clock again (duration, heartbeat, fault schedule); the frames left wait in the socket."""
FINAL_DRAIN_S = 3.0
"""At the end of a run, the longest time bench up takes the frames still in the socket."""


@dataclass(frozen=True)
class RigOptions:
    """What one run of the rig is asked to do (the options of `bench up`)."""

    strategy: str = "skyhook"
    road: str | None = DEFAULT_ROAD
    """None: the plant's default (DEFAULT_ROAD; with an FMU that makes its own road, that)."""
    sensors: str = "realistic"
    seed: int = 1
    duration_s: float | None = None
    """None: until interrupted. With lockstep: simulated time."""
    left_out: frozenset[str] = frozenset()
    """Nodes not started (an external node takes their place)."""
    lockstep: bool = False
    record: Path | None = None
    trace: Path | None = None
    publish_truth: bool = False
    fmu: Path | None = None
    """An FMI co-simulation FMU as the plant (passed to rt_plant --fmu)."""
    fmu_map: Path | None = None
    """Its map (rt_plant --fmu-map); None: the map the FMU carries."""
    log_dir: Path | None = None
    """Folder of the node logs; default bench-results/up-<time>/."""
    startup_timeout_s: float = 30.0
    stop_timeout_s: float = 3.0
    view_every_s: float | None = None
    """Live view period (s); None: 1 s on a TTY, 5 s piped (bench.rig.live_view)."""
    quiet: bool = False
    faults: Sequence[str] = ()
    """Fault specs with their time (bench.contract.faults)."""
    restart: RestartPolicy = field(default_factory=RestartPolicy)
    node_args: Sequence[str] = ()
    """Extra arguments for every node process."""
    args_of_node: Mapping[str, Sequence[str]] = field(default_factory=dict)
    """Extra arguments per node (PLANT, ECU, CTRL)."""
    dbc: str | None = None
    vehicle: str = "quarter"
    """quarter or full: the DBC must describe it (full without dbc: dbc/full_car_fd.dbc)."""
    force: bool = False
    """Start even when another bench's heartbeats are heard on the bus."""


SUMMARY_INDENT = " " * 8
"""Continuation lines of a summary row (rows are wrapped at live_view.WIDTH columns)."""


def wrapped(row: str) -> str:
    """A summary row: its lines (a row breaks between its groups of figures) indented under
    the first, each wrapped at word boundaries within live_view.WIDTH columns should it be
    longer (a long reason, many restarts)."""
    import textwrap

    from bench.rig.live_view import WIDTH

    first, *rest = row.split("\n")
    lines = [first, *(SUMMARY_INDENT + line for line in rest)]
    return "\n".join(
        textwrap.fill(line, WIDTH, subsequent_indent=SUMMARY_INDENT, break_long_words=False,
                      break_on_hyphens=False)
        for line in lines
    )  # fmt: skip


def run_rig(
    options: RigOptions,
    config: BusConfig,
    out: TextIO | None = None,
    err: TextIO | None = None,
    before_start: Callable[[], None] | None = None,
) -> int:
    """Run the rig until the duration ends, SIGINT/SIGTERM, or a node dies; returns the exit
    code (0, or 1 when a node died that the bench did not kill). Bad options raise ConfigError
    before any process starts; a failed recording raises RecordingError after the summary.
    ``before_start`` is called once the options and the bus are checked, before any node
    starts (bench up prints its set-up warnings there)."""
    from bench.contract.dbc import load_database
    from bench.contract.errors import ConfigError
    from bench.contract.faults import parse_fault_spec
    from bench.rig.recorder import check_output_path
    from bench.runtime.bus import for_fd, open_bus, require_fd
    from controller.strategies import STRATEGY_NAMES
    from rt_plant.road import make_road

    out = out or sys.stdout
    err = err or sys.stderr
    db = load_database(options.dbc, vehicle=options.vehicle)
    if db.vehicle == "full":
        _check_full_car(options, db)
    elif options.strategy not in STRATEGY_NAMES:
        raise ConfigError(
            f"unknown strategy {options.strategy!r}; choose from {', '.join(STRATEGY_NAMES)}"
        )
    elif options.road is not None:
        make_road(options.road)  # a bad spec fails here, in one line, before any process starts
    if options.fmu_map is not None and options.fmu is None:
        raise ConfigError("--fmu-map needs --fmu")
    config = for_fd(config, db.is_fd)
    schedule = [parse_fault_spec(text, db) for text in options.faults]
    for spec in schedule:
        if spec.node is not None and spec.node in options.left_out:
            raise ConfigError(f"fault {spec.text!r}: node {spec.node} is left out (--without)")
    if config.fell_back:
        print(
            "bench up: no vcan0 here (no SocketCAN in this kernel, or vcan0 not set up)\n"
            "bench up: using udp_multicast between this host's processes "
            "(scripts/setup_vcan.sh sets up vcan0)",
            file=err,
        )
    if options.record is not None:
        check_output_path(options.record)
    bus = open_bus(config)
    try:
        if db.is_fd:
            require_fd(bus, config, db.path.name)
        if not options.force:
            _refuse_a_running_bench(bus, db, config, options.left_out)
    except BaseException:
        bus.shutdown()
        raise

    if before_start is not None:
        before_start()
    stop_signals = stop_on_signals()
    return _Session(options, config, db, bus, schedule, out, err, stop_signals).run()


def _check_full_car(options: RigOptions, db: BenchDatabase) -> None:
    """The full car's options, in one line each before any process starts: its strategy (one
    law or four FL/FR/RL/RR), its wheel-road spec, its truth frames, and what it does not have
    yet."""
    from bench.contract.errors import ConfigError
    from controller.full_car_node import corner_strategies
    from rt_plant.full_car_node import wheel_roads

    corner_strategies(options.strategy, db)
    wheel_roads(options.road)
    if options.fmu is not None:
        raise ConfigError("--fmu is a quarter-car plant; it does not apply to --vehicle full")
    if options.publish_truth and not db.truth_messages():
        raise ConfigError(f"--publish-truth: {db.path.name} has no PLANT_TRUTH frame")


def _refuse_a_running_bench(
    bus: can.BusABC, db: BenchDatabase, config: BusConfig, left_out: frozenset[str]
) -> None:
    """BusError when a bench is active on the bus: within one listening window, the heartbeat
    of another bench up, or of a node this run will start (bench.runtime.presence). The nodes
    left out (--without) are expected to be on the bus already: an external controller."""
    from bench.contract.errors import BusError
    from bench.runtime.presence import heard_heartbeats, listen_window_s

    window_s = listen_window_s(db)
    ours = [n for n in NODES if n not in left_out]
    heard = heard_heartbeats(bus, db, [*ours, "BENCH"], window_s)
    if heard:
        raise BusError(
            f"a bench is already running on {config.describe()} (heartbeats of "
            f"{', '.join(sorted(heard))} heard in {window_s:.2f} s); stop it, use another "
            "channel or port, or pass --force"
        )


class _Session:
    """The state of one run: bus, view, recording, nodes, fault campaign, restarts."""

    def __init__(
        self,
        options: RigOptions,
        config: BusConfig,
        db: BenchDatabase,
        bus: can.BusABC,
        schedule: list[FaultSpec],
        out: TextIO,
        err: TextIO,
        stop_signals: list[str] | None = None,
    ) -> None:
        from bench.rig.status_view import BusView
        from bench.runtime.receive import Receiver

        self.options = options
        self.config = config
        self.db = db
        self.bus = bus
        self.schedule = schedule
        self.out = out
        self.err = err
        self.terminal = TerminalView(out, out.isatty() and not options.quiet)
        self.view = BusView(db)
        self.stop_signals = stop_signals if stop_signals is not None else []
        """Signals that asked the rig to stop, first one first."""
        self.totals_paths: dict[str, Path] = {}
        """Where each node writes its counters in full at exit (--exit-report)."""
        self._receiver = Receiver(bus, "bench up")
        """Reads the bus while no fault campaign does (the campaign's client has its own)."""
        self.recorder: RecordSink | None = None
        self.nodes: list[NodeProcess] = []
        self.campaign: FaultCampaign | None = None
        self.restart_at: dict[str, float] = {}
        self.node_died = False
        """The run ended because a node died (and was not restarted)."""
        self.t0 = time.monotonic()
        self.pump_cut_short = 0
        """Times the bus had more frames waiting than PUMP_BUDGET_S could take (the rest
        waited for the next pump)."""

    def say(self, text: str) -> None:
        self.terminal.clear()  # a message goes above the live block, which is drawn again
        print(f"bench up: {text}", file=self.err)

    def record(self, msg: can.Message) -> None:
        if self.recorder is not None:
            self.recorder(msg)

    # -- the run -------------------------------------------------------------------------

    def run(self) -> int:
        from bench.contract.errors import BenchError
        from bench.rig.campaign import FaultCampaign
        from bench.rig.recorder import RecordingError, RecordSink
        from bench.rig.supervisor import stop_all

        options = self.options
        record_error: BenchError | None = None
        try:
            if options.record is not None:
                self.recorder = RecordSink(options.record)
            log_dir = options.log_dir or Path("bench-results") / datetime.now().strftime(
                "up-%Y%m%d-%H%M%S"
            )
            self._start_nodes(log_dir)
            self.campaign = FaultCampaign(
                self.db, self.bus, {n.name: n for n in self.nodes}, self.schedule,
                bus_argv=self.config.to_argv(), log_dir=log_dir, record=self.record,
                say=self.say,
            )  # fmt: skip
            log_dir.mkdir(parents=True, exist_ok=True)
            try:
                self._wait_for_heartbeats()
                outcome = self._watch()
            except RecordingError as exc:
                record_error = exc  # the recording failed: stop the rig, then report it
                outcome = "recording failed"
                self.recorder = None
        except KeyboardInterrupt:
            by = f" ({self.stop_signals[0]})" if self.stop_signals else ""
            outcome = f"interrupted{by}"
        finally:
            if self.campaign is not None:
                self.campaign.stop_floods()

            # Keep reading while the nodes stop: their last status frames go to view and record.
            def _while_stopping() -> None:
                with contextlib.suppress(BenchError):
                    self._pump(0.02, with_campaign=False)

            stop_all(self.nodes, options.stop_timeout_s, _while_stopping, self.say)
            # The nodes are gone: what still waits in the socket is the end of the run (their
            # last frames and status pages). Take it all, at most FINAL_DRAIN_S, before the
            # recording closes (the pump's budget left it behind, so recordings lacked up to a
            # few hundred of the frames the nodes had counted).
            with contextlib.suppress(BenchError):
                end = time.monotonic() + FINAL_DRAIN_S
                while time.monotonic() < end:
                    before = self.view.frames
                    self._pump(0.05, with_campaign=False)
                    if self.view.frames == before:
                        break
            if self.recorder is not None:
                self.recorder.close()
            self.bus.shutdown()
        self.terminal.clear()
        print(self.summary(outcome), file=self.out)
        if record_error is not None:
            raise record_error
        return 1 if self.node_died or any(n.failed for n in self.nodes) else 0

    def _start_nodes(self, log_dir: Path) -> None:
        from bench.rig.supervisor import NodeProcess, child_env, node_argv

        o = self.options
        # --force: each node would otherwise listen for a twin of itself for 3.5 status cycles
        # (0.35 s) before it starts; run_rig has listened for all of them (and for another
        # bench up) just before, or was told not to (bench up --force).
        common = ["--dbc", str(self.db.path), "--force"] + (["--lockstep"] if o.lockstep else [])
        options = {
            "PLANT": [
                *(["--road", o.road] if o.road is not None else []),
                *(["--fmu", str(o.fmu.resolve())] if o.fmu is not None else []),
                *(["--fmu-map", str(o.fmu_map.resolve())] if o.fmu_map is not None else []),
                "--sensors", o.sensors, "--seed", str(o.seed),
                *(["--trace", str(o.trace)] if o.trace else []),
                *(["--publish-truth"] if o.publish_truth else []),
                *(["--duration", str(o.duration_s)] if o.lockstep and o.duration_s else []),
            ],
            "ECU": [],
            "CTRL": ["--strategy", o.strategy],
        }  # fmt: skip
        env = child_env()
        for name in NODES:
            if name in o.left_out:
                continue
            extra = [*o.node_args, *o.args_of_node.get(name, ())]
            report = log_dir / f"{name.lower()}-totals.json"
            self.totals_paths[name] = report
            report.unlink(missing_ok=True)
            argv = node_argv(
                name,
                self.config.to_argv(),
                [*common, *options[name], "--exit-report", str(report), *extra],
            )
            node = NodeProcess(name, argv, log_dir / f"{name.lower()}.log")
            node.start(env)
            self.nodes.append(node)
        self.say(f"bus {self.config.describe()}")
        self.say(
            "nodes "
            + ", ".join(f"{n.name} (pid {n.process.pid if n.process else '-'})" for n in self.nodes)
            + (f"; without {', '.join(sorted(o.left_out))}" if o.left_out else "")
        )
        self.say(f"logs in {log_dir}/")

    def _pump(self, timeout_s: float, with_campaign: bool = True) -> None:
        """Take the waiting frames (waiting up to timeout_s for the first) into the view and
        the recording; with the campaign, its acknowledgements and requests too. At most
        PUMP_BUDGET_S of them: the rest wait for the next call, so a bus faster than bench up
        can decode (hostile traffic and a flood on a loaded machine) delays the view but never
        stops the loop (the duration, the heartbeat, the fault schedule, restarts). Without
        the bound a 90 s soak ran on for minutes."""
        campaign = self.campaign if with_campaign else None
        recv = campaign.recv if campaign is not None else self._receiver.recv
        msg = recv(timeout_s)
        budget_end = time.monotonic() + PUMP_BUDGET_S
        while msg is not None:
            if time.monotonic() > budget_end:
                self.pump_cut_short += 1
                self._feed_one(msg, campaign)
                break
            self._feed_one(msg, campaign)
            msg = recv(0.0)
        if self.recorder is not None:
            self.recorder.maybe_flush()

    def _feed_one(self, msg: can.Message, campaign: FaultCampaign | None) -> None:
        """One frame into the view and the recording (and the campaign's requests)."""
        self.view.feed(msg)
        own = campaign is not None and msg.arbitration_id == campaign.fault_id
        if own and campaign is not None and campaign.heard_own(msg):
            return  # already on record, and not a request from someone else
        self.record(msg)
        if own and campaign is not None:
            campaign.on_request(msg)

    def _wait_for_heartbeats(self) -> None:
        from bench.contract.errors import NodeError

        timeout_s = self.options.startup_timeout_s
        deadline = time.monotonic() + timeout_s
        while True:
            self._pump(0.05)
            missing = [n for n in self.nodes if self.view.nodes[n.name].last_seen_s is None]
            if not missing:
                self.t0 = time.monotonic()
                if self.campaign is not None:
                    self.campaign.t0 = self.t0
                return
            for n in self.nodes:
                if n.poll() is not None:
                    raise NodeError(
                        f"node {n.name} did not come up ({n.describe_exit()}): {n.last_log_line()}"
                    )
            if time.monotonic() > deadline:
                names = ", ".join(n.name for n in missing)
                raise NodeError(
                    f"no heartbeat from {names} within {timeout_s:g} s "
                    f"(logs: {missing[0].log_path})"
                )

    def _watch(self) -> str:
        """Run until the duration ends, Ctrl-C, or a node dies. Returns what ended the run."""
        from bench.contract import signals
        from bench.contract.codec import FrameCodec

        o = self.options
        status_codec = FrameCodec(self.db, signals.BENCH_STATUS)
        start = self.t0
        every_s = o.view_every_s or (TTY_EVERY_S if self.terminal.tty else PIPED_EVERY_S)
        next_view = start + every_s
        next_status = start
        lockstep_plant = o.lockstep and any(n.name == "PLANT" for n in self.nodes)
        while True:
            self._pump(0.02)
            now = time.monotonic()
            if self.campaign is not None:
                self.campaign.service(now)
            self._restart_due(now)
            if now >= next_status:
                self.bus.send(
                    status_codec.encode(
                        {
                            "Page": 0,
                            "NodeState": 1,
                            "Flags": 0,
                            "StepCount": int((now - start) * 10),
                            "Overruns": 0,
                        }
                    )
                )
                next_status += HEARTBEAT_S
                if next_status <= now:
                    next_status = now + HEARTBEAT_S
            for n in self.nodes:
                if n.name in self.restart_at or n.end_handled:
                    continue
                code = n.poll()
                if code is None:
                    continue
                if lockstep_plant and n.name == "PLANT" and code == 0:
                    return "plant finished its lockstep run"
                n.end_handled = True
                if self._on_death(n, now):
                    continue
                self.say(
                    f"error: node {n.name} died ({n.describe_exit()}) after "
                    f"{now - start:.1f} s: {n.last_log_line()}"
                )
                # Keep listening a moment so the others' reaction (ECU fail-safe) is on record.
                end = time.monotonic() + AFTER_DEATH_S
                while time.monotonic() < end:
                    self._pump(0.02, with_campaign=False)
                self.node_died = True
                return f"node {n.name} died"
            if not o.lockstep and o.duration_s is not None and now - start >= o.duration_s:
                return f"duration {o.duration_s:g} s reached"
            if not o.quiet and now >= next_view:
                next_view += every_s
                self._show(now - start)

    # -- supervision ---------------------------------------------------------------------

    def _on_death(self, node: NodeProcess, now: float) -> bool:
        """A node ended during the run; True when the run goes on (a restart is due, or the
        bench killed it on purpose)."""
        how = node.describe_exit() + (" (bench)" if node.killed_by_bench else "")
        policy = self.options.restart
        delay = policy.delay_s(node.restarts)
        if delay is not None:
            self.restart_at[node.name] = now + delay
            self.say(
                f"node {node.name} ended ({how}) after {now - self.t0:.1f} s; "
                f"restarting in {delay:g} s ({node.restarts + 1}/{policy.max_restarts})"
            )
            return True
        if node.killed_by_bench:
            self.say(
                f"node {node.name} ended ({how}) after {now - self.t0:.1f} s; "
                "not restarted (--restart never)"
            )
            return True
        return False

    def _restart_due(self, now: float) -> None:
        by_name = {n.name: n for n in self.nodes}
        for name, at in list(self.restart_at.items()):
            if now >= at:
                del self.restart_at[name]
                node = by_name[name]
                node.restart()
                pid = node.process.pid if node.process is not None else "-"
                text = f"restart {name} (pid {pid}) after {node.deaths[-1]}, #{node.restarts}"
                if self.campaign is not None:
                    self.campaign.note(now, text)

    # -- what it shows -------------------------------------------------------------------

    def _show(self, elapsed_s: float) -> None:
        from bench.rig import live_view

        procs = {n.name: n for n in self.nodes}
        processes = {
            name: "alive" if proc.alive else proc.describe_exit() for name, proc in procs.items()
        }
        now = time.monotonic()
        block = live_view.rows(self.view, processes, elapsed_s, now)
        self.terminal.show(block, live_view.compact_line(self.view, elapsed_s))

    def _node_figures(self, name: str, proc: NodeProcess) -> str:
        """A node's figures for the summary: its exit report (every counter in full) when it
        wrote one, else its last heartbeat (a saturated field reads ">= MAX"); a node that
        died says so instead of showing values from before its death."""
        import json

        from bench.contract.signals import NodeState

        path = self.totals_paths.get(name)
        totals = None
        if path is not None and path.exists():
            with contextlib.suppress(OSError, ValueError):
                totals = json.loads(path.read_text())
        if isinstance(totals, dict):
            failsafe = totals.get("failsafe_reason")
            since = totals.get("failsafe_since_s")
            return (
                f"steps {totals['steps']}, overruns {totals['overruns']}, "
                f"rx errors {totals['rx_errors']} (undecodable {totals['rx_undecodable']})\n"
                f"lateness max {totals['lateness_max_us']:.0f} us p99 "
                f"{totals['lateness_p99_us']:.0f} us, turnaround p50 "
                f"{totals['turnaround_p50_ms']:.1f} ms p99 {totals['turnaround_p99_ms']:.1f} ms, "
                f"last state {totals['state']}"
                + (
                    f"\nFAILSAFE since t = {since:.3f} s: {failsafe}"
                    if failsafe and isinstance(since, int | float)
                    else (f"\nFAILSAFE: {failsafe}" if failsafe else "")
                )
            )
        nv = self.view.nodes[name]
        if nv.last_seen_s is None:
            return "no heartbeat"
        if proc.poll() not in (0, None):
            return "no exit report (it died); its heartbeats stopped"
        last = enum_name(NodeState, nv.value("NodeState"), "")
        return (
            f"from its last heartbeat: steps {int(nv.value('StepCount'))}, overruns "
            f"{nv.text('Overruns')}, rx errors {nv.text('RxErrors')}\n"
            f"lateness max {nv.worst_lateness_us:.0f} us p99 {nv.text('LatenessP99')} us, "
            f"turnaround p50 {nv.text('TurnaroundP50', '.1f')} ms p99 "
            f"{nv.text('TurnaroundP99', '.1f')} ms, last state {last}"
        )

    def summary(self, outcome: str) -> str:
        """The summary printed at the end: how each node ended, its figures, key signals."""

        view = self.view
        procs = {n.name: n for n in self.nodes}
        lines = [f"bench up summary: {outcome}"]
        for name in NODES:
            proc = procs.get(name)
            if proc is None:
                lines.append(f"  {name:<5} left out")
                continue
            restarts = f"restarts {proc.restarts} ({'; '.join(proc.deaths)}); "
            by_bench = "(killed by the bench) "
            lines.append(
                f"  {name:<5} {proc.describe_exit():<16} "
                + (by_bench if proc.killed_by_bench else "")
                + (restarts if proc.restarts else "")
                + self._node_figures(name, proc)
            )
        total = sum(view.state_counts) or 1
        hard_share = view.state_counts[0] / total
        failsafe_share = view.state_counts[3] / total
        lines.append(
            f"  signals (from sensor frames): a_B rms {view.body_accel.rms:.3f} m/s2, "
            f"F_z std {view.wheel_load.std:.1f} N, min {view.wheel_load.minimum:.1f} N;\n"
            f"damper HARD {hard_share:.0%} FAILSAFE {failsafe_share:.0%}; "
            f"strategy {view.strategy()}"
        )
        if math.isnan(view.body_accel.rms):
            lines.append("  no sensor frames were seen")
        undecodable = self._receiver.bad + (
            self.campaign.client.bad_frames if self.campaign is not None else 0
        )
        lines.append(
            f"  frames {view.frames}, undecodable {undecodable};\n"
            f"figures from E2E- and plausibility-checked frames: {view.screen.summary()}"
        )
        if self.pump_cut_short:
            lines.append(
                f"  the bus outran bench up {self.pump_cut_short} times (frames waited in the "
                "socket, which drops what overflows: these figures may miss frames)"
            )
        injected = self.campaign.injected if self.campaign is not None else []
        if injected:
            shown = injected if len(injected) <= 8 else [*injected[:8], "..."]
            lines.append(f"  faults injected: {len(injected)}: " + ", ".join(shown))
        return "\n".join(wrapped(line) for line in lines)
