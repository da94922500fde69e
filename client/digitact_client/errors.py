"""The error a message the other side sent can be wrong with, shared by the server and its clients.

The server's core (``digitact.service.core.errors``) builds its hierarchy on ``DomainError``; the
API layer maps each class to a gRPC status by one table.
"""

__all__ = ["DomainError", "InvalidArgumentError"]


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
