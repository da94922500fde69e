"""Structured logs: one JSON object per line (or plain text), with the ``extra`` fields of each record."""

import contextlib
import json
import logging
import sys
import time
import warnings
from collections.abc import Iterator

__all__ = ["configure_logging", "logging_configured"]

LOGGERS = ("digitact", "py.warnings")
"""The loggers configure_logging sets up: the project's and the one Python's warnings go to."""

_STANDARD = set(logging.LogRecord("", 0, "", 0, "", (), None).__dict__) | {"message", "asctime"}


class JsonFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        document = {
            "time": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(record.created)) + f".{int(record.msecs):03d}Z",
            "level": record.levelname.lower(),
            "logger": record.name,
            "message": record.getMessage(),
        }
        document.update({k: v for k, v in record.__dict__.items() if k not in _STANDARD})
        if record.exc_info:
            document["exception"] = self.formatException(record.exc_info)
        return json.dumps(document, default=str)


class TextFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        extra = " ".join(f"{k}={v}" for k, v in record.__dict__.items() if k not in _STANDARD)
        line = f"{time.strftime('%H:%M:%S', time.localtime(record.created))} {record.levelname.lower()} "
        line += f"{record.getMessage()}{' ' + extra if extra else ''}"
        if record.exc_info:
            line += "\n" + self.formatException(record.exc_info)
        return line


def configure_logging(*, json_lines: bool = False, level: str = "info") -> None:
    """Sends the service's logs to stderr, as JSON lines or plain text; Python's warnings (numpy's
    RuntimeWarnings among them) go the same way, so that a JSON log stays one object per line."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(JsonFormatter() if json_lines else TextFormatter())
    logging.captureWarnings(True)
    for name in LOGGERS:
        logger = logging.getLogger(name)
        logger.handlers[:] = [handler]
        logger.setLevel(level.upper())
        logger.propagate = False
    # A warning's record holds "<file>:<line>: <Category>: <text>\n  <source line>": one line of it is enough.
    warnings_logger = logging.getLogger("py.warnings")
    if _one_line_warning not in warnings_logger.filters:
        warnings_logger.addFilter(_one_line_warning)


def _one_line_warning(record: logging.LogRecord) -> bool:
    """Keeps a captured warning's first line (file, line, category, text), drops the echoed source."""
    message = record.getMessage()
    record.msg, record.args = message.splitlines()[0] if message else message, None
    return True


@contextlib.contextmanager
def logging_configured(*, json_lines: bool = False, level: str = "info") -> Iterator[None]:
    """``configure_logging`` for the block only: the loggers, and where warnings go, are as they were
    after it (a command run in-process, e.g. by tests, leaves no handler on a stream that has gone)."""
    saved = [(logger, logger.handlers[:], logger.level, logger.propagate) for logger in map(logging.getLogger, LOGGERS)]
    with warnings.catch_warnings():  # restores warnings.showwarning, which captureWarnings replaces
        configure_logging(json_lines=json_lines, level=level)
        try:
            yield
        finally:
            logging.captureWarnings(False)
            for logger, handlers, old_level, propagate in saved:
                logger.handlers[:] = handlers
                logger.setLevel(old_level)
                logger.propagate = propagate
