"""The service's configuration: what the core needs (model, robot, recognizer, limits) and how it binds."""

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

from digitact.service.config_files import load_config_file
from digitact.service.core.motion_hint import MotionHintConfig
from digitact.service.models import RobotModelConfig
from digitact.service.recognition.recognizer import RecognizerConfig

__all__ = ["EVENT_BACKENDS", "EventsConfig", "LimitsConfig", "ServerConfig", "ServiceConfig", "load_service_config"]


def _recognizer_for_service() -> RecognizerConfig:
    # The service reports contact start/end as well: a task's safety layer stops on them.
    return RecognizerConfig(report_contacts=True)


@dataclass
class LimitsConfig:
    """What one client may ask of the service; beyond these a request is refused, never queued without bound."""

    max_samples_per_message: int = 1000
    """Samples in one RobotState message."""
    max_message_bytes: int = 4 * 1024 * 1024
    """Largest message the server receives [bytes] (gRPC answers RESOURCE_EXHAUSTED beyond)."""
    max_robots: int = 64
    """Robot state streams at once."""
    max_subscribers: int = 1024
    """Event subscriptions at once (an idle one costs a queue, no thread)."""
    max_command_subscriptions: int = 64
    """Command subscriptions (one per robot id) at once."""
    event_queue_size: int = 1024
    """Events held for a subscriber that reads slowly; beyond it the oldest are dropped (and counted)."""
    command_queue_size: int = 32
    """Commands waiting for a robot that has not read them yet."""
    max_classify_samples: int = 20000
    """Samples in one Classify request."""


EVENT_BACKENDS = ("embedded", "redis")


@dataclass
class EventsConfig:
    """Where published events go: this process's own fan-out, or a Redis stream every replica shares."""

    backend: str = "embedded"
    """``embedded``: in-process fan-out (one machine; subscribers see this server's robots only). ``redis``:
    every event is added to a Redis stream and subscriptions read from it, so any replica serves any
    subscription and a subscriber resumes after its last event id (needs the ``fleet`` extra)."""
    redis_url: str = "redis://127.0.0.1:6379/0"
    """The Redis server (backend redis)."""
    stream: str = "digitact:events"
    """The stream's key: one for all robots, so an event id is one position for every subscription."""
    max_len: int = 100_000
    """Events the stream keeps (trimmed approximately, ``MAXLEN ~``): how far back a resume reaches."""


@dataclass
class ServiceConfig:
    """The core's settings: models, event rules and limits."""

    model_dir: str = ""
    """Digit model folder; empty: the model shipped with the package."""
    robot_model: RobotModelConfig = field(default_factory=RobotModelConfig)
    """The robot (and pad, payload) the estimator uses."""
    recognizer: RecognizerConfig = field(default_factory=_recognizer_for_service)
    """Estimator, baseline, segmentation and event rules, per robot stream."""
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    motion_hint: MotionHintConfig = field(default_factory=MotionHintConfig)
    """How a streamed commanded position (``q_commanded``) tells the estimator a commanded motion runs."""
    events: EventsConfig = field(default_factory=EventsConfig)
    """The event backend (embedded fan-out by default)."""
    classifier_threads: int = 1
    """Torch threads for classifying digits (process-wide). One: a digit at a time takes well under a
    millisecond, and with more, torch's workers contend with the streams' threads (1 s stalls seen)."""

    def as_json(self) -> str:
        """The configuration in force, for GetInfo."""
        return json.dumps(asdict(self), default=str, sort_keys=True)


@dataclass
class ServerConfig:
    """How the server binds and whom it lets in (command-line flags override these)."""

    address: str = "127.0.0.1"
    """Interface to bind; anything but loopback requires TLS and a token."""
    port: int = 50051
    """Port; 0 picks a free one."""
    tls_cert: str = ""
    """Server certificate chain (PEM); with tls_key, the server speaks TLS."""
    tls_key: str = ""
    """Server private key (PEM)."""
    tls_client_ca: str = ""
    """CA bundle (PEM); when given, clients must present a certificate it signed (mutual TLS)."""
    token_file: str = ""
    """File holding the bearer token clients must send as ``authorization: Bearer <token>``."""
    metrics_port: int = 0
    """Prometheus metrics on this HTTP port (0: off)."""
    metrics_address: str = "127.0.0.1"
    """Interface for the metrics endpoint."""
    chain_threads: int = 4
    """Threads that run the robots' chains and session opens/closes off the event loop (streams
    themselves hold no thread). More than the robots that feed at once gains nothing. 0: feed on the
    event loop (no thread hop, ~10 % less CPU per sample; a slow call delays every stream; not with
    session_workers, whose replies block)."""
    inline_samples: int = 50
    """A message of at most this many samples, to a session in the server process, is fed on the event
    loop itself: its chain (≤ ~2 ms, a classification included) costs less than the hop to a chain
    thread and back (~10 % of the server's CPU per sample, half its p99 at 5 robots; docs/benchmarks.md).
    Larger messages, up to ``max_samples_per_message``, go to the chain threads, so one robot's big
    block never stalls the other streams. 0: every message to the threads."""
    grace_s: float = 5.0
    """On SIGTERM/SIGINT, how long open streams may take to finish [s]."""
    session_workers: int = 0
    """Processes to run robot sessions in (0: in the server process). Each loads the models (~0.4 GB);
    more than the machine's cores gains nothing."""
    service: ServiceConfig = field(default_factory=ServiceConfig)


def load_service_config(path: str | Path | None) -> ServerConfig:
    """The server's configuration from a YAML or TOML file over the defaults (None: the defaults).

    ConfigFileError names the file and the field that is wrong.
    """
    if path is None:
        return ServerConfig()
    return load_config_file(ServerConfig, path)
