"""One exception type per failure class, shared by every study (docs/architecture.md, Conventions)."""


def _short(text: str, limit: int) -> str:
    text = " ".join(text.split()) if any(c in text for c in "\n\r\t") else text
    return text if len(text) <= limit else text[:limit - 3] + "..."


class DrivetrainError(Exception):
    """Base class of the errors the CLI reports as one line without a traceback.

    ``field`` names the offending configuration field (dotted path), ``message`` says what is expected."""

    MAX_FIELD = 120
    MAX_MESSAGE = 300

    def __init__(self, field: str, message: str):
        # one line, short: line breaks (a library's multi-line message) collapsed, long values cut
        self.field = _short(str(field), self.MAX_FIELD)
        self.message = _short(str(message), self.MAX_MESSAGE)
        super().__init__(f"{self.field}: {self.message}")

    def __reduce__(self):  # keep (field, message) when raised in a worker process
        return (type(self), (self.field, self.message))


class InputError(DrivetrainError, ValueError):
    """Bad user input."""


class SolverError(DrivetrainError, RuntimeError):
    """A numerical method could not produce a trustworthy result (singular system, divergence...)."""
