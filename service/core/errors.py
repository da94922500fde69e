"""The core's errors: a small hierarchy the API layer maps to status codes by one table."""

__all__ = [
    "AlreadyExistsError",
    "DomainError",
    "FailedPreconditionError",
    "InvalidArgumentError",
    "NotFoundError",
    "ResourceExhaustedError",
    "UnavailableError",
]


class DomainError(Exception):
    """Something the caller asked for that the service will not do; the message says why."""


class InvalidArgumentError(DomainError):
    """A request field is wrong; the message starts with the field's path (``samples[3].q: ...``)."""

    def __init__(self, field: str, problem: str) -> None:
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem

    def __reduce__(self):
        # Rebuilt from (field, problem), not from the message: errors cross process boundaries (session workers).
        return (type(self), (self.field, self.problem))


class AlreadyExistsError(DomainError):
    """E.g. a second state stream for a robot that is already streaming."""


class NotFoundError(DomainError):
    """E.g. a command for a robot that has no command subscription."""


class FailedPreconditionError(DomainError):
    """The request is well formed but the service is not in a state to do it."""


class ResourceExhaustedError(DomainError):
    """A limit of the service's configuration is reached (robots, subscribers, queued commands)."""


class UnavailableError(DomainError):
    """The service is starting (model still loading) or shutting down."""
