"""`bench up`: the HIL rig. Starts the plant, ECU and controller as processes on one bus, waits
for each heartbeat, shows a live status view, and stops them gracefully at the end
(bench.rig.session).

Fault injection (`--fault SPEC`, repeatable; grammar in bench.contract.faults) is the campaign
of bench.rig.campaign: frame faults as BENCH_FAULT frames acknowledged by their node, cleared
after their duration; kill/pause/flood on the processes; kill and pause requests of other
senders (`bench fault kill:ecu`) carried out. Every injection is on the bus and in the
--record file.

Supervision: `--restart on-failure` starts a node that ended again (bounded, with backoff; see
bench.rig.supervisor) while the others keep running. Exit code 1 when a node died that the bench
did not kill itself (even if it was restarted), 2 for bad input or a failed recording.

Recording (`--record FILE`): bench.rig.recorder, flushed at least every 0.5 s, so a SIGKILL of
bench up loses at most that much; a write error (full disk) stops the run with one line and
exit code 2."""

from __future__ import annotations

import argparse
from pathlib import Path

MAX_RESTARTS = 100
"""The most restarts per node --max-restarts may ask for."""


def register(sub: argparse._SubParsersAction) -> None:
    from bench.rig.session import DEFAULT_ROAD
    from bench.rig.supervisor import DEFAULT_MAX_RESTARTS, RESTART_POLICIES
    from bench.runtime.args import DURATION_S, SEED, TIMEOUT_S, bounded
    from bench.runtime.bus import add_bus_arguments

    p = sub.add_parser(
        "up",
        help="run the HIL rig: plant, ECU and controller processes on one CAN bus",
        description="Start rt_plant, ecu_sim and controller on one bus (vcan0 where it exists, "
        "else udp_multicast on this host, or any python-can interface by flags), watch their "
        "heartbeats, show their status, stop them on Ctrl-C or after --duration.",
    )
    p.add_argument(
        "--vehicle",
        choices=("quarter", "full"),
        default="quarter",
        help="quarter: the paper's corner (default); full: the 7-DOF car on CAN FD "
        "(dbc/full_car_fd.dbc unless --dbc)",
    )
    p.add_argument("--duration", type=DURATION_S, help="run this many seconds, then stop")
    p.add_argument(
        "--strategy",
        default="skyhook",
        help="controller strategy (skyhook); full car: one law or four FL/FR/RL/RR joined by '/'",
    )
    p.add_argument(
        "--road", help=f"road spec ({DEFAULT_ROAD}); full car: a wheel-road spec (see bench sil)"
    )
    p.add_argument("--sensors", default="realistic", help="sensor profile: realistic or ideal")
    p.add_argument("--seed", type=SEED, default=1, help="sensor noise seed, >= 0 (1)")
    p.add_argument(
        "--without",
        action="append",
        default=[],
        metavar="NODE",
        help="leave a node out (plant, ecu, controller), e.g. for an external controller",
    )
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="deterministic mode: the plant steps only when the answer to its sample arrived; "
        "--duration is then simulated time",
    )
    p.add_argument("--record", type=Path, help="record the bus to this log (.log .blf .asc .csv)")
    p.add_argument("--trace", type=Path, help="plant: write its true outputs per step to CSV")
    p.add_argument(
        "--publish-truth",
        action="store_true",
        help="plant: send its true outputs as PLANT_TRUTH frames (for recordings and reports)",
    )
    p.add_argument(
        "--fmu",
        type=Path,
        metavar="FILE.fmu",
        help="plant: step this FMI co-simulation FMU instead of the built-in quarter car",
    )
    p.add_argument(
        "--fmu-map",
        type=Path,
        metavar="MAP.toml",
        help="plant: the FMU's map (default: the map the FMU carries)",
    )
    p.add_argument("--log-dir", type=Path, help="folder for node logs (default bench-results/)")
    p.add_argument("--startup-timeout", type=TIMEOUT_S, default=30.0, help="heartbeat wait, s (30)")
    p.add_argument(
        "--stop-timeout",
        type=bounded(0.0, 60.0, "s", low_open=True),
        default=3.0,
        help="graceful stop wait, s (3)",
    )
    p.add_argument(
        "--view-every",
        type=bounded(0.0, 60.0, "s", low_open=True),
        default=None,
        help="live view refresh, s (1 on a terminal; piped: one line of at most 100 "
        "characters every 5 s)",
    )
    p.add_argument("--quiet", action="store_true", help="no live view, only the summary")
    p.add_argument(
        "--force",
        action="store_true",
        help="start even when another bench's heartbeats are heard on this bus",
    )
    p.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="SPEC",
        help="inject a fault at a time, e.g. drop:SENS_ACCEL:0.3@5s, delay:DAMPER_STATE:30@4s+2s, "
        "substitute:DAMPER_CMD.PwmDuty:102.3@3s+1s, kill:controller@6s, pause:ecu@5s+500ms, "
        "flood:0x000@8s+1s (repeatable; times from when every node is up)",
    )
    p.add_argument(
        "--restart",
        choices=RESTART_POLICIES,
        default=RESTART_POLICIES[0],
        help="restart a node that died (bounded, with backoff) while the others keep running",
    )
    p.add_argument(
        "--max-restarts",
        type=int,
        default=DEFAULT_MAX_RESTARTS,
        help=f"restarts per node with --restart ({DEFAULT_MAX_RESTARTS})",
    )
    p.add_argument(
        "--node-arg",
        action="append",
        default=[],
        metavar="ARG",
        help="extra argument for every node process, e.g. --node-arg=--rt-priority=10",
    )
    for node in ("plant", "ecu", "ctrl"):
        p.add_argument(
            f"--{node}-arg",
            action="append",
            default=[],
            metavar="ARG",
            help=f"extra argument for the {node} process (repeatable)",
        )
    p.add_argument("--dbc", help="DBC file (default: dbc/suspension.dbc or $BENCH_DBC)")
    add_bus_arguments(p)
    p.set_defaults(run=run)


