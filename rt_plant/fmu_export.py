"""The bench's own plant as an FMI 2.0 co-simulation FMU (the library of ``bench fmu export``).

The FMU is C, generated from the bench's model and compiled with the system C compiler for
linux64; it needs no Python at run time. For the quarter car it carries the plant's own exact
zero-order-hold matrices (:meth:`rt_plant.model.QuarterCar.matrices`, one pair per 1 mA of
valve current and tire mode: 3202 of them, written as C hexadecimal floating literals, so the
binary holds the same doubles) and the output equations with the same operations in the same
order: the FMU reproduces :class:`~rt_plant.model.QuarterCar` bit for bit (compiled with
``-ffp-contract=off``: no fused multiply-add).

    export_fmu("plant.fmu")                        # the quarter car, 1 ms step
    export_fmu("plant.fmu", step_s=0.0005)          # matrices for another step

The archive holds modelDescription.xml, binaries/linux64/<id>.so, the C sources (sources/,
listed in the model description, so any FMI tool can rebuild it for another platform) and
resources/bench-map.toml, the map with which the bench's FMU backend
(:class:`rt_plant.fmu_plant.FmuPlant`) drives it.

Why C and not pythonfmu: a pythonfmu FMU runs the Python model inside the importing tool, so
it needs a compatible Python with numpy there at run time (a real-time HIL target typically has
none), and a step costs tens of microseconds of interpreter time (about 39 us for a small
quarter car, shared/notes/next-stack.md); the C FMU is self-contained, portable through its
sources, and its step computes in a fraction of a microsecond (a few 4x4 multiply-adds).

Vehicles: :data:`VEHICLES` maps a name to a :class:`VehicleExport` that declares the FMU's
variables and writes its model sources; the FMI glue (fmu_c/fmi2_cs.c), the model description,
the build and the archive are shared. The full car (four corners) is a second entry there
once the bench has that plant.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import uuid
import xml.sax.saxutils
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar

from bench.contract.errors import ConfigError
from rt_plant.fmu_errors import FmuBuildError
from rt_plant.model import QuarterCar, QuarterCarParams

C_SOURCE_DIR = ("rt_plant", "fmu_c")
"""Where the C sources live: package data of rt_plant (pyproject.toml)."""
GLUE_SOURCES = ("fmi2_cs.c", "fmu_model.h")
PLATFORM = "linux64"
COMPILE_FLAGS = (
    "-shared", "-fPIC", "-O2", "-std=c99", "-fvisibility=hidden",
    "-ffp-contract=off", "-fno-fast-math", "-Wall", "-Wextra", "-Werror",
)  # fmt: skip
"""gcc flags: strict IEEE double arithmetic (no contraction into FMA, no fast-math), so the
binary computes what the bench's Python computes."""


@dataclass(frozen=True)
class Variable:
    """One variable of an exported FMU (FMI 2.0 ScalarVariable)."""

    name: str
    type: str
    """Real or Boolean."""
    causality: str
    """parameter, input, output or local."""
    variability: str
    description: str
    unit: str | None = None
    start: float | bool | None = None

    @property
    def kind(self) -> int:
        """The C glue's KIND_* of this variable."""
        return {"parameter": 0, "input": 1, "output": 2, "local": 3}[self.causality]


UNIT_DEFINITIONS = {
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "A": {"A": 1},
    "s": {"s": 1},
}


class VehicleExport:
    """What one vehicle contributes to an exported FMU: its variables (Reals first, then
    Booleans; value reference = position), its C model sources and its bench map."""

    name: ClassVar[str]
    model_name: ClassVar[str]
    model_identifier: ClassVar[str]
    description: ClassVar[str]
    variables: ClassVar[tuple[Variable, ...]]
    model_sources: ClassVar[tuple[str, ...]]
    """Files of fmu_c/ this vehicle's model needs (its .c first)."""

    def __init__(self, step_s: float) -> None:
        self.step_s = step_s

    def generated_sources(self) -> dict[str, str]:
        """Generated files (name -> text) beside the model sources."""
        raise NotImplementedError

    def constants(self) -> dict[str, float]:
        """Start values of the constant (and other computed) variables, by name."""
        return {}

    def map_text(self) -> str:
        """The bench map (TOML) that drives this FMU from :class:`FmuPlant`."""
        raise NotImplementedError


