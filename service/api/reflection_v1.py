"""Server reflection under ``grpc.reflection.v1`` as well as ``v1alpha``.

grpcio-reflection ships only the v1alpha service; grpcurl, Postman and newer gRPC libraries ask for v1
first. The two services' messages are the same on the wire (only the package differs), so v1 is
served by the v1alpha implementation under the v1 name, and a v1 descriptor (v1alpha's, renamed) is
added to the pool so the v1 service can itself be described through reflection.
"""

import grpc
from google.protobuf import descriptor_pb2, descriptor_pool
from grpc_reflection.v1alpha import _async as reflection_aio
from grpc_reflection.v1alpha import reflection, reflection_pb2

__all__ = ["V1_SERVICE_NAME", "enable_reflection"]

V1_SERVICE_NAME = "grpc.reflection.v1.ServerReflection"
_V1_FILE = "grpc/reflection/v1/reflection.proto"
_ALPHA, _V1 = "grpc.reflection.v1alpha", "grpc.reflection.v1"


def _add_v1_descriptor(pool: descriptor_pool.DescriptorPool) -> None:
    try:
        pool.FindFileByName(_V1_FILE)
        return  # added by an earlier server in this process
    except KeyError:
        pass
    proto = descriptor_pb2.FileDescriptorProto()
    reflection_pb2.DESCRIPTOR.CopyToProto(proto)
    proto.name, proto.package = _V1_FILE, _V1
    proto.options.Clear()  # v1alpha's are marked deprecated and name v1alpha's Java/Go packages
    prefix = f".{_ALPHA}."
    for message in proto.message_type:
        for field in message.field:
            if field.type_name.startswith(prefix):
                field.type_name = f".{_V1}." + field.type_name[len(prefix) :]
    for method in proto.service[0].method:
        method.input_type = f".{_V1}." + method.input_type[len(prefix) :]
        method.output_type = f".{_V1}." + method.output_type[len(prefix) :]
    pool.AddSerializedFile(proto.SerializeToString())


def enable_reflection(service_names: tuple[str, ...], server: grpc.aio.Server) -> None:
    """Serves reflection v1alpha and v1 on ``server``, listing ``service_names`` and both reflections."""
    pool = descriptor_pool.Default()
    _add_v1_descriptor(pool)
    names = (*service_names, reflection.SERVICE_NAME, V1_SERVICE_NAME)
    reflection.enable_server_reflection(names, server)
    servicer = reflection_aio.ReflectionServicer(names, pool=pool)
    handler = grpc.method_handlers_generic_handler(
        V1_SERVICE_NAME,
        {
            "ServerReflectionInfo": grpc.stream_stream_rpc_method_handler(
                servicer.ServerReflectionInfo,
                request_deserializer=reflection_pb2.ServerReflectionRequest.FromString,
                response_serializer=reflection_pb2.ServerReflectionResponse.SerializeToString,
            )
        },
    )
    server.add_generic_rpc_handlers((handler,))
