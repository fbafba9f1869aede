"""The full car's set-up warnings: each rule fires on a set-up that breaks it and stays quiet
on one that does not."""

from __future__ import annotations

from bench.contract.dbc import load_database
from bench.sim.full_car_check import full_car_result_warnings, wheel_road_warnings
from bench.sim.full_car_config import FullCarSilConfig
from bench.sim.full_car_loop import run_full_car_sil
from rt_plant.road_wheels import make_wheel_roads

DB = load_database(vehicle="full")
L = 2.79


def test_a_wheel_road_above_half_the_plant_rate_is_named_once() -> None:
    assert wheel_road_warnings(make_wheel_roads("sine:freq=600", L), 0.001) == [
        "road at 600 Hz, above half the plant rate (500 Hz): it aliases"
    ]
    assert wheel_road_warnings(make_wheel_roads("sine:freq=14,side=left", L), 0.001) == []


def test_lift_off_names_the_worst_corner_and_a_gentle_road_is_quiet() -> None:
    rough = FullCarSilConfig(road="sine:amp=0.03,freq=14,side=left", duration_s=1.0, settle_s=0.4)
    warnings = full_car_result_warnings([run_full_car_sil(rough, "passive_hard", DB)], DB)
    # The left wheels fly (FL 36 %, RL 42 % of the time): the worst corner is named.
    assert warnings == [
        "a wheel lifts off 42% of the time (passive_hard, RL; over 5%): too much road"
    ]
    gentle = FullCarSilConfig(road="sine:amp=0.01,freq=1.3", duration_s=1.0, settle_s=0.4)
    assert full_car_result_warnings([run_full_car_sil(gentle, "passive_hard", DB)], DB) == []
