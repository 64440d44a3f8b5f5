"""Keys never reach a log: a logging filter that replaces the value of every ``token=`` query
parameter (dashboard and WebSocket URLs) and every Bearer credential in a record's text, installed
on the server's and the service's loggers (uvicorn's access and error logs included)."""

from __future__ import annotations

import logging
import re

REDACTED = "REDACTED"
# ?token=KEY / &token=KEY (also percent-encoded '=' and any case), up to the next separator
_TOKEN = re.compile(r"((?:^|[?&;\s])token(?:=|%3[dD]))[^&#\s\"']*", re.IGNORECASE)
_BEARER = re.compile(r"(\bbearer\s+)[^\s\"',;]+", re.IGNORECASE)
LOGGERS = ("uvicorn", "uvicorn.access", "uvicorn.error", "valve_health", "fastapi")


def redact(text: str) -> str:
    """``text`` with every token query value and Bearer credential replaced by REDACTED."""
    if "oken" not in text and "earer" not in text and "OKEN" not in text and "EARER" not in text:
        return text
    return _BEARER.sub(rf"\g<1>{REDACTED}", _TOKEN.sub(rf"\g<1>{REDACTED}", text))


class RedactKeys(logging.Filter):
    """Rewrites a record's message (its arguments merged in) without keys."""

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        cleaned = redact(message)
        if cleaned != message:
            record.msg, record.args = cleaned, None
        return True


_FILTER = RedactKeys()


def install() -> None:
    """Add the filter to every logger in ``LOGGERS`` and to the handlers of the root logger
    (records that child loggers propagate are filtered by handlers, not by parents). Idempotent."""
    for name in LOGGERS:
        logger = logging.getLogger(name)
        if _FILTER not in logger.filters:
            logger.addFilter(_FILTER)
        for handler in logger.handlers:
            if _FILTER not in handler.filters:
                handler.addFilter(_FILTER)
    for handler in logging.getLogger().handlers:
        if _FILTER not in handler.filters:
            handler.addFilter(_FILTER)
