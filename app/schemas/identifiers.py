"""Identifiers every route checks: the valve/model id pattern (paths, bodies, queries) and the
length of a telemetry batch id."""

from __future__ import annotations

import re

ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._:\-]{0,63}$"
ID_RE = re.compile(ID_PATTERN)
MAX_BATCH_ID_LENGTH = 128
