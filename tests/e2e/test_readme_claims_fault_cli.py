"""README, "Faults, E2E and safety": `bench fault corrupt:DAMPER_CMD:0.5` "now, acknowledged by
the sending node" and `bench fault clear` "everything", from the CLI against a running `bench
up`, as a user types them; a fault with a duration lapses by itself (`drop:DAMPER_CMD+1s`), and
`pause:ecu+0.5s` is carried out by `bench up` (SIGSTOP, SIGCONT after the duration).

Everything is judged from bench up's recording: the BENCH_FAULT frames, the controller's status
page 6 (its acknowledgement and its count of faulted frames), the DAMPER_CMD frames themselves
(their CRC, their gap) and the ECU's reaction. The controller runs passive_soft, so a healthy
loop commands 100 % (SOFT) and the ECU's fail-safe stands out."""

from __future__ import annotations

import time

import numpy as np
import pytest

from bench.contract.e2e import E2EState
from bench.contract.faults import ALL_FRAMES, FaultKind
from tests.e2e.claims import ID, Recording, running_bench
from tests.e2e.conftest import run_bench

pytestmark = pytest.mark.e2e
FAILSAFE, SOFT = 3, 1

CORRUPT_SHARE = (0.35, 0.65)
"""Share of DAMPER_CMD frames with a bad CRC while corrupt:DAMPER_CMD:0.5 is on (about 700
frames in the window). Measured, 5 runs: 0.473, 0.474, 0.474, 0.479, 0.489. A binomial share
of 0.5 over 700 frames has a standard deviation of 0.019: the band is over 6 sigma from the
measured values on either side; a fault not applied (0), applied to every frame (1) or with
its amount halved (tried: 0.263, fails) fails."""

LAPSE_S = (0.95, 1.3)
"""Gap in the DAMPER_CMD stream under `bench fault drop:DAMPER_CMD+1s`: from the last command
before the drop to the first after its clear. Measured, 5 runs: 1.005, 1.006, 1.007, 1.010,
1.011 s (the command waits 1 s after the acknowledgement, then the clear's trip). Margin 45 ms
below, 0.29 s above; a fault that never lapses (no command after it; tried) or lapses at once
fails."""

PAUSE_GAP_S = (0.45, 0.8)
"""Gap in the DAMPER_STATE stream under `bench fault pause:ecu+0.5s`, carried out by bench up.
Measured, 3 runs: 0.519, 0.526, 0.532 s (bench up's watch loop serves its timers at least every
20 ms). Margin 69 ms below, 0.27 s above; a pause never resumed (the ECU silent to the end) or
not carried out (a 2 ms gap) fails."""


