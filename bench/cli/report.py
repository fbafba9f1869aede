"""`bench report FILE`: metrics per strategy segment, plots and a Markdown summary of a bus
recording (any python-can log format) or a SIL result folder / metrics.json."""

from __future__ import annotations

import argparse
from pathlib import Path

from bench.runtime.args import non_negative_float


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report",
        help="report of a recording or SIL result: metrics per strategy segment, plots",
        description="Read a bus recording (.log .asc .blf .csv .trc .mf4; from `bench up "
        "--record`, true values where it has PLANT_TRUTH frames from --publish-truth, sensor "
        "frames otherwise) or a SIL result folder (`bench sil --out`, `bench run`), split it "
        "into strategy segments and write metrics, PNG plots and report.md. A full-car "
        "recording gives one run per corner; without --dbc the profile is read from the "
        "recording's frames (the quarter car's, or the full car's FD or classic profile).",
    )
    p.add_argument("path", type=Path, metavar="FILE", help="recording, SIL folder or metrics.json")
    p.add_argument(
        "--out",
        type=Path,
        help="report folder (default beside FILE: run.log gives run-log-report/, run.asc "
        "run-asc-report/, a SIL folder NAME NAME-report/)",
    )
    p.add_argument(
        "--settle",
        type=non_negative_float,
        help="seconds at the start of a run that metrics skip (3; a SIL result's own setting)",
    )
    p.add_argument(
        "--switch-settle",
        type=non_negative_float,
        default=1.0,
        help="seconds after a strategy change that metrics skip (1)",
    )
    p.add_argument("--no-plots", action="store_true", help="write no PNG plots")
    p.add_argument(
        "--dbc",
        help="DBC file (default: of dbc/suspension.dbc or $BENCH_DBC and the full car's "
        "profiles, the one whose loop frames the recording holds)",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from bench.analysis.loading import load_runs, recording_database
    from bench.analysis.report import default_report_dir, format_segments, write_report
    from bench.analysis.runs import describe_gaps, gaps
    from bench.contract.dbc import load_database

    path: Path = args.path
    db = load_database(args.dbc)
    if args.dbc is None and path.is_file() and path.suffix.lower() != ".json":
        db = recording_database(path, db)
        if db.vehicle == "full":
            print(f"{path.name}: a full-car recording; reading it with {db.path.name}")
    runs, sil_settle = load_runs(path, db)
    settle = args.settle if args.settle is not None else (sil_settle or 3.0)
    out = args.out or default_report_dir(path)
    report = write_report(
        runs,
        out,
        settle_s=settle,
        switch_settle_s=args.switch_settle,
        title=f"Report of {path.name}",
        plots=not args.no_plots,
    )
    for r in runs:
        print(f"{r.label}: {r.time_s.size} samples at {r.sample_rate_hz:g} Hz; from {r.source}")
        found = gaps(r)
        if found:
            print(f"  {describe_gaps(found)} (flagged in report.md, left empty in the plots)")
    print(format_segments(report.segments))
    for r in runs:
        for c in r.changes:
            value = f"{c.value:.7g}" if isinstance(c.value, float) else c.value
            print(f"  t={c.t_s:8.3f} s  {c.kind:<8} {c.name} = {value}")
    print(f"wrote {len(report.files)} files to {out}/ (summary {report.summary_path.name})")
    return 0
