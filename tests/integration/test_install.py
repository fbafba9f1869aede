"""Installed as a user installs it: a wheel built from this checkout, installed with pip into a
fresh virtual environment (its dependencies resolved by pip, not borrowed from the dev
environment), and the console script run from a folder that is not the checkout. The DBC
must come with the package (an editable install or the checkout's own folders would hide a
missing package-data entry)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.install


def _run(argv: list[str], cwd: Path, timeout_s: float = 600.0) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "BENCH_DBC")}
    env["PYTHONNOUSERSITE"] = "1"
    return subprocess.run(
        argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout_s, check=False
    )


def _clean_copy(target: Path) -> Path:
    """The files git would check out (tracked, or new and not ignored), links kept as links:
    what a fresh clone has, without build/ or *.egg-info/ leftovers of earlier installs."""
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT, capture_output=True, check=True,
    ).stdout.decode().split("\0")  # fmt: skip
    for name in filter(None, listed):
        src = ROOT / name
        if not src.exists() and not src.is_symlink():
            continue  # deleted in the work tree
        dst = target / name
        dst.parent.mkdir(parents=True, exist_ok=True)
        if src.is_symlink():
            dst.symlink_to(os.readlink(src))
        else:
            shutil.copy2(src, dst)
    return target


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The wheel built from a clean copy of the checkout."""
    base = tmp_path_factory.mktemp("wheel")
    source = _clean_copy(base / "source")
    wheels = base / "wheels"
    build = _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(source)],
        cwd=base,
    )
    assert build.returncode == 0, build.stderr
    (built,) = wheels.glob("suspension_hil_bench-*.whl")
    return built


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory, wheel: Path) -> Path:
    """A fresh venv with the bench installed from a wheel; returns its bin folder."""
    base = tmp_path_factory.mktemp("install")
    env_dir = base / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    bin_dir = env_dir / "bin"
    install = _run([str(bin_dir / "python"), "-m", "pip", "install", "-q", str(wheel)], cwd=base)
    assert install.returncode == 0, install.stderr
    return bin_dir


def test_wheel_carries_the_dbc_as_a_file(installed: Path, tmp_path: Path) -> None:
    probe = _run(
        [
            str(installed / "python"),
            "-c",
            "import bench.contract.dbc as d, os; p = d.default_dbc_path(); "
            "print(p); print(os.path.islink(p)); print(p.stat().st_size)",
        ],
        cwd=tmp_path,
    )
    assert probe.returncode == 0, probe.stderr
    path, is_link, size = probe.stdout.split()
    assert Path(path).is_relative_to(installed.parent)  # the installed copy, not the checkout
    assert is_link == "False"
    assert int(size) == (ROOT / "dbc" / "suspension.dbc").stat().st_size


