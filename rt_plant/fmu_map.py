"""The map file of an FMU plant: which FMU variables take the damper current and the road, and
which fill each sensor signal, with their units (TOML).

    vehicle = "quarter"                # optional: the signal set (one corner)

    [road]
    source = "bench"                   # "bench" (default): the bench sets the road inputs below;
                                       # "fmu": the FMU makes its own road (no road inputs)
    sample = "mid"                     # "mid" (default) or "start": the road sample the inputs
                                       # hold over a step, at t + h/2 or at t

    [inputs]
    damper_current = "i_damper"        # a variable name (unit: as the FMU declares it, else SI)
    road_height = { name = "zr", unit = "mm" }
    road_velocity = "vr"               # optional
    # road_height_mid, road_velocity_mid: optional; then road_height/road_velocity take the road
    # at the step start and these the road at mid-step (the bench's own exported plant)

    [outputs]
    body_accel = "a_body"
    wheel_accel = { name = "a_wheel", unit = "g" }
    wheel_load = { name = "F_dyn", offset = 4031.91 }   # bench = scale * SI(value) + offset
    spring_travel = { name = "s_mm", unit = "mm", scale = -1.0 }
    # optional: relative_velocity, body_velocity, wheel_velocity, lifted_off (Boolean, or a
    # Real that is > 0.5 while the tire is off the ground)

    [parameters]                       # optional: start values set before initialization,
    h_internal = 0.00025               # in the FMU's own units

    [experiment]
    tolerance = 1e-6                   # optional: passed to the FMU at set-up

A signal's table takes ``name`` (required), ``unit``, ``scale`` and ``offset``. The value the
bench uses is ``scale * SI(fmu_value) + offset`` (inputs: the inverse), where SI() converts
from the variable's unit: the map's ``unit``, else the unit the FMU declares, else the bench's
SI unit. A unit is a name the FMU defines (UnitDefinitions with a BaseUnit of the right
dimension) or one of :data:`UNITS`. A map unit that contradicts the FMU's declared one is an
error. Bench units and signs: shared/notes/domain.md (z up; travel and relative velocity > 0 in
rebound; wheel load with the static load, >= 0).

:func:`load_map` / :func:`parse_map` check the file's shape; :func:`bind_map` checks it against
an FMU's model description and resolves value references and conversions.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rt_plant.fmu_errors import FmuMapError, FmuVariableError

# Dimensions as exponents of (kg, m, s, A), the FMI BaseUnit attributes the bench needs.
LENGTH = (0, 1, 0, 0)
VELOCITY = (0, 1, -1, 0)
ACCELERATION = (0, 1, -2, 0)
FORCE = (1, 1, -2, 0)
CURRENT = (0, 0, 0, 1)
FLAG = None
"""lifted_off: a Boolean (or a Real > 0.5), no unit."""

DIMENSION_NAMES = {
    LENGTH: "a length",
    VELOCITY: "a velocity",
    ACCELERATION: "an acceleration",
    FORCE: "a force",
    CURRENT: "a current",
}

STANDARD_GRAVITY_MPS2 = 9.80665
UNITS: dict[tuple[int, int, int, int], dict[str, float]] = {
    LENGTH: {"m": 1.0, "mm": 1e-3, "cm": 1e-2},
    VELOCITY: {"m/s": 1.0, "mm/s": 1e-3, "km/h": 1 / 3.6},
    ACCELERATION: {
        "m/s2": 1.0,
        "m/s^2": 1.0,
        "m.s-2": 1.0,
        "mm/s2": 1e-3,
        "g": STANDARD_GRAVITY_MPS2,
    },
    FORCE: {"N": 1.0, "kN": 1e3, "daN": 10.0},
    CURRENT: {"A": 1.0, "mA": 1e-3},
}
"""Units the bench knows without the FMU's help: name -> factor to SI, per dimension. "g" is
standard gravity (9.80665 m/s2), not the plant's gravity parameter."""


@dataclass(frozen=True)
class SignalSpec:
    """One bench signal a map can name."""

    dimension: tuple[int, int, int, int] | None
    required: bool


ROAD_INPUTS = ("road_height", "road_velocity", "road_height_mid", "road_velocity_mid")

