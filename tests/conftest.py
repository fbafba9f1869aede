"""Fixtures shared by every test tier (unit, integration, e2e): the FMU plants. The C test
plant is built from source once per session (FMI 2.0, FMI 3.0 and a Model Exchange twin) and
the bench's own plant exported once.

Building needs a C compiler; without one these tests fail (they do not skip): .ci/run
installs gcc where it is missing.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

TESTS_FMU = Path(__file__).resolve().parent / "fmu"
TEST_MAP = TESTS_FMU / "maps" / "quarter_car_test.toml"


def _load_build_helper() -> ModuleType:
    spec = importlib.util.spec_from_file_location("fmu_build", TESTS_FMU / "fmu_build.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("fmu_build", module)
    spec.loader.exec_module(module)
    return module


fmu_build = _load_build_helper()


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fmus")


@pytest.fixture(scope="session")
def test_fmu2(fmu_dir: Path) -> Path:
    """The C quarter car as an FMI 2.0 co-simulation FMU."""
    return Path(fmu_build.build_fmu(fmu_dir, "2.0"))


@pytest.fixture(scope="session")
def test_fmu3(fmu_dir: Path) -> Path:
    """The C quarter car as an FMI 3.0 co-simulation FMU."""
    return Path(fmu_build.build_fmu(fmu_dir, "3.0"))


@pytest.fixture(scope="session")
def test_fmu_me(fmu_dir: Path) -> Path:
    """The FMI 2.0 FMU whose model description offers Model Exchange only."""
    return Path(fmu_build.build_fmu(fmu_dir, "2.0", variant="model_exchange"))


@pytest.fixture(scope="session")
def test_map() -> Path:
    return TEST_MAP


@pytest.fixture(scope="session")
def exported_fmu(fmu_dir: Path) -> Path:
    """The bench's own quarter car exported as an FMU (1 ms step)."""
    from rt_plant.fmu_export import export_fmu

    return export_fmu(fmu_dir / "bench_quarter_car.fmu")
