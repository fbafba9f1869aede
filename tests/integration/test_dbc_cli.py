"""`bench dbc --dbc FILE` for the full car's profiles: the FD-aware load per message and in
total, as the contract computes it; bad input one line with exit code 2."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from bench.contract.dbc import FULL_CAR_DBC_PATHS, load_database

ROOT = Path(__file__).resolve().parents[2]


def bench(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "bench", "dbc", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )


def _worst(stdout: str) -> float:
    match = re.search(r"default profile: [\d.]+% nominal, ([\d.]+)% worst case", stdout)
    assert match, stdout
    return float(match.group(1)) / 100


@pytest.mark.parametrize(
    ("profile", "data_bitrate", "frame"),
    [("fd", None, "FD+BRS"), ("fd", "5000000", "FD+BRS"), ("classic", None, None)],
)
def test_the_full_car_profiles(profile: str, data_bitrate: str | None, frame: str | None) -> None:
    path = FULL_CAR_DBC_PATHS[profile]
    extra = ["--data-bitrate", data_bitrate] if data_bitrate else []
    result = bench("--dbc", str(path), *extra)
    assert result.returncode == 0, result.stderr
    db = load_database(path)
    data_bps = float(data_bitrate) if data_bitrate else None
    expected = db.bus_load(500_000, data_bitrate_bps=data_bps)
    assert _worst(result.stdout) == pytest.approx(expected, abs=0.0005)
    assert _worst(result.stdout) <= 0.60 and "(full car)" in result.stdout
    if frame is None:
        assert "FD" not in result.stdout
    else:
        assert result.stdout.count(frame) == len(db.message_loads())


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--dbc", "/nonexistent/full_car_fd.dbc"], "no such DBC file"),
        (["--dbc", str(FULL_CAR_DBC_PATHS["fd"]), "--data-bitrate", "0"], "positive integer"),
        (["--dbc", str(FULL_CAR_DBC_PATHS["fd"]), "--data-bitrate", "fast"], "not an integer"),
    ],
)
def test_bad_input_is_one_line(args: list[str], needle: str) -> None:
    result = bench(*args)
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], result.stderr


def test_a_long_frame_without_fd_flag_is_one_line(tmp_path: Path) -> None:
    text = FULL_CAR_DBC_PATHS["fd"].read_text()
    broken = tmp_path / "broken.dbc"
    broken.write_text(
        text.replace('BA_ "VFrameFormat" BO_ 257 14;', 'BA_ "VFrameFormat" BO_ 257 0;')
    )
    result = bench("--dbc", str(broken))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "DAMPER_STATE4 has 20 bytes but is not a CAN FD frame" in lines[0]
