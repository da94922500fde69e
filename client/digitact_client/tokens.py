"""Bearer tokens as both sides read them: a file, else $DIGITACT_TOKEN."""

import os
from pathlib import Path

__all__ = ["TOKEN_ENV", "read_bearer_token"]

TOKEN_ENV = "DIGITACT_TOKEN"


def read_bearer_token(token_file: str | None) -> str:
    """The token in ``token_file`` (stripped), else $DIGITACT_TOKEN, else "" (no token).

    ValueError naming the file if it cannot be read or holds nothing: a token file that was meant to
    hold a token and does not is a mistake, on either side of the connection."""
    if token_file:
        try:
            token = Path(token_file).read_text().strip()
        except OSError as error:
            raise ValueError(str(error)) from error
        if not token:
            raise ValueError(f"{token_file} is empty")
        return token
    return os.environ.get(TOKEN_ENV, "").strip()
