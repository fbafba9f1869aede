"""Parameter files (bench.rig.params): the strategy line, older files without one, bad input
naming its line; the parameter table of `bench params list` within 100 columns."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from bench.contract.dbc import load_database
from bench.contract.errors import ConfigError
from bench.contract.params import PARAMS
from bench.rig.params import params_table, read_params_file

DB = load_database()
NAMES, STRATEGIES = list(DB.param_ids), list(DB.strategy_ids)


def test_strategy_and_values(tmp_path: Path) -> None:
    path = tmp_path / "p.toml"
    path.write_text('# saved\nstrategy = "minimax"\n[params]\n"minimax.lead_s" = 0.02\n')
    got = read_params_file(path, NAMES, STRATEGIES)
    assert got.strategy == "minimax" and got.values == {"minimax.lead_s": 0.02}


def test_a_file_without_a_strategy_still_loads(tmp_path: Path) -> None:
    path = tmp_path / "old.toml"
    path.write_text('[params]\n"hybrid.alpha" = 0.5\n')
    got = read_params_file(path, NAMES, STRATEGIES)
    assert got.strategy is None and got.values == {"hybrid.alpha": 0.5}


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('strategy = "telepathy"\n[params]\n', "line 1: unknown strategy 'telepathy'"),
        ("strategy = 3\n[params]\n", "unknown strategy 3"),
        ('[params]\n"nope.x" = 1\n', "line 2: unknown parameter 'nope.x'"),
        ('[params]\n"hybrid.alpha" = "high"\n', "line 2"),
        ('mode = "x"\n[params]\n', "optionally a strategy, nothing else"),
        ("strategy = \n", "bad TOML"),
    ],
)
def test_bad_files_name_the_problem(tmp_path: Path, text: str, needle: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=None) as info:
        read_params_file(path, NAMES, STRATEGIES)
    assert needle in str(info.value) and "\n" not in str(info.value)


def test_table_lists_every_parameter_within_100_columns() -> None:
    offline = params_table(None)
    live = params_table(
        {name: spec.default for name, spec in PARAMS.items()} | {"road.frequency_hz": math.nan}
    )
    assert len(offline) == len(live) == len(PARAMS) + 1
    assert all(len(row) <= 100 for row in offline + live)
    row = next(r for r in live if r.startswith("road.frequency_hz "))
    assert row.split()[-1] == "n/a"  # the running model (an ISO road, say) has none
