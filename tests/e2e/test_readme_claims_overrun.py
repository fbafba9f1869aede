"""README, "Real time against SIL": after a tick later than a full period "the missed steps run
back to back (counted as overruns; `--overrun skip` drops them instead and the plant's time
stretches)". End to end: `bench up --plant-arg=--overrun=skip` with short stalls forced on the
plant (`--fault pause:plant@T+10ms`, SIGSTOP for 10 ms: 10 missed 1 ms ticks, below the 20 that
catch-up takes back), and its twin with the default catch_up, judged from the recording: the
samples the plant publishes after each stall (SENS_ACCEL's 4-bit alive counter, one per 2 ms
of plant time), and the overruns and dropped ticks in its summary."""

from __future__ import annotations

import itertools
import random
import re
from pathlib import Path

import numpy as np
import pytest

from bench.contract.faults import FaultKind
from tests.e2e.claims import ID, Recording
from tests.e2e.conftest import run_bench

pytestmark = pytest.mark.e2e
PAUSES = [2.0 + 0.7 * k for k in range(8)]
PAUSE_MS = 10


def missing_samples(counters: list[int]) -> int:
    """Samples left out of a run of SENS_ACCEL alive counters (each step should be +1 mod 16)."""
    return sum((b - a) % 16 - 1 for a, b in itertools.pairwise(counters))


def run(tmp: Path, policy: str) -> tuple[Recording, str]:
    port = random.Random().randrange(40000, 60000)
    bus_args = ["--interface", "udp_multicast", "--channel", "239.192.77.1",
                "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip
    log = tmp / f"{policy}.log"
    faults = [a for t in PAUSES for a in ("--fault", f"pause:plant@{t:g}s+{PAUSE_MS}ms")]
    result = run_bench(
        ["up", "--duration", f"{PAUSES[-1] + 1.5:g}", "--quiet", "--record", str(log),
         "--log-dir", str(tmp / policy), f"--plant-arg=--overrun={policy}", *faults, *bus_args],
        timeout_s=180,
    )  # fmt: skip
    assert "PLANT exit 0" in result.stdout, result.stdout + result.stderr
    plant_log = (tmp / policy / "plant.log").read_text()
    return Recording(log), plant_log + result.stdout


def per_pause(rec: Recording) -> list[tuple[float, int]]:
    """Per forced stall: (its length from the PAUSE to the RESUME marker in s, the samples
    missing from SENS_ACCEL from just before it to 100 ms after it)."""
    markers = [(f.t, int(f.values["FaultKind"])) for f in rec.of("BENCH_FAULT")
               if int(f.values["FaultFrameId"]) == ID["PLANT_STATUS"]]  # fmt: skip
    pauses = [t for t, k in markers if k == FaultKind.PAUSE]
    resumes = [t for t, k in markers if k == FaultKind.RESUME]
    assert len(pauses) == len(resumes) == len(PAUSES), markers
    out = []
    for t0, t1 in zip(pauses, resumes, strict=True):
        counters = [int(f.values["Counter"]) for f in rec.of("SENS_ACCEL", t0 - 0.02, t1 + 0.1)]
        out.append((t1 - t0, missing_samples(counters)))
    return out


DEFICIT_TOL = 25
"""|samples the stream lacks against wall time - dropped ticks / 2| over the run (the plant
publishes a sample every second 1 ms step). Measured on the loaded host (load average 7-9,
thousands of overruns per run): skip 4.3, 3.2, 0.4, 3.2 (4 runs); catch_up 0.3, 0.4, 0.0, 0.3,
0.2 (5 runs). The difference comes from ticks dropped before the first or after the
last recorded frame. 25 samples (50 ms) is several times that; a plant that drops samples
instead of stretching its time, or that does not count what it drops, misses it by hundreds
here (tried: the skip policy's drops left uncounted misses by 1774 and 86; fails)."""

MIN_FORCED_TICKS = 48
"""At least 6 of the 8 forced stalls are 5-20 ms long (asserted; measured 10.0-17.8 ms from
PAUSE to RESUME marker in 31 of 32 stalls, one 39.5 ms): at least 6 x 8 missed 1 ms ticks."""


@pytest.mark.parametrize("policy", ["skip", "catch_up"])
def test_overrun_policy_end_to_end(tmp_path: Path, policy: str) -> None:
    rec, text = run(tmp_path, policy)
    stalls = per_pause(rec)
    # Most stalls below 20 ticks (bench up's own loop, starved, stretched one to 39.5 ms once).
    assert sum(0.005 < length < 0.02 for length, _ in stalls) >= 6, stalls
    totals = re.search(r"PLANT: \d+ steps, \d+ overruns, .* (\d+) overruns, (\d+) skipped", text)
    assert totals, text
    overruns, skipped = int(totals.group(1)), int(totals.group(2))
    frames = rec.of("SENS_ACCEL")
    t = np.array([f.t for f in frames])
    # No sample is lost under either policy: the alive counter runs on without a gap ...
    assert missing_samples([int(f.values["Counter"]) for f in frames]) == 0
    # ... and the plant's time falls behind wall time by exactly the ticks it dropped.
    deficit = (t[-1] - t[0]) / 0.002 - (len(t) - 1)
    assert abs(deficit - skipped / 2) <= DEFICIT_TOL, (deficit, skipped)
    if policy == "skip":
        # Every overrun tick dropped (the loop counts ceil against floor of the lateness), the
        # forced stalls among them: the time stretches by at least those.
        assert skipped >= overruns and skipped >= MIN_FORCED_TICKS, (overruns, skipped)
    else:
        # The forced stalls (under 20 ticks) run back to back: counted, not dropped.
        assert overruns - skipped >= MIN_FORCED_TICKS, (overruns, skipped)
