"""Keys never reach a log: a logging filter that replaces the value of every ``token=`` query
parameter (dashboard and WebSocket URLs), every Bearer credential and every webhook secret
(``whsec_...``, e.g. in a failed statement's parameters) in a record's text, installed on the
server's and the service's loggers (uvicorn's access and error logs included)."""

from __future__ import annotations

import logging
import re

REDACTED = "REDACTED"
# ?token=KEY / &token=KEY (also percent-encoded '=' and any case), up to the next separator
_TOKEN = re.compile(r"((?:^|[?&;\s])token(?:=|%3[dD]))[^&#\s\"']*", re.IGNORECASE)
_BEARER = re.compile(r"(\bbearer\s+)[^\s\"',;]+", re.IGNORECASE)
_WEBHOOK_SECRET = re.compile(r"(whsec_)[A-Za-z0-9+/=]+")
LOGGERS = ("uvicorn", "uvicorn.access", "uvicorn.error", "valve_health", "fastapi")


def redact(text: str) -> str:
    """``text`` with every token query value, Bearer credential and webhook secret replaced by
    REDACTED."""
    if "whsec_" in text:
        text = _WEBHOOK_SECRET.sub(rf"\g<1>{REDACTED}", text)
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
