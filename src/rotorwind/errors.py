"""The project's exceptions: one base class, each a built-in kind so callers can catch either."""


class RotorwindError(Exception):
    """Base of every error rotorwind raises on purpose."""


class ConfigError(RotorwindError, ValueError):
    """A configuration value is missing, of the wrong type or outside its allowed range."""

    def __init__(self, key: str, message: str):
        self.key = key
        super().__init__(f"config key '{key}': {message}")


class EnvelopeError(RotorwindError, RuntimeError):
    """A simulated or estimated flight left the vehicle's flight envelope."""


class TrimError(RotorwindError, RuntimeError):
    """The trim solver did not converge."""


class LogFormatError(RotorwindError, ValueError):
    """A flight log is malformed: missing column, NaN, wrong units, bad time axis."""


class CheckpointError(RotorwindError, ValueError):
    """An exported network checkpoint is missing, corrupt or does not match the vehicle."""
