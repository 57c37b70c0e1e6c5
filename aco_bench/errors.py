"""Exception types that the command line turns into one clear message (no traceback)."""


class AcoBenchError(Exception):
    """Base class: an error the user can fix (bad input, missing file, missing tool)."""


class ConfigError(AcoBenchError, ValueError):
    """A settings file or option is missing, mistyped or out of range; the message names it."""


class UnknownNameError(AcoBenchError, KeyError):
    """A name that no registry knows; the message lists the known names."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class SimulatorError(AcoBenchError, RuntimeError):
    """SUMO / pybullet is missing, failed to start, or rejected the input."""