def _c_double(value: float) -> str:
    """A C hexadecimal floating literal: the exact double."""
    return float(value).hex()


class QuarterCarExport(VehicleExport):
    """The quarter car of rt_plant/model.py (parameters: QuarterCarParams, Table I by
    default)."""

    name = "quarter"
    model_name = "SuspensionBenchQuarterCar"
    model_identifier = "bench_quarter_car"
    description = (
        "Quarter car of the suspension HIL bench (Zhang, Winner and Li, Table I): exact "
        "zero-order hold per 1 mA of damper current, tire lift-off; exported by bench fmu export"
    )
    model_sources = ("quarter_car.c", "quarter_car.h")
    variables = (
        Variable("damper_current", "Real", "input", "continuous", "damper valve current: 0 A hard (6000 N.s/m), 1.6 A soft (1500 N.s/m)", "A", 0.0),  # noqa: E501
        Variable("road_height", "Real", "input", "continuous", "road height z_0 at the step start (mode decision, outputs), up positive", "m", 0.0),  # noqa: E501
        Variable("road_velocity", "Real", "input", "continuous", "road velocity dz_0/dt at the step start", "m/s", 0.0),  # noqa: E501
        Variable("road_height_mid", "Real", "input", "continuous", "road height at mid-step, held over the step when mid_step_road", "m", 0.0),  # noqa: E501
        Variable("road_velocity_mid", "Real", "input", "continuous", "road velocity at mid-step, held over the step when mid_step_road", "m/s", 0.0),  # noqa: E501
        Variable("body_accel", "Real", "output", "continuous", "body acceleration", "m/s2"),
        Variable("wheel_accel", "Real", "output", "continuous", "wheel acceleration", "m/s2"),
        Variable("wheel_load", "Real", "output", "continuous", "tire contact force, static load included, >= 0", "N"),  # noqa: E501
        Variable("spring_travel", "Real", "output", "continuous", "z_B - z_W from static, > 0 rebound", "m"),  # noqa: E501
        Variable("relative_velocity", "Real", "output", "continuous", "v_B - v_W, > 0 rebound", "m/s"),  # noqa: E501
        Variable("body_velocity", "Real", "output", "continuous", "body velocity", "m/s"),
        Variable("wheel_velocity", "Real", "output", "continuous", "wheel velocity", "m/s"),
        Variable("body_position", "Real", "output", "continuous", "body height from static equilibrium", "m"),  # noqa: E501
        Variable("wheel_position", "Real", "output", "continuous", "wheel height from static equilibrium", "m"),  # noqa: E501
        Variable("static_wheel_load", "Real", "local", "constant", "(m_B + m_W) g", "N"),
        Variable("plant_step", "Real", "local", "constant", "the step the matrices are exact for; a communication step must be a multiple of it", "s"),  # noqa: E501
        Variable("mid_step_road", "Boolean", "parameter", "fixed", "propagate with road_height_mid/road_velocity_mid (the bench's mid-step road) instead of the step-start road", None, False),  # noqa: E501
        Variable("lifted_off", "Boolean", "output", "discrete", "the tire carries no load"),
    )  # fmt: skip

    current_resolution_a = 0.001
    """The plant's current grid (QuarterCar's default: DAMPER_STATE.Current's resolution)."""

    def __init__(self, step_s: float, params: QuarterCarParams | None = None) -> None:
        super().__init__(step_s)
        self.params = params or QuarterCarParams()

    def constants(self) -> dict[str, float]:
        """Start values of the constant variables."""
        return {"static_wheel_load": self.params.static_wheel_load_n, "plant_step": self.step_s}

    def generated_sources(self) -> dict[str, str]:
        resolution_a = self.current_resolution_a
        plant = QuarterCar(self.params, self.step_s, resolution_a)
        plant.precompute()  # the bench's own table (disk cache or computed), bit for bit
        top = plant.current_level(self.params.current_soft_a)
        levels = range(top + 1)
        rows: dict[str, list[str]] = {"ad": [], "bd": []}
        for airborne in (False, True):
            ad_rows, bd_rows = [], []
            for level in levels:
                m = plant.matrices(level, airborne)
                ad_rows.append("{" + ",".join(_c_double(v) for v in m.ad) + "}")
                bd_rows.append("{" + ",".join(_c_double(v) for v in m.bd) + "}")
            rows["ad"].append("{\n" + ",\n".join(ad_rows) + "}")
            rows["bd"].append("{\n" + ",\n".join(bd_rows) + "}")
        damping = ",\n".join(
            _c_double(self.params.damping_ns_per_m(level * resolution_a)) for level in levels
        )
        p = self.params
        text = f"""/* Generated by rt_plant/fmu_export.py from rt_plant.model.QuarterCar;
 * do not edit.
 * Exact zero-order-hold matrices of the plant step {self.step_s!r} s per damper level
 * (level * {resolution_a!r} A) and tire mode ([0] contact, [1] lifted off), row-major:
 * x[k+1] = Ad x[k] + Bd [z_0, v_0, 1]. Values are C99 hexadecimal literals: exact doubles. */
#ifndef QUARTER_CAR_TABLES_H
#define QUARTER_CAR_TABLES_H

#define QC_TOP_LEVEL {top}
#define QC_LEVELS {top + 1}

static const double QC_STEP_S = {_c_double(self.step_s)};
static const double QC_RESOLUTION_A = {_c_double(resolution_a)};
static const double QC_STATIC_N = {_c_double(p.static_wheel_load_n)};
static const double QC_C_W = {_c_double(p.tire_stiffness_n_per_m)};
static const double QC_K_W = {_c_double(p.tire_damping_ns_per_m)};
static const double QC_C_B = {_c_double(p.body_spring_n_per_m)};
static const double QC_M_B = {_c_double(p.body_mass_kg)};
static const double QC_M_W = {_c_double(p.wheel_mass_kg)};

/* k_B (N.s/m) per level: QuarterCarParams.damping_ns_per_m(level * resolution). */
static const double QC_KB[QC_LEVELS] = {{
{damping}}};

static const double QC_AD[2][QC_LEVELS][16] = {{
{",".join(rows["ad"])}}};

static const double QC_BD[2][QC_LEVELS][12] = {{
{",".join(rows["bd"])}}};

#endif
"""
        return {"quarter_car_tables.h": text}

    def map_text(self) -> str:
        return """# The bench's map for its own exported quarter car (rt_plant.fmu_plant.FmuPlant).
# road_height/road_velocity take the road at the step start (tire mode, outputs), the _mid
# inputs the road at mid-step, as the bench's plant samples it: bit for bit the built-in plant.
[inputs]
damper_current = "damper_current"
road_height = "road_height"
road_velocity = "road_velocity"
road_height_mid = "road_height_mid"
road_velocity_mid = "road_velocity_mid"

[outputs]
body_accel = "body_accel"
wheel_accel = "wheel_accel"
wheel_load = "wheel_load"
spring_travel = "spring_travel"
relative_velocity = "relative_velocity"
body_velocity = "body_velocity"
wheel_velocity = "wheel_velocity"
lifted_off = "lifted_off"

[parameters]
mid_step_road = true
"""


