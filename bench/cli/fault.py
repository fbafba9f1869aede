"""`bench fault SPEC`: inject a fault into the running bench now (the CANoe/dSPACE role).

SPEC is bench.contract.faults' grammar without the time part: ``bench fault drop:SENS_ACCEL:0.3``,
``bench fault substitute:DAMPER_CMD.PwmDuty:102.3``, ``bench fault clear:SENS_ACCEL``,
``bench fault clear`` (everything). A frame fault goes out as a BENCH_FAULT frame and waits for
the acknowledgement of the node that sends the frame (its status page 6; sent again every
0.5 s until then). With ``+DURATION`` (``bench fault drop:DAMPER_CMD+1s``) the command holds the
fault that long and then clears it (``clear:MESSAGE``, acknowledged too; also on Ctrl-C);
without, the fault stays until ``bench fault clear``. ``kill:NODE`` and
``pause:NODE[+DURATION]`` are requests to `bench up`, which owns the processes (not
acknowledged: watch the node's status). ``flood[:ID[:RATE]]``
runs the babbling node in this process for its duration (default 1 s, at most 10 s).
"""

from __future__ import annotations

import argparse
import time


def register(sub: argparse._SubParsersAction) -> None:
    from bench.rig.client import add_client_arguments

    p = sub.add_parser(
        "fault",
        help="inject a fault into the running bench now (drop, delay, corrupt, kill, flood ...)",
        description="Inject a fault now: KIND:MESSAGE[.SIGNAL][:AMOUNT] with KIND drop, delay, "
        "jitter, freeze, skip, corrupt, substitute, +DURATION to clear it after that long; "
        "clear[:MESSAGE]; kill:NODE; "
        "pause:NODE[+DURATION]; flood[:ID[:RATE]][+DURATION]. See bench.contract.faults for "
        "amounts.",
    )
    p.add_argument(
        "spec", help="fault, e.g. drop:SENS_ACCEL:0.3 or substitute:DAMPER_CMD.PwmDuty:102"
    )
    add_client_arguments(p, "ack wait")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from bench.contract.dbc import load_database
    from bench.contract.faults import FaultKind
    from bench.rig.client import BenchClient, immediate_fault
    from bench.rig.flood import flood
    from bench.runtime.bus import bus_config_from_args, open_bus

    db = load_database(args.dbc)
    spec = immediate_fault(args.spec, db)
    lapse_s = spec.duration_s if spec.is_frame_fault else None
    bus = open_bus(bus_config_from_args(args))
    try:
        client = BenchClient(bus, db)
        if spec.kind == FaultKind.FLOOD:
            client.inject_fault(spec)  # the marker, then the babbling
            sent = flood(bus, spec.frame_id, spec.duration_s or 1.0, spec.rate_hz)
            print(f"flooded 0x{spec.frame_id:03X}: {sent} frames in {spec.duration_s:g} s")
            return 0
        node = client.inject_fault(spec, args.timeout)
        sender = client.fault_sender(spec)
        if node is not None:
            print(f"{node} applied {args.spec}")
        elif sender is None:
            print(f"sent {args.spec}")
        else:
            print(f"sent {args.spec} ({spec.message} is sent by {sender}, which has no status)")
        if lapse_s is not None:
            clear = immediate_fault(f"clear:{spec.message}", db)
            try:
                time.sleep(lapse_s)
            finally:  # Ctrl-C too: a fault with a duration never outlives the command
                cleared_by = client.inject_fault(clear, args.timeout)
            print(f"{cleared_by or 'sent'} cleared {spec.message} after {lapse_s:g} s")
        return 0
    finally:
        bus.shutdown()