VEHICLES: dict[str, tuple[dict[str, SignalSpec], dict[str, SignalSpec]]] = {
    "quarter": (
        {
            "damper_current": SignalSpec(CURRENT, True),
            "road_height": SignalSpec(LENGTH, False),  # required when the bench makes the road
            "road_velocity": SignalSpec(VELOCITY, False),
            "road_height_mid": SignalSpec(LENGTH, False),
            "road_velocity_mid": SignalSpec(VELOCITY, False),
        },
        {
            "body_accel": SignalSpec(ACCELERATION, True),
            "wheel_accel": SignalSpec(ACCELERATION, True),
            "wheel_load": SignalSpec(FORCE, True),
            "spring_travel": SignalSpec(LENGTH, True),
            "relative_velocity": SignalSpec(VELOCITY, False),
            "body_velocity": SignalSpec(VELOCITY, False),
            "wheel_velocity": SignalSpec(VELOCITY, False),
            "lifted_off": SignalSpec(FLAG, False),
        },
    ),
}
"""Per vehicle: (inputs, outputs) a map can name. A second vehicle (the full car) adds its own
signal set here (one damper current and road input per corner ...)."""

TOP_KEYS = {"vehicle", "road", "inputs", "outputs", "parameters", "experiment"}
ROAD_SOURCES = ("bench", "fmu")
ROAD_SAMPLES = ("mid", "start")


@dataclass(frozen=True)
class SignalMap:
    """A bench signal and the FMU variable that carries it, as the map file says."""

    signal: str
    variable: str
    unit: str | None = None
    scale: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class FmuMap:
    """A checked map file (its shape; :func:`bind_map` checks it against an FMU)."""

    vehicle: str
    road_source: str
    road_sample: str
    inputs: tuple[SignalMap, ...]
    outputs: tuple[SignalMap, ...]
    parameters: tuple[tuple[str, bool | int | float | str], ...] = ()
    tolerance: float | None = None
    source: str = "map"
    """Where the map came from (a file name), for messages."""

    def input(self, signal: str) -> SignalMap | None:
        """The input mapping of a bench signal, or None."""
        return next((s for s in self.inputs if s.signal == signal), None)

    def output(self, signal: str) -> SignalMap | None:
        """The output mapping of a bench signal, or None."""
        return next((s for s in self.outputs if s.signal == signal), None)


def load_map(path: str | Path) -> FmuMap:
    """Read and check a map file. FmuMapError (one line) for anything malformed."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise FmuMapError(f"cannot read FMU map {path}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise FmuMapError(f"FMU map {path} is not UTF-8 text") from None
    return parse_map_text(text, str(path))


def parse_map_text(text: str, source: str = "map") -> FmuMap:
    """Check a map given as TOML text."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise FmuMapError(f"{source}: not valid TOML: {exc}") from None
    return parse_map(data, source)


def _where(source: str, key: str) -> str:
    return f"{source}: {key}"


def _table(data: Mapping[str, Any], key: str, source: str) -> Mapping[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, Mapping):
        raise FmuMapError(f"{_where(source, key)} must be a table, got {_kind(value)}")
    return value


def _kind(value: object) -> str:
    return {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "an array",
        dict: "a table",
    }.get(type(value), type(value).__name__)


def _choice(table: Mapping[str, Any], key: str, choices: tuple[str, ...], where: str) -> str:
    value = table.get(key, choices[0])
    if not isinstance(value, str) or value not in choices:
        shown = repr(value) if isinstance(value, str) else _kind(value)
        raise FmuMapError(f"{where}.{key} must be one of {', '.join(choices)}, got {shown}")
    return value