VEHICLES: dict[str, Callable[[float, Any], VehicleExport]] = {"quarter": QuarterCarExport}
"""Vehicles the exporter can build, by their --vehicle name: (plant step s, the vehicle's
parameters or None for its defaults) -> VehicleExport."""

PLANNED_VEHICLES = ("full",)
"""Names users may try that the bench has no plant for yet."""


def _model_description(vehicle: VehicleExport, guid: str, sources: list[str]) -> str:
    esc = xml.sax.saxutils.quoteattr
    constants = vehicle.constants()
    lines = []
    outputs = []
    reals = [v for v in vehicle.variables if v.type == "Real"]
    booleans = [v for v in vehicle.variables if v.type == "Boolean"]
    if vehicle.variables != (*reals, *booleans):
        raise ValueError("an exported FMU lists its Reals before its Booleans")
    for vr, v in enumerate(vehicle.variables):  # Reals, then Booleans: vr = position
        attrs = (
            f'name={esc(v.name)} valueReference="{vr}" causality="{v.causality}" '
            f'variability="{v.variability}"'
        )
        start = constants.get(v.name, v.start)
        if v.causality == "local" and v.variability == "constant":
            attrs += ' initial="exact"'
        attrs += f" description={esc(v.description)}"
        type_attrs = f' unit="{v.unit}"' if v.unit else ""
        if start is not None:
            text = ("true" if start else "false") if v.type == "Boolean" else repr(float(start))
            type_attrs += f' start="{text}"'
        lines.append(f"    <ScalarVariable {attrs}><{v.type}{type_attrs}/></ScalarVariable>")
        if v.causality == "output":
            outputs.append(vr + 1)  # ModelStructure counts ScalarVariables from 1
    units = "\n".join(
        f'    <Unit name="{name}"><BaseUnit '
        + " ".join(f'{base}="{exp}"' for base, exp in exps.items())
        + "/></Unit>"
        for name, exps in UNIT_DEFINITIONS.items()
    )
    files = "\n".join(f'        <File name="{name}"/>' for name in sources)
    unknowns = "\n".join(f'      <Unknown index="{i}"/>' for i in outputs)
    step = repr(float(vehicle.step_s))
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="{vehicle.model_name}"
  guid="{guid}"
  description={esc(vehicle.description)}
  generationTool="suspension-hil-bench rt_plant/fmu_export.py"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <CoSimulation
    modelIdentifier="{vehicle.model_identifier}"
    canHandleVariableCommunicationStepSize="false"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true"
    canNotUseMemoryManagementFunctions="true">
    <SourceFiles>
{files}
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
{units}
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusError" description="errors"/>
    <Category name="logAll" description="everything"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stepSize="{step}"/>
  <ModelVariables>
{chr(10).join(lines)}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{unknowns}
    </Outputs>
    <InitialUnknowns>
{unknowns}
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def _config_header(vehicle: VehicleExport, guid: str) -> str:
    constants = vehicle.constants()
    reals = [v for v in vehicle.variables if v.type == "Real"]
    booleans = [v for v in vehicle.variables if v.type == "Boolean"]
    defines = [f"#define VR_{v.name.upper()} {i}" for i, v in enumerate(reals)]
    defines += [f"#define VR_{v.name.upper()} {len(reals) + i}" for i, v in enumerate(booleans)]

    def start(v: Variable) -> str:
        value = constants.get(v.name, v.start)
        if v.type == "Boolean":
            return "1" if value else "0"
        return _c_double(0.0 if value is None else float(value))

    header = vehicle.model_sources[1] if len(vehicle.model_sources) > 1 else None
    return f"""/* Generated by rt_plant/fmu_export.py: do not edit. */
#ifndef FMU_CONFIG_H
#define FMU_CONFIG_H

#define FMU_GUID "{guid}"
#define FMU_N_REAL {len(reals)}
#define FMU_N_BOOLEAN {len(booleans)}
#define FMU_BOOLEAN_VR0 {len(reals)}

{chr(10).join(defines)}

/* KIND_PARAMETER 0, KIND_INPUT 1, KIND_OUTPUT 2, KIND_CONSTANT 3 (fmu_model.h) */
static const unsigned char fmu_real_kind[FMU_N_REAL] = {{{", ".join(str(v.kind) for v in reals)}}};
static const double fmu_real_start[FMU_N_REAL] = {{{", ".join(start(v) for v in reals)}}};
static const unsigned char fmu_boolean_kind[FMU_N_BOOLEAN] = {{{", ".join(str(v.kind) for v in booleans)}}};
static const int fmu_boolean_start[FMU_N_BOOLEAN] = {{{", ".join(start(v) for v in booleans)}}};

{f'#include "{header}"' if header else ""}

#endif
"""  # noqa: E501


