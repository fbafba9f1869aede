"""bench.runtime.rt: option parsing, the automatic defaults, and graceful failure of each one."""

from __future__ import annotations

import argparse
import gc
import os
from collections.abc import Callable
from typing import Any

import pytest

from bench.contract.errors import ConfigError
from bench.runtime.rt import (
    AUTO_PRIORITY,
    AUTO_SPIN_US,
    Appliers,
    GcFreeze,
    RtOptions,
    RtPlan,
    add_rt_arguments,
    apply_rt,
    claim_spin_cpu,
    parse_cpu_list,
    resolve,
)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(exit_on_error=False)
    add_rt_arguments(p)
    return p


def options(*argv: str) -> RtOptions:
    return RtOptions.from_args(parser().parse_args(list(argv)))


def refuse(exc: OSError) -> Callable[..., None]:
    """A system call stand-in that fails with ``exc``."""

    def _raise(*_args: object) -> None:
        raise exc

    return _raise


def quiet_appliers(**overrides: object) -> Appliers:
    """Appliers that change nothing in the test process unless overridden."""
    base: dict[str, object] = {
        "set_fifo": lambda _p: None,
        "set_affinity": lambda _c: None,
        "mlockall": lambda: None,
        "memlock_ok": lambda: (True, ""),
        "set_timer_slack": lambda _n: None,
        "claim_spin_cpu": lambda _cpu: None,
    }
    base.update(overrides)
    return Appliers(**base)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("text", "cpus"),
    [("1", {1}), ("0,2-3", {0, 2, 3}), (" 4 , 1 ", {1, 4}), ("2-2", {2})],
)
def test_cpu_lists(text: str, cpus: set[int]) -> None:
    assert parse_cpu_list(text) == frozenset(cpus)


@pytest.mark.parametrize("text", ["", "a", "3-1", "-1", "1,,2", "1-x"])
def test_bad_cpu_lists(text: str) -> None:
    with pytest.raises(ConfigError):
        parse_cpu_list(text)


def test_options_from_the_command_line() -> None:
    o = options("--rt", "off", "--rt-priority", "20", "--cpu", "0-1", "--mlock", "--gc-freeze",
                "--spin-us", "80")  # fmt: skip
    assert o == RtOptions("off", 20, frozenset({0, 1}), True, True, 80.0)
    assert options() == RtOptions()


@pytest.mark.parametrize(
    "argv",
    [["--rt-priority", "0"], ["--rt-priority", "100"], ["--rt-priority", "x"], ["--cpu", "3-1"],
     ["--spin-us", "-1"], ["--rt", "max"]],
)  # fmt: skip
def test_bad_options_are_refused(argv: list[str]) -> None:
    with pytest.raises((argparse.ArgumentError, SystemExit)):
        parser().parse_args(argv)


def test_auto_on_two_cpus_neither_fifo_nor_spin() -> None:
    plan = resolve(RtOptions(), fixed_rate=True, cpus_available=2)
    assert plan.priority is None
    assert plan.spin_us == 0.0
    assert plan.cpus is None and not plan.mlock and not plan.gc_freeze
    assert plan.timer_slack_ns == 1


def test_auto_on_four_cpus_modest_fifo_and_spin_for_fixed_rate_nodes() -> None:
    plan = resolve(RtOptions(), fixed_rate=True, cpus_available=4)
    assert plan.priority == AUTO_PRIORITY < 50
    assert plan.spin_us == AUTO_SPIN_US
    event_driven = resolve(RtOptions(), fixed_rate=False, cpus_available=8)
    assert event_driven.spin_us == 0.0
    assert event_driven.priority == AUTO_PRIORITY