def test_bench_dbc_from_another_folder(installed: Path, tmp_path: Path) -> None:
    result = _run([str(installed / "bench"), "dbc"], cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "SENS_ACCEL" in result.stdout
    assert "worst" in result.stdout


def test_bench_sil_from_another_folder(installed: Path, tmp_path: Path) -> None:
    result = _run(
        [str(installed / "bench"), "sil", "--no-plots", "--duration", "2", "--settle", "0.5"],
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    assert "skyhook" in result.stdout
    assert not (tmp_path / "bench" / "__init__.py").exists()


def test_full_car_sweep_from_another_folder(installed: Path, tmp_path: Path) -> None:
    """The full car's batch plant step is compiled by numba (a dependency pip resolves) at its
    first call; its cache goes beside the installed module. Two runs: the first compiles, the
    second loads, and both give the same table."""
    argv = [str(installed / "bench"), "sweep", "--vehicle", "full", "--count", "2",
            "--modes", "heave", "--strategies", "passive_soft", "--fmin", "1", "--fmax", "2",
            "--no-plots"]  # fmt: skip
    first = _run([*argv, "--out", str(tmp_path / "a")], cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    second = _run([*argv, "--out", str(tmp_path / "b")], cwd=tmp_path)
    assert second.returncode == 0, second.stderr
    assert "heave" in first.stdout
    tables = [(tmp_path / d / "sweep.json").read_text() for d in ("a", "b")]
    assert tables[0] == tables[1]
    site = next((installed.parent / "lib").glob("python3*/site-packages"))
    assert list((site / "rt_plant" / "__pycache__").glob("full_car_batch_kernel.*.nbi"))


def test_full_car_sil_from_another_folder(installed: Path, tmp_path: Path) -> None:
    """The full car's scalar SIL runs as a numba-compiled loop, compiled at its first run and
    cached beside the installed module: the first run says it compiles, then both print the
    same table (the first one's wall time includes the compilation, some 9 s)."""
    argv = [str(installed / "bench"), "sil", "--vehicle", "full", "--duration", "2",
            "--settle", "0.5", "--strategies", "skyhook_modal", "--no-plots",
            "--out", str(tmp_path / "out")]  # fmt: skip
    first = _run(argv, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    second = _run(argv, cwd=tmp_path)
    assert second.returncode == 0, second.stderr
    assert "skyhook_modal" in first.stdout
    assert "compiling the full car's loop" in first.stderr  # said, as it takes seconds
    assert "compiling" not in second.stderr

    def table(out: str) -> list[str]:  # without the line of wall-clock time
        return [line for line in out.splitlines() if " wall" not in line]

    assert table(first.stdout) == table(second.stdout)
    site = next((installed.parent / "lib").glob("python3*/site-packages"))
    assert list((site / "bench" / "sim" / "__pycache__").glob("full_car_kernels.*.nbi"))


def test_the_wheel_carries_the_dashboard_page(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    static = ROOT / "bench" / "rig" / "ui_static"
    files = {f"bench/rig/ui_static/{p.name}" for p in static.iterdir() if p.is_file()}
    assert {"bench/rig/ui_static/index.html", "bench/rig/ui_static/dashboard.js"} <= files
    assert files <= names


def test_without_aiohttp_bench_ui_says_how_to_get_it(installed: Path, tmp_path: Path) -> None:
    result = _run([str(installed / "bench"), "ui", "--duration", "1"], cwd=tmp_path)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "pip install 'suspension-hil-bench[ui]'" in result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1


# -- the FMI extra ------------------------------------------------------------------------
# In file order: first without FMPy (the plain install), then with the [fmi] extra added.


def test_the_wheel_carries_the_c_sources_of_the_fmu_export(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    sources = {p.name for p in (ROOT / "rt_plant" / "fmu_c").iterdir() if p.suffix in (".c", ".h")}
    assert sources and {f"rt_plant/fmu_c/{name}" for name in sources} <= names


def test_without_fmpy_the_fmu_path_says_how_to_get_it(installed: Path, tmp_path: Path) -> None:
    result = _run([str(installed / "bench"), "fmu", "export", "-o", "plant.fmu"], cwd=tmp_path)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "pip install 'suspension-hil-bench[fmi]'" in result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def installed_fmi(installed: Path, wheel: Path) -> Path:
    """The same venv with the [fmi] extra installed (FMPy, from the package index)."""
    extra = _run(
        [str(installed / "python"), "-m", "pip", "install", "-q", f"{wheel}[fmi]"],
        cwd=installed.parent,
    )
    assert extra.returncode == 0, extra.stderr
    return installed


def test_export_and_sil_with_the_fmu_from_another_folder(
    installed_fmi: Path, tmp_path: Path
) -> None:
    """`bench fmu export` compiles the C sources that came in the wheel; `bench sil --fmu`
    runs the FMU (its own map) and gives the built-in plant's metrics."""
    exported = _run([str(installed_fmi / "bench"), "fmu", "export", "-o", "plant.fmu"], tmp_path)
    assert exported.returncode == 0, exported.stderr
    assert "validate_fmu: no problems" in exported.stdout
    common = [str(installed_fmi / "bench"), "sil", "--no-plots", "--duration", "2", "--settle",
              "0.5", "--strategies", "skyhook"]  # fmt: skip
    plain = _run([*common, "--out", "plain"], cwd=tmp_path)
    fmu = _run([*common, "--out", "fmu", "--fmu", "plant.fmu"], cwd=tmp_path)
    assert plain.returncode == 0 and fmu.returncode == 0, plain.stderr + fmu.stderr
    want = json.loads((tmp_path / "plain" / "metrics.json").read_text())["metrics"]
    got = json.loads((tmp_path / "fmu" / "metrics.json").read_text())["metrics"]
    assert got == want
