"""``digitact serve``: the gRPC service (default 127.0.0.1:50051), until SIGTERM or Ctrl-C.

With no arguments it serves the shipped digit model and the iiwa + touchpad
model. A config file (YAML or TOML) sets thresholds, model path, robot model
and limits; flags override its server settings. Binding to anything but
loopback needs TLS and a bearer token.
"""

import argparse
import logging
import os
import sys

from digitact.commands.common import CommandError
from digitact.service.api.log_format import configure_logging
from digitact.service.api.server import DigiTactServer, ServerSetupError
from digitact.service.config_files import ConfigFileError
from digitact.service.core.config import load_service_config
from digitact.service.recognition.model import ModelFileError

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Adds the ``serve`` subcommand."""
    parser = subparsers.add_parser("serve", help="run the gRPC service", description=__doc__)
    parser.add_argument("--config", metavar="FILE", help="service config (YAML or TOML)")
    parser.add_argument("--address", help="interface to bind (default 127.0.0.1)")
    parser.add_argument("--port", type=int, help="port (default 50051; 0: any free one)")
    parser.add_argument("--model", metavar="DIR", help="digit model folder (default: the shipped model)")
    parser.add_argument("--tls-cert", metavar="FILE", help="server certificate chain (PEM)")
    parser.add_argument("--tls-key", metavar="FILE", help="server private key (PEM)")
    parser.add_argument("--tls-client-ca", metavar="FILE", help="require client certificates signed by this CA")
    parser.add_argument("--token-file", metavar="FILE", help="bearer token clients must send (or $DIGITACT_TOKEN)")
    parser.add_argument("--metrics-port", type=int, help="serve Prometheus metrics on this HTTP port")
    parser.add_argument("--log-format", choices=("text", "json"), default="text", help="default: %(default)s")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Serves until a signal; raises CommandError for a bad config."""
    # ``digitact --log-format json serve`` or ``digitact serve --log-format json``: either one.
    configure_logging(json_lines="json" in (args.log_format, getattr(args, "cli_log_format", None)))
    try:
        config = load_service_config(args.config)
    except ConfigFileError as error:
        raise CommandError(f"--config: {error}") from error
    overrides = {
        "address": args.address,
        "port": args.port,
        "tls_cert": args.tls_cert,
        "tls_key": args.tls_key,
        "tls_client_ca": args.tls_client_ca,
        "token_file": args.token_file,
        "metrics_port": args.metrics_port,
    }
    for name, value in overrides.items():
        if value is not None:
            setattr(config, name, value)
    if args.model:
        config.service.model_dir = args.model
    try:
        server = DigiTactServer(config)
        server.serve_forever()
    except ServerSetupError as error:
        raise CommandError(str(error)) from error
    except ModelFileError as error:
        raise CommandError(f"model: {error}") from error
    # The server has stopped gracefully. Skip the interpreter's teardown: destroying gRPC's and torch's
    # native threads there sometimes aborts the process ("terminate called without an active exception",
    # seen on SIGTERM), which would turn a clean stop into exit code -6.
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)
