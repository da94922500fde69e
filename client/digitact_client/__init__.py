"""DigiTact's light client: the typed gRPC client, the generated API, events and commands.

    from digitact_client import DigiTactClient

    with DigiTactClient("robot-pc:50051") as client:
        for received in client.events(kinds=["digit"]):
            print(received.robot_id, received.payload.digit)

Needs grpcio, protobuf and numpy only; the server (the ``digitact`` distribution, with Drake and
PyTorch) imports its wire types and converters from here, so both sides share one copy.
"""

from digitact_client.client import DigiTactClient, EventSubscription, ReceivedEvent
from digitact_client.commands import Command, CommandStatus
from digitact_client.events import (
    DigitEvent,
    EstimatorReset,
    NumberEvent,
    PublishedEvent,
    RobotConnection,
    TouchEvent,
)
from digitact_client.samples import RobotSampleBatch

__version__ = "0.1.0"

__all__ = [
    "Command",
    "CommandStatus",
    "DigiTactClient",
    "DigitEvent",
    "EstimatorReset",
    "EventSubscription",
    "NumberEvent",
    "PublishedEvent",
    "ReceivedEvent",
    "RobotConnection",
    "RobotSampleBatch",
    "TouchEvent",
]
