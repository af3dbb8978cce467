"""The query parameters of the skill search (``GET /skills``) beyond world, predicate and
prefix: tags, fingerprints, creator, creation time and free text."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated

from fastapi import Depends, Query

from skillbank.registry.search import SkillFilter
from skillbank.registry.tags import parse_tag

#: sha256 hex digests (world and language fingerprints).
FINGERPRINT_PATTERN = r"^[0-9a-f]{64}$"
#: Free text without control characters.
TEXT_PATTERN = r"^[^\x00-\x1f\x7f]+$"
#: How many ``tag=`` filters one search may give.
MAX_TAG_FILTERS = 16


async def search_filter(
    tag: Annotated[
        list[str] | None,
        Query(
            max_length=MAX_TAG_FILTERS,
            description="`KEY=VALUE`: skills holding the tag (on the skill or on one of its "
            "versions); repeat for several, all of which must hold",
            examples=["team=manipulation"],
        ),
    ] = None,
    world_fingerprint: Annotated[
        str | None,
        Query(
            pattern=FINGERPRINT_PATTERN,
            description="Skills with a version trained in a world of this fingerprint",
        ),
    ] = None,
    fingerprint: Annotated[
        str | None,
        Query(
            pattern=FINGERPRINT_PATTERN,
            description="Skills with a version whose spec has this language fingerprint",
        ),
    ] = None,
    creator: Annotated[
        str | None,
        Query(
            min_length=1,
            max_length=128,
            pattern=TEXT_PATTERN,
            description="Skills with a version registered by this principal (its `created_by`)",
        ),
    ] = None,
    created_after: Annotated[
        datetime | None, Query(description="Skills created at or after this time (ISO 8601)")
    ] = None,
    created_before: Annotated[
        datetime | None, Query(description="Skills created before this time (ISO 8601)")
    ] = None,
    q: Annotated[
        str | None,
        Query(
            min_length=1,
            max_length=200,
            pattern=TEXT_PATTERN,
            description="Text the skill's name or one of its versions' specs contains "
            "(case-insensitive)",
        ),
    ] = None,
) -> SkillFilter:
    """The search's filters from the query (each ``tag`` checked: 422 saying why).

    A coroutine though it awaits nothing: FastAPI runs a plain function dependency in its
    thread pool, a hop that costs more than this parsing."""
    return SkillFilter(
        tags=tuple(parse_tag(t) for t in tag or ()),
        world_fingerprint=world_fingerprint,
        fingerprint=fingerprint,
        creator=creator,
        created_after=created_after,
        created_before=created_before,
        q=q,
    )


SearchFilter = Annotated[SkillFilter, Depends(search_filter)]
