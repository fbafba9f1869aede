"""A plant backend that steps an FMI co-simulation FMU at the plant's fixed step, with FMPy.

:class:`FmuPlant` has the step/outputs interface of :class:`rt_plant.model.QuarterCar`, so the
plant node and the SIL can use a user's plant (a Modelica, Simulink or hand-written model
exported as an FMU) where they use the built-in one:

    step(current_a, z0_mid_m, v0_mid_mps, z0_m, v0_mps)   # one step of step_s
    outputs(current_a, z0_m, v0_mps) -> PlantOutputs       # at the present instant

FMI 2.0 and FMI 3.0 co-simulation FMUs are supported (FMPy's FMU2Slave and FMU3Slave). Per
instance: instantiate, parameter start values from the map, setupExperiment (FMI 2.0), enter
and exit initialization mode with the initial inputs; then per step set the inputs, doStep
(t = k * step_s, h = step_s) and, at a sample, set the inputs of that instant and get the
outputs; terminate and free at :meth:`FmuPlant.close`. Which variables take the damper current
and the road and which fill each sensor signal comes from a map file (:mod:`rt_plant.fmu_map`).

Inputs hold over a step (the master's zero-order hold). By default (map ``road.sample =
"mid"``) step() sets the road at mid-step, t + h/2, which the bench samples anyway: the held
road is then second-order accurate, as the built-in plant's. outputs() sets the road at the
instant it evaluates, so outputs with direct feedthrough (a tire force) see the present road.

Start-up checks, each a one-line ConfigError (:mod:`rt_plant.fmu_errors`): an FMU that is not
co-simulation, an unsupported FMI version or platform, a malformed map, a mapped variable the
FMU lacks, a step the FMU cannot take (FMI 3.0 fixedInternalStepSize; and a probe: a throwaway
instance takes one step at start-up, so an FMU that refuses the step size fails here and not in
the loop). A doStep that fails while the plant runs raises :class:`FmuStepError` (as does an
output that is not finite); the instance is unusable afterwards and every later call raises the
same error, so the caller (the plant node) can go to its fail-safe state.

The per-step cost is some microseconds, about twice the built-in plant's (scripts/bench_fmu.py
measures both side by side): the loop calls the FMU's functions through ctypes with prepared
arguments and buffers, which costs less than half of what FMPy's list-based methods do.
"""

from __future__ import annotations

import math
import operator
import shutil
import struct
import tempfile
import weakref
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bench.contract.errors import ConfigError
from rt_plant.fmu_errors import (
    FmuConfigError,
    FmuInterfaceError,
    FmuStepError,
    FmuStepSizeError,
)
from rt_plant.fmu_instance import Instance, import_fmpy, status_label
from rt_plant.fmu_map import FmuMap, bind_map, load_map, parse_map_text
from rt_plant.model import PlantOutputs

EMBEDDED_MAP = "resources/bench-map.toml"
"""Where an FMU may carry its own map (the bench's exported plant does)."""

STEP_TOLERANCE = 1e-9
"""Relative tolerance of "the plant step is a multiple of the FMU's fixed internal step"."""

# Which argument of step(current, z0_mid, v0_mid, z0, v0) feeds each input signal; outputs()
# takes (current, z0, v0).
_STEP_ARG = {
    "damper_current": 0,
    "road_height": 1,
    "road_velocity": 2,
    "road_height_mid": 1,
    "road_velocity_mid": 2,
}
_STEP_ARG_AT_START = {"road_height": 3, "road_velocity": 4}
_OUTPUT_ARG = {"damper_current": 0, "road_height": 1, "road_velocity": 2}
_OUTPUT_ORDER = (
    "body_accel",
    "wheel_accel",
    "wheel_load",
    "spring_travel",
    "relative_velocity",
    "body_velocity",
    "wheel_velocity",
    "lifted_off",
)
"""The order of the Real outputs in the read buffer (the first four are required)."""


def embedded_map(fmu_path: str | Path) -> FmuMap | None:
    """The map an FMU carries in resources/bench-map.toml, or None."""
    try:
        with zipfile.ZipFile(fmu_path) as zf:
            if EMBEDDED_MAP not in zf.namelist():
                return None
            text = zf.read(EMBEDDED_MAP).decode("utf-8")
    except (OSError, zipfile.BadZipFile, UnicodeDecodeError) as exc:
        raise FmuInterfaceError(f"{fmu_path}: not a readable FMU: {exc}") from None
    return parse_map_text(text, f"{fmu_path}!{EMBEDDED_MAP}")


