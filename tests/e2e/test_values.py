"""Out-of-range runtime parameters: the CLI refuses them before sending (exit 2, the range in
the line), and the owning node refuses them when they reach it anyway (a BENCH_CTRL frame
from another tool): bad-value acknowledgement, the old value kept."""

from __future__ import annotations

import random
import subprocess
from collections.abc import Iterator
from pathlib import Path

import can
import pytest

from bench.contract.dbc import load_database
from bench.contract.protocol import Ack, Command, Page
from bench.rig.client import BenchClient
from tests.e2e.conftest import run_bench, start_bench, wait_until_up

pytestmark = pytest.mark.e2e

DB = load_database()


@pytest.fixture(scope="module")
def bench_up(
    tmp_path_factory: pytest.TempPathFactory,
) -> Iterator[tuple[list[str], subprocess.Popen[bytes]]]:
    """One bench for the three owners: every value sent is refused, so none changes it."""
    tmp_path = tmp_path_factory.mktemp("values")
    port = random.Random().randrange(40000, 60000)
    bus_args = ["--interface", "udp_multicast", "--channel", "239.192.77.1",
                "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip
    proc = start_bench(["up", "--duration", "180", "--quiet", "--log-dir",
                        str(tmp_path / "logs"), *bus_args], tmp_path / "up.out")  # fmt: skip
    wait_until_up(bus_args)
    yield bus_args, proc
    proc.send_signal(2)
    proc.wait(timeout=60)


@pytest.mark.parametrize(
    ("name", "bad", "owner", "range_text"),
    [
        ("road.frequency_hz", 1e9, "PLANT", "(0, 1000] Hz"),
        ("ecu.lag_tau_s", 100.0, "ECU", "[0, 0.1] s"),
        ("hybrid.alpha", 5.0, "CTRL", "[0, 1]"),
    ],
)
def test_out_of_range_values_are_refused_by_cli_and_node(
    bench_up: tuple[list[str], subprocess.Popen[bytes]],
    name: str,
    bad: float,
    owner: str,
    range_text: str,
) -> None:
    bus_args, _proc = bench_up
    before = run_bench(["get", name, *bus_args], timeout_s=30)
    assert before.returncode == 0, before.stderr
    cli = run_bench(["set", name, repr(bad), *bus_args], timeout_s=30)
    assert cli.returncode == 2
    line = cli.stderr.strip()
    assert "\n" not in line and "refused before sending" in line and range_text in line, line
    # The same value on the bus from another tool: the owning node answers BAD_VALUE.
    port = int(bus_args[bus_args.index("--bus-kwargs") + 1].split("=")[1])
    bus = can.Bus(interface="udp_multicast", channel="239.192.77.1", port=port, hop_limit=0)
    try:
        client = BenchClient(bus, DB)
        values = {"Command": Command.SET_PARAM, "ParamId": DB.param_ids[name], "ParamValue": bad}
        request = client._control(
            f"{name}={bad:g}", owner, values, Page=Page.ACK, AckCounter=0,
            AckParamId=DB.param_ids[name],
        )  # fmt: skip
        page = client.request(request, 5.0)
    finally:
        bus.shutdown()
    assert int(page["AckResult"]) == Ack.BAD_VALUE
    after = run_bench(["get", name, *bus_args], timeout_s=30)
    assert after.returncode == 0 and after.stdout == before.stdout


def test_bench_up_warns_about_a_setup_that_lifts_the_wheel_off(tmp_path: Path) -> None:
    port = random.Random().randrange(40000, 60000)
    result = run_bench(
        ["up", "--duration", "2", "--quiet", "--log-dir", str(tmp_path), "--road",
         "sine:amp=0.05,freq=14", "--interface", "udp_multicast", "--channel", "239.192.77.1",
         "--bus-kwargs", f"port={port}", "hop_limit=0"], timeout_s=120,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "bench up: warning: the wheel lifts off" in result.stderr


@pytest.mark.no_timing
def test_bench_up_warns_about_a_full_car_set_up_that_lifts_a_wheel_off(tmp_path: Path) -> None:
    """The full car's preview (bench.sim.full_car_check) on the real command: the warning on
    stderr before the run, and the run itself goes on (exit 0)."""
    port = random.Random().randrange(40000, 60000)
    result = run_bench(
        ["up", "--vehicle", "full", "--duration", "2", "--quiet", "--log-dir", str(tmp_path),
         "--road", "sine:amp=0.05,freq=14", "--interface", "udp_multicast", "--channel",
         "239.192.77.1", "--bus-kwargs", f"port={port}", "hop_limit=0"], timeout_s=120,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    warnings = [line for line in result.stderr.splitlines() if "warning" in line]
    assert len(warnings) == 1, result.stderr
    assert warnings[0].startswith("bench up: warning: a wheel lifts off ")
    assert "bench up summary: duration 2 s reached" in result.stdout + result.stderr
