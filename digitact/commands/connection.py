"""Command-line options every client command shares: which server, TLS, token."""

import argparse
from pathlib import Path

from digitact.commands.errors import CommandError
from digitact_client import DigiTactClient
from digitact_client.tokens import read_bearer_token

__all__ = ["add_connection_options", "connect"]


def add_connection_options(parser: argparse.ArgumentParser) -> None:
    """--server, --tls-ca, --client-cert/--client-key, --token-file (or $DIGITACT_TOKEN)."""
    group = parser.add_argument_group("connection")
    group.add_argument("--server", default="127.0.0.1:50051", metavar="HOST:PORT", help="default: %(default)s")
    group.add_argument("--tls-ca", metavar="FILE", help="CA certificate (PEM) to verify the server: use TLS")
    group.add_argument("--client-cert", metavar="FILE", help="client certificate (PEM) for mutual TLS")
    group.add_argument("--client-key", metavar="FILE", help="client private key (PEM) for mutual TLS")
    group.add_argument("--token-file", metavar="FILE", help="bearer token file (default: $DIGITACT_TOKEN)")


def connect(args: argparse.Namespace, *, timeout_s: float = 10.0) -> DigiTactClient:
    """A client for the options in ``args``; CommandError for unreadable files."""
    try:
        token = read_bearer_token(args.token_file) or None
    except ValueError as error:
        raise CommandError(f"--token-file: {error}") from error
    for option in ("tls_ca", "client_cert", "client_key"):
        path = getattr(args, option)
        if path and not Path(path).is_file():
            raise CommandError(f"--{option.replace('_', '-')}: {path}: no such file")
    return DigiTactClient(
        args.server,
        tls_ca=args.tls_ca,
        token=token,
        client_cert=args.client_cert,
        client_key=args.client_key,
        timeout_s=timeout_s,
    )
