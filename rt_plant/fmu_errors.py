"""Errors of the FMU plant backend and the FMU exporter: one line each, no traceback (the CLI
turns every BenchError into one line and exit code 2).

Start-up problems are ConfigErrors (the node refuses to start); a doStep that fails while the
plant runs is an :class:`FmuStepError`, which the plant node answers with its fail-safe state.
"""

from __future__ import annotations

from bench.contract.errors import BenchError, ConfigError


class FmuError(BenchError):
    """Root of every problem with an FMU."""


class FmuConfigError(FmuError, ConfigError):
    """The FMU or its map cannot be used; found at start-up."""


class FmuMapError(FmuConfigError):
    """The map file is malformed: missing or unknown keys, wrong types, unknown units."""


class FmuInterfaceError(FmuConfigError):
    """The FMU is not one the backend can step: not co-simulation, an unsupported FMI version,
    no binary for this platform, a library that does not load or instantiate."""


class FmuVariableError(FmuConfigError):
    """A mapped variable is missing from the FMU, or has the wrong causality or type."""


class FmuStepSizeError(FmuConfigError):
    """The FMU cannot take the plant's fixed step (declared, or refused at start-up)."""


class FmuStepError(FmuError, RuntimeError):
    """doStep failed (or gave non-finite outputs) while the plant ran: the FMU instance is
    unusable from then on. Carries the simulated time and the FMU's last log message."""

    def __init__(self, message: str, time_s: float, status: str, fmu_message: str = "") -> None:
        super().__init__(message)
        self.time_s = time_s
        """Start of the step that failed (s)."""
        self.status = status
        """The FMI status the step returned (DISCARD, ERROR, FATAL, PENDING) or NON_FINITE."""
        self.fmu_message = fmu_message
        """The FMU's last log message, if it logged one."""


class FmuBuildError(FmuError):
    """The exporter could not build an FMU (no C compiler, a compile error)."""
