"""Server lifecycle: bind (TLS, token), health NOT_SERVING → load the core → SERVING; graceful stop.

The gRPC server is grpc.aio on an event loop of its own thread, so ``start``/``stop`` stay plain calls
for the command line, tests and embedding programs.
"""

import asyncio
import gc
import ipaddress
import logging
import signal
import threading
from collections.abc import Callable, Coroutine
from pathlib import Path

import grpc
from grpc_health.v1 import health, health_pb2, health_pb2_grpc

from digitact.service.api.auth import TokenInterceptor, read_bearer_token
from digitact.service.api.hosts import LocalSessionHost, SessionHost
from digitact.service.api.metrics import ServiceMetrics
from digitact.service.api.reflection_v1 import enable_reflection
from digitact.service.api.servicer import DigiTactServicer
from digitact.service.api.workers import SessionWorkers
from digitact.service.core.config import ServerConfig
from digitact.service.core.core import DigiTactCore
from digitact_client.generated import digitact_pb2, digitact_pb2_grpc

__all__ = ["SERVICE_NAME", "DigiTactServer", "ServerSetupError", "is_loopback", "read_token"]

log = logging.getLogger("digitact.service")

SERVICE_NAME = digitact_pb2.DESCRIPTOR.services_by_name["DigiTact"].full_name


class ServerSetupError(ValueError):
    """The server cannot start as configured (unsafe binding, unreadable certificate, ...)."""


def is_loopback(address: str) -> bool:
    """Whether ``address`` (a host name or IP) only accepts connections from this machine."""
    if address == "localhost":
        return True
    try:
        return ipaddress.ip_address(address.strip("[]")).is_loopback
    except ValueError:
        return False


def read_token(token_file: str) -> str:
    """The bearer token from ``token_file``, else from $DIGITACT_TOKEN, else empty (ServerSetupError)."""
    try:
        return read_bearer_token(token_file)
    except ValueError as error:
        raise ServerSetupError(f"token_file: {error}") from error


def _read(field: str, path: str) -> bytes:
    try:
        return Path(path).read_bytes()
    except OSError as error:
        raise ServerSetupError(f"{field}: {error}") from error


def _credentials(config: ServerConfig) -> grpc.ServerCredentials | None:
    if not config.tls_cert and not config.tls_key:
        if config.tls_client_ca:
            raise ServerSetupError("tls_client_ca: mutual TLS needs tls_cert and tls_key too")
        return None
    if not (config.tls_cert and config.tls_key):
        raise ServerSetupError("tls_cert and tls_key: give both or neither")
    pair = (_read("tls_key", config.tls_key), _read("tls_cert", config.tls_cert))
    ca = _read("tls_client_ca", config.tls_client_ca) if config.tls_client_ca else None
    return grpc.ssl_server_credentials([pair], root_certificates=ca, require_client_auth=ca is not None)


