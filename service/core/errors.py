"""The core's errors: a small hierarchy the API layer maps to status codes by one table."""

# The base and the field error are the client distribution's: converters on both sides raise them.
from digitact_client.errors import DomainError, InvalidArgumentError

__all__ = [
    "AlreadyExistsError",
    "DomainError",
    "FailedPreconditionError",
    "InvalidArgumentError",
    "NotFoundError",
    "ResourceExhaustedError",
    "UnavailableError",
]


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
