"""`bench status`, `bench get`, `bench params list | save | load` against a running `bench up`
(real processes on udp_multicast), and the same commands where no bench runs."""

from __future__ import annotations

import random
import re
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from bench.contract.params import PARAMS
from tests.e2e.conftest import one_line_error, run_bench, start_bench, wait_until_up

pytestmark = pytest.mark.e2e


def udp_bus() -> list[str]:
    port = random.Random().randrange(40000, 60000)
    return ["--interface", "udp_multicast", "--channel", "239.192.77.1",
            "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> Iterator[list[str]]:
    tmp = tmp_path_factory.mktemp("status")
    bus_args = udp_bus()
    proc = start_bench(
        ["up", "--duration", "120", "--quiet", "--strategy", "skyhook", "--log-dir",
         str(tmp / "logs"), *bus_args],
        tmp / "up.out",
    )  # fmt: skip
    wait_until_up(bus_args)
    yield bus_args
    proc.send_signal(2)
    proc.wait(timeout=60)


def fits(text: str) -> None:
    assert all(len(line) <= 100 for line in text.splitlines()), max(text.splitlines(), key=len)


def test_status_names_each_node_and_its_state(bench: list[str]) -> None:
    result = run_bench(["status", *bench], timeout_s=30)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    found = re.fullmatch(r"bench up running on udp_multicast .* \(heard in ([0-9.]+) s\)", lines[0])
    assert found, lines[0]
    heard = float(found[1])
    # Every heartbeat (100 ms) heard once ends the listening: about one period.
    assert heard <= 0.25, lines[0]
    for node in ("PLANT", "ECU", "CTRL"):
        assert any(re.fullmatch(rf"  {node}\s+RUN", line) for line in lines), lines
    fits(result.stdout)


def test_status_without_a_bench_says_so_in_its_window() -> None:
    start = time.monotonic()
    result = run_bench(["status", *udp_bus()], timeout_s=30)
    elapsed = time.monotonic() - start
    assert result.returncode == 1, result.stdout + result.stderr
    found = re.fullmatch(r"no bench on .* \(no heartbeat in ([0-9.]+) s\)\n", result.stdout)
    assert found and float(found[1]) < 0.3, result.stdout
    assert result.stderr == ""
    assert elapsed < 10  # (Python's start-up comes on top of the 0.25 s window)


def test_get_prints_value_unit_and_owner(bench: list[str]) -> None:
    result = run_bench(["get", "minimax.lead_s", "ecu.lag_tau_s", "hybrid.alpha", *bench])
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == [
        f"minimax.lead_s = {PARAMS['minimax.lead_s'].default:.7g} s (CTRL)",
        f"ecu.lag_tau_s = {PARAMS['ecu.lag_tau_s'].default:.7g} s (ECU)",
        f"hybrid.alpha = {PARAMS['hybrid.alpha'].default:.7g} (CTRL)",
    ]


def test_params_list_with_current_values(bench: list[str]) -> None:
    assert run_bench(["set", "minimax.lead_s", "0.02", *bench]).returncode == 0
    result = run_bench(["params", "list", *bench], timeout_s=60)
    assert result.returncode == 0, result.stderr
    rows = {line.split()[0]: line.split() for line in result.stdout.splitlines()[1:]}
    assert set(rows) == set(PARAMS)
    assert rows["minimax.lead_s"][1:] == ["CTRL", "s", "[0,", "0.1]", "0.01", "0.02"]
    assert rows["ecu.lag_tau_s"][1] == "ECU" and rows["road.frequency_hz"][2] == "Hz"
    fits(result.stdout)
    run_bench(["set", "minimax.lead_s", "0.01", *bench])


@pytest.mark.no_timing
def test_params_list_without_a_bench_shows_the_table_and_says_why_no_values() -> None:
    result = run_bench(["params", "list", *udp_bus()], timeout_s=30)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].split() == ["parameter", "owner", "unit", "range", "default"]
    assert len(lines) == len(PARAMS) + 2 and lines[-1].startswith("(no bench on udp_multicast")
    fits(result.stdout)


def test_save_keeps_the_strategy_and_load_restores_it(bench: list[str], tmp_path: Path) -> None:
    saved = tmp_path / "params.toml"
    result = run_bench(["params", "save", str(saved), *bench], timeout_s=60)
    assert result.returncode == 0, result.stderr
    assert 'strategy = "skyhook"' in saved.read_text()
    # Loaded at once: everything is already in place, and said so.
    again = run_bench(["params", "load", str(saved), *bench], timeout_s=60)
    assert again.returncode == 0, again.stderr
    n = len([line for line in saved.read_text().splitlines() if line.startswith('"')])
    assert again.stdout.strip().endswith(
        f"0 of {n} parameters set, {n} already in place; strategy skyhook already in place"
    ), again.stdout
    # Another strategy and one value changed: load puts back both, and only those.
    assert run_bench(["set", "strategy", "minimax", *bench]).returncode == 0
    assert run_bench(["set", "hybrid.alpha", "0.25", *bench]).returncode == 0
    back = run_bench(["params", "load", str(saved), *bench], timeout_s=60)
    assert back.returncode == 0, back.stderr
    assert "CTRL acknowledged strategy=skyhook" in back.stdout
    assert "CTRL acknowledged hybrid.alpha=" in back.stdout
    assert back.stdout.strip().endswith(
        f"1 of {n} parameters set, {n - 1} already in place; strategy skyhook set"
    ), back.stdout
    got = run_bench(["get", "hybrid.alpha", *bench])
    assert got.stdout.strip() == f"hybrid.alpha = {PARAMS['hybrid.alpha'].default:.7g} (CTRL)"


@pytest.mark.no_timing
@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["params", "list", "extra.toml"], "params list takes no FILE"),
        (["params", "save"], "params save needs a FILE"),
        (["params", "load"], "params load needs a FILE"),
        (["params", "show"], "invalid choice: 'show'"),
        (["status", "--interface", "nonexistent_iface"], "invalid choice"),
        (["get", "no.such_param"], "unknown parameter"),
    ],
)
def test_bad_arguments_are_one_line(args: list[str], needle: str) -> None:
    one_line_error(run_bench([*args, *udp_bus()], timeout_s=30), needle)


def test_load_refuses_an_unknown_strategy_before_sending(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('strategy = "telepathy"\n[params]\n"minimax.lead_s" = 0.01\n')
    result = run_bench(["params", "load", str(bad), *udp_bus()], timeout_s=30)
    one_line_error(result, "line 1: unknown strategy 'telepathy'")
