"""The full car's legal but implausible set-ups (bench.sim.setup_check's rules, README
"Values"), for `bench sil --vehicle full` and, from a short SIL preview, `bench up --vehicle
full`: a wheel road above half the plant rate, a corner that lifts off for more than
LIFTOFF_WARN_SHARE of the time, outputs beyond the plausibility limits of their bus signals.
Apart from setup_check so that the quarter car's commands do not import the full car."""

from __future__ import annotations

from collections.abc import Sequence

from bench.contract.dbc import BenchDatabase
from bench.contract.plausibility import signal_limits
from bench.sim.full_car_config import FULL_CAR_BUS_SIGNALS, FullCarSilConfig, bus_signal
from bench.sim.full_car_loop import FullCarSilResult, run_full_car_sil
from bench.sim.setup_check import LIFTOFF_WARN_SHARE, road_warnings
from rt_plant.full_car import CORNERS
from rt_plant.road_wheels import WheelRoads, make_wheel_roads

FULL_CAR_PREVIEW_S = 4.0
"""Longest SIL preview of the full car before a live run (s). The full car's SIL runs at about
12 times real time (README, "Performance"), so the preview adds about 0.4 s to the start of
`bench up --vehicle full` (README, "Values"); the quarter car's (setup_check.PREVIEW_S) is 10 s."""


def wheel_road_warnings(roads: WheelRoads, plant_step_s: float) -> list[str]:
    """The full car's road warnings: each distinct wheel road's, once."""
    out: list[str] = []
    for road in roads.roads:
        out += [w for w in road_warnings(road, plant_step_s) if w not in out]
    return out


def full_car_result_warnings(results: Sequence[FullCarSilResult], db: BenchDatabase) -> list[str]:
    """The full car's run warnings: the worst corner's lift-off share; body accelerations over
    the sensor corners, spring travels and wheel loads beyond the plausibility limits of their
    bus signals (FULL_CAR_BUS_SIGNALS)."""
    out = []
    worst = max(
        (
            (m["liftoff_share"], f"{r.strategy}, {name}")
            for r in results
            for name, m in zip(CORNERS, r.metrics.corners, strict=True)
        ),
        default=None,
    )
    if worst is not None and worst[0] > LIFTOFF_WARN_SHARE:
        out.append(
            f"a wheel lifts off {worst[0]:.0%} of the time ({worst[1]}; over "
            f"{LIFTOFF_WARN_SHARE:.0%}): too much road"
        )
    beyond = []
    for kind, series in (
        ("body_accel", "corner_accel"),
        ("spring_travel", "spring_travel_m"),
        ("wheel_load", "wheel_load_n"),
    ):
        for i, corner in enumerate(CORNERS):
            name = f"{kind}_{corner.lower()}"
            if name not in FULL_CAR_BUS_SIGNALS:
                continue  # no sensor there (the body accelerometers sit over three corners)
            message, signal = bus_signal(db, name)
            lim = signal_limits(db, message).get(signal)
            if lim is None:
                continue
            values = [getattr(r, series)[i] for r in results]
            if any(v.size and (v.max() > lim.maximum or v.min() < lim.minimum) for v in values):
                beyond.append(f"{kind}_{corner.lower()}")
    if beyond:
        out.append(f"{', '.join(beyond)} beyond plausible: the rig's controller drops such frames")
    return out


def full_car_preview_warnings(
    config: FullCarSilConfig, strategy: str | tuple[str, ...], db: BenchDatabase
) -> list[str]:
    """The warnings of a set-up before a live run: its wheel roads' and those of a SIL run of
    ``config`` (a short preview: FULL_CAR_PREVIEW_S at most, settle_s 0). The preview runs the
    Python loop (0.5 s for 4 s): the compiled one would make `bench up` import numba and, on a
    machine without its cache, compile the loop first (about 10 s natively, minutes in an
    emulated VM)."""
    roads = make_wheel_roads(config.road, config.vehicle.wheelbase_m)
    result = run_full_car_sil(config, strategy, db, roads, compiled=False)
    return wheel_road_warnings(roads, config.plant_step_s) + full_car_result_warnings([result], db)