class DigiTactServer:
    """One gRPC server around a DigiTactCore; ``start`` binds and loads, ``stop`` drains."""

    def __init__(
        self,
        config: ServerConfig | None = None,
        *,
        core: DigiTactCore | None = None,
        core_factory: Callable[[], DigiTactCore] | None = None,
    ) -> None:
        """``core``: serve this one; else ``core_factory()`` (default: load the configured models) at start."""
        self.config = config or ServerConfig()
        self._core_factory = (lambda: core) if core is not None else core_factory
        self.metrics = ServiceMetrics()
        self.servicer = DigiTactServicer(
            self.metrics, chain_threads=self.config.chain_threads, inline_samples=self.config.inline_samples
        )
        self.health: health.aio.HealthServicer | None = None
        self.port: int | None = None
        self.host: SessionHost | None = None
        self._stopped = threading.Event()
        self._stopping = threading.Lock()
        self._server: grpc.aio.Server | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._loop_thread: threading.Thread | None = None
        if self.config.chain_threads < 0 or (self.config.chain_threads == 0 and self.config.session_workers > 0):
            raise ServerSetupError(
                f"chain_threads: {self.config.chain_threads} (0 feeds on the event loop, which session workers' "
                "blocking replies cannot share; give at least 1 with session_workers, never fewer than 0)"
            )
        if self.config.inline_samples < 0:
            raise ServerSetupError(
                f"inline_samples: {self.config.inline_samples} (samples in a message fed on the event loop; "
                "0 or more, 0 sends every message to the chain threads)"
            )
        self.token = read_token(self.config.token_file)
        self.credentials = _credentials(self.config)
        if not is_loopback(self.config.address) and (self.credentials is None or not self.token):
            raise ServerSetupError(
                f"address: {self.config.address} is reachable from other machines; serving there needs TLS "
                "(tls_cert, tls_key) and a bearer token (token_file or $DIGITACT_TOKEN). "
                "Bind to 127.0.0.1 for local use."
            )

    @property
    def target(self) -> str:
        """host:port clients should dial."""
        host = self.config.address
        if host in ("0.0.0.0", "::", "[::]"):
            host = "localhost"
        if ":" in host and not host.startswith("["):
            host = f"[{host}]"
        return f"{host}:{self.port}"

    def _on_loop(self, coroutine: Coroutine):
        """Runs ``coroutine`` on the server's event loop and returns its result (from any other thread)."""
        return asyncio.run_coroutine_threadsafe(coroutine, self._loop).result()

    async def _warm_up(self, core: DigiTactCore) -> None:
        # The loop feeds small messages itself (inline_samples): its first inference here, not on a digit.
        core.warm_up()

    async def _bind(self) -> int:
        config = self.config
        limits = config.service.limits
        server = grpc.aio.server(
            interceptors=[TokenInterceptor(self.token)] if self.token else [],
            options=[
                ("grpc.max_receive_message_length", limits.max_message_bytes),
                ("grpc.max_send_message_length", limits.max_message_bytes),
                ("grpc.so_reuseport", 0),
            ],
        )
        digitact_pb2_grpc.add_DigiTactServicer_to_server(self.servicer, server)
        self.health = health.aio.HealthServicer()
        health_pb2_grpc.add_HealthServicer_to_server(self.health, server)
        enable_reflection((SERVICE_NAME, health.SERVICE_NAME), server)
        await self._set_health(health_pb2.HealthCheckResponse.NOT_SERVING)
        host = config.address if ":" not in config.address or config.address.startswith("[") else f"[{config.address}]"
        where = f"{host}:{config.port}"
        try:
            port = (
                server.add_secure_port(where, self.credentials) if self.credentials else server.add_insecure_port(where)
            )
        except RuntimeError as error:
            raise ServerSetupError(f"port: cannot bind {where} ({error})") from error
        if port == 0 and config.port != 0:
            raise ServerSetupError(f"port: cannot bind {where} (in use?)")
        await server.start()
        self._server = server
        log.info(
            "listening",
            extra={"address": where, "port": port, "tls": self.credentials is not None, "token": bool(self.token)},
        )
        return port

    async def _set_health(self, status) -> None:
        for name in ("", SERVICE_NAME):
            await self.health.set(name, status)

    def start(self) -> int:
        """Binds, serves health (NOT_SERVING), loads the core, then SERVING. Returns the bound port."""
        config = self.config
        self._loop = asyncio.new_event_loop()
        self._loop_thread = threading.Thread(target=self._loop.run_forever, name="digitact-grpc", daemon=True)
        self._loop_thread.start()
        try:
            self.port = self._on_loop(self._bind())
        except BaseException:
            self._end_loop()
            raise
        if config.metrics_port:
            self.metrics.serve_http(config.metrics_address, config.metrics_port, lambda: self.servicer.core)
        core = self._core_factory() if self._core_factory else DigiTactCore(config.service)
        # Everything loaded so far (torch, Drake, the models, the chain's compiled loops) lives as long as
        # the server: keep it out of the cyclic collector's full passes, which otherwise stall every stream
        # for 100+ ms now and then.
        gc.collect()
        gc.freeze()
        if config.session_workers > 0:
            self.host = SessionWorkers(config.service, config.session_workers, core.hub)
        else:
            self.host = LocalSessionHost(core)
        self.servicer.attach(core, self.host)
        self._on_loop(self._warm_up(core))
        self._on_loop(self._set_health(health_pb2.HealthCheckResponse.SERVING))
        log.info("serving", extra={"model": core.model_source})
        return self.port

    def _end_loop(self) -> None:
        loop, thread = self._loop, self._loop_thread
        if loop is None:
            return
        loop.call_soon_threadsafe(loop.stop)
        if thread is not None:
            thread.join(10)
        if not loop.is_running():
            loop.close()

    def stop(self, grace_s: float | None = None) -> None:
        """NOT_SERVING, end subscriptions, let open streams finish within the grace period, stop."""
        with self._stopping:
            if self._server is None or self._stopped.is_set():
                return
            grace = self.config.grace_s if grace_s is None else grace_s
            self._on_loop(self.health.enter_graceful_shutdown())
            if self.servicer.core is not None:
                self.servicer.core.shutdown()
            self._on_loop(self._server.stop(grace))
            self.servicer.close()  # the session closes the ended streams left queued
            if self.host is not None:
                self.host.close()
            self._end_loop()
            self._stopped.set()
            log.info("stopped")

    def wait(self) -> None:
        """Blocks until the server has stopped."""
        self._stopped.wait()

    def serve_forever(self) -> None:
        """start, then run until SIGTERM or SIGINT, then a graceful stop (call from the main thread)."""

        def on_signal(signum, frame) -> None:
            log.info("signal %s: shutting down", signal.Signals(signum).name)
            threading.Thread(target=self.stop, name="digitact-stop", daemon=True).start()

        previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGTERM, signal.SIGINT)}
        try:
            self.start()
            self.wait()
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            self.stop(0)
