"""Error tree of the bench. The CLI turns every BenchError into one line and exit code 2."""


class BenchError(Exception):
    """Root of every error the bench reports to a user."""


class ConfigError(BenchError, ValueError):
    """A bad command-line argument, parameter value or configuration file."""


class DbcError(BenchError, ValueError):
    """The DBC file does not parse or lacks a message or signal the code needs."""


class BusError(BenchError, OSError):
    """A CAN bus could not be opened or used."""


class NodeError(BenchError, RuntimeError):
    """A node process did not come up, died, or stopped answering."""


def check_batch_size(batch_size: object) -> int:
    """``batch_size`` when it is an integer >= 1 (a bool is not); ConfigError otherwise. The
    lane count of every batch model (plant, ECU) goes through this one check."""
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise ConfigError(f"batch_size must be an integer >= 1, got {batch_size!r}")
    return batch_size
