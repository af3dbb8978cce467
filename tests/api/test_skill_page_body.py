"""``GET /skills`` writes its page with pydantic's JSON writer: the bytes ``render`` (the
``JSONResponse`` of the model's dump) writes for the same page, odd text included."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta, timezone

from skillbank.api.schemas import SkillPage, SkillRead, VersionSummaryRead, render
from skillbank.api.schemas.skills import render_skill_page


def _page(text: str) -> SkillPage:
    when = datetime(2026, 3, 1, 12, 30, 5, 123456, tzinfo=UTC)
    versions = [
        VersionSummaryRead(
            version=n,
            version_label=text,
            created_at=when.astimezone(timezone(timedelta(hours=-5))) if n == 2 else when,
            archived=n == 2,
            bundle_sha256="ab" * 32,
        )
        for n in (1, 2)
    ]
    skill = SkillRead(
        name="reach_b",
        created_at=datetime(2026, 3, 1),  # naive, as SQLite hands it back
        latest=1,
        spec=text,
        world_ids=["skillbank/GridWorld-v0"],
        aliases={"stable": 1},
        versions=versions,
        tags={"team": text},
    )
    return SkillPage(data=[skill, skill.model_copy(update={"latest": None})], count=2)


def test_the_page_body_is_what_render_writes() -> None:
    for text in ("F b", "", 'quote " back \\ slash /', "é ü 漢字 \u2028 😀", "\x00\x1f\x7f\n\t"):
        page = _page(text)
        assert render_skill_page(page) == render(page), text
    empty = SkillPage(data=[], count=0)
    assert render_skill_page(empty) == render(empty) == b'{"data":[],"count":0}'
