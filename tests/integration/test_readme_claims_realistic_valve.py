"""README, "The paper's claims": near wheel hop (1 cm sine at 14 Hz) MiniMax beating skyhook on
wheel load "does not hold with the realistic valve (8 ms lag, 2 ms dead time) and
sensor-based estimates: ... skyhook ... damps the wheel better than MiniMax's late switching,
and passive hard is best of all". Measured with `bench sil --freq 14` (10 s runs, metrics after
3 s): wheel-load std passive soft 2448, passive hard 1754, skyhook 1836, MiniMax 2078 N.

The table's row is rerun with that command (deterministic: sensor seed 1), and the finding at
reduced size (6 s runs, 3 s of metrics) over other sensor seeds, with a bound from their
spread."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bench.cli import main
from bench.sim.config import SilConfig
from bench.sim.loop import run_sil

ROAD = "sine:amp=0.01,freq=14"
README_ROW = {"passive_soft": 2448, "passive_hard": 1754, "skyhook": 1836, "minimax": 2078}

MINIMAX_OVER_SKYHOOK = 1.10
"""MiniMax's wheel-load std over skyhook's, 6 s runs, sensor seeds 1-5: 1.1513, 1.1548,
1.1460, 1.1510, 1.1465 (spread 0.009; 1.1315 in the table's 10 s run). 1.10 is over 5x that
spread below the lowest; the paper's finding (MiniMax better, below 1) and the paper-ideal
setting (true states, instant valve: 1616 / 2443 = 0.66) fail, and so does the realistic
setting with an instant valve (tried: the ECU's lag and dead time set to 0 gives 0.75)."""

HARD_OVER_SKYHOOK = 0.99
"""Passive hard's over skyhook's, same runs: 0.9717, 0.9743, 0.9674, 0.9713, 0.9679 (0.9551 in
the table's run). 0.99 is 2x the seed spread (0.007) above the highest; a skyhook as good as
passive hard fails."""


def test_bench_sil_freq_14_gives_the_readme_row(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sil"
    strategies = ",".join(README_ROW)
    args = ["sil", "--freq", "14", "--strategies", strategies, "--out", str(out), "--no-plots"]
    assert main(args) == 0
    capsys.readouterr()
    metrics = json.loads((out / "metrics.json").read_text())["metrics"]
    for name, std_n in README_ROW.items():
        # The table rounds to 1 N; the run is deterministic (seed 1).
        assert metrics[name]["wheel_load_std_n"] == pytest.approx(std_n, abs=0.5), name


@pytest.mark.parametrize("seed", [2, 3, 4])
def test_skyhook_beats_minimax_on_wheel_load_with_the_realistic_valve(seed: int) -> None:
    cfg = SilConfig(duration_s=6.0, settle_s=3.0, road=ROAD, seed=seed)
    std = {s: run_sil(cfg, s).metrics["wheel_load_std_n"] for s in README_ROW}
    assert std["minimax"] > MINIMAX_OVER_SKYHOOK * std["skyhook"], std
    assert std["passive_hard"] < HARD_OVER_SKYHOOK * std["skyhook"], std  # best of all
    assert std["passive_hard"] == min(std.values()), std
