"""scripts/full_car_classic_cost.py measures what it claims: the loop period is the only
difference between the profiles, so a passive damper (no loop; only its start-up current ramp
is sampled per period, measured up to 5e-7 relative) is the same on both, while a closed loop
differs (measured 5e-3 .. 9e-3 in this 2 s run); the table carries every strategy and ratio."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[3] / "scripts" / "full_car_classic_cost.py"
spec = importlib.util.spec_from_file_location("full_car_classic_cost", SCRIPT)
assert spec is not None and spec.loader is not None
cost = importlib.util.module_from_spec(spec)
sys.modules["full_car_classic_cost"] = cost
spec.loader.exec_module(cost)


def test_only_the_closed_loop_pays_for_the_slower_classic_loop() -> None:
    means = cost.measure(["passive_soft", "skyhook"], seeds=1, duration_s=2.0)
    for key in cost.FIGURES:
        assert means["passive_soft"]["ratio"][key] == pytest.approx(1.0, abs=1e-5)
        assert abs(means["skyhook"]["ratio"][key] - 1.0) > 1e-4, key
    table = cost.format_table(means)
    assert table.count("\n") == 3 and "skyhook" in table and "ratio" in table
