"""The service's transport-free core: robot sessions, event fan-out and command relay; no gRPC in here."""
