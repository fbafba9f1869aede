"""Roads under four wheels: tracks, the rear delay, one-sided and diagonal inputs, four-column
CSV files and the spec grammar's errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bench.contract.errors import ConfigError
from rt_plant.road import Iso8608Road, make_road
from rt_plant.road_wheels import FlatRoad, WheelRoads, make_wheel_roads

L = 2.79


def test_a_one_track_road_goes_under_both_tracks_and_the_rear_follows() -> None:
    roads = make_wheel_roads("bump:height=0.05,length=2,speed=10,start=0.5", L)
    assert roads.delays_s == (0.0, 0.0, L / 10, L / 10)
    bump = make_road("bump:height=0.05,length=2,speed=10,start=0.5")
    t = 0.55
    z, _ = roads.sample(t)
    assert z[0] == z[1] == bump.sample(t)[0] and z[2] == z[3] == bump.sample(t - L / 10)[0]
    zs, _ = roads.samples(np.array([t, t + L / 10]))
    assert zs.shape == (4, 2) and zs[2, 1] == pytest.approx(zs[0, 0], abs=1e-12)
    assert roads.end_s == pytest.approx(0.5 + 0.2 + L / 10)


def test_a_shaker_sine_reaches_all_wheels_at_once_unless_given_a_speed() -> None:
    assert make_wheel_roads("sine:freq=1.3", L).delays_s == (0.0,) * 4
    assert make_wheel_roads("sine:freq=1.3,speed=15", L).delays_s[2] == pytest.approx(L / 15)
    assert make_wheel_roads("iso:speed=20,rear=same", L).delays_s == (0.0,) * 4


def test_one_sided_bump_leaves_the_other_track_flat() -> None:
    roads = make_wheel_roads("bump:height=0.05,speed=10,side=left", L)
    assert isinstance(roads.roads[1], FlatRoad) and isinstance(roads.roads[3], FlatRoad)
    z, _ = roads.sample(1.1)
    assert z[0] > 0.0 and z[1] == 0.0


def test_the_twist_is_a_pure_diagonal_input() -> None:
    roads = make_wheel_roads("twist:height=0.04,time=0.5,rise=0.2", L)
    z, _ = roads.sample(2.0)
    assert z == [0.02, -0.02, -0.02, 0.02]


def _coherence(left: np.ndarray, right: np.ndarray, n_bins: slice) -> float:
    fl, fr = np.fft.rfft(left), np.fft.rfft(right)
    cross = np.abs(np.sum((fl * np.conj(fr))[n_bins]))
    return float(cross / np.sqrt(np.sum(np.abs(fl[n_bins]) ** 2) * np.sum(np.abs(fr[n_bins]) ** 2)))


@pytest.mark.parametrize(
    ("tracks", "long_waves", "short_waves"),
    [("identical", 1.0, 1.0), ("coherent", 0.9, 0.3), ("independent", 0.3, 0.3)],
)
def test_left_and_right_iso_tracks(tracks: str, long_waves: float, short_waves: float) -> None:
    roads = make_wheel_roads(f"iso:class=C,speed=20,seed=4,fade=0,tracks={tracks}", L)
    left, right = roads.roads[0], roads.roads[1]
    assert isinstance(left, Iso8608Road) and isinstance(right, Iso8608Road)
    x = np.arange(100_000) * 0.01  # one profile length, 1000 m
    zl, zr = left.samples(x / 20.0)[0], right.samples(x / 20.0)[0]
    # Spatial frequency bins k / 1000 m: long waves 0.011-0.05 cycle/m, short 1-2.8.
    long_c, short_c = _coherence(zl, zr, slice(11, 50)), _coherence(zl, zr, slice(1000, 2800))
    if tracks == "identical":
        assert long_c == pytest.approx(1.0) and short_c == pytest.approx(1.0)
    elif tracks == "coherent":
        assert long_c > long_waves and short_c < short_waves
    else:
        assert long_c < long_waves and short_c < short_waves
    # Each track keeps the class's level: the same variance within a few per cent.
    assert np.var(zr) == pytest.approx(np.var(zl), rel=0.3)


def test_four_column_csv(tmp_path: Path) -> None:
    path = tmp_path / "road4.csv"
    path.write_text("time_s,z_fl,z_fr,z_rl,z_rr\n0,0,0,0,0\n1,0.01,0.02,0.03,0.04\n")
    roads = make_wheel_roads(f"csv4:path={path}", L)
    z, v = roads.sample(0.5)
    assert z == pytest.approx([0.005, 0.01, 0.015, 0.02]) and v == pytest.approx(
        [0.01, 0.02, 0.03, 0.04]
    )


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("time_s,z_fl,z_fr,z_rl\n0,0,0,0\n1,0,0,0\n", "lacks column 'z_rr'"),
        ("time_s,z_fl,z_fr,z_rl,z_rr\n0,0,0,0,0\n1,0,x,0,0\n", "line 3: non-numeric z_fr"),
    ],
)
def test_four_column_csv_errors_are_one_line(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match) as info:
        make_wheel_roads(f"csv4:path={path}", L)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("sine:tracks=coherent", "needs an iso road"),
        ("iso:tracks=crossed", "tracks must be one of"),
        ("bump:side=middle", "side must be"),
        ("sine:rear=delay", "needs speed"),
        ("twist:height=x", "not a number"),
        ("twist:side=left", "takes no 'side'"),
        ("csv4:speed=3", "needs path"),
        ("sine:freq=1,coherence=3", "coherence applies"),
        ("flyover", "unknown kind"),
        # The ranges of rt_plant.road_spec.RANGES (a twist is two steps).
        ("twist:height=5", r"height=5 is out of range \[-0.2, 0.2\] m"),
        ("twist:rise=0", "rise=0 is out of range"),
        ("sine:freq=1,speed=0,rear=delay", r"speed=0 is out of range \(0, 100\] m/s"),
        ("csv4:path=x.csv,speed=1e6", "speed=1e6 is out of range"),
        ("iso:class=C,coherence=-1", r"coherence=-1 is out of range \[0, 100\] m"),
        ("iso:class=C,coherence=inf", "coherence=inf is out of range"),
    ],
)
def test_spec_errors_are_one_line(spec: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match) as info:
        make_wheel_roads(spec, L)
    assert "\n" not in str(info.value)


def test_wheel_roads_need_four() -> None:
    with pytest.raises(ConfigError):
        WheelRoads((FlatRoad(),) * 3)  # type: ignore[arg-type]


def test_a_runtime_parameter_changes_every_wheel_road_that_is_not_flat() -> None:
    roads = make_wheel_roads("sine:amp=0.01,freq=1.3,speed=15", L)
    louder = roads.with_param("road.amplitude_m", 0.02, at_s=1.0)
    assert louder.param("road.amplitude_m") == 0.02 and roads.param("road.amplitude_m") == 0.01
    assert len({id(r) for r in louder.roads}) == 1  # still one road, the rear a wheelbase late
    assert louder.delays_s == roads.delays_s
    t = 3.0
    assert louder.sample(t)[0] == [2 * z for z in roads.sample(t)[0]]
    one_side = make_wheel_roads("sine:amp=0.01,freq=1.3,side=left", L).with_param(
        "road.frequency_hz", 2.0, at_s=0.0
    )
    assert one_side.param("road.frequency_hz") == 2.0
    assert isinstance(one_side.roads[1], FlatRoad) and isinstance(one_side.roads[3], FlatRoad)


def test_a_runtime_parameter_a_road_does_not_take_is_refused_and_changes_nothing() -> None:
    iso = make_wheel_roads("iso:class=C,speed=20", L)
    with pytest.raises(ConfigError, match="not supported"):
        iso.with_param("road.frequency_hz", 2.0)
    with pytest.raises(ConfigError, match="not supported"):
        WheelRoads((FlatRoad(),) * 4).param("road.amplitude_m")
