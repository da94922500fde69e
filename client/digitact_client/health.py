"""The standard gRPC health check (grpc.health.v1.Health/Check) without grpcio-health-checking.

Its two messages are declared here in a descriptor pool of our own: the server process imports
grpcio-health-checking's copy into protobuf's default pool, and a second definition there would clash.
"""

import grpc
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

__all__ = ["SERVING_STATUS_NAMES", "check_health"]

SERVING_STATUS_NAMES = {0: "UNKNOWN", 1: "SERVING", 2: "NOT_SERVING", 3: "SERVICE_UNKNOWN"}
_METHOD = "/grpc.health.v1.Health/Check"


def _message_classes():
    """HealthCheckRequest {string service = 1} and HealthCheckResponse {ServingStatus status = 1}."""
    field = descriptor_pb2.FieldDescriptorProto
    file = descriptor_pb2.FileDescriptorProto(
        name="digitact_client/health.proto", package="grpc.health.v1", syntax="proto3"
    )
    file.message_type.add(name="HealthCheckRequest").field.add(
        name="service", number=1, type=field.TYPE_STRING, label=field.LABEL_OPTIONAL
    )
    # The enum as its wire type: an int32 reads the same varint and keeps the declaration short.
    file.message_type.add(name="HealthCheckResponse").field.add(
        name="status", number=1, type=field.TYPE_INT32, label=field.LABEL_OPTIONAL
    )
    pool = descriptor_pool.DescriptorPool()
    pool.Add(file)
    return (
        message_factory.GetMessageClass(pool.FindMessageTypeByName("grpc.health.v1.HealthCheckRequest")),
        message_factory.GetMessageClass(pool.FindMessageTypeByName("grpc.health.v1.HealthCheckResponse")),
    )


_Request, _Response = _message_classes()


def check_health(channel: grpc.Channel, service: str = "", *, timeout_s: float | None = None) -> str:
    """The serving status of ``service`` ("" for the whole server): SERVING, NOT_SERVING, ...

    Raises grpc.RpcError when the server cannot be reached (or NOT_FOUND for an unknown service)."""
    call = channel.unary_unary(
        _METHOD, request_serializer=_Request.SerializeToString, response_deserializer=_Response.FromString
    )
    reply = call(_Request(service=service), timeout=timeout_s)
    return SERVING_STATUS_NAMES.get(reply.status, f"UNKNOWN({reply.status})")
