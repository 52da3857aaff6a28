"""One exception type per failure class, shared by every study (ARCHITECTURE.md, Conventions)."""


class DrivetrainError(Exception):
    """Base class of the errors the CLI reports as one line without a traceback.

    ``field`` names the offending configuration field (dotted path), ``message`` says what is expected."""

    def __init__(self, field: str, message: str):
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")

    def __reduce__(self):  # keep (field, message) when raised in a worker process
        return (type(self), (self.field, self.message))


class InputError(DrivetrainError, ValueError):
    """Bad user input."""


class SolverError(DrivetrainError, RuntimeError):
    """A numerical method could not produce a trustworthy result (singular system, divergence...)."""
