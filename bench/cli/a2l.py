"""`bench a2l -o FILE [--node CTRL|ECU]`: the A2L file of a node's XCP slave, for CANape, INCA,
pyxcp or any A2L tool: MEASUREMENT, CHARACTERISTIC, COMPU_METHOD and IF_DATA XCP with
XCP_ON_CAN (the ids of the node's XCP messages in the DBC, the DBC's bit rate), written from
the same tables the node builds its slave from (controller/xcp_map.py, ecu_sim/xcp_map.py; the
full car's controller/full_car_xcp_map.py and ecu_sim/full_car_xcp_map.py when the DBC is a
full-car profile; bench.contract.params)."""

from __future__ import annotations

import argparse
from pathlib import Path

NODES = ("CTRL", "ECU")
CLASSIC_BITRATE_BPS = (10_000, 1_000_000)
"""The bit rates of classic CAN (ISO 11898): 10 kbit/s to 1 Mbit/s."""
FD_DATA_BITRATE_BPS = (500_000, 12_000_000)
"""CAN FD data-phase bit rates transceivers offer (up to 12 Mbit/s)."""


def register(sub: argparse._SubParsersAction) -> None:
    from bench.runtime.args import bounded

    p = sub.add_parser(
        "a2l",
        help="write the A2L file of a node's XCP slave (controller or ECU)",
        description="Write the A2L (ASAP2 1.7) of the XCP-on-CAN slave in the controller (CTRL, "
        "default) or the ECU node: one CHARACTERISTIC per runtime parameter, one MEASUREMENT "
        "per state variable, the event channels and the CAN ids of the DBC. Its EPK is the "
        "string the running node returns for GET_ID type 5.",
    )
    p.add_argument("-o", "--output", type=Path, required=True, metavar="FILE", help="A2L file")
    p.add_argument(
        "--node", type=str.upper, choices=NODES, default="CTRL", help="CTRL (default) or ECU"
    )
    p.add_argument(
        "--dbc",
        help="DBC file (default: dbc/suspension.dbc or $BENCH_DBC); a full-car profile gives "
        "the full car's nodes' slaves",
    )
    p.add_argument(
        "--bitrate",
        type=bounded(*CLASSIC_BITRATE_BPS, "bit/s", integer=True),
        help="BAUDRATE in the A2L, bit/s, 10000-1000000 (default: the DBC's Baudrate attribute)",
    )
    p.add_argument(
        "--data-bitrate",
        type=bounded(*FD_DATA_BITRATE_BPS, "bit/s", integer=True),
        default=2_000_000,
        help="CAN FD data-phase bit rate, when the DBC's XCP messages are FD, 500000-12000000 "
        "(2000000)",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from bench.contract.dbc import load_database
    from bench.contract.errors import ConfigError
    from bench.runtime.xcp_node import a2l_for

    db = load_database(args.dbc)
    full = db.vehicle == "full"
    if args.node == "CTRL":
        from controller import full_car_xcp_map, xcp_map

        SLAVE = full_car_xcp_map.SLAVE if full else xcp_map.SLAVE
    else:
        from ecu_sim import full_car_xcp_map as ecu_full_map
        from ecu_sim import xcp_map as ecu_map

        SLAVE = ecu_full_map.SLAVE if full else ecu_map.SLAVE
    text = a2l_for(
        db,
        SLAVE,
        baudrate_bps=None if args.bitrate is None else int(args.bitrate),
        data_baudrate_bps=int(args.data_bitrate),
    )
    try:
        args.output.write_text(text, encoding="ascii")
    except OSError as exc:
        raise ConfigError(f"cannot write {args.output}: {exc.strerror or exc}") from None
    print(
        f"bench a2l: {args.output}: {SLAVE.module} ({SLAVE.a2l_name}), "
        f"{text.count('/begin CHARACTERISTIC')} characteristics, "
        f"{text.count('/begin MEASUREMENT')} measurements"
    )
    return 0