def _number(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise FmuMapError(f"{where} must be a number, got {_kind(value)}")
    number = float(value)
    if not math.isfinite(number):
        raise FmuMapError(f"{where} must be finite, got {number}")
    return number


def _signal(signal: str, value: object, where: str, spec: SignalSpec) -> SignalMap:
    if isinstance(value, str):
        value = {"name": value}
    if not isinstance(value, Mapping):
        raise FmuMapError(
            f"{where} must be a variable name or a table with name, unit, scale, offset; "
            f"got {_kind(value)}"
        )
    unknown = sorted(set(value) - {"name", "unit", "scale", "offset"})
    if unknown:
        raise FmuMapError(f"{where}: unknown key {unknown[0]!r} (name, unit, scale, offset)")
    name = value.get("name")
    if not isinstance(name, str) or not name:
        raise FmuMapError(f"{where}.name must be a variable name, got {_kind(name)}")
    unit = value.get("unit")
    if unit is not None and (not isinstance(unit, str) or not unit):
        raise FmuMapError(f"{where}.unit must be a unit name, got {_kind(unit)}")
    scale = _number(value.get("scale", 1.0), f"{where}.scale")
    offset = _number(value.get("offset", 0.0), f"{where}.offset")
    if scale == 0.0:
        raise FmuMapError(f"{where}.scale must not be 0")
    if spec.dimension is FLAG and (unit is not None or "scale" in value or "offset" in value):
        raise FmuMapError(f"{where} is a flag: it takes a name only (no unit, scale, offset)")
    return SignalMap(signal, name, unit, scale, offset)


def _signals(
    table: Mapping[str, Any], specs: dict[str, SignalSpec], where: str
) -> tuple[SignalMap, ...]:
    unknown = sorted(set(table) - set(specs))
    if unknown:
        raise FmuMapError(f"{where}: unknown signal {unknown[0]!r}; choose from {', '.join(specs)}")
    for signal, spec in specs.items():
        if spec.required and signal not in table:
            raise FmuMapError(f"{where}.{signal} is missing (it is required)")
    return tuple(
        _signal(signal, table[signal], f"{where}.{signal}", specs[signal])
        for signal in specs
        if signal in table
    )


def parse_map(data: Mapping[str, Any], source: str = "map") -> FmuMap:
    """Check a map given as parsed TOML (a dict)."""
    unknown = sorted(set(data) - TOP_KEYS)
    if unknown:
        raise FmuMapError(
            f"{source}: unknown key {unknown[0]!r}; a map has {', '.join(sorted(TOP_KEYS))}"
        )
    vehicle = data.get("vehicle", "quarter")
    if not isinstance(vehicle, str) or vehicle not in VEHICLES:
        shown = repr(vehicle) if isinstance(vehicle, str) else _kind(vehicle)
        raise FmuMapError(f"{source}: vehicle must be one of {', '.join(VEHICLES)}, got {shown}")
    input_specs, output_specs = VEHICLES[vehicle]

    road = _table(data, "road", source)
    unknown = sorted(set(road) - {"source", "sample"})
    if unknown:
        raise FmuMapError(f"{source}: road: unknown key {unknown[0]!r} (source, sample)")
    road_where = _where(source, "road")
    road_source = _choice(road, "source", ROAD_SOURCES, road_where)
    road_sample = _choice(road, "sample", ROAD_SAMPLES, road_where)

    if "inputs" not in data:
        raise FmuMapError(f"{source}: [inputs] is missing")
    if "outputs" not in data:
        raise FmuMapError(f"{source}: [outputs] is missing")
    inputs = _signals(_table(data, "inputs", source), input_specs, _where(source, "inputs"))
    outputs = _signals(_table(data, "outputs", source), output_specs, _where(source, "outputs"))

    mapped = {s.signal for s in inputs}
    road_mapped = sorted(mapped & set(ROAD_INPUTS))
    if road_source == "fmu" and road_mapped:
        raise FmuMapError(
            f"{source}: inputs.{road_mapped[0]} is mapped but road.source is fmu "
            "(the FMU makes its own road)"
        )
    if road_source == "bench":
        if "road_height" not in mapped:
            raise FmuMapError(
                f"{source}: inputs.road_height is missing (required while road.source is "
                'bench; set road.source = "fmu" when the FMU makes its own road)'
            )
        mids = [s for s in ("road_height_mid", "road_velocity_mid") if s in mapped]
        if mids and "sample" in road:
            raise FmuMapError(
                f"{source}: road.sample has no meaning when inputs.{mids[0]} is mapped "
                "(the start and mid-step roads each have their input)"
            )
        for mid in mids:
            base = mid.removesuffix("_mid")
            if base not in mapped:
                raise FmuMapError(f"{source}: inputs.{mid} is mapped without inputs.{base}")

    parameters_table = _table(data, "parameters", source)
    parameters: list[tuple[str, bool | int | float | str]] = []
    for name, value in parameters_table.items():
        if not isinstance(value, bool | int | float | str):
            raise FmuMapError(
                f"{source}: parameters.{name} must be a number, boolean or string, "
                f"got {_kind(value)}"
            )
        parameters.append((name, value))

    experiment = _table(data, "experiment", source)
    unknown = sorted(set(experiment) - {"tolerance"})
    if unknown:
        raise FmuMapError(f"{source}: experiment: unknown key {unknown[0]!r} (tolerance)")
    tolerance = None
    if "tolerance" in experiment:
        tolerance = _number(experiment["tolerance"], f"{source}: experiment.tolerance")
        if not tolerance > 0:
            raise FmuMapError(f"{source}: experiment.tolerance must be > 0, got {tolerance}")

    return FmuMap(
        vehicle, road_source, road_sample, inputs, outputs, tuple(parameters), tolerance, source
    )


# -- binding to an FMU ---------------------------------------------------------------------


@dataclass(frozen=True)
class BoundSignal:
    """A mapped signal resolved against an FMU: bench = gain * fmu + bias."""

    signal: str
    variable: str
    value_reference: int
    type: str
    """The FMU variable's type: Real (FMI 2.0), Float64 (FMI 3.0) or Boolean."""
    gain: float
    bias: float

    @property
    def identity(self) -> bool:
        """True when the value passes unchanged (no arithmetic in the hot path)."""
        return self.gain == 1.0 and self.bias == 0.0

    def to_fmu(self, bench_value: float) -> float:
        """An input's bench value (SI) as the FMU takes it."""
        return bench_value if self.identity else (bench_value - self.bias) / self.gain

    def to_bench(self, fmu_value: float) -> float:
        """An output's FMU value in the bench's unit and sign."""
        return fmu_value if self.identity else self.gain * fmu_value + self.bias


@dataclass(frozen=True)
class BoundMap:
    """A map checked against an FMU's model description."""

    map: FmuMap
    inputs: tuple[BoundSignal, ...]
    outputs: tuple[BoundSignal, ...]
    parameters: tuple[tuple[int, str, bool | int | float | str], ...]
    """(value reference, FMU type, value) of each parameter start value."""

    def input(self, signal: str) -> BoundSignal | None:
        """The bound input of a bench signal, or None."""
        return next((s for s in self.inputs if s.signal == signal), None)

    def output(self, signal: str) -> BoundSignal | None:
        """The bound output of a bench signal, or None."""
        return next((s for s in self.outputs if s.signal == signal), None)


REAL_TYPES = ("Real", "Float64")
SETTABLE_INPUT = ("input",)
READABLE_OUTPUT = ("output", "local")


def _declared_unit(variable: Any) -> str | None:
    unit = getattr(variable, "unit", None)
    if unit:
        return str(unit)
    declared = getattr(variable, "declaredType", None)
    unit = getattr(declared, "unit", None) if declared is not None else None
    return str(unit) if unit else None


def _unit_factor(
    unit: str, dimension: tuple[int, int, int, int], fmu_units: Mapping[str, Any]
) -> tuple[float, float] | None:
    """(factor, offset) to SI for a unit name of a dimension: the FMU's definition first, then
    the bench's table; None when neither knows it (or the FMU's has another dimension)."""
    defined = fmu_units.get(unit)
    base = getattr(defined, "baseUnit", None) if defined is not None else None
    if base is not None:
        exponents = (base.kg, base.m, base.s, base.A)
        other = (base.K, base.mol, base.cd, base.rad)
        if exponents == dimension and not any(other):
            return float(base.factor), float(base.offset)
        return None
    factor = UNITS[dimension].get(unit)
    return None if factor is None else (factor, 0.0)


def _unit_error(where: str, unit: str, dimension: tuple[int, int, int, int]) -> FmuMapError:
    known = ", ".join(UNITS[dimension])
    return FmuMapError(
        f"{where}: unknown unit {unit!r} for {DIMENSION_NAMES[dimension]}: use one of {known} "
        "or a unit the FMU defines with that dimension"
    )


def _bind_signal(
    mapping: SignalMap,
    spec: SignalSpec,
    where: str,
    variables: Mapping[str, Any],
    fmu_units: Mapping[str, Any],
    causalities: tuple[str, ...],
    fmu_name: str,
) -> BoundSignal:
    variable = variables.get(mapping.variable)
    role = "input" if causalities == SETTABLE_INPUT else "output"
    if variable is None:
        candidates = sorted(n for n, v in variables.items() if v.causality in causalities)
        shown = ", ".join(candidates[:12]) + (" ..." if len(candidates) > 12 else "")
        raise FmuVariableError(
            f"{where}: the FMU {fmu_name} has no variable {mapping.variable!r} "
            f"(its {role}s: {shown or 'none'})"
        )
    if variable.causality not in causalities:
        raise FmuVariableError(
            f"{where}: {mapping.variable!r} has causality {variable.causality}, "
            f"not {' or '.join(causalities)}"
        )
    vtype = str(variable.type)
    if spec.dimension is FLAG:
        if vtype not in (*REAL_TYPES, "Boolean"):
            raise FmuVariableError(f"{where}: {mapping.variable!r} is {vtype}, not Boolean or Real")
        return BoundSignal(
            mapping.signal, mapping.variable, variable.valueReference, vtype, 1.0, 0.0
        )
    if vtype not in REAL_TYPES:
        raise FmuVariableError(f"{where}: {mapping.variable!r} is {vtype}, not Real/Float64")
    if getattr(variable, "shape", None) or getattr(variable, "dimensions", None):
        raise FmuVariableError(f"{where}: {mapping.variable!r} is an array, not a scalar")
    dimension = spec.dimension
    declared = _declared_unit(variable)
    factor, offset = 1.0, 0.0
    if mapping.unit is not None:
        found = _unit_factor(mapping.unit, dimension, fmu_units)
        if found is None:
            raise _unit_error(where, mapping.unit, dimension)
        factor, offset = found
        if declared is not None and declared != mapping.unit:
            declared_factor = _unit_factor(declared, dimension, fmu_units)
            if declared_factor is not None and declared_factor != found:
                raise FmuMapError(
                    f"{where}: the map says unit {mapping.unit!r}, the FMU declares "
                    f"{declared!r} for {mapping.variable!r}"
                )
    elif declared is not None:
        found = _unit_factor(declared, dimension, fmu_units)
        if found is None:
            raise FmuMapError(
                f"{where}: the FMU declares unit {declared!r} for {mapping.variable!r}, which is "
                f"not {DIMENSION_NAMES[dimension]} the bench knows; name the unit in the map"
            )
        factor, offset = found
    # bench = scale * (factor * fmu + offset) + map offset
    gain = mapping.scale * factor
    bias = mapping.scale * offset + mapping.offset
    return BoundSignal(mapping.signal, mapping.variable, variable.valueReference, vtype, gain, bias)


def bind_map(fmap: FmuMap, model_description: Any, fmu_name: str = "") -> BoundMap:
    """Check a map against an FMU's model description (as fmpy.read_model_description gives
    it) and resolve value references, types and unit conversions. FmuVariableError for a
    missing variable or a wrong causality or type; FmuMapError for units and parameters."""
    fmu_name = fmu_name or getattr(model_description, "modelName", "") or "?"
    variables = {v.name: v for v in model_description.modelVariables}
    fmu_units = {u.name: u for u in (getattr(model_description, "unitDefinitions", None) or ())}
    input_specs, output_specs = VEHICLES[fmap.vehicle]
    src = fmap.source
    inputs = tuple(
        _bind_signal(
            m, input_specs[m.signal], f"{src}: inputs.{m.signal}", variables, fmu_units,
            SETTABLE_INPUT, fmu_name,
        )
        for m in fmap.inputs
    )  # fmt: skip
    outputs = tuple(
        _bind_signal(
            m, output_specs[m.signal], f"{src}: outputs.{m.signal}", variables, fmu_units,
            READABLE_OUTPUT, fmu_name,
        )
        for m in fmap.outputs
    )  # fmt: skip
    parameters = []
    for name, value in fmap.parameters:
        where = f"{src}: parameters.{name}"
        variable = variables.get(name)
        if variable is None:
            raise FmuVariableError(f"{where}: the FMU {fmu_name} has no variable {name!r}")
        if variable.causality not in ("parameter", "input") or variable.variability == "constant":
            raise FmuVariableError(
                f"{where}: {name!r} has causality {variable.causality} and variability "
                f"{variable.variability}: it cannot be given a start value"
            )
        vtype = str(variable.type)
        ok = (
            (vtype in REAL_TYPES and isinstance(value, int | float) and not isinstance(value, bool))
            or (vtype == "Boolean" and isinstance(value, bool))
            or (vtype.startswith(("Integer", "Int", "UInt", "Enumeration"))
                and isinstance(value, int) and not isinstance(value, bool))
            or (vtype == "String" and isinstance(value, str))
        )  # fmt: skip
        if not ok:
            raise FmuMapError(f"{where}: {name!r} is {vtype}, got {_kind(value)}")
        parameters.append((variable.valueReference, vtype, value))
    return BoundMap(fmap, inputs, outputs, tuple(parameters))
