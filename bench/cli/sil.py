"""`bench sil`: the paper's SILS stage. Plant, ECU and controller cores in one process, in
lockstep, much faster than real time; a table per strategy, CSV/JSON and the paper's plots."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from bench.contract.params import PARAMS
from bench.runtime.args import DURATION_S, SEED, bounded, non_negative_float

DEFAULT_STRATEGIES = "passive_soft,passive_hard,skyhook,minimax"
FULL_CAR_DEFAULT_STRATEGIES = "passive_soft,passive_hard,skyhook,skyhook_modal,minimax"
VEHICLES = ("quarter", "full")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sil",
        help="run plant + ECU + controller offline (software in the loop)",
        description="Run the closed loop offline for one or several strategies on a road. "
        "Default: the paper's 1 cm sine at --freq Hz.",
    )
    p.add_argument(
        "--vehicle",
        choices=VEHICLES,
        default="quarter",
        help="quarter: the paper's corner (default); full: the 7-DOF car with four corners",
    )
    p.add_argument(
        "--strategies",
        help=f"comma-separated strategies (default {DEFAULT_STRATEGIES}; full car: "
        f"{FULL_CAR_DEFAULT_STRATEGIES}, each one law or four FL/FR/RL/RR joined by '/')",
    )
    freq, amp = PARAMS["road.frequency_hz"], PARAMS["road.amplitude_m"]
    p.add_argument(
        "--freq",
        type=bounded(freq.minimum, freq.maximum, "Hz", low_open=True),
        help=f"sine frequency in Hz, {freq.range_text()} (1.3)",
    )
    p.add_argument(
        "--amp",
        type=bounded(amp.minimum, amp.maximum, "m"),
        help=f"sine amplitude in m, {amp.range_text()} (0.01)",
    )
    p.add_argument(
        "--road",
        help="road spec instead of the sine, e.g. iso:class=C,speed=20,seed=1; full car: a "
        "wheel-road spec, e.g. iso:class=C,speed=20,tracks=coherent, twist:height=0.03, "
        "bump:height=0.05,length=2,speed=10,side=left, csv4:path=road4.csv",
    )
    p.add_argument("--duration", type=DURATION_S, default=10.0, help="seconds, up to a day (10)")
    p.add_argument(
        "--settle", type=non_negative_float, default=3.0, help="seconds skipped by metrics (3)"
    )
    p.add_argument("--sensors", default="realistic", help="sensor profile: realistic or ideal")
    p.add_argument("--seed", type=SEED, default=1, help="seed of the sensor noise, >= 0 (1)")
    p.add_argument(
        "--ideal-state",
        action="store_true",
        help="reference mode: the controller sees the true states instead of estimates",
    )
    p.add_argument(
        "--no-quantize", action="store_true", help="skip the DBC quantization of bus values"
    )
    p.add_argument(
        "--plant-step",
        type=bounded(0.0, 0.01, "s", low_open=True),
        default=0.001,
        help="plant step in s, (0, 0.01], a divisor of the sensor period (0.001)",
    )
    p.add_argument("--out", type=Path, default=Path("sil-results"), help="output folder")
    p.add_argument("--no-plots", action="store_true", help="write no PNG plots")
    p.add_argument(
        "--fmu",
        type=Path,
        metavar="FILE.fmu",
        help="an FMI co-simulation FMU as the plant instead of the built-in quarter car",
    )
    p.add_argument(
        "--fmu-map",
        type=Path,
        metavar="MAP.toml",
        help="the FMU's map (default: the map the FMU carries); see README 'Your own plant'",
    )
    p.add_argument(
        "--dbc",
        help="DBC file (default: dbc/suspension.dbc or $BENCH_DBC; full car: "
        "dbc/full_car_fd.dbc, or dbc/full_car_classic.dbc for the classic-CAN profile)",
    )
    p.set_defaults(run=run)


def _road_spec(args: argparse.Namespace) -> str:
    """The road of the run: --road, else the sine of --amp and --freq; for an FMU that makes
    its own road none of them may be given. ConfigError in one line."""
    from bench.contract.errors import ConfigError

    if args.fmu is not None:
        from bench.sim.loop import FMU_OWN_ROAD
        from rt_plant.fmu_plant import map_of

        if map_of(args.fmu, args.fmu_map).road_source == "fmu":
            given = [f"--{n}" for n in ("road", "freq", "amp") if getattr(args, n) is not None]
            if given:
                raise ConfigError(
                    f"{given[0]} does not apply: the FMU {args.fmu.name} makes its own road "
                    '(its map says road.source = "fmu")'
                )
            return FMU_OWN_ROAD
    elif args.fmu_map is not None:
        raise ConfigError("--fmu-map needs --fmu")
    if args.road is not None:
        if args.freq is not None or args.amp is not None:
            raise ConfigError("--road and --freq/--amp exclude each other")
        return str(args.road)
    amp = 0.01 if args.amp is None else args.amp
    freq = 1.3 if args.freq is None else args.freq
    return f"sine:amp={amp},freq={freq}"


def run(args: argparse.Namespace) -> int:
    if args.vehicle == "full":
        return run_full_car(args)
    # Heavy imports here, so that `bench --help` stays fast.
    from bench.analysis.sil_output import format_table, write_outputs
    from bench.contract.dbc import load_database
    from bench.contract.errors import ConfigError
    from bench.sim.config import SilConfig
    from bench.sim.loop import FMU_OWN_ROAD, run_sil
    from bench.sim.setup_check import result_warnings, road_warnings
    from controller.strategies import STRATEGY_NAMES
    from rt_plant.road import make_road

    given = DEFAULT_STRATEGIES if args.strategies is None else args.strategies
    strategies = [s.strip() for s in given.split(",") if s.strip()]
    unknown = [s for s in strategies if s not in STRATEGY_NAMES]
    if not strategies or unknown:
        raise ConfigError(
            f"unknown strategy {', '.join(unknown) or '(none given)'}; "
            f"choose from {', '.join(STRATEGY_NAMES)}"
        )
    road_spec = _road_spec(args)
    config = SilConfig(
        road=road_spec,
        duration_s=args.duration,
        settle_s=args.settle,
        plant_step_s=args.plant_step,
        sensors=args.sensors,
        seed=args.seed,
        quantize=not args.no_quantize,
        ideal_state=args.ideal_state,
        fmu=None if args.fmu is None else str(args.fmu),
        fmu_map=None if args.fmu_map is None else str(args.fmu_map),
    )
    db = load_database(args.dbc, vehicle="quarter")
    road = None if road_spec == FMU_OWN_ROAD else make_road(road_spec)
    results = []
    wall_s = 0.0
    for strategy in strategies:
        t0 = time.perf_counter()
        results.append(run_sil(config, strategy, db=db, road=road))
        wall_s += time.perf_counter() - t0
    mode = "ideal-state reference" if args.ideal_state else "sensor-based estimators"
    road_text = "the FMU's own" if road_spec == FMU_OWN_ROAD else road_spec
    plant = "" if args.fmu is None else f"plant FMU {args.fmu}, "
    print(f"SIL: {plant}road {road_text}, {args.duration:g} s, sensors {args.sensors}, {mode}")
    print(format_table(results))
    simulated_s = args.duration * len(strategies)
    print(
        f"{simulated_s:g} simulated s in {wall_s:.2f} s wall: {simulated_s / wall_s:.0f}x real time"
    )
    warnings = [] if road is None else road_warnings(road, config.plant_step_s)
    for warning in warnings + result_warnings(results, db):
        print(f"bench sil: warning: {warning}", file=sys.stderr)
    paths = write_outputs(results, args.out, plots=not args.no_plots)
    print(f"wrote {len(paths)} files to {args.out}/")
    return 0


def run_full_car(args: argparse.Namespace) -> int:
    """`bench sil --vehicle full`: the full car's loop per strategy, a table per strategy with
    the corners and the body (ISO 2631 Wk weighted), CSV/JSON and the FL corner's figures."""
    from bench.analysis.iso2631 import wk_sos
    from bench.analysis.sil_output import format_full_car_tables, write_full_car_outputs
    from bench.contract.dbc import load_database
    from bench.contract.errors import ConfigError
    from bench.sim.full_car_check import full_car_result_warnings, wheel_road_warnings
    from bench.sim.full_car_config import FullCarSilConfig, check_strategy
    from bench.sim.full_car_loop import run_full_car_sil
    from rt_plant.road_wheels import make_wheel_roads

    given = FULL_CAR_DEFAULT_STRATEGIES if args.strategies is None else args.strategies
    items = [s.strip() for s in given.split(",")]
    strategies: list[str | tuple[str, ...]] = []
    for item in filter(None, items):
        names = tuple(n.strip() for n in item.split("/"))
        check_strategy(names)
        strategies.append(names[0] if len(names) == 1 else names)
    if not strategies:
        raise ConfigError("no strategy given")
    if args.fmu is not None or args.fmu_map is not None:
        flag = "--fmu" if args.fmu is not None else "--fmu-map"
        raise ConfigError(f"{flag} is a quarter-car plant; it does not apply to --vehicle full")
    road_spec = _road_spec(args)
    config = FullCarSilConfig(
        road=road_spec,
        duration_s=args.duration,
        settle_s=args.settle,
        plant_step_s=args.plant_step,
        sensors=args.sensors,
        seed=args.seed,
        quantize=not args.no_quantize,
        ideal_state=args.ideal_state,
    )
    db = load_database(args.dbc, vehicle="full")
    roads = make_wheel_roads(road_spec, config.vehicle.wheelbase_m)
    weighting = wk_sos(1.0 / config.plant_step_s)
    if not args.ideal_state:
        from bench.sim.full_car_kernels import loop_is_cached

        if not loop_is_cached():
            print(
                "bench sil: compiling the full car's loop for this machine (once, about 10 s; "
                "numba keeps it in its cache)",
                file=sys.stderr,
            )
    results = []
    wall_s = 0.0
    for strategy in strategies:
        t0 = time.perf_counter()
        results.append(run_full_car_sil(config, strategy, db, roads, weighting=weighting))
        wall_s += time.perf_counter() - t0
    mode = "ideal-state reference" if args.ideal_state else "sensor-based estimators"
    period_ms = config.schedule(db).sensor_period_s * 1e3
    print(
        f"SIL, full car ({db.path.name}, loop {period_ms:g} ms), {args.duration:g} s, "
        f"sensors {args.sensors}, {mode}"
    )
    print(f"road {road_spec}")
    print(format_full_car_tables(results))
    simulated_s = args.duration * len(strategies)
    print(
        f"{simulated_s:g} simulated s in {wall_s:.2f} s wall: {simulated_s / wall_s:.0f}x real time"
    )
    warnings = wheel_road_warnings(roads, config.plant_step_s)
    for warning in warnings + full_car_result_warnings(results, db):
        print(f"bench sil: warning: {warning}", file=sys.stderr)
    paths = write_full_car_outputs(results, args.out, plots=not args.no_plots)
    print(f"wrote {len(paths)} files to {args.out}/")
    return 0
