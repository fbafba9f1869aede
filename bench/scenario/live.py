"""Live scenario runs: the scenario on the rig, `bench up --record --publish-truth` as a process,
its schedule, parameter changes and faults driven over the bus through bench.rig.client at their
plant times."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bench.analysis.runs import RunSeries
from bench.contract.e2e import SampleIndex
from bench.contract.errors import ConfigError
from bench.scenario.format import Scenario, fault_action

if TYPE_CHECKING:
    from bench.runtime.bus import BusConfig


OWN_END_MARGIN_S = 15.0
"""`bench up` is started with --duration of the scenario's duration plus this (s), so that it
ends on its own when the runner cannot stop it (killed with SIGKILL, or by a caller's
timeout); the runner stops it with SIGINT at the scenario's end well before."""


class _PlantClock:
    """The plant's time from its sample counters as frames arrive (bench.contract.e2e.SampleIndex
    on the frames' receive timestamps: the kernel's, so a stalled reader does not see false
    gaps); between frames extrapolated with the wall clock (at most 50 ms)."""

    def __init__(self, period_s: float) -> None:
        self._period_s = period_s
        self._unwrap = SampleIndex(period_s)

    def feed(self, counter: int, stamp_s: float) -> None:
        """A clock frame with alive counter ``counter`` received at ``stamp_s`` (s, epoch)."""
        self._unwrap.feed(counter, stamp_s)

    def now_s(self) -> float:
        """Plant time in s (before the first frame: -inf)."""
        import time

        index = self._unwrap.index
        if index < 0:
            return -math.inf
        ahead = min(max(time.time() - self._unwrap.last_stamp_s, 0.0), 0.05)
        return index * self._period_s + ahead


def _clock_frame(scenario: Scenario, db: Any) -> tuple[str, str]:
    """(the frame whose sample counter times the run, the sensor frame): the plant's truth
    frame (PLANT_TRUTH, the full car's PLANT_TRUTH4; `bench up --publish-truth` sends it at
    every sensor sample), so that a fault on the sensor frame (a DROP, a frozen counter) does
    not stop or skew the runner's clock; the sensor frame when the scenario faults the truth
    frame; ConfigError in one line when it faults both."""
    from bench.contract import signals as sig

    full = scenario.vehicle == "full"
    sensor = db.signal_message("BodyAccelFL") if full else sig.SENS_ACCEL
    truth = db.truth_messages()[0] if full else sig.PLANT_TRUTH
    faulted = {f.message for f in scenario.faults}
    for name in (truth, sensor):
        if name not in faulted:
            return name, sensor
    raise ConfigError(
        f"a live scenario times its run by the plant's {truth} or {sensor} frames: "
        "fault one of them, not both"
    )


def _timed_faults(scenario: Scenario) -> list[tuple[float, str]]:
    """(plant time s, fault spec acting now) of the scenario's faults and their clears."""
    out = []
    for f in scenario.faults:
        out.append((f.at_s, fault_action(f)))
        if f.duration_s is not None:
            out.append((f.at_s + f.duration_s, f"clear:{f.message}"))
    return out


