"""The client's calls of the skill search, of tags and of validation listings.

:class:`SearchCalls` is a base of :class:`skillbank.client.Client`, which gives it
``_request`` (an answer of status 400 or more raises the error the server named).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from datetime import datetime
from typing import Any

import httpx

from skillbank.api.schemas import SkillPage, SkillRead, SkillVersionRead, ValidationPage


def tag_filters(tags: Mapping[str, str] | Iterable[str]) -> list[str]:
    """``KEY=VALUE`` filters from a mapping (or already written ones)."""
    if isinstance(tags, Mapping):
        return [f"{k}={v}" for k, v in tags.items()]
    return list(tags)


class SearchCalls:
    """``GET /skills`` with its filters, ``PUT``/``DELETE`` of tags, validation pages."""

    def _request(self, method: str, url: str, **kwargs: Any) -> httpx.Response:
        raise NotImplementedError  # Client's

    def list_skills(
        self,
        *,
        world: str | None = None,
        predicate: str | None = None,
        prefix: str | None = None,
        tags: Mapping[str, str] | Iterable[str] = (),
        world_fingerprint: str | None = None,
        fingerprint: str | None = None,
        creator: str | None = None,
        created_after: datetime | None = None,
        created_before: datetime | None = None,
        q: str | None = None,
        offset: int = 0,
        limit: int = 50,
    ) -> SkillPage:
        """GET /skills with filters, all of which must hold (``tags``: ``{key: value}`` or
        ``["key=value", ...]``, each held by the skill or one of its versions; ``q``: text in
        the name or spec; ``fingerprint``: the spec's language fingerprint)."""
        params: dict[str, Any] = {"offset": offset, "limit": limit}
        given = {
            "world": world,
            "predicate": predicate,
            "prefix": prefix,
            "world_fingerprint": world_fingerprint,
            "fingerprint": fingerprint,
            "creator": creator,
            "created_after": None if created_after is None else created_after.isoformat(),
            "created_before": None if created_before is None else created_before.isoformat(),
            "q": q,
        }
        params.update({k: v for k, v in given.items() if v})
        written = tag_filters(tags)
        if written:
            params["tag"] = written
        return SkillPage.model_validate(self._request("GET", "/skills", params=params).json())

    def set_skill_tag(self, name: str, key: str, value: str) -> SkillRead:
        """PUT /skills/{name}/tags/{key}: the skill with its tags."""
        response = self._request("PUT", f"/skills/{name}/tags/{key}", json={"value": value})
        return SkillRead.model_validate(response.json())

    def remove_skill_tag(self, name: str, key: str) -> SkillRead:
        """DELETE /skills/{name}/tags/{key}."""
        return SkillRead.model_validate(
            self._request("DELETE", f"/skills/{name}/tags/{key}").json()
        )

    def set_version_tag(
        self, name: str, version: str | int, key: str, value: str
    ) -> SkillVersionRead:
        """PUT /skills/{name}/versions/{version}/tags/{key}: the version with its tags."""
        url = f"/skills/{name}/versions/{version}/tags/{key}"
        return SkillVersionRead.model_validate(
            self._request("PUT", url, json={"value": value}).json()
        )

    def remove_version_tag(self, name: str, version: str | int, key: str) -> SkillVersionRead:
        """DELETE /skills/{name}/versions/{version}/tags/{key}."""
        url = f"/skills/{name}/versions/{version}/tags/{key}"
        return SkillVersionRead.model_validate(self._request("DELETE", url).json())

    def list_version_validations(
        self, name: str, version: str | int = "latest", *, offset: int = 0, limit: int = 50
    ) -> ValidationPage:
        """A skill version's validations, newest first."""
        url = f"/skills/{name}/versions/{version}/validations"
        params = {"offset": offset, "limit": limit}
        return ValidationPage.model_validate(self._request("GET", url, params=params).json())

    def list_composition_validations(
        self, composition_id: str, *, offset: int = 0, limit: int = 50
    ) -> ValidationPage:
        """A composition's validations, newest first."""
        url = f"/compositions/{composition_id}/validations"
        params = {"offset": offset, "limit": limit}
        return ValidationPage.model_validate(self._request("GET", url, params=params).json())
