"""The gRPC face of the service: generated code, converters, the thin servicer, server lifecycle."""