def map_of(fmu_path: str | Path, fmap: FmuMap | str | Path | None) -> FmuMap:
    """The map an FMU plant uses: ``fmap`` (a map or its file), else the one the FMU carries;
    FmuConfigError when there is none. Checks the map's shape only (not against the FMU)."""
    if isinstance(fmap, FmuMap):
        return fmap
    if fmap is not None:
        return load_map(fmap)
    if not Path(fmu_path).is_file():
        raise FmuInterfaceError(f"no FMU file {fmu_path}")
    found = embedded_map(fmu_path)
    if found is None:
        raise FmuConfigError(
            f"FMU {Path(fmu_path).name}: no map given and the FMU carries none ({EMBEDDED_MAP})"
        )
    return found


_isfinite = math.isfinite
_NAN = math.nan
_new_tuple = tuple.__new__  # a NamedTuple from a tuple without a per-field call


def _picker(indexes: list[int]) -> Callable[[tuple[float, ...]], tuple[float, ...]] | None:
    """A function that takes these items of an argument tuple (as a tuple), or None."""
    if not indexes:
        return None
    if len(indexes) == 1:
        index = indexes[0]
        return lambda args: (args[index],)
    return operator.itemgetter(*indexes)


class FmuOwnRoad:
    """The road of an FMU that makes its own (map ``road.source = "fmu"``), in the place of a
    :class:`rt_plant.road.Road`: the bench does not know it, so every sample is NaN (the FMU
    takes no road input, so nothing reads them but a trace), and the road parameters
    (road.amplitude_m, road.frequency_hz) do not apply: ConfigError, which the plant node
    answers with a bad-value acknowledgement."""

    def __init__(self, fmu_name: str) -> None:
        self.fmu_name = fmu_name

    def sample(self, t_s: float) -> tuple[float, float]:
        """(NaN, NaN): the road is inside the FMU."""
        return _NAN, _NAN

    def samples(self, t_s: Any) -> tuple[Any, Any]:
        """NaN arrays of the shape of t_s."""
        import numpy as np

        nan = np.full(np.shape(t_s), _NAN)
        return nan, nan.copy()

    def _refuse(self, name: str) -> ConfigError:
        return FmuConfigError(
            f"{name} does not apply: the FMU {self.fmu_name} makes its own road "
            '(its map says road.source = "fmu")'
        )

    def with_param(self, name: str, value: float, at_s: float | None = None) -> FmuOwnRoad:
        """Always ConfigError: the bench cannot change a road it does not make."""
        raise self._refuse(name)

    def param(self, name: str) -> float:
        """Always ConfigError (bench get shows NaN)."""
        raise self._refuse(name)

    @property
    def end_s(self) -> float | None:
        """None: the bench does not know when the FMU's road ends."""
        return None


def _check_fixed_step(md: Any, step_s: float) -> None:
    declared = getattr(md.coSimulation, "fixedInternalStepSize", None)
    if not declared:
        return
    fixed = float(declared)
    n = round(step_s / fixed)
    if n < 1 or abs(n * fixed - step_s) > STEP_TOLERANCE * step_s:
        raise FmuStepSizeError(
            f"FMU {md.modelName} has a fixed internal step of {fixed * 1e3:g} ms; the plant "
            f"step of {step_s * 1e3:g} ms is not a multiple of it"
        )


