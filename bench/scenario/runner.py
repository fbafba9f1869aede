"""Running a scenario end to end (`bench run`): in SIL (bench.sim) or on the live rig
(bench.scenario.live), then the report of its run (bench.analysis) and the verdict of each of
its criteria (bench.scenario.judge)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bench.analysis.loading import load_runs
from bench.analysis.report import Report, write_report
from bench.analysis.runs import RunSeries, run_from_sil, write_sil_run
from bench.analysis.segments import Segment, segments
from bench.scenario.format import Scenario
from bench.scenario.judge import Verdict, judge, verdicts_markdown, whole_run
from bench.scenario.live import run_scenario_live, truncate
from bench.sim.loop import SilResult, run_sil

if TYPE_CHECKING:
    from bench.runtime.bus import BusConfig

RESULTS_DIR = Path("scenario-results")
"""Where scenario runs go unless told otherwise: one folder per scenario name."""


@dataclass
class ScenarioRun:
    """A scenario run, its report and the verdicts of its criteria."""

    scenario: Scenario
    run: RunSeries
    whole: Segment | None
    """The whole run after settle_s as one segment."""
    verdicts: list[Verdict]
    report: Report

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


def scenario_warnings(scenario: Scenario) -> list[str]:
    """The legal but implausible parts of a scenario's set-up (bench.sim.setup_check), from a
    SIL preview of its road with the strategy it starts with."""
    from bench.contract.dbc import load_database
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
        runs, _ = load_runs(recording)
        run = truncate(runs[0], scenario.duration_s)
    else:
        result = run_scenario_sil(scenario)
        out_dir.mkdir(parents=True, exist_ok=True)
        write_sil_run(result, out_dir)
        run = run_from_sil(result, label=f"SIL {scenario.name}")
    segs = segments(run, scenario.settle_s, scenario.switch_settle_s)
    whole = whole_run(run, scenario.settle_s)
    verdicts = judge(scenario, segs, whole)
    report = write_report(
        [run], out_dir, settle_s=scenario.settle_s, switch_settle_s=scenario.switch_settle_s,
        title=f"Scenario {scenario.name} ({mode_name(live is not None)})", plots=plots,
        extra_markdown=verdicts_markdown(verdicts),
    )  # fmt: skip
    return ScenarioRun(scenario, run, whole, verdicts, report)