def find_compiler(cc: str | None = None) -> str:
    """The C compiler: ``cc``, else $CC, gcc or cc on PATH. FmuBuildError when none is."""
    for name in (cc, os.environ.get("CC"), "gcc", "cc"):
        if name and (path := shutil.which(name)):
            return path
    raise FmuBuildError(
        "bench fmu export compiles the plant in C and finds no compiler ($CC, gcc, cc): "
        "install one (Debian: apt-get install gcc)"
    )


def _fmi_headers() -> Path:
    from rt_plant.fmu_instance import import_fmpy

    fmpy = import_fmpy()
    path = Path(str(fmpy.__file__)).parent / "c-code"
    if not (path / "fmi2Functions.h").is_file():
        raise FmuBuildError(f"FMPy's FMI 2.0 headers are missing: no {path / 'fmi2Functions.h'}")
    return path


def make_vehicle(vehicle: str, step_s: float, params: Any = None) -> VehicleExport:
    """The exporter of a vehicle by name (ConfigError for one the bench has not)."""
    if not step_s > 0:
        raise ConfigError(f"plant step must be > 0 s, got {step_s}")
    if vehicle in PLANNED_VEHICLES:
        raise ConfigError(
            f"the {vehicle} vehicle has no plant in the bench yet; choose from "
            f"{', '.join(VEHICLES)}"
        )
    factory = VEHICLES.get(vehicle)
    if factory is None:
        raise ConfigError(f"unknown vehicle {vehicle!r}; choose from {', '.join(VEHICLES)}")
    return factory(step_s, params)


