"""`bench sil --vehicle full` as a user runs it: a table per strategy with the corners and the
body, CSV/JSON, roads per wheel; each input beside a malformed twin that is refused in one line
with exit code 2."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SHORT = ["--duration", "1", "--settle", "0.5"]


def bench(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "bench", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )


def _refused(result: subprocess.CompletedProcess[str], needle: str) -> None:
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert needle in lines[0]
    assert "Traceback" not in result.stderr


def test_full_car_writes_tables_json_and_csv_per_strategy(tmp_path: Path) -> None:
    out = tmp_path / "full"
    result = bench(
        "sil", "--vehicle", "full", *SHORT, "--strategies", "skyhook_modal,skyhook/skyhook/"
        "groundhook/groundhook", "--road", "iso:class=C,speed=20,seed=2,tracks=coherent",
        "--out", str(out),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    text = result.stdout
    assert "strategy skyhook_modal\n" in text
    assert "strategy skyhook/skyhook/groundhook/groundhook\n" in text
    for corner in ("FL ", "FR ", "RL ", "RR "):
        assert text.count(f"\n{corner}") == 2  # one row per corner in each table
    assert text.count("body rms: heave ") == 2 and "Wk rms" in text
    lines = [line for line in text.splitlines() if not line.startswith("road ")]  # the user's
    assert max(len(line) for line in lines) <= 100  # a 100-column terminal
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["vehicle"] == "full"
    assert set(summary["metrics"]) == {"skyhook_modal", "skyhook/skyhook/groundhook/groundhook"}
    modal = summary["metrics"]["skyhook_modal"]
    assert set(modal["corners"]) == {"FL", "FR", "RL", "RR"}
    assert modal["corners"]["RL"]["wheel_load_std_n"] > 0
    assert modal["body"]["heave_wk_rms_mps2"] > 0 and modal["body"]["roll_rms_radps2"] > 0
    with (out / "timeseries_skyhook-skyhook-groundhook-groundhook.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 1000  # 1 s at the 1 ms plant step
    # A coherent ISO road: the two tracks differ, the rear follows the front by L / V.
    assert any(r["road_m_fl"] != r["road_m_fr"] for r in rows)
    assert "x real time" in text
    for png in ("fig3_body_accel.png", "fig4_wheel_load.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_full_car_roads_per_wheel(tmp_path: Path) -> None:
    """A twist and a four-column CSV: a left-right antisymmetric input rolls the body, a
    one-sided bump only lifts the left wheels' loads."""
    road4 = tmp_path / "road4.csv"
    road4.write_text(
        "time_s,z_fl,z_fr,z_rl,z_rr\n0,0,0,0,0\n0.3,0.02,-0.02,0.02,-0.02\n2,0.02,-0.02,0.02,-0.02\n"
    )
    figures = {}
    for name, road in (
        ("csv4", f"csv4:path={road4}"),
        ("twist", "twist:height=0.03,time=0.2,rise=0.2"),
        ("bump", "bump:height=0.03,length=1,speed=10,start=0.6,side=left"),
    ):
        out = tmp_path / name
        result = bench(
            "sil", "--vehicle", "full", *SHORT, "--strategies", "passive_soft",
            "--sensors", "ideal", "--road", road, "--out", str(out), "--no-plots",
        )  # fmt: skip
        assert result.returncode == 0, result.stderr
        figures[name] = json.loads((out / "metrics.json").read_text())["metrics"]["passive_soft"]
    roll = figures["csv4"]["body"]
    assert roll["roll_rms_radps2"] > 10 * roll["pitch_rms_radps2"]
    assert figures["twist"]["corners"]["FL"]["wheel_load_std_n"] > 0
    bump = figures["bump"]["corners"]
    assert bump["FL"]["wheel_load_std_n"] > 3 * bump["FR"]["wheel_load_std_n"]


@pytest.mark.parametrize(
    ("dbc", "header"),
    [
        (None, "full_car_fd.dbc, loop 2 ms"),
        ("dbc/full_car_classic.dbc", "full_car_classic.dbc, loop 4 ms"),
    ],
)
def test_the_dbc_profile_sets_the_loop(dbc: str | None, header: str, tmp_path: Path) -> None:
    extra = ["--dbc", dbc] if dbc else []
    result = bench(
        "sil", "--vehicle", "full", *SHORT, "--strategies", "skyhook", *extra,
        "--out", str(tmp_path), "--no-plots",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f"SIL, full car ({header})")


def test_the_quarter_car_stays_the_default(tmp_path: Path) -> None:
    result = bench("sil", *SHORT, "--strategies", "skyhook", "--out", str(tmp_path), "--no-plots")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("SIL: road sine:amp=0.01,freq=1.3")
    assert "corner" not in result.stdout
    assert "vehicle" not in json.loads((tmp_path / "metrics.json").read_text())


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--vehicle", "truck"], "invalid choice: 'truck'"),
        (["--vehicle", "full", "--strategies", "skyhook,flyhook"], "unknown strategy 'flyhook'"),
        (["--vehicle", "full", "--strategies", "skyhook/minimax"], "one strategy or four"),
        (["--vehicle", "full", "--strategies", ","], "no strategy given"),
        (["--vehicle", "full", "--strategies", ""], "no strategy given"),
        (["--strategies", ""], "unknown strategy (none given)"),
        (["--strategies", "skyhook_modal"], "unknown strategy skyhook_modal"),
        (["--vehicle", "full", "--road", "twist:height=abc"], "height='abc' is not a number"),
        (["--vehicle", "full", "--road", "twist:height=5"], "out of range"),
        (["--vehicle", "full", "--road", "iso:class=C,tracks=crossed"], "tracks must be one of"),
        (["--vehicle", "full", "--road", "bump:height=0.03,side=middle"], "side must be"),
        (["--vehicle", "full", "--road", "csv4:path=/nonexistent/road4.csv"], "road4.csv"),
        (["--vehicle", "full", "--road", "twist:height=0.03,side=left"], "takes no 'side'"),
        (["--vehicle", "full", "--sensors", "psychic"], "psychic"),
        (["--vehicle", "full", "--duration", "2", "--settle", "5"], "settle"),
        (["--vehicle", "full", "--freq", "-2"], "out of range (0, 1000] Hz"),
        (["--vehicle", "full", "--dbc", "dbc/suspension.dbc"], "describes the quarter car"),
        (["--dbc", "dbc/full_car_fd.dbc"], "describes the full car, not the quarter car"),
    ],
)
def test_full_car_bad_arguments_are_one_line_errors(
    args: list[str], needle: str, tmp_path: Path
) -> None:
    _refused(bench("sil", *args, "--out", str(tmp_path / "x"), "--no-plots"), needle)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("time_s,z_fl,z_fr,z_rl\n0,0,0,0\n1,0,0,0\n", "lacks column 'z_rr'"),
        ("time_s,z_fl,z_fr,z_rl,z_rr\n0,0,0,0,0\n1,0,x,0,0\n", "non-numeric z_fr"),
    ],
    ids=["missing column", "non-numeric column"],
)
def test_a_malformed_four_column_csv_is_one_line(tmp_path: Path, text: str, needle: str) -> None:
    road4 = tmp_path / "bad4.csv"
    road4.write_text(text)
    args = ["--vehicle", "full", "--road", f"csv4:path={road4}", "--out", str(tmp_path / "x")]
    result = bench("sil", *args)
    _refused(result, needle)
    assert not (tmp_path / "x").exists()  # nothing written