def _nodes_left_out(values: list[str]) -> frozenset[str]:
    from bench.contract.errors import ConfigError
    from bench.contract.protocol import NODE_OF_OPTION

    out = set()
    for value in values:
        for item in value.split(","):
            key = item.strip().lower()
            if key not in NODE_OF_OPTION:
                raise ConfigError(f"--without {item!r}: choose from plant, ecu, controller")
            out.add(NODE_OF_OPTION[key])
    return frozenset(out)


def _setup_warnings(args: argparse.Namespace) -> list[str]:
    """One line per legal but implausible part of the set-up (bench.sim.setup_check, and
    bench.sim.full_car_check for the full car), from a short SIL preview of the same road,
    sensors and strategy; a bad road or strategy is left to the rig's own checks (one line,
    exit 2). With --fmu there is no preview: it would judge the built-in plant, not the
    user's."""
    from bench.contract.errors import ConfigError

    if args.fmu is not None:
        return []
    try:
        warnings = _full_car_preview(args) if args.vehicle == "full" else _preview(args)
    except ConfigError:
        return []
    return [f"bench up: warning: {warning}" for warning in warnings]


class _SetupWarnings:
    """:func:`_setup_warnings` in a thread from construction on, printed by :meth:`print`: the
    preview (about 0.4 s for the quarter car and 1 s for the full car, imports included) runs
    while run_rig checks the options and listens for a running bench (0.35 s, mostly waiting),
    so the nodes start up to that much sooner. A rig refused before it starts prints none."""

    def __init__(self, args: argparse.Namespace) -> None:
        import threading

        self._lines: list[str] = []
        self._thread = threading.Thread(
            target=lambda: self._lines.extend(_setup_warnings(args)),
            name="set-up preview",
            daemon=True,
        )
        self._thread.start()

    def print(self) -> None:
        """Wait for the preview, then print its warnings on stderr."""
        import sys

        self._thread.join()
        for line in self._lines:
            print(line, file=sys.stderr)


def _preview(args: argparse.Namespace) -> list[str]:
    """The quarter car's set-up warnings."""
    from bench.contract.dbc import load_database
    from bench.rig.session import DEFAULT_ROAD
    from bench.sim.config import SilConfig
    from bench.sim.setup_check import PREVIEW_S, preview_warnings

    duration_s = min(args.duration or PREVIEW_S, PREVIEW_S)
    config = SilConfig(road=args.road or DEFAULT_ROAD, duration_s=duration_s, settle_s=0.0,
                       sensors=args.sensors, seed=args.seed)  # fmt: skip
    return preview_warnings(config, args.strategy, load_database(args.dbc))


def _full_car_preview(args: argparse.Namespace) -> list[str]:
    """The full car's set-up warnings, for its profile (--dbc, else the CAN FD one)."""
    from bench.contract.dbc import load_database
    from bench.sim.full_car_check import FULL_CAR_PREVIEW_S, full_car_preview_warnings
    from bench.sim.full_car_config import FullCarSilConfig
    from rt_plant.full_car_node import DEFAULT_WHEEL_ROAD

    names = tuple(n.strip() for n in args.strategy.split("/"))
    duration_s = min(args.duration or FULL_CAR_PREVIEW_S, FULL_CAR_PREVIEW_S)
    config = FullCarSilConfig(road=args.road or DEFAULT_WHEEL_ROAD, duration_s=duration_s,
                              settle_s=0.0, sensors=args.sensors, seed=args.seed)  # fmt: skip
    strategy = names[0] if len(names) == 1 else names
    return full_car_preview_warnings(config, strategy, load_database(args.dbc, vehicle="full"))


def run(args: argparse.Namespace) -> int:
    from bench.contract.errors import ConfigError
    from bench.rig.session import RigOptions, run_rig
    from bench.rig.supervisor import RestartPolicy
    from bench.runtime.bus import bus_config_from_args

    if not 0 <= args.max_restarts <= MAX_RESTARTS:
        raise ConfigError(
            f"--max-restarts must be >= 0 and at most {MAX_RESTARTS}, got {args.max_restarts}"
        )
    warnings = _SetupWarnings(args)
    options = RigOptions(
        strategy=args.strategy,
        road=args.road,  # None: the plant's default road (or the FMU's own)
        sensors=args.sensors,
        seed=args.seed,
        duration_s=args.duration,
        left_out=_nodes_left_out(args.without),
        lockstep=args.lockstep,
        record=args.record,
        trace=args.trace,
        publish_truth=args.publish_truth,
        fmu=args.fmu,
        fmu_map=args.fmu_map,
        log_dir=args.log_dir,
        startup_timeout_s=args.startup_timeout,
        stop_timeout_s=args.stop_timeout,
        view_every_s=args.view_every,
        quiet=args.quiet,
        faults=args.fault,
        restart=RestartPolicy(args.restart, args.max_restarts),
        node_args=args.node_arg,
        args_of_node={"PLANT": args.plant_arg, "ECU": args.ecu_arg, "CTRL": args.ctrl_arg},
        dbc=args.dbc,
        vehicle=args.vehicle,
        force=args.force,
    )
    return run_rig(options, bus_config_from_args(args), before_start=warnings.print)
