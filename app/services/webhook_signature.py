"""Standard Webhooks signing (symmetric ``v1``): the secret's ``whsec_`` + base64 form, and the
``webhook-id`` / ``webhook-timestamp`` / ``webhook-signature`` headers of one delivery attempt,
an HMAC-SHA256 over ``{id}.{timestamp}.{body}`` with the decoded secret."""

from __future__ import annotations

import base64
import binascii
import hashlib
import hmac
import re

SECRET_PREFIX = "whsec_"
# the specification: a random key of at least 24 bytes (192 bits) and at most 64 (512 bits)
MIN_SECRET_BYTES = 24
MAX_SECRET_BYTES = 64
_BASE64 = re.compile(r"[A-Za-z0-9+/]*={0,2}")


class InvalidSecret(ValueError):
    """The secret is not ``whsec_`` + base64 of 24-64 bytes; the message never repeats it."""


def secret_key(secret: str) -> bytes:
    """The HMAC key of a ``whsec_...`` secret (padding optional); raises InvalidSecret."""
    if not secret.startswith(SECRET_PREFIX):
        raise InvalidSecret(f"must start with {SECRET_PREFIX!r} followed by base64 (Standard Webhooks)")
    encoded = secret[len(SECRET_PREFIX):]
    if len(encoded) > 2 * MAX_SECRET_BYTES or not _BASE64.fullmatch(encoded):
        raise InvalidSecret(f"the part after {SECRET_PREFIX!r} must be base64 (A-Z a-z 0-9 + /, "
                            f"optional = padding) of {MIN_SECRET_BYTES}-{MAX_SECRET_BYTES} bytes")
    try:
        key = base64.b64decode(encoded.rstrip("=") + "=" * (-len(encoded.rstrip("=")) % 4), validate=True)
    except binascii.Error:
        raise InvalidSecret(f"the part after {SECRET_PREFIX!r} is not valid base64") from None
    if not MIN_SECRET_BYTES <= len(key) <= MAX_SECRET_BYTES:
        raise InvalidSecret(f"decodes to {len(key)} bytes; the key must be {MIN_SECRET_BYTES}-"
                            f"{MAX_SECRET_BYTES} random bytes")
    return key


def secret_hint(secret: str) -> str:
    """What a listing shows of a secret: its prefix and last four characters."""
    return f"{SECRET_PREFIX}…{secret.rstrip('=')[-4:]}"


def signature(key: bytes, message_id: str, timestamp_s: int, body: bytes) -> str:
    """``v1,`` + base64 HMAC-SHA256 of ``{message_id}.{timestamp_s}.{body}``."""
    digest = hmac.new(key, f"{message_id}.{timestamp_s}.".encode() + body, hashlib.sha256).digest()
    return "v1," + base64.b64encode(digest).decode("ascii")


def headers(key: bytes, message_id: str, timestamp_s: int, body: bytes) -> dict[str, str]:
    """The request headers of one attempt, sent at ``timestamp_s`` (Unix seconds)."""
    return {"webhook-id": message_id, "webhook-timestamp": str(timestamp_s),
            "webhook-signature": signature(key, message_id, timestamp_s, body),
            "content-type": "application/json"}
