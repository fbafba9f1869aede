"""Build the quarter-car test plant (tests/fmu/quarter_car/) into co-simulation FMUs.

The plant is written in C apart from the bench's own model, so the bench can drive a plant it
did not write. This compiles it with the system C compiler ($CC, else gcc, else cc) against the
FMI headers FMPy ships, for this machine's platform only, and zips a proper .fmu:
modelDescription.xml, binaries/<platform>/quarter_car_test.<ext> and sources/.

    python tests/fmu/fmu_build.py -o build/            # FMI 2.0 and FMI 3.0 FMUs
    build_fmu(dest_dir, fmi_version="2.0")              # from a test

``variant="model_exchange"`` writes the FMI 2.0 FMU with a model description that declares
only Model Exchange (the same binary): the twin for "not a co-simulation FMU".
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

SOURCE_DIR = Path(__file__).resolve().parent / "quarter_car"
MODEL_IDENTIFIER = "quarter_car_test"
COMMON_SOURCES = ("model.c", "model.h")
INTERFACE_SOURCE = {"2.0": "fmi2.c", "3.0": "fmi3.c"}
MODEL_DESCRIPTION = {"2.0": "modelDescription2.xml", "3.0": "modelDescription3.xml"}


class BuildError(RuntimeError):
    """The test FMU could not be built (no compiler, a compile error)."""


def find_compiler() -> str:
    """The C compiler to use: $CC, gcc or cc on PATH. BuildError when there is none."""
    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name and (path := shutil.which(name)):
            return path
    raise BuildError(
        "no C compiler on PATH ($CC, gcc, cc): the FMU tests build their plant from source; "
        "install one (Debian: apt-get install gcc)"
    )


def fmi_headers(fmi_version: str) -> Path:
    """FMPy's folder of FMI headers (fmi2Functions.h, fmi3Functions.h ...)."""
    import fmpy

    path = Path(fmpy.__file__).parent / "c-code"
    header = "fmi2Functions.h" if fmi_version == "2.0" else "fmi3Functions.h"
    if not (path / header).is_file():
        raise BuildError(f"FMPy's FMI headers are missing: no {path / header}")
    return path


def platform_folder(fmi_version: str) -> tuple[str, str]:
    """(binaries subfolder, shared-library extension) of this machine for an FMI version."""
    import fmpy

    folder = fmpy.platform if fmi_version == "2.0" else fmpy.platform_tuple
    return folder, fmpy.sharedLibraryExtension


def compile_library(fmi_version: str, out_file: Path) -> None:
    """Compile model.c and the interface of ``fmi_version`` into a shared library."""
    cc = find_compiler()
    sources = [SOURCE_DIR / "model.c", SOURCE_DIR / INTERFACE_SOURCE[fmi_version]]
    command = [
        cc, "-shared", "-fPIC", "-O2", "-std=c99", "-ffp-contract=off",
        "-Wall", "-Wextra", "-Wno-unused-parameter", "-Werror",
        "-I", str(fmi_headers(fmi_version)), "-I", str(SOURCE_DIR),
        *map(str, sources), "-o", str(out_file), "-lm",
    ]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise BuildError(f"{' '.join(command)} failed:\n{done.stderr}")


def build_fmu(dest_dir: Path, fmi_version: str = "2.0", variant: str | None = None) -> Path:
    """Build the test plant as an FMI ``fmi_version`` ("2.0" or "3.0") co-simulation FMU in
    ``dest_dir``; returns the .fmu path. ``variant="model_exchange"`` (FMI 2.0 only) declares
    Model Exchange instead of Co-Simulation."""
    if fmi_version not in INTERFACE_SOURCE:
        raise ValueError(f"fmi_version must be 2.0 or 3.0, got {fmi_version!r}")
    if variant not in (None, "model_exchange"):
        raise ValueError(f"unknown variant {variant!r}")
    dest_dir.mkdir(parents=True, exist_ok=True)
    suffix = "" if variant is None else f"_{variant}"
    fmu_path = dest_dir / f"{MODEL_IDENTIFIER}_fmi{fmi_version[0]}{suffix}.fmu"
    description = (SOURCE_DIR / MODEL_DESCRIPTION[fmi_version]).read_text()
    if variant == "model_exchange":
        if fmi_version != "2.0":
            raise ValueError("the model_exchange variant is an FMI 2.0 FMU")
        start = description.index("<CoSimulation")
        end = description.index("/>", start) + 2
        description = (
            description[:start]
            + f'<ModelExchange modelIdentifier="{MODEL_IDENTIFIER}"/>'
            + description[end:]
        )
    folder, extension = platform_folder(fmi_version)
    with tempfile.TemporaryDirectory(prefix="bench-test-fmu-") as tmp:
        library = Path(tmp) / f"{MODEL_IDENTIFIER}{extension}"
        compile_library(fmi_version, library)
        with zipfile.ZipFile(fmu_path, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("modelDescription.xml", description)
            zf.write(library, f"binaries/{folder}/{library.name}")
            for name in (*COMMON_SOURCES, INTERFACE_SOURCE[fmi_version]):
                zf.write(SOURCE_DIR / name, f"sources/{name}")
    return fmu_path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--out", default="build", help="output folder (build)")
    parser.add_argument("--fmi", choices=("2.0", "3.0", "both"), default="both")
    args = parser.parse_args(argv)
    versions = ("2.0", "3.0") if args.fmi == "both" else (args.fmi,)
    try:
        for version in versions:
            print(build_fmu(Path(args.out), version))
    except BuildError as exc:
        print(f"fmu_build: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
