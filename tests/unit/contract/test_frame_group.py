"""FrameGroup: the full car's signals over the frames of either DBC profile."""

from __future__ import annotations

import pytest

from bench.contract import signals
from bench.contract.dbc import FULL_CAR_DBC_PATHS, load_database
from bench.contract.frame_group import FrameGroup

SENSORS = {name: 0.01 * (i + 1) for i, name in enumerate(signals.FULL_CAR_SENSOR_SIGNALS)}
"""Within every signal's range (spring travel: +-0.327 m), distinct per signal."""


@pytest.mark.parametrize(("profile", "frames"), [("fd", 1), ("classic", 5)])
def test_the_sensors_go_out_in_the_profiles_frames_and_come_back_whole(
    profile: str, frames: int
) -> None:
    db = load_database(FULL_CAR_DBC_PATHS[profile])
    group = FrameGroup(db, signals.FULL_CAR_SENSOR_SIGNALS, key="Counter")
    sent = group.encode(SENSORS, counter=7)
    assert len(sent) == frames
    assert all(m.is_fd == (profile == "fd") for m in sent)
    merged = None
    for i, msg in enumerate(sent):
        values = group.codec(msg.arbitration_id).decode(msg)
        assert values is not None
        merged = group.feed(msg.arbitration_id, values)
        assert (merged is None) == (i < frames - 1)  # whole only with the last frame
    assert merged is not None and int(merged["Counter"]) == 7
    for name, value in SENSORS.items():
        signal = db.signal(db.signal_message(name), name)
        assert merged[name] == pytest.approx(value, abs=signal.scale)  # the bus quantization


def test_frames_of_different_samples_do_not_make_one() -> None:
    db = load_database(FULL_CAR_DBC_PATHS["classic"])
    group = FrameGroup(db, signals.FULL_CAR_SENSOR_SIGNALS, key="Counter")
    old, new = group.encode(SENSORS, counter=1), group.encode(SENSORS, counter=2)
    parts = [*old[:-1], new[-1]]  # the last frame of sample 1 was lost
    results = [
        group.feed(m.arbitration_id, group.codec(m.arbitration_id).decode(m) or {}) for m in parts
    ]
    assert results == [None] * len(parts)
    # sample 2's other frames complete it
    for m in new[:-1]:
        last = group.feed(m.arbitration_id, group.codec(m.arbitration_id).decode(m) or {})
    assert last is not None and int(last["Counter"]) == 2
