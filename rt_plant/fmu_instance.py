"""One instantiated FMI co-simulation FMU (the part of :mod:`rt_plant.fmu_plant` that talks to
FMPy and to the FMU's library).

FMPy's slave objects (FMU2Slave, FMU3Slave) serve the life cycle: instantiate with a logger
that keeps the FMU's last messages, parameter start values, set-up, initialization, terminate
and free. The loop calls the FMI functions through fresh ctypes function pointers with
prepared arguments (:meth:`Instance.setter`, :meth:`Instance.getter`, :meth:`Instance.stepper`),
since FMPy's bindings convert every argument on every call, which costs more than the FMU's
own work. An FMI 3.0 request to terminate, return early or handle an event counts as ERROR.
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
from collections.abc import Callable
from types import ModuleType
from typing import Any

from rt_plant.fmu_errors import FmuConfigError, FmuInterfaceError
from rt_plant.fmu_map import BoundMap

STATUS_LABELS = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")


def import_fmpy() -> ModuleType:
    """FMPy, or a one-line ConfigError saying how to install it."""
    try:
        import fmpy
    except ImportError:
        raise FmuInterfaceError(
            "FMU plants need FMPy: pip install 'suspension-hil-bench[fmi]' (or fmpy>=0.3.32)"
        ) from None
    return fmpy


def status_label(code: int) -> str:
    """An FMI status code by its name."""
    return STATUS_LABELS[code] if 0 <= code < len(STATUS_LABELS) else f"status {code}"


class Instance:
    """One instantiated FMU: FMPy's slave object for the life cycle, raw calls for the loop.

    The loop calls the FMI functions through fresh ctypes pointers without argtypes, every
    argument a prepared ctypes object (:meth:`setter`, :meth:`getter`, :meth:`stepper`):
    FMPy's bindings convert each argument on every call, which costs more than the FMU's own
    work.
    """

    def __init__(self, fmpy: ModuleType, md: Any, unzip_dir: str, instance_name: str) -> None:
        self.version = md.fmiVersion
        self.log: collections.deque[str] = collections.deque(maxlen=8)
        self.alive = False
        self.fatal = False
        kwargs = {
            "guid": md.guid,
            "unzipDirectory": unzip_dir,
            "modelIdentifier": md.coSimulation.modelIdentifier,
            "instanceName": instance_name,
        }
        try:
            if self.version == "2.0":
                from fmpy.fmi2 import FMU2Slave

                self.fmu: Any = FMU2Slave(**kwargs)
                self.fmu.instantiate(callbacks=self._fmi2_callbacks(fmpy), loggingOn=False)
            else:
                from fmpy.fmi3 import FMU3Slave

                self.fmu = FMU3Slave(**kwargs)
                self.fmu.instantiate(loggingOn=False, logMessage=self._log_fmi3)
        except Exception as exc:  # FMPy raises plain Exception for load/instantiate failures
            raise FmuInterfaceError(
                f"FMU {md.modelName}: cannot load or instantiate: {exc}{self.last_message(': ')}"
            ) from None
        self.alive = True
        dll = self.fmu.dll
        self._c = ctypes.c_void_p(self.fmu.component)
        prefix = "fmi2" if self.version == "2.0" else "fmi3"
        real = "Real" if self.version == "2.0" else "Float64"
        self._raw = {
            name: dll._FuncPtr((prefix + name, dll))
            for name in (f"Set{real}", f"Get{real}", "GetBoolean", "DoStep")
        }
        self._real = real
        self.bool_type: Any = ctypes.c_int if self.version == "2.0" else ctypes.c_bool

    # -- raw calls for the loop -------------------------------------------------------------

    def _transfer(self, function: str, vrs: list[int], value_type: Any) -> tuple[Any, Any]:
        n = len(vrs)
        vr_array = (ctypes.c_uint * max(1, n))(*vrs)
        values = (value_type * max(1, n))()
        count = ctypes.c_size_t(n)
        raw, c = self._raw[function], self._c
        if self.version == "2.0":

            def call() -> int:
                return raw(c, vr_array, count, values)
        else:

            def call() -> int:
                return raw(c, vr_array, count, values, count)

        return values, call

    def setter(self, vrs: list[int]) -> tuple[Any, Callable[[], int]]:
        """(value buffer, call) that sets these Real/Float64 variables from the buffer."""
        return self._transfer(f"Set{self._real}", vrs, ctypes.c_double)

    def getter(self, vrs: list[int], boolean: bool = False) -> tuple[Any, Callable[[], int]]:
        """(value buffer, call) that reads these Real/Float64 (or Boolean) variables."""
        if boolean:
            return self._transfer("GetBoolean", vrs, self.bool_type)
        return self._transfer(f"Get{self._real}", vrs, ctypes.c_double)

    def stepper(self) -> Callable[[float, float], int]:
        """doStep(t, h) -> FMI status (an FMI 3.0 request to terminate, return early or handle
        an event counts as ERROR: the bench cannot honour it)."""
        raw, c = self._raw["DoStep"], self._c
        t_arg, h_arg = ctypes.c_double(), ctypes.c_double()
        if self.version == "2.0":
            true = ctypes.c_int(1)

            def step(t: float, h: float) -> int:
                t_arg.value = t
                h_arg.value = h
                return raw(c, t_arg, h_arg, true)

            return step
        event, terminate, early = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool()
        last = ctypes.c_double()
        refs = (ctypes.byref(event), ctypes.byref(terminate), ctypes.byref(early))
        last_ref = ctypes.byref(last)
        true3 = ctypes.c_bool(True)
        log = self.log

        def step3(t: float, h: float) -> int:
            t_arg.value = t
            h_arg.value = h
            status: int = raw(c, t_arg, h_arg, true3, *refs, last_ref)
            if status <= 1 and (terminate.value or early.value or event.value):
                log.append(
                    "[ERROR] the FMU asked to terminate" if terminate.value
                    else "[ERROR] the FMU returned early or asked for event handling"
                )  # fmt: skip
                return 3
            return status

        return step3

    # -- logging ------------------------------------------------------------------------

    def _fmi2_callbacks(self, fmpy: ModuleType) -> Any:
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(self._log_fmi2)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        try:  # FMPy's native proxy formats the variadic arguments of the message
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(callbacks))
        except Exception:  # pragma: no cover - without the proxy the raw format string shows
            pass
        return callbacks

    def _log_fmi2(self, env: Any, name: Any, status: int, category: Any, message: Any) -> None:
        self._remember(status, message)

    def _log_fmi3(self, env: Any, status: int, category: Any, message: Any) -> None:
        self._remember(status, message)

    def _remember(self, status: int, message: bytes | None) -> None:
        text = (message or b"").decode("utf-8", "replace").strip().replace("\n", " ")
        if text:
            self.log.append(f"[{status_label(status)}] {text}")

    def last_message(self, prefix: str = "") -> str:
        """The FMU's last log message with a prefix, or ""."""
        return f"{prefix}{self.log[-1]}" if self.log else ""

    # -- life cycle ---------------------------------------------------------------------

    def _set_start_value(self, vr: int, vtype: str, value: bool | int | float | str) -> None:
        fmu = self.fmu
        if vtype in ("Real", "Float64"):
            method = "setReal" if self.version == "2.0" else "setFloat64"
        elif vtype in ("Boolean", "String"):
            method = f"set{vtype}"
        elif self.version == "2.0":  # Integer, Enumeration
            method = "setInteger"
        else:  # Int8 ... UInt64; an FMI 3.0 Enumeration is an Int64
            method = "setInt64" if vtype == "Enumeration" else f"set{vtype}"
        getattr(fmu, method)([vr], [value])

    def start(self, md: Any, bound: BoundMap, initial: dict[str, float], tol: float | None) -> None:
        """Parameter start values, set-up, initialization with the initial inputs."""
        fmu = self.fmu
        try:
            for vr, vtype, value in bound.parameters:
                self._set_start_value(vr, vtype, value)
            if self.version == "2.0":
                fmu.setupExperiment(tolerance=tol, startTime=0.0)
                fmu.enterInitializationMode()
            else:
                fmu.enterInitializationMode(tolerance=tol, startTime=0.0)
            if bound.inputs:
                vrs = [s.value_reference for s in bound.inputs]
                values = [s.to_fmu(initial[s.signal]) for s in bound.inputs]
                if self.version == "2.0":
                    fmu.setReal(vrs, values)
                else:
                    fmu.setFloat64(vrs, values)
            fmu.exitInitializationMode()
        except Exception as exc:  # FMICallException, or ctypes errors for odd types
            raise FmuConfigError(
                f"FMU {md.modelName} failed to initialize: {exc}{self.last_message(': ')}"
            ) from None

    def close(self) -> None:
        """Terminate (when the FMU is still sane) and free the instance."""
        if not self.alive:
            return
        self.alive = False
        if self.fatal:  # FMI: after fmi2Fatal no further call is allowed, not even free
            return
        fmu = self.fmu
        with contextlib.suppress(Exception):  # after an error terminate may be refused
            fmu.terminate()
        with contextlib.suppress(Exception):
            fmu.freeInstance()
