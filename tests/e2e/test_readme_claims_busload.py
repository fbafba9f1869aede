"""README, "Performance": "The live bus load matched the DBC computation within 0.5 % in every
run" (`bench busload --duration` on a running bench against `bench dbc`: 38.1 % nominal, 46.1 %
worst case at 500 kbit/s). Here on a running `bench up` (the live capture of
tests/integration/test_latency_cli.py ran on an empty bus), in two parts: the bits per frame
of every message as captured against the DBC's (exact: a wrong length or stuffing model shows),
and the load and rates against `bench dbc`'s figures, within the spread measured on this
host."""

from __future__ import annotations

import json
import random
import re
import time
from pathlib import Path

import pytest

from tests.e2e.claims import DB, running_bench
from tests.e2e.conftest import run_bench

pytestmark = pytest.mark.e2e


def frame_bits(dlc: int) -> tuple[int, int]:
    """Bits of a classic CAN frame with an 11-bit id (ISO 11898-1), written out here rather
    than taken from bench.contract: SOF 1, id 11, RTR 1, IDE 1, r0 1, DLC 4, data 8n, CRC 15,
    CRC delimiter 1, ACK 2, EOF 7, interframe space 3 = 47 + 8n nominal; worst case adds one
    stuff bit per 4 bits of the 34 + 8n stuffed ones (SOF to CRC): floor((33 + 8n) / 4)
    (135 bits for 8 bytes, the textbook figure)."""
    nominal = 47 + 8 * dlc
    return nominal, nominal + (33 + 8 * dlc) // 4


LOAD_REL = 0.03
"""|live load / DBC load - 1| over a 5 s capture of a default `bench up` (no --rt-priority).
Measured, 4 runs on the loaded 2-core host: 0.997, 0.999, 0.999, 0.980 (the last: the plant
dropped samples after stalls beyond the 20 ticks it catches up, its three messages at 0.98 of
their rate). The README's 0.5 % was measured with every node SCHED_FIFO 10; without it this
host gives 2 %. 3 % is 1.5x the worst run. It fails a message missing or at half rate (the
sensor frames are 9.5 % each), a wrong stuffing model (worst against nominal: 21 %), not a
missing status message (0.6 %); that, and a frame of the wrong length, the per-frame check
below catches exactly."""

RATE_REL = 0.03
"""Each cyclic message's live rate against the DBC's: measured within 0.995-1.000 in the runs
above but the slow one (0.980); the same 3 %. A period read from the wrong attribute (a 2 ms
message at 10 ms: 80 %) fails."""


def test_live_bus_load_of_a_running_bench_matches_bench_dbc(tmp_path: Path) -> None:
    port = random.Random().randrange(40000, 60000)
    bus_args = ["--interface", "udp_multicast", "--channel", "239.192.77.1",
                "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip
    dbc = run_bench(["dbc"], timeout_s=60)
    assert dbc.returncode == 0, dbc.stderr
    found = re.search(r"bus load, default profile: ([\d.]+)% nominal, ([\d.]+)% worst", dbc.stdout)
    assert found, dbc.stdout
    dbc_nominal, dbc_worst = float(found.group(1)) / 100, float(found.group(2)) / 100
    out = tmp_path / "load.json"
    with running_bench([], bus_args, tmp_path):
        time.sleep(1.0)
        live = run_bench(["busload", "--duration", "5", "--json", str(out), *bus_args])
        assert live.returncode == 0, live.stderr
    data = json.loads(out.read_text())
    # bench dbc's figures (printed to 0.1 %) are the ones busload compares with.
    assert data["dbc_load_nominal"] == pytest.approx(dbc_nominal, abs=5e-4)
    assert data["dbc_load_worst"] == pytest.approx(dbc_worst, abs=5e-4)
    messages = {m["name"]: m for m in data["messages"]}
    expected = {m.name for m in DB.cyclic_messages() if not DB.is_optional(m.name)}
    assert set(messages) == expected, sorted(messages)  # every message, nothing else
    for m in DB.cyclic_messages():
        if m.name not in expected:
            continue
        got = messages[m.name]
        # Bits per frame as captured: the standard's for the DBC's length (a frame of another
        # length, or another stuffing model, shows).
        nominal, worst = frame_bits(m.length)
        assert got["bits_nominal"] / got["count"] == nominal, m.name
        assert got["bits_worst"] / got["count"] == worst, m.name
        rate_hz = 1000.0 / m.cycle_time
        assert got["rate_hz"] / rate_hz == pytest.approx(1.0, abs=RATE_REL), m.name
    # bench dbc's load, recomputed from the standard's frame sizes and the DBC's cycle times.
    for kind, k, dbc_load in (("nominal", 0, dbc_nominal), ("worst", 1, dbc_worst)):
        own = sum(frame_bits(DB.message(n).length)[k] * 1000.0 / DB.message(n).cycle_time
                  for n in expected) / data["bitrate_bps"]  # fmt: skip
        assert own == pytest.approx(dbc_load, abs=5e-4), kind
    for kind, dbc_load in (("nominal", dbc_nominal), ("worst", dbc_worst)):
        assert data[f"load_{kind}"] / dbc_load == pytest.approx(1.0, abs=LOAD_REL), kind
