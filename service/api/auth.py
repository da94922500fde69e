"""Bearer tokens: reading one (server and clients alike), and the check for every call but health checks."""

import hmac
import os
from pathlib import Path

import grpc

__all__ = ["TOKEN_ENV", "TokenInterceptor", "read_bearer_token"]

TOKEN_ENV = "DIGITACT_TOKEN"


def read_bearer_token(token_file: str | None) -> str:
    """The token in ``token_file`` (stripped), else $DIGITACT_TOKEN, else "" (no token).

    ValueError naming the file if it cannot be read or holds nothing: a token file that was meant to
    hold a token and does not is a mistake, on either side of the connection."""
    if token_file:
        try:
            token = Path(token_file).read_text().strip()
        except OSError as error:
            raise ValueError(str(error)) from error
        if not token:
            raise ValueError(f"{token_file} is empty")
        return token
    return os.environ.get(TOKEN_ENV, "").strip()


# Health checks carry no data and must work for orchestrators that hold no token.
OPEN_METHODS = ("/grpc.health.v1.Health/Check", "/grpc.health.v1.Health/Watch")


def _refusal(handler: grpc.RpcMethodHandler, message: str) -> grpc.RpcMethodHandler:
    """A handler of the same shape as ``handler`` that refuses the call with UNAUTHENTICATED."""

    def refuse(request, context):
        context.abort(grpc.StatusCode.UNAUTHENTICATED, message)

    kwargs = {"request_deserializer": handler.request_deserializer, "response_serializer": handler.response_serializer}
    if handler.request_streaming and handler.response_streaming:
        return grpc.stream_stream_rpc_method_handler(refuse, **kwargs)
    if handler.request_streaming:
        return grpc.stream_unary_rpc_method_handler(refuse, **kwargs)
    if handler.response_streaming:
        return grpc.unary_stream_rpc_method_handler(refuse, **kwargs)
    return grpc.unary_unary_rpc_method_handler(refuse, **kwargs)


class TokenInterceptor(grpc.ServerInterceptor):
    """Lets a call through only with ``authorization: Bearer <token>`` metadata (constant-time compare)."""

    def __init__(self, token: str) -> None:
        if not token:
            raise ValueError("token must not be empty")
        self._expected = f"Bearer {token}".encode()

    def intercept_service(self, continuation, handler_call_details):
        handler = continuation(handler_call_details)
        if handler is None or handler_call_details.method in OPEN_METHODS:
            return handler
        sent = dict(handler_call_details.invocation_metadata or ()).get("authorization", "")
        if isinstance(sent, bytes):
            sent = sent.decode(errors="replace")
        if hmac.compare_digest(sent.encode(), self._expected):
            return handler
        problem = "missing authorization metadata" if not sent else "wrong bearer token"
        return _refusal(handler, f"{problem}: send 'authorization: Bearer <token>'")