def cli(*args: str, bus_args: list[str]) -> tuple[float, float, str]:
    """`bench fault ARGS` as a user runs it: exit 0 required; (wall time before, after, stdout)."""
    t0 = time.time()
    result = run_bench(["fault", *args, *bus_args], timeout_s=60)
    assert result.returncode == 0, result.stdout + result.stderr
    return t0, time.time(), result.stdout


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Recording, dict[str, tuple]]:
    import random

    tmp = tmp_path_factory.mktemp("fault_cli")
    port = random.Random().randrange(40000, 60000)
    bus_args = ["--interface", "udp_multicast", "--channel", "239.192.77.1",
                "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip
    log = tmp / "run.log"
    steps: dict[str, tuple] = {}
    with running_bench(["--strategy", "passive_soft", "--record", str(log)], bus_args, tmp):
        time.sleep(2.0)  # the ECU leaves its start-up fail-safe
        steps["corrupt"] = cli("corrupt:DAMPER_CMD:0.5", bus_args=bus_args)
        time.sleep(1.5)
        steps["clear"] = cli("clear", bus_args=bus_args)
        time.sleep(1.5)
        steps["drop"] = cli("drop:DAMPER_CMD+1s", bus_args=bus_args)
        time.sleep(1.5)
        steps["pause"] = cli("pause:ecu+0.5s", bus_args=bus_args)
        time.sleep(2.0)
    return Recording(log), steps


def test_corrupt_is_acknowledged_applied_and_cleared(run: tuple[Recording, dict]) -> None:
    rec, steps = run
    c0, c1, out = steps["corrupt"]
    k0, k1, clear_out = steps["clear"]
    assert out.strip() == "CTRL applied corrupt:DAMPER_CMD:0.5", out
    assert clear_out.strip() == "sent clear", clear_out
    # Both BENCH_FAULT frames are on bench up's recording, with what they ask for.
    faults = [f.values for f in rec.of("BENCH_FAULT", c0, k1)]
    kinds = [(int(v["FaultKind"]), int(v["FaultFrameId"])) for v in faults]
    assert (FaultKind.CORRUPT_CRC, ID["DAMPER_CMD"]) in kinds, kinds
    assert (FaultKind.CLEAR, ALL_FRAMES) in kinds, kinds
    corrupt = next(v for v in faults if int(v["FaultKind"]) == FaultKind.CORRUPT_CRC)
    assert corrupt["FaultAmount"] == pytest.approx(0.5)
    # The controller's acknowledgement (page 6) and its injection state while it is on.
    during = rec.status("CTRL", 6, c1, k0)
    assert during, "no CTRL status page 6 while the fault was on"
    assert all(int(f.values["FaultAckKind"]) == FaultKind.CORRUPT_CRC for f in during)
    assert all(int(f.values["FaultAckFrameId"]) == ID["DAMPER_CMD"] for f in during)
    assert all(int(f.values["FaultActiveFrames"]) >= 1 for f in during)
    assert all(int(f.values["Flags"]) & 4 for f in during)  # bit 2: a fault on its tx path

    # On the bus: half the commands with a bad CRC, none before, none after the clear.
    def crc_share(t0: float, t1: float) -> float:
        states = rec.e2e_states("DAMPER_CMD", t0, t1)
        assert len(states) > 300, (t0, t1, len(states))
        return float(np.mean([s is E2EState.CRC_ERROR for s in states]))

    assert crc_share(c0 - 1.5, c0) == 0.0
    share = crc_share(c1, k0)
    assert CORRUPT_SHARE[0] <= share <= CORRUPT_SHARE[1], share
    assert crc_share(k1 + 0.1, steps["drop"][0]) == 0.0
    after = rec.status("CTRL", 6, k1 + 0.3, steps["drop"][0])
    assert after and all(int(f.values["FaultActiveFrames"]) == 0 for f in after)
    assert all(not int(f.values["Flags"]) & 4 for f in after)

    # The receiver saw it: the ECU's CRC error count for DAMPER_CMD (status page 5, every
    # 0.6 s) moves while the fault is on and stands still before it and after the clear. The
    # count wraps at 256 (DBC), so it is not compared before against after: a CI run counted a
    # multiple of 256 (about 500 bad frames) and read 0 both times. Between two pages of the
    # fault it rises by about 150 (250 bad frames a second), never a multiple of 256.
    def ecu_crc_errors(t0: float, t1: float) -> list[int]:
        pages = [f for f in rec.status("ECU", 5, t0, t1)
                 if int(f.values["E2EFrameId"]) == ID["DAMPER_CMD"]]  # fmt: skip
        assert pages, (t0, t1)
        return [int(f.values["E2ECrcErrors"]) for f in pages]

    before, after = ecu_crc_errors(c0 - 2.0, c0), ecu_crc_errors(k1 + 0.3, k1 + 1.4)
    assert len(set(before)) == 1 and len(set(after)) == 1, (before, after)
    during = ecu_crc_errors(c1, k0)
    assert len(set(during)) >= 2, during  # counting while the fault is on


def test_a_fault_with_a_duration_lapses_by_itself(run: tuple[Recording, dict]) -> None:
    rec, steps = run
    d0, d1, out = steps["drop"]
    assert out.splitlines() == [
        "CTRL applied drop:DAMPER_CMD+1s",
        "CTRL cleared DAMPER_CMD after 1 s",
    ], out
    cmds = [f.t for f in rec.of("DAMPER_CMD", d0 - 0.5, d1 + 1.0)]
    gaps = np.diff(cmds)
    gap = float(gaps.max())
    assert cmds[-1] > d1 + 0.5, "no command after the fault's duration: it did not lapse"
    assert LAPSE_S[0] <= gap <= LAPSE_S[1], gap
    # The clear came from the CLI, on the recording, acknowledged by the controller.
    clears = [f for f in rec.of("BENCH_FAULT", d0, d1)
              if int(f.values["FaultKind"]) == FaultKind.CLEAR]  # fmt: skip
    assert clears and int(clears[0].values["FaultFrameId"]) == ID["DAMPER_CMD"]
    # The ECU failed safe during the drop and was SOFT again within 0.5 s of the clear.
    states = rec.of("DAMPER_STATE", d0, d1)
    assert any(int(f.values["DamperState"]) == FAILSAFE for f in states)
    later = rec.of("DAMPER_STATE", d1 + 0.5, d1 + 1.5)
    assert len(later) > 400 and all(int(f.values["DamperState"]) == SOFT for f in later)


def test_pause_from_the_cli_is_carried_out_and_lapses(run: tuple[Recording, dict]) -> None:
    rec, steps = run
    p0, p1, out = steps["pause"]
    assert out.strip() == "sent pause:ecu+0.5s", out
    markers = [(f.t, int(f.values["FaultKind"]), int(f.values["FaultFrameId"]))
               for f in rec.of("BENCH_FAULT", p0, p1 + 2.0)]  # fmt: skip
    ecu_status = ID["ECU_STATUS"]
    # The request (from the CLI), bench up's PAUSE marker, its RESUME marker.
    assert [k for _, k, fid in markers if fid == ecu_status].count(FaultKind.PAUSE) >= 1, markers
    resume = [t for t, k, fid in markers if k == FaultKind.RESUME and fid == ecu_status]
    assert len(resume) == 1, markers
    states = [f.t for f in rec.of("DAMPER_STATE", p0 - 0.2, p1 + 2.0)]
    gap = float(np.diff(states).max())
    assert PAUSE_GAP_S[0] <= gap <= PAUSE_GAP_S[1], gap
    assert states[-1] > resume[0] + 1.0  # the ECU runs again after its resume
    assert rec.status("ECU", 0, resume[0] + 0.2, resume[0] + 1.5)  # and its heartbeat
