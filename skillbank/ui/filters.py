"""The skills page's filters: read from its address as ``GET /api/v1/skills`` reads them.

The page's form sends every field, empty ones included: an empty field is no filter. Each
value given is checked against the API's pattern for it (the page answers the API's 422 and
message otherwise), tags by :func:`skillbank.registry.tags.parse_tag`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from urllib.parse import urlencode

from skillbank.api.routes.search_params import FINGERPRINT_PATTERN, MAX_TAG_FILTERS, TEXT_PATTERN
from skillbank.api.schemas import PREDICATE_PATTERN, PREFIX_PATTERN, WORLD_ID_PATTERN
from skillbank.errors import InvalidRequestError
from skillbank.registry.search import SkillFilter
from skillbank.registry.tags import parse_tag

#: The text filters: query parameter -> (pattern, what the error calls it, longest).
_TEXT = {
    "prefix": (PREFIX_PATTERN, "name prefix", 64),
    "q": (TEXT_PATTERN, "text", 200),
    "world": (WORLD_ID_PATTERN, "world", 128),
    "predicate": (PREDICATE_PATTERN, "predicate", 128),
    "creator": (TEXT_PATTERN, "creator", 128),
    "world_fingerprint": (FINGERPRINT_PATTERN, "world fingerprint", 64),
    "fingerprint": (FINGERPRINT_PATTERN, "language fingerprint", 64),
}
_TIMES = {"created_after": "created after", "created_before": "created before"}


@dataclass(frozen=True)
class ListFilters:
    """The filters as given (``values``, for the form and the page links) and as a search."""

    values: Mapping[str, str]
    tags: tuple[str, ...]
    where: SkillFilter

    @property
    def any(self) -> bool:
        """Whether any filter is given."""
        return bool(self.tags) or any(self.values.values())

    def page_base(self) -> str:
        """The list's address with its filters, ready for ``offset=...&limit=...``."""
        pairs = [(k, v) for k, v in self.values.items() if v] + [("tag", t) for t in self.tags]
        return f"/?{urlencode(pairs)}&" if pairs else "/?"


def _checked(value: str, pattern: str, what: str, longest: int) -> str:
    if len(value) > longest or re.fullmatch(pattern.strip("^$"), value) is None:
        raise InvalidRequestError(f"invalid {what} {value[:80]!r}", value=value[:80])
    return value


def _time(value: str, what: str) -> datetime:
    try:
        return datetime.fromisoformat(value)
    except ValueError:
        raise InvalidRequestError(
            f"invalid {what} {value[:80]!r}: a date or time as ISO 8601 writes it (2026-01-31)",
            value=value[:80],
        ) from None


def read_filters(query: Mapping[str, str], tags: Sequence[str]) -> ListFilters:
    """The filters of the page's query (``tags``: every ``tag`` parameter), checked."""
    values = {
        name: _checked(query.get(name, "").strip(), *rule) if query.get(name, "").strip() else ""
        for name, rule in _TEXT.items()
    }
    values |= {name: query.get(name, "").strip() for name in _TIMES}
    given = tuple(t.strip() for t in tags if t.strip())
    if len(given) > MAX_TAG_FILTERS:
        raise InvalidRequestError(f"at most {MAX_TAG_FILTERS} tag filters")
    times = {name: _time(values[name], what) for name, what in _TIMES.items() if values[name]}
    text = {name: values[name] or None for name in _TEXT}
    where = SkillFilter(
        world=text["world"],
        predicate=text["predicate"],
        prefix=text["prefix"],
        world_fingerprint=text["world_fingerprint"],
        fingerprint=text["fingerprint"],
        creator=text["creator"],
        q=text["q"],
        tags=tuple(parse_tag(t) for t in given),
        created_after=times.get("created_after"),
        created_before=times.get("created_before"),
    )
    return ListFilters(values, given, where)
