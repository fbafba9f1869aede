"""`bench fmu export`: the bench's own plant as an FMI 2.0 co-simulation FMU (C, compiled here
with the system C compiler for linux64; rt_plant.fmu_export), checked with FMPy's
validate_fmu. The FMU needs nothing at run time but itself; building it needs a C compiler
(gcc or $CC) and FMPy (for the FMI headers)."""

from __future__ import annotations

import argparse
from pathlib import Path

from bench.runtime.args import positive_float


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "fmu",
        help="FMI: export the bench's own plant as a co-simulation FMU",
        description="FMI tools for the plant. `bench fmu export -o plant.fmu` builds the "
        "bench's quarter car as a self-contained FMI 2.0 co-simulation FMU (bit for bit the "
        "built-in plant) for other tools (FMPy, VEOS, CANoe, ...). To run your own FMU as the "
        "plant: bench sil --fmu / bench up --fmu / rt-plant --fmu.",
    )
    actions = p.add_subparsers(dest="fmu_command", metavar="ACTION", parser_class=type(p))
    actions.required = True
    export = actions.add_parser(
        "export",
        help="build the bench's plant as an FMI 2.0 co-simulation FMU",
        description="Build the bench's plant as an FMI 2.0 co-simulation FMU for linux64 with "
        "the C compiler ($CC, gcc or cc) and check it with FMPy's validate_fmu. The FMU "
        "carries its C sources and the bench map (resources/bench-map.toml).",
    )
    export.add_argument("-o", "--output", type=Path, required=True, help="the .fmu file to write")
    export.add_argument(
        "--vehicle", default="quarter", help="which plant: quarter (the quarter car; default)"
    )
    export.add_argument(
        "--plant-step",
        type=positive_float,
        default=0.001,
        help="the step (s) the FMU is exact for; a communication step must be a multiple (0.001)",
    )
    export.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from bench.contract.errors import ConfigError
    from rt_plant.fmu_export import export_fmu, make_vehicle

    if args.output.suffix != ".fmu":
        raise ConfigError(f"-o {args.output}: an FMU file ends in .fmu")
    make_vehicle(args.vehicle, args.plant_step)  # an unknown vehicle fails before compiling
    path = export_fmu(args.output, args.vehicle, step_s=args.plant_step)
    from fmpy.validation import validate_fmu

    problems = validate_fmu(str(path))
    if problems:
        raise ConfigError(f"{path} fails FMPy's validate_fmu: {'; '.join(map(str, problems))}")
    size_kb = path.stat().st_size / 1024
    print(
        f"wrote {path}: FMI 2.0 co-simulation, linux64, {args.vehicle} car, step "
        f"{args.plant_step * 1e3:g} ms, {size_kb:.0f} kB; FMPy validate_fmu: no problems"
    )
    return 0
