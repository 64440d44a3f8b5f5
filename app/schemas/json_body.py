"""Strict reading of JSON request bodies: the bytes must be UTF-8 (RFC 8259), and a key repeated
inside one object is refused, since parsers silently keep one of the values and the client's
intent is then ambiguous."""

from __future__ import annotations

import json
from typing import Any

from app.errors import InvalidInput, echo


class _DuplicateKey(ValueError):
    def __init__(self, key: str) -> None:
        super().__init__(key)
        self.key = key


def _pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    obj: dict[str, Any] = {}
    for key, value in pairs:
        if key in obj:
            raise _DuplicateKey(key)
        obj[key] = value
    return obj


def reject_duplicate_keys(body: bytes) -> None:
    """InvalidInput (422) naming the first key some object of ``body`` repeats, or saying that
    it is not UTF-8. A body that is not JSON otherwise passes: its parser reports that."""
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InvalidInput(f"request body is not UTF-8: byte {exc.start} is {body[exc.start:exc.start + 1]!r}",
                           loc=("body",), type_="json_invalid") from None
    try:
        json.loads(text, object_pairs_hook=_pairs)
    except _DuplicateKey as exc:
        raise InvalidInput(f"key {echo(exc.key)} appears more than once in one JSON object",
                           loc=("body", exc.key[:64]), type_="json_duplicate_key") from None
    except (ValueError, RecursionError):  # not JSON, not UTF-8 or too deep: left to the body's parser
        pass