def export_fmu(
    path: str | Path,
    vehicle: str = "quarter",
    *,
    step_s: float = 0.001,
    params: Any = None,
    cc: str | None = None,
) -> Path:
    """Build the bench's plant ``vehicle`` as an FMI 2.0 co-simulation FMU at ``path`` for the
    plant step ``step_s`` (s), with the vehicle's parameters (None: its defaults; the quarter
    car takes a QuarterCarParams) and the C compiler ``cc`` (None: $CC, gcc or cc). Returns
    the path. ConfigError for an unknown vehicle or step, FmuBuildError when it cannot
    compile."""
    from rt_plant.fmu_instance import import_fmpy

    fmpy = import_fmpy()
    if fmpy.platform != PLATFORM:
        raise FmuBuildError(f"the exporter builds {PLATFORM} binaries; this is {fmpy.platform}")
    export = make_vehicle(vehicle, step_s, params)
    path = Path(path)
    compiler = find_compiler(cc)
    headers = _fmi_headers()

    generated = export.generated_sources()
    digest = hashlib.sha256()
    for name in sorted(generated):
        digest.update(generated[name].encode())
    digest.update(export.model_identifier.encode())
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, digest.hexdigest())) + "}"
    package, folder = C_SOURCE_DIR
    c_dir = resources.files(package).joinpath(folder)
    sources = {
        name: c_dir.joinpath(name).read_text() for name in (*GLUE_SOURCES, *export.model_sources)
    }
    sources.update(generated)
    sources["fmu_config.h"] = _config_header(export, guid)
    c_files = [GLUE_SOURCES[0], export.model_sources[0]]

    with tempfile.TemporaryDirectory(prefix="bench-fmu-export-") as tmp:
        src = Path(tmp) / "sources"
        src.mkdir()
        for name, text in sources.items():
            (src / name).write_text(text)
        library = Path(tmp) / f"{export.model_identifier}.so"
        command = [
            compiler, *COMPILE_FLAGS, "-I", str(headers), "-I", str(src),
            *(str(src / name) for name in c_files), "-o", str(library), "-lm",
        ]  # fmt: skip
        try:
            done = subprocess.run(command, capture_output=True, text=True, check=False)
        except OSError as exc:
            raise FmuBuildError(f"cannot run {compiler}: {exc.strerror}") from None
        if done.returncode != 0:
            lines = done.stderr.strip().splitlines()
            first = next((ln for ln in lines if "error" in ln), lines[0] if lines else "")
            raise FmuBuildError(
                f"{Path(compiler).name} failed (exit code {done.returncode})"
                + (f": {first.strip()}" if first else "")
            )
        description = _model_description(export, guid, c_files)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            partial = path.with_name(f".{path.name}.{os.getpid()}.part")
            with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
                zf.writestr("modelDescription.xml", description)
                zf.write(library, f"binaries/{PLATFORM}/{library.name}")
                for name in sorted(sources):
                    zf.write(src / name, f"sources/{name}")
                zf.writestr("resources/bench-map.toml", export.map_text())
            os.replace(partial, path)
        except OSError as exc:
            raise ConfigError(f"cannot write {path}: {exc.strerror}") from None
    return path
