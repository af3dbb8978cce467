"""Tags: set (``PUT``) and remove (``DELETE``) a skill's or a version's ``key = value`` tag.

Writes need a write token, as every other write; the answer is the skill (or version) as its
read shows it, tags included. A key or value the registry refuses is a 422 saying what it may
hold (:mod:`skillbank.registry.tags`).
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body

from skillbank.api.deps import RegistryDep, WriteAccess
from skillbank.api.errors import error_responses
from skillbank.api.routes.params import NamePath, TagKeyPath, VersionPath
from skillbank.api.schemas import SkillRead, SkillVersionRead, TagUpdate
from skillbank.registry import tags

router = APIRouter(tags=["tags"])


@router.put(
    "/skills/{name}/tags/{key}",
    response_model=SkillRead,
    responses=error_responses(401, 403, 404, 422),
)
def set_skill_tag(
    name: NamePath,
    key: TagKeyPath,
    body: Annotated[TagUpdate, Body()],
    registry: RegistryDep,
    _token: WriteAccess,
) -> SkillRead:
    """Set the skill's tag ``key`` to ``value`` (creating or replacing it)."""
    return SkillRead.of(tags.set_skill_tag(registry, name, key, body.value))


@router.delete(
    "/skills/{name}/tags/{key}",
    response_model=SkillRead,
    responses=error_responses(401, 403, 404, 422),
)
def remove_skill_tag(
    name: NamePath, key: TagKeyPath, registry: RegistryDep, _token: WriteAccess
) -> SkillRead:
    """Remove the skill's tag ``key`` (404 when it has none of that key)."""
    return SkillRead.of(tags.remove_skill_tag(registry, name, key))


@router.put(
    "/skills/{name}/versions/{version}/tags/{key}",
    response_model=SkillVersionRead,
    responses=error_responses(401, 403, 404, 422),
)
def set_version_tag(
    name: NamePath,
    version: VersionPath,
    key: TagKeyPath,
    body: Annotated[TagUpdate, Body()],
    registry: RegistryDep,
    _token: WriteAccess,
) -> SkillVersionRead:
    """Set tag ``key`` of a version (number, ``latest`` or alias) to ``value``."""
    return SkillVersionRead.of(tags.set_version_tag(registry, name, version, key, body.value))


@router.delete(
    "/skills/{name}/versions/{version}/tags/{key}",
    response_model=SkillVersionRead,
    responses=error_responses(401, 403, 404, 422),
)
def remove_version_tag(
    name: NamePath,
    version: VersionPath,
    key: TagKeyPath,
    registry: RegistryDep,
    _token: WriteAccess,
) -> SkillVersionRead:
    """Remove tag ``key`` of a version (404 when it has none of that key)."""
    return SkillVersionRead.of(tags.remove_version_tag(registry, name, version, key))