class FmuPlant:
    """An FMU as the plant, with QuarterCar's step/outputs interface. Time is the caller's:
    step k runs from k * step_s to (k + 1) * step_s.

    ``fmap`` is a map (:class:`FmuMap`, or a path to its TOML file); None uses the map the FMU
    carries (resources/bench-map.toml). ``initial_current_a`` and ``initial_road`` (z0 m, v0
    m/s) are the inputs at initialization. ``probe`` steps a throwaway instance once at
    start-up, so that a step size the FMU refuses is a start-up error.
    """

    def __init__(
        self,
        fmu_path: str | Path,
        fmap: FmuMap | str | Path | None = None,
        step_s: float = 0.001,
        *,
        initial_current_a: float = 0.0,
        initial_road: tuple[float, float] = (0.0, 0.0),
        probe: bool = True,
    ) -> None:
        if not step_s > 0:
            raise ConfigError(f"plant step must be > 0 s, got {step_s}")
        fmpy = import_fmpy()
        from fmpy import read_model_description, supported_platforms

        self.fmu_path = Path(fmu_path)
        self.step_s = step_s
        self._instance: Instance | None = None
        self._failure: FmuStepError | None = None
        self._steps = 0
        self.warnings = 0
        """doSteps that returned WARNING (the plant goes on)."""
        if not self.fmu_path.is_file():
            raise FmuInterfaceError(f"no FMU file {self.fmu_path}")
        try:
            md = read_model_description(str(self.fmu_path), validate=False)
        except Exception as exc:
            raise FmuInterfaceError(f"{self.fmu_path}: not a readable FMU: {exc}") from None
        self.model_description = md
        self.name: str = md.modelName or self.fmu_path.stem
        if md.fmiVersion not in ("2.0", "3.0"):
            raise FmuInterfaceError(
                f"FMU {self.name} is FMI {md.fmiVersion}; the bench steps FMI 2.0 and 3.0"
            )
        if md.coSimulation is None:
            offers = "Model Exchange" if md.modelExchange is not None else "no interface"
            raise FmuInterfaceError(
                f"FMU {self.name} is not a co-simulation FMU (it offers {offers}); the plant "
                "steps co-simulation FMUs: export it for Co-Simulation"
            )
        platforms = supported_platforms(str(self.fmu_path))
        if fmpy.platform not in platforms:
            has = ", ".join(p for p in platforms if p != "c-code") or "none"
            hint = (
                f"; it has C sources: `fmpy compile {self.fmu_path}` builds one"
                if "c-code" in platforms
                else ""
            )
            raise FmuInterfaceError(
                f"FMU {self.name} has no binary for {fmpy.platform} (binaries for: {has}){hint}"
            )

        if fmap is None:
            found = embedded_map(self.fmu_path)
            if found is None:
                raise FmuConfigError(
                    f"FMU {self.name}: no map given and the FMU carries none ({EMBEDDED_MAP})"
                )
            fmap = found
        elif not isinstance(fmap, FmuMap):
            fmap = load_map(fmap)
        self.map = fmap
        self.bound = bind_map(fmap, md, self.name)
        _check_fixed_step(md, step_s)
        self.initial_current_a = initial_current_a
        self.initial_road = initial_road
        self._build_plans()

        self._unzip_dir = tempfile.mkdtemp(prefix="bench-fmu-")
        self._cleanup = weakref.finalize(self, shutil.rmtree, self._unzip_dir, True)
        try:
            fmpy.extract(str(self.fmu_path), self._unzip_dir)
            if probe:
                self._probe()
            self._open()
        except FmuConfigError:
            self.close()
            raise
        except Exception as exc:
            self.close()
            raise FmuInterfaceError(f"{self.fmu_path}: cannot extract or start: {exc}") from None
        self.static_wheel_load_n = self.outputs(
            initial_current_a, initial_road[0], initial_road[1]
        ).wheel_load_n
        """The wheel load (N) right after initialization: the FMU's static load when it
        starts at rest on a flat road."""

    @property
    def makes_own_road(self) -> bool:
        """True when the FMU makes its own road (map road.source = "fmu"): the bench's road
        and its parameters do not apply (:class:`FmuOwnRoad`)."""
        return self.map.road_source == "fmu"

    @property
    def has_velocities(self) -> bool:
        """True when the map gives outputs.body_velocity and outputs.wheel_velocity, which the
        ideal-state reference mode needs (:meth:`velocities`)."""
        return self._index["body_velocity"] >= 0 and self._index["wheel_velocity"] >= 0

    def require_velocities(self) -> None:
        """FmuConfigError (one line) unless :attr:`has_velocities`."""
        if not self.has_velocities:
            raise FmuConfigError(
                f"{self.map.source}: the ideal-state mode needs the true body and wheel "
                "velocities: map outputs.body_velocity and outputs.wheel_velocity"
            )

    # -- set-up ---------------------------------------------------------------------------

    def _build_plans(self) -> None:
        """Which argument feeds each input, in which order the outputs come, conversions."""
        bound = self.bound
        at_start = bound.input("road_height_mid") is not None or self.map.road_sample == "start"
        step_inputs = []
        for s in bound.inputs:
            arg = _STEP_ARG[s.signal]
            if at_start and s.signal in _STEP_ARG_AT_START:
                arg = _STEP_ARG_AT_START[s.signal]
            step_inputs.append((arg, s))
        self._step_inputs = step_inputs
        self._step_identity = all(s.identity for _a, s in step_inputs)
        self._step_pick = _picker([arg for arg, _s in step_inputs])
        self._step_plan = [(arg, s.gain, s.bias) for arg, s in step_inputs]
        out_inputs = [(_OUTPUT_ARG[s.signal], s) for s in bound.inputs if s.signal in _OUTPUT_ARG]
        self._out_inputs = out_inputs
        self._out_in_identity = all(s.identity for _a, s in out_inputs)
        self._out_in_pick = _picker([arg for arg, _s in out_inputs])
        self._out_in_plan = [(arg, s.gain, s.bias) for arg, s in out_inputs]

        order = list(_OUTPUT_ORDER)
        reals = sorted(
            (s for s in bound.outputs if s.type != "Boolean"), key=lambda s: order.index(s.signal)
        )
        self._out_signals = reals
        self._out_identity = all(s.identity for s in reals)
        self._out_plan = [(s.gain, s.bias) for s in reals]
        self._unpack_out = struct.Struct(f"{len(reals)}d").unpack_from
        names = [s.signal for s in reals]
        self._index = {name: names.index(name) if name in names else -1 for name in order}
        self._tail = (
            self._index["relative_velocity"],
            self._index["body_velocity"],
            self._index["wheel_velocity"],
            self._index["lifted_off"],
        )
        flag = bound.output("lifted_off")
        self._flag_signal = flag if flag is not None and flag.type == "Boolean" else None

    def _initial_inputs(self) -> dict[str, float]:
        z0, v0 = self.initial_road
        return {
            "damper_current": self.initial_current_a,
            "road_height": z0,
            "road_velocity": v0,
            "road_height_mid": z0,
            "road_velocity_mid": v0,
        }

    def _new_instance(self, name: str) -> Instance:
        instance = Instance(import_fmpy(), self.model_description, self._unzip_dir, name)
        try:
            instance.start(
                self.model_description, self.bound, self._initial_inputs(), self.map.tolerance
            )
        except BaseException:
            instance.close()
            raise
        return instance

    def _probe(self) -> None:
        """One step on a throwaway instance: a refused step size fails here, at start-up."""
        probe = self._new_instance("rt_plant_probe")
        try:
            status = probe.stepper()(0.0, self.step_s)
            if status > 1:
                probe.fatal = status == 4
                raise FmuStepSizeError(
                    f"FMU {self.name} cannot take the plant step of {self.step_s * 1e3:g} ms: "
                    f"its first doStep returned {status_label(status)}{probe.last_message(': ')}"
                )
        finally:
            probe.close()

    def _open(self) -> None:
        instance = self._instance = self._new_instance("rt_plant")
        self._step_values, self._set_step = instance.setter(
            [s.value_reference for _a, s in self._step_inputs]
        )
        self._out_in_values, self._set_out_in = instance.setter(
            [s.value_reference for _a, s in self._out_inputs]
        )
        self._out_values, self._get_out = instance.getter(
            [s.value_reference for s in self._out_signals]
        )
        flag = self._flag_signal
        self._flag_values, self._get_flag = instance.getter(
            [flag.value_reference] if flag is not None else [], boolean=True
        )
        self._do_step = instance.stepper()
        self._steps = 0
        self._failure = None

    # -- the loop -------------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        """The plant's time: the end of the last step (s)."""
        return self._steps * self.step_s

    @property
    def failure(self) -> FmuStepError | None:
        """The error that made the FMU unusable, or None."""
        return self._failure

    def _fail(self, status: int | str, t_s: float) -> FmuStepError:
        label = status_label(status) if isinstance(status, int) else status
        instance = self._instance
        message = instance.last_message() if instance is not None else ""
        if instance is not None and label == "FATAL":
            instance.fatal = True
        if label == "NON_FINITE":
            text = f"FMU {self.name}: an output is not finite at t = {t_s:.6f} s"
        else:
            text = (
                f"FMU {self.name}: doStep from t = {t_s:.6f} s over {self.step_s * 1e3:g} ms "
                f"returned {label}"
            )
        self._failure = FmuStepError(
            text + (f": {message}" if message else ""), t_s, label, message
        )
        return self._failure

    def step(
        self, current_a: float, z0_mid_m: float, v0_mid_mps: float, z0_m: float, v0_mps: float
    ) -> None:
        """Advance one step: set the inputs (the road at mid-step by default; see the module
        docstring), doStep from t = k step_s. FmuStepError when the FMU fails."""
        if self._failure is not None:
            raise self._failure
        t_s = self._steps * self.step_s
        if self._step_pick is not None:
            args = (current_a, z0_mid_m, v0_mid_mps, z0_m, v0_mps)
            values = self._step_values
            if self._step_identity:
                values[:] = self._step_pick(args)
            else:
                for i, (arg, gain, bias) in enumerate(self._step_plan):
                    values[i] = (args[arg] - bias) / gain
            status = self._set_step()
            if status > 1:
                raise self._fail(status, t_s)
        status = self._do_step(t_s, self.step_s)
        if status:
            if status > 1:
                raise self._fail(status, t_s)
            self.warnings += 1
        self._steps += 1

    def outputs(self, current_a: float, z0_m: float, v0_mps: float) -> PlantOutputs:
        """The sensor signals now, with the inputs of this instant (direct feedthrough):
        body and wheel acceleration (m/s^2), wheel load (N, static load included), spring
        travel (m, > 0 rebound), relative velocity (m/s; NaN unless the map gives it or both
        body and wheel velocity) and lift-off (mapped, else wheel load <= 0)."""
        if self._failure is not None:
            raise self._failure
        if self._out_in_pick is not None:
            args = (current_a, z0_m, v0_mps)
            values = self._out_in_values
            if self._out_in_identity:
                values[:] = self._out_in_pick(args)
            else:
                for i, (arg, gain, bias) in enumerate(self._out_in_plan):
                    values[i] = (args[arg] - bias) / gain
            status = self._set_out_in()
            if status > 1:
                raise self._fail(status, self.time_s)
        status = self._get_out()
        if status > 1:
            raise self._fail(status, self.time_s)
        out: tuple[float, ...] = self._unpack_out(self._out_values)
        if not self._out_identity:
            out = tuple(
                gain * x + bias for x, (gain, bias) in zip(out, self._out_plan, strict=True)
            )
        a_body, a_wheel, load, travel = out[0], out[1], out[2], out[3]
        # One test for all four: a NaN or an infinity in any of them makes the sum non-finite.
        if not _isfinite(a_body + a_wheel + load + travel):
            raise self._fail("NON_FINITE", self.time_s)
        i_rel, i_body, i_wheel, i_flag = self._tail
        if i_rel >= 0:
            v_rel = out[i_rel]
        elif i_body >= 0 and i_wheel >= 0:
            v_rel = out[i_body] - out[i_wheel]
        else:
            v_rel = _NAN
        if self._flag_signal is not None:
            status = self._get_flag()
            if status > 1:
                raise self._fail(status, self.time_s)
            lifted = bool(self._flag_values[0])
        elif i_flag >= 0:
            lifted = out[i_flag] > 0.5
        else:
            lifted = load <= 0.0
        return _new_tuple(PlantOutputs, (a_body, a_wheel, load, travel, v_rel, lifted))

    def velocities(self) -> tuple[float, float]:
        """(body velocity, wheel velocity) in m/s now, for the ideal-state reference mode;
        ConfigError unless the map gives outputs.body_velocity and outputs.wheel_velocity."""
        self.require_velocities()
        i_body, i_wheel = self._index["body_velocity"], self._index["wheel_velocity"]
        if self._failure is not None:
            raise self._failure
        status = self._get_out()
        if status > 1:
            raise self._fail(status, self.time_s)
        raw = self._out_values
        return (
            self._out_signals[i_body].to_bench(raw[i_body]),
            self._out_signals[i_wheel].to_bench(raw[i_wheel]),
        )

    # -- life cycle -------------------------------------------------------------------------

    def reset(self) -> None:
        """Back to the initial state: a fresh instance, initialized as at start-up (also after
        a failure)."""
        if self._instance is not None:
            self._instance.close()
            self._instance = None
        self._open()

    def close(self) -> None:
        """Terminate and free the instance and remove the extracted files (idempotent)."""
        if self._instance is not None:
            self._instance.close()
            self._instance = None
        self._cleanup()

    def __enter__(self) -> FmuPlant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
