"""FMU plants on the command line: `bench sil --fmu`, `rt-plant --fmu` (python -m rt_plant) and
`bench fmu export`, as a user runs them. Every error the issue names (not co-simulation, a
missing mapped variable, a step size the FMU cannot take, a failing doStep, a malformed map) is
one line and exit code 2, or the plant node's documented fail-safe, each next to its twin that
differs only in the defect and runs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _run(module: str, args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        cwd=cwd, env=env, capture_output=True, text=True, timeout=180, check=False,
    )  # fmt: skip


def bench(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return _run("bench", args, cwd)


def plant_node(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    """The plant node on a process-private virtual bus (python-can's 'virtual' interface)."""
    bus = ["--interface", "virtual", "--channel", f"fmu-cli-{os.getpid()}-{cwd.name}"]
    return _run("rt_plant", [*bus, *args], cwd)


def one_line_error(result: subprocess.CompletedProcess[str], *needles: str) -> str:
    assert result.returncode == 2, result.stdout + result.stderr
    lines = [line for line in result.stderr.strip().splitlines() if "error" in line]
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def _map(tmp_path: Path, test_map: Path, name: str, old: str = "", new: str = "") -> Path:
    """A copy of the test plant's map with one change (old -> new; a bare new is appended)."""
    text = test_map.read_text()
    if old:
        assert old in text
        text = text.replace(old, new)
    elif new:
        text += "\n" + new
    path = tmp_path / name
    path.write_text(text)
    return path


SIL = ["sil", "--strategies", "skyhook", "--duration", "1", "--settle", "0", "--no-plots"]

# case -> (FMU: "me" for the Model Exchange twin else the FMI 2.0 plant,
#          (bad map change), (twin map change), what the one line says)
ERRORS = {
    "not co-simulation": (
        "me", None, None,
        ["is not a co-simulation FMU (it offers Model Exchange)", "export it for Co-Simulation"],
    ),
    "missing mapped variable": (
        "cs", ('"a_wheel"', '"a_tyre"'), ('"a_wheel"', '"a_wheel"'),
        ["outputs.wheel_accel: the FMU QuarterCarTest has no variable 'a_tyre'"],
    ),
    "step size": (
        "cs", ("", "[parameters]\nh_internal = 0.0003\n"),
        ("", "[parameters]\nh_internal = 0.0005\n"),
        ["cannot take the plant step of 1 ms: its first doStep returned ERROR"],
    ),
    "malformed map": (
        "cs", ('"F_tire"', '{ name = "F_tire", scale = 0 }'),
        ('"F_tire"', '{ name = "F_tire", scale = 1 }'),
        ["outputs.wheel_load.scale must not be 0"],
    ),
}  # fmt: skip


@pytest.fixture
def fmus(test_fmu2: Path, test_fmu_me: Path) -> dict[str, Path]:
    return {"cs": test_fmu2, "me": test_fmu_me}


def _case(case: str, fmus: dict[str, Path], test_map: Path, tmp_path: Path) -> tuple[Path, ...]:
    """(bad FMU, bad map, twin FMU, twin map) of an error case."""
    kind, bad_change, twin_change, _ = ERRORS[case]
    bad_map = twin_map = test_map
    if bad_change is not None:
        bad_map = _map(tmp_path, test_map, "bad.toml", *bad_change)
    if twin_change is not None:
        twin_map = _map(tmp_path, test_map, "twin.toml", *twin_change)
    return fmus[kind], bad_map, fmus["cs"], twin_map


@pytest.mark.parametrize("case", sorted(ERRORS))
def test_sil_errors_are_one_line_and_their_twins_run(
    case: str, fmus: dict[str, Path], test_map: Path, tmp_path: Path
) -> None:
    bad_fmu, bad_map, twin_fmu, twin_map = _case(case, fmus, test_map, tmp_path)
    out = ["--out", str(tmp_path / "out")]
    twin = bench([*SIL, "--fmu", str(twin_fmu), "--fmu-map", str(twin_map), *out], tmp_path)
    assert twin.returncode == 0, twin.stderr
    assert f"plant FMU {twin_fmu}" in twin.stdout and "skyhook" in twin.stdout
    bad = bench([*SIL, "--fmu", str(bad_fmu), "--fmu-map", str(bad_map), *out], tmp_path)
    line = one_line_error(bad, *ERRORS[case][3])
    assert line.startswith("bench sil: error:")


@pytest.mark.parametrize("case", sorted(ERRORS))
def test_plant_node_errors_are_one_line(
    case: str, fmus: dict[str, Path], test_map: Path, tmp_path: Path
) -> None:
    bad_fmu, bad_map, _twin_fmu, _twin_map = _case(case, fmus, test_map, tmp_path)
    bad = plant_node(["--fmu", str(bad_fmu), "--fmu-map", str(bad_map), "--duration", "0.2"],
                     tmp_path)  # fmt: skip
    line = one_line_error(bad, *ERRORS[case][3])
    assert line.startswith("rt_plant: error:")


def test_the_plant_node_runs_an_fmu_and_its_fail_safe_is_reported(
    test_fmu2: Path, test_map: Path, tmp_path: Path
) -> None:
    """doStep failing in the node is no exit: the node goes FAILSAFE, says why in one log line,
    in its summary and in its exit report; its twin without the failure runs through."""
    report = tmp_path / "totals.json"
    args = ["--fmu", str(test_fmu2), "--duration", "1", "--exit-report", str(report)]
    twin = plant_node([*args, "--fmu-map", str(test_map)], tmp_path)
    assert twin.returncode == 0, twin.stderr
    assert "FAILSAFE" not in twin.stderr
    totals = json.loads(report.read_text())
    assert totals["failsafe_reason"] is None and totals["steps"] == 1000
    failing = _map(tmp_path, test_map, "fail.toml", new="[parameters]\nfail_at = 0.3\n")
    result = plant_node([*args, "--fmu-map", str(failing)], tmp_path)
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr
    logged = [line for line in result.stderr.splitlines() if "stopped stepping" in line]
    assert len(logged) == 1, result.stderr
    assert logged[0].startswith("rt_plant: PLANT: FAILSAFE: FMU QuarterCarTest: doStep from t")
    assert "returned ERROR" in logged[0] and "injected failure" in logged[0]
    totals = json.loads(report.read_text())
    assert totals["failsafe_since_s"] == pytest.approx(0.3)
    assert "injected failure" in totals["failsafe_reason"]
    assert totals["steps"] == 1000  # the node's time ran on to the end of its duration
    assert "FAILSAFE since t = 0.300 s" in result.stderr


def test_sil_step_failure_is_one_line_with_the_fmus_reason(
    test_fmu2: Path, test_map: Path, tmp_path: Path
) -> None:
    failing = _map(tmp_path, test_map, "fail.toml", new="[parameters]\nfail_at = 0.5\n")
    result = bench([*SIL, "--fmu", str(test_fmu2), "--fmu-map", str(failing)], tmp_path)
    one_line_error(result, "doStep from t = 0.500000 s over 1 ms returned ERROR", "injected")


def test_sil_fmu_with_the_exported_plant_equals_bench_sil(
    exported_fmu: Path, tmp_path: Path
) -> None:
    """The CLI path end to end: the metrics of `bench sil --fmu` on the export (its own map)
    are those of `bench sil`, to the last digit of the JSON."""
    common = ["sil", "--freq", "14", "--duration", "3", "--settle", "1", "--no-plots"]
    plain = bench([*common, "--out", str(tmp_path / "plain")], tmp_path)
    fmu = bench([*common, "--out", str(tmp_path / "fmu"), "--fmu", str(exported_fmu)], tmp_path)
    assert plain.returncode == 0 and fmu.returncode == 0, plain.stderr + fmu.stderr
    want = json.loads((tmp_path / "plain" / "metrics.json").read_text())["metrics"]
    got = json.loads((tmp_path / "fmu" / "metrics.json").read_text())["metrics"]
    assert got == want


def test_an_fmu_with_its_own_road_refuses_a_road(
    test_fmu2: Path, test_map: Path, tmp_path: Path
) -> None:
    text = test_map.read_text().replace('source = "bench"', 'source = "fmu"')
    text = text.replace('sample = "mid"\n', "")
    text = "\n".join(line for line in text.splitlines() if not line.startswith("road_"))
    own = tmp_path / "own.toml"
    own.write_text(text + "\n")
    fmu = ["--fmu", str(test_fmu2), "--fmu-map", str(own)]
    ok = bench([*SIL, *fmu, "--out", str(tmp_path / "o")], tmp_path)
    assert ok.returncode == 0, ok.stderr
    assert "road the FMU's own" in ok.stdout
    for given in (["--road", "sine"], ["--freq", "3"]):
        bad = bench([*SIL, *fmu, *given, "--out", str(tmp_path / "o")], tmp_path)
        one_line_error(bad, f"{given[0]} does not apply: the FMU", "makes its own road")
    node = plant_node([*fmu, "--road", "sine", "--duration", "0.2"], tmp_path)
    one_line_error(node, "--road does not apply: the FMU QuarterCarTest makes its own road")


def test_ideal_state_without_the_velocities_is_one_line(
    test_fmu2: Path, test_map: Path, tmp_path: Path
) -> None:
    lines = [
        line
        for line in test_map.read_text().splitlines()
        if not line.startswith(("body_velocity", "wheel_velocity"))
    ]
    bare = tmp_path / "bare.toml"
    bare.write_text("\n".join(lines) + "\n")
    ideal = [*SIL, "--ideal-state", "--fmu", str(test_fmu2), "--out", str(tmp_path / "o")]
    assert bench([*ideal, "--fmu-map", str(test_map)], tmp_path).returncode == 0
    one_line_error(
        bench([*ideal, "--fmu-map", str(bare)], tmp_path),
        "the ideal-state mode needs the true body and wheel velocities",
    )


def test_what_the_fmu_path_refuses(tmp_path: Path, test_map: Path) -> None:
    one_line_error(bench(["sil", "--fmu-map", str(test_map)], tmp_path), "--fmu-map needs --fmu")
    one_line_error(bench(["sweep", "--fmu", "x.fmu"], tmp_path), "batch SIL", "bench sil --fmu")
    one_line_error(bench([*SIL, "--fmu", str(tmp_path / "absent.fmu")], tmp_path), "no FMU file")


def test_bench_fmu_export(tmp_path: Path) -> None:
    out = tmp_path / "plant.fmu"
    result = bench(["fmu", "export", "-o", str(out)], tmp_path)
    assert result.returncode == 0, result.stderr
    assert "FMPy validate_fmu: no problems" in result.stdout
    with zipfile.ZipFile(out) as zf:
        assert "resources/bench-map.toml" in zf.namelist()
    full = bench(["fmu", "export", "-o", str(tmp_path / "full.fmu"), "--vehicle", "full"], tmp_path)
    one_line_error(full, "the full vehicle has no plant in the bench yet; choose from quarter")
    assert not (tmp_path / "full.fmu").exists()
    one_line_error(bench(["fmu", "export", "-o", str(tmp_path / "x.zip")], tmp_path), ".fmu")
