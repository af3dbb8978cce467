"""Conditional requests: ``If-None-Match`` evaluated as RFC 9110 (section 13.1.2) says.

``*`` matches any current representation, and entity tags are compared weakly: ``W/"x"``
matches ``"x"``. A GET or HEAD whose ``If-None-Match`` matches is answered 304.
"""

from __future__ import annotations

import re

_ENTITY_TAG = re.compile(r'"[^"]*"')


def none_match(if_none_match: str | None, etag: str) -> bool:
    """Whether an ``If-None-Match`` header matches ``etag`` (so that the answer is 304)."""
    if if_none_match is None:
        return False
    if if_none_match.strip() == "*":
        return True
    opaque = etag.removeprefix("W/")
    return opaque in _ENTITY_TAG.findall(if_none_match)
