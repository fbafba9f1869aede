"""Running a scenario end to end (`bench run`): in SIL (bench.sim) or on the live rig
(bench.scenario.live), then the report of its run (bench.analysis) and the verdict of each of
its criteria (bench.scenario.judge)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bench.analysis.loading import load_runs
from bench.analysis.report import Report, write_report
from bench.analysis.runs import (
    RunSeries,
    run_from_sil,
    runs_from_full_car_sil,
    write_run_csv,
    write_sil_run,
)
from bench.analysis.segments import Segment, segments
from bench.contract.errors import ConfigError
from bench.scenario.format import Scenario
from bench.scenario.judge import Verdict, judge, judge_full_car, verdicts_markdown, whole_run
from bench.scenario.live import run_scenario_live, truncate
from bench.sim.loop import SilResult, run_sil

if TYPE_CHECKING:
    from bench.contract.dbc import BenchDatabase
    from bench.runtime.bus import BusConfig
    from bench.sim.full_car_loop import FullCarSilResult

RESULTS_DIR = Path("scenario-results")
"""Where scenario runs go unless told otherwise: one folder per scenario name."""


@dataclass
class ScenarioRun:
    """A scenario run, its report and the verdicts of its criteria."""

    scenario: Scenario
    runs: list[RunSeries]
    """The run (quarter car) or one run per corner (full car: FL, FR, RL, RR)."""
    wholes: list[Segment | None]
    """Each run after settle_s as one segment."""
    verdicts: list[Verdict]
    report: Report

    @property
    def run(self) -> RunSeries:
        """The (first) run."""
        return self.runs[0]

    @property
    def whole(self) -> Segment | None:
        """The (first) run after settle_s as one segment."""
        return self.wholes[0]

    @property
    def failed(self) -> list[Verdict]:
        """The criteria that did not hold."""
        return [v for v in self.verdicts if not v.passed]


def mode_name(live: bool) -> str:
    """Where a scenario runs, as reports and messages name it."""
    return "live bench" if live else "SIL"


def default_out_dir(scenario: Scenario) -> Path:
    """scenario-results/<scenario name, as a file name>."""
    slug = "".join(c if c.isalnum() or c in "-_." else "-" for c in scenario.name).strip("-")
    return RESULTS_DIR / (slug or "scenario")


def run_scenario_sil(scenario: Scenario) -> SilResult:
    """The scenario through bench.sim.loop (schedule, parameter changes and faults as events)."""
    return run_sil(
        scenario.sil_config(), scenario.strategy, events=scenario.events, trace_states=True
    )


def run_full_car_scenario_sil(scenario: Scenario) -> FullCarSilResult:
    """A full-car scenario through bench.sim.full_car_loop (schedule and parameter changes as
    events)."""
    from bench.sim.full_car_loop import run_full_car_sil

    return run_full_car_sil(scenario.full_car_config(), scenario.strategy, events=scenario.events)


def scenario_warnings(scenario: Scenario) -> list[str]:
    """The legal but implausible parts of a scenario's set-up (bench.sim.setup_check; the full
    car: its wheel roads against the plant step), from a SIL preview of its road with the
    strategy it starts with."""
    from bench.contract.dbc import load_database

    if scenario.vehicle == "full":
        from bench.sim.full_car_check import wheel_road_warnings
        from rt_plant.road_wheels import make_wheel_roads

        config = scenario.full_car_config()
        roads = make_wheel_roads(config.road, config.vehicle.wheelbase_m)
        return wheel_road_warnings(roads, config.plant_step_s)
    from bench.sim.setup_check import preview_warnings

    return preview_warnings(scenario.sil_config(), scenario.strategy, load_database())


def run_scenario(
    scenario: Scenario,
    out_dir: Path,
    *,
    live: BusConfig | None = None,
    startup_timeout_s: float = 60.0,
    plots: bool = True,
    log: Any = None,
    node_args: tuple[str, ...] = (),
) -> ScenarioRun:
    """Run the scenario (in SIL, or on the live rig over the bus of `live`), write its report
    with the verdicts into out_dir and return them. `log` takes the live run's progress;
    `node_args` go to every node process of the live rig (bench up --node-arg)."""
    if live is not None:
        recording = run_scenario_live(
            scenario, out_dir, live, startup_timeout_s=startup_timeout_s, log=log,
            node_args=node_args,
        )  # fmt: skip
        loaded, _ = load_runs(recording, _database(scenario))
        runs = [truncate(r, scenario.duration_s) for r in loaded]
    elif scenario.vehicle == "full":
        if scenario.rig_faults:
            raise ConfigError(
                f"{scenario.path}: its faults on "
                f"{', '.join(sorted({f.message for f in scenario.rig_faults}))} run on the rig "
                "only (the full car's SIL models those on DAMPER_CMD4): add --live"
            )
        full = run_full_car_scenario_sil(scenario)
        out_dir.mkdir(parents=True, exist_ok=True)
        runs = runs_from_full_car_sil(full, label=f"SIL {scenario.name}")
        for r in runs:
            write_run_csv(r, out_dir / f"timeseries_scenario_{r.label.rsplit(' ', 1)[-1]}.csv")
    else:
        result = run_scenario_sil(scenario)
        out_dir.mkdir(parents=True, exist_ok=True)
        write_sil_run(result, out_dir)
        runs = [run_from_sil(result, label=f"SIL {scenario.name}")]
    per_run = [
        (segments(r, scenario.settle_s, scenario.switch_settle_s), whole_run(r, scenario.settle_s))
        for r in runs
    ]
    if scenario.vehicle == "full":
        corners = {r.label.rsplit(" ", 1)[-1]: segs for r, segs in zip(runs, per_run, strict=True)}
        verdicts = judge_full_car(scenario, corners)
    else:
        verdicts = judge(scenario, *per_run[0])
    report = write_report(
        runs, out_dir, settle_s=scenario.settle_s, switch_settle_s=scenario.switch_settle_s,
        title=f"Scenario {scenario.name} ({mode_name(live is not None)})", plots=plots,
        extra_markdown=verdicts_markdown(verdicts),
    )  # fmt: skip
    return ScenarioRun(scenario, runs, [w for _, w in per_run], verdicts, report)


def _database(scenario: Scenario) -> BenchDatabase:
    """The DBC of the scenario's vehicle (the full car: its FD profile)."""
    from bench.contract.dbc import load_database

    return load_database(vehicle="full") if scenario.vehicle == "full" else load_database()
