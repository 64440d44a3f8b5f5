"""Identifiers and text every route checks: the valve/model id pattern (paths, bodies, queries),
the pattern of free text (labels, sites, batch ids: no control characters), the length of a
telemetry batch id, and the bounds of paging parameters. Patterns are matched whole
(``fullmatch`` in Python; ``$`` is the end of the text in JSON Schema and pydantic)."""

from __future__ import annotations

import re

ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._:\-]{0,63}$"
ID_RE = re.compile(ID_PATTERN)
ID_RULE = "1-64 characters of letters, digits and . _ : - (starting with a letter or a digit)"
# no C0 control character (NUL included) and no DEL
TEXT_PATTERN = r"^[^\x00-\x1f\x7f]*$"
TEXT_RE = re.compile(TEXT_PATTERN)
MAX_BATCH_ID_LENGTH = 128
# offsets stay far inside a signed 64-bit integer (and JavaScript's exact integers)
MAX_OFFSET = 2**53 - 1
