"""The typed client, re-exported from the light client distribution (``digitact_client``).

Existing code imports it from here; new code that runs away from the server should import
``digitact_client`` directly (it needs neither Drake nor PyTorch).
"""

from digitact_client.client import DigiTactClient, EventSubscription, ReceivedEvent
from digitact_client.samples import RobotSampleBatch, block_to_proto, sample_list_to_proto, samples_to_proto

__all__ = [
    "DigiTactClient",
    "EventSubscription",
    "ReceivedEvent",
    "RobotSampleBatch",
    "block_to_proto",
    "sample_list_to_proto",
    "samples_to_proto",
]
