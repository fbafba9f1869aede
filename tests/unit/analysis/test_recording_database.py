"""recording_database: `bench report` without --dbc reads the profile from a recording's loop
frames (the profiles share frame ids, so the lengths decide); a frame of the right id and the
wrong length, foreign frames or an unreadable file do not pick a profile."""

from __future__ import annotations

from pathlib import Path

import can
import pytest

from bench.analysis.loading import recording_database
from bench.contract.dbc import FULL_CAR_DBC_PATHS, BenchDatabase, load_database
from bench.contract.errors import ConfigError

QUARTER = load_database()
PROFILES = {"quarter": QUARTER, **{k: load_database(p) for k, p in FULL_CAR_DBC_PATHS.items()}}


def write_log(path: Path, frames: list[can.Message]) -> Path:
    with can.Logger(str(path)) as log:  # type: ignore[attr-defined]
        for i, msg in enumerate(frames):
            msg.timestamp = 0.002 * i
            log.on_message_received(msg)
    return path


def loop_frames(db: BenchDatabase, cycles: int = 3) -> list[can.Message]:
    loop = [db.db.get_message_by_name(n) for n in db.loop_messages()]
    return [
        can.Message(
            arbitration_id=m.frame_id,
            data=bytes(m.length),
            is_extended_id=False,
            is_fd=m.is_fd,
            bitrate_switch=m.is_fd,
        )
        for _ in range(cycles)
        for m in loop
    ]


@pytest.mark.parametrize("profile", sorted(PROFILES))
def test_each_profile_is_read_from_its_loop_frames(tmp_path: Path, profile: str) -> None:
    db = PROFILES[profile]
    got = recording_database(write_log(tmp_path / "run.log", loop_frames(db)), QUARTER)
    assert got.path == db.path


def test_the_right_ids_with_the_wrong_lengths_pick_no_full_car(tmp_path: Path) -> None:
    frames = [
        can.Message(
            arbitration_id=m.frame_id, data=bytes(m.length - 1), is_extended_id=False, is_fd=m.is_fd
        )
        for m in (PROFILES["fd"].db.get_message_by_name(n) for n in PROFILES["fd"].loop_messages())
    ]
    got = recording_database(write_log(tmp_path / "run.log", frames), QUARTER)
    assert got.path == QUARTER.path


def test_foreign_frames_keep_the_default(tmp_path: Path) -> None:
    frames = [can.Message(arbitration_id=0x7FF, data=bytes(8), is_extended_id=False)] * 5
    got = recording_database(write_log(tmp_path / "run.log", frames), QUARTER)
    assert got.path == QUARTER.path


def test_an_unreadable_recording_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "run.blf"
    bad.write_bytes(b"not a blf file at all")
    with pytest.raises(ConfigError) as err:
        recording_database(bad, QUARTER)
    assert "\n" not in str(err.value) and str(bad) in str(err.value)