def test_explicit_options_win_and_off_applies_only_them() -> None:
    plan = resolve(RtOptions(priority=30, spin_us=5.0), fixed_rate=True, cpus_available=2)
    assert (plan.priority, plan.spin_us) == (30, 5.0)
    off = resolve(RtOptions(mode="off"), fixed_rate=True, cpus_available=16)
    assert (off.priority, off.spin_us, off.timer_slack_ns) == (None, 0.0, None)
    pinned = resolve(RtOptions(cpus=frozenset({3})), fixed_rate=True)
    assert pinned.priority is None  # one CPU to run on: no automatic SCHED_FIFO


def test_sched_fifo_refused_is_one_warning_not_a_crash(caplog: pytest.LogCaptureFixture) -> None:
    plan = RtPlan(priority=10, cpus=None, mlock=False, gc_freeze=False, spin_us=0.0,
                  timer_slack_ns=None)  # fmt: skip
    ap = quiet_appliers(set_fifo=refuse(PermissionError(1, "Operation not permitted")))
    result = apply_rt(plan, ap, name="rt_plant")
    assert result.policy == "SCHED_OTHER"
    assert len(result.warnings) == 1
    warning = result.warnings[0]
    assert warning.startswith("rt_plant: warning: SCHED_FIFO 10 refused: not permitted")
    assert "\n" not in warning
    assert "SCHED_FIFO 10 refused" in caplog.text


def test_every_refusal_is_a_warning() -> None:
    plan = RtPlan(priority=10, cpus=frozenset({7}), mlock=True, gc_freeze=False, spin_us=0.0,
                  timer_slack_ns=1)  # fmt: skip
    ap = quiet_appliers(
        set_fifo=refuse(PermissionError(1, "Operation not permitted")),
        set_affinity=refuse(OSError(22, "Invalid argument")),
        mlockall=refuse(OSError(12, "Cannot allocate memory")),
        set_timer_slack=refuse(OSError(22, "Invalid argument")),
    )
    result = apply_rt(plan, ap)
    assert [w.split(": warning: ")[1].split()[0] for w in result.warnings] == [
        "--cpu", "SCHED_FIFO", "--mlock"
    ]  # fmt: skip
    assert "Invalid argument" in result.warnings[0]
    assert "Cannot allocate memory" in result.warnings[2]
    assert result.cpus is None and not result.mlocked and result.timer_slack_ns is None
    assert "SCHED_OTHER" in result.describe()


def test_mlock_skipped_under_a_memlock_limit() -> None:
    plan = RtPlan(None, None, True, False, 0.0, None)
    called = []
    ap = quiet_appliers(
        memlock_ok=lambda: (False, "RLIMIT_MEMLOCK is 8192 kB"),
        mlockall=lambda: called.append(1),
    )
    result = apply_rt(plan, ap)
    assert called == [] and not result.mlocked
    assert "RLIMIT_MEMLOCK" in result.warnings[0]


PROBE = r"""
import json, os, sys
from bench.runtime.rt import RtPlan, apply_rt
priority, cpu, mlock, slack = json.loads(sys.argv[1])
plan = RtPlan(priority, None if cpu is None else frozenset({cpu}), mlock, False, 20.0, slack)
result = apply_rt(plan, name="probe")
status = dict(line.split(":", 1) for line in open("/proc/self/status"))
print(json.dumps({
    "said": {"policy": result.policy, "priority": result.priority,
             "cpus": None if result.cpus is None else sorted(result.cpus),
             "mlocked": result.mlocked, "timer_slack_ns": result.timer_slack_ns},
    "warnings": result.warnings, "describe": result.describe(),
    "kernel": {"fifo": os.sched_getscheduler(0) == os.SCHED_FIFO,
               "priority": os.sched_getparam(0).sched_priority,
               "cpus": sorted(os.sched_getaffinity(0)),
               "locked_kb": int(status["VmLck"].split()[0]),
               "timer_slack_ns": int(open("/proc/self/timerslack_ns").read())},
}))
"""