def run_scenario_live(
    scenario: Scenario,
    out_dir: Path,
    config: BusConfig,
    *,
    startup_timeout_s: float = 60.0,
    log: Any = None,
    node_args: tuple[str, ...] = (),
) -> Path:
    """Run the scenario on the live bench: `bench up --record --publish-truth` as a process on
    the bus of `config`; the schedule, parameter changes and faults (BENCH_FAULT, and a
    ``clear:MESSAGE`` when a fault's duration ends) sent through bench.rig.client at their
    plant times (the sample counters of the plant's truth frames, or of its sensor frames
    when the scenario faults the truth frame: _clock_frame), each waiting for its
    acknowledgement; a full-car scenario runs `bench up --vehicle full`.
    Stops the rig once the plant has run duration_s. `node_args` go to every node process
    (bench up --node-arg, e.g. --rt-priority=10). Returns the recording's path."""
    import signal as os_signal
    import subprocess
    import sys
    import time

    from bench.contract import signals as sig
    from bench.contract.dbc import load_database
    from bench.contract.e2e import frame_counter
    from bench.rig.client import BenchClient, immediate_fault
    from bench.rig.supervisor import child_env
    from bench.runtime.bus import open_bus

    def say(text: str) -> None:
        if log is not None:
            print(text, file=log, flush=True)

    if scenario.ideal_state:
        raise ConfigError("ideal_state is a SIL-only reference mode: run without --live")
    full = scenario.vehicle == "full"
    db = load_database(vehicle="full") if full else load_database()
    clock_frame, sensor_frame = _clock_frame(scenario, db)
    out_dir.mkdir(parents=True, exist_ok=True)
    recording = out_dir / "run.log"
    if recording.exists():
        recording.unlink()
    up_log = out_dir / "bench-up.txt"
    argv = [
        sys.executable, "-m", "bench", "up", "--quiet", "--publish-truth",
        "--record", str(recording), "--log-dir", str(out_dir / "logs"),
        "--strategy", scenario.strategy, "--road", scenario.road,
        "--sensors", scenario.sensors, "--seed", str(scenario.seed),
        "--startup-timeout", f"{startup_timeout_s:g}", *(("--vehicle", "full") if full else ()),
        "--duration", f"{scenario.duration_s + OWN_END_MARGIN_S:g}",
        *(f"--node-arg={arg}" for arg in node_args), *config.to_argv(),
    ]  # fmt: skip
    bus = open_bus(config)
    client = BenchClient(bus, db)
    up_out = up_log.open("w")
    proc = subprocess.Popen(argv, stdout=up_out, stderr=subprocess.STDOUT, env=child_env())
    say(f"bench run: bench up started (pid {proc.pid}); recording {recording}")
    try:
        clock = _PlantClock(db.cycle_time_s(sensor_frame))
        clock_id = db.message(clock_frame).frame_id
        status_ids = {db.message(sig.STATUS_MESSAGE_OF_NODE[n]).frame_id for n in ("ECU", "CTRL")}

        def listen(timeout_s: float) -> int | None:
            """One frame (its id) from the bus; the clock frames move the plant clock on."""
            msg = client.recv(timeout_s)
            if msg is None:
                return None
            if msg.arbitration_id == clock_id:
                clock.feed(frame_counter(msg.data), msg.timestamp)
            return msg.arbitration_id

        seen_status: set[int] = set()
        deadline = time.monotonic() + startup_timeout_s
        while clock.now_s() == -math.inf or len(seen_status) < len(status_ids):
            if proc.poll() is not None:
                raise ConfigError(
                    f"bench up exited ({proc.returncode}) before the run started; see {up_log}"
                )
            if time.monotonic() > deadline:
                raise ConfigError(f"the bench did not come up within {startup_timeout_s:g} s")
            frame_id = listen(0.05)
            if frame_id in status_ids:
                seen_status.add(frame_id)

        def wait_until(t_s: float) -> None:
            while clock.now_s() < t_s and proc.poll() is None:
                listen(0.02)

        actions: list[tuple[float, str, Any]] = [
            (e.at_s, "strategy", e) for e in scenario.schedule
        ] + [(e.at_s, "param", e) for e in scenario.params]
        actions += [(t, "fault", a) for t, a in _timed_faults(scenario)]
        actions.sort(key=lambda a: a[0])
        for at_s, kind, item in actions:
            wait_until(at_s)
            if kind == "strategy":
                client.set_strategy(item.strategy)
            elif kind == "param":
                client.set_param(item.name, item.value)
            else:
                client.inject_fault(immediate_fault(item, db))
            say(f"bench run: plant t={clock.now_s():6.2f} s  {kind} {item}")
        wait_until(scenario.duration_s + 0.3)
        if proc.poll() is not None:
            raise ConfigError(f"bench up ended early (exit {proc.returncode}); see {up_log}")
        proc.send_signal(os_signal.SIGINT)
        code = proc.wait(timeout=60)
        if code != 0:
            raise ConfigError(f"bench up exited {code}; see {up_log}")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        up_out.close()
        bus.shutdown()
    return recording


def truncate(run: RunSeries, duration_s: float) -> RunSeries:
    """The run up to plant time duration_s."""
    return run.select(run.time_s < duration_s)