def probe(priority: int | None, cpu: int | None, mlock: bool, slack: int | None) -> dict[str, Any]:
    """apply_rt with the real system calls in a fresh process, and what the kernel then says
    about that process (sched_getscheduler, sched_getaffinity, VmLck, timerslack_ns)."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[3]
    done = subprocess.run(
        [sys.executable, "-c", PROBE, json.dumps([priority, cpu, mlock, slack])],
        capture_output=True, text=True, timeout=60, cwd=root, check=True,
    )  # fmt: skip
    return json.loads(done.stdout.splitlines()[-1])  # type: ignore[no-any-return]


def test_what_apply_rt_reports_is_what_the_kernel_has() -> None:
    """The real system calls, read back from the kernel: each setting is either in force and
    reported, or refused with its one warning and not reported; never reported and absent.
    (As root here every setting is granted; where SCHED_FIFO or mlock is refused the warning
    branch is the one checked.)"""
    got = probe(priority=5, cpu=0, mlock=True, slack=1)
    said, kernel, warnings = got["said"], got["kernel"], " ".join(got["warnings"])
    if said["policy"] == "SCHED_FIFO":
        assert kernel["fifo"] and kernel["priority"] == said["priority"] == 5
        assert got["describe"].startswith("SCHED_FIFO 5, cpus 0, spin 20 us")
    else:
        assert not kernel["fifo"] and "SCHED_FIFO 5 refused" in warnings
    if said["cpus"] == [0]:
        assert kernel["cpus"] == [0]
    else:
        assert kernel["cpus"] != [0] and "--cpu 0 refused" in warnings
    if said["mlocked"]:
        assert kernel["locked_kb"] > 1000  # the interpreter's resident pages are locked
    else:
        assert kernel["locked_kb"] == 0 and "--mlock" in warnings
    # A SCHED_FIFO task has no timer slack at all (the kernel reports 0); otherwise 1 ns.
    assert said["timer_slack_ns"] == 1
    assert kernel["timer_slack_ns"] == (0 if kernel["fifo"] else 1)


def test_auto_on_two_cpus_sets_only_the_timer_slack_in_the_kernel() -> None:
    got = probe(priority=None, cpu=None, mlock=False, slack=1)
    kernel = got["kernel"]
    assert got["warnings"] == [] and got["said"]["timer_slack_ns"] == 1
    assert kernel["timer_slack_ns"] == 1  # the default slack of a normal thread is 50,000 ns
    assert not kernel["fifo"] and kernel["locked_kb"] == 0
    assert len(kernel["cpus"]) == len(os.sched_getaffinity(0))


def test_two_spinning_nodes_never_share_a_pinned_cpu() -> None:
    plan = RtPlan(None, frozenset({0}), False, False, 50.0, None)
    busy = apply_rt(plan, quiet_appliers(claim_spin_cpu=lambda _cpu: None))
    assert busy.spin_us == 0.0
    assert "sleeping instead of spinning" in busy.warnings[0]
    not_pinned = apply_rt(RtPlan(None, None, False, False, 50.0, None), quiet_appliers())
    assert not_pinned.spin_us == 50.0 and not_pinned.warnings == []


def test_the_spin_lock_of_a_cpu_is_exclusive_and_released() -> None:
    cpu = 4095  # no real node pins there
    first = claim_spin_cpu(cpu)
    assert first is not None
    try:
        assert claim_spin_cpu(cpu) is None
    finally:
        first.close()
    again = claim_spin_cpu(cpu)
    assert again is not None
    again.close()


def test_gc_freeze_disables_and_restores_the_collector() -> None:
    assert gc.isenabled()
    with GcFreeze() as frozen:
        assert not gc.isenabled()
        assert gc.get_freeze_count() > 0
        a: list[object] = []
        a.append(a)  # a cycle made in the loop: collected only at exit
        del a
    assert gc.isenabled()
    assert gc.get_freeze_count() == 0
    assert frozen.collected_at_exit >= 1
    with GcFreeze(enabled=False):
        assert gc.isenabled()
