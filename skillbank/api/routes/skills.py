"""Skills: register (POST), list, show, alias, archive."""

from __future__ import annotations

import functools
from typing import Annotated, Any

from fastapi import APIRouter, Body, Query, Request, Response
from fastapi.concurrency import run_in_threadpool

from skillbank.api.deps import ReadAccess, RegistryDep, SettingsDep, WriteAccess, principal
from skillbank.api.errors import error_responses
from skillbank.api.executor import wake_executor
from skillbank.api.routes.params import AliasPath, NamePath, VersionPath
from skillbank.api.routes.search_params import SearchFilter
from skillbank.api.schemas import (
    PREDICATE_PATTERN,
    PREFIX_PATTERN,
    WORLD_ID_PATTERN,
    AliasUpdate,
    RegistrationWarning,
    SkillMatchRead,
    SkillPage,
    SkillRead,
    SkillSearchPage,
    SkillVersionRead,
    model_response,
    render_new_version,
    render_skill_page,
)
from skillbank.api.upload import (
    ACCEPT_WORLD_MISMATCH,
    FIELD,
    TRAINING_SUPPLEMENT,
    receive_bundle,
    streams_upload,
)
from skillbank.config import Settings
from skillbank.errors import ConfigError
from skillbank.registry import meaning
from skillbank.registry.meaning import MAX_SPEC_CHARS
from skillbank.registry.search import SkillFilter
from skillbank.skills.bundle import BundleLimits

router = APIRouter(tags=["skills"])

_UPLOAD_BODY: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": [FIELD],
                    "properties": {
                        FIELD: {
                            "type": "string",
                            "format": "binary",
                            "description": "The skill bundle (a zip, see skillbank.skills.bundle)",
                        },
                        ACCEPT_WORLD_MISMATCH: {
                            "type": "boolean",
                            "default": False,
                            "description": "Register a bundle whose world fingerprint is not "
                            "the server's (recorded as a warning on the version)",
                        },
                        TRAINING_SUPPLEMENT: {
                            "type": "string",
                            "description": "A JSON object adding to the stored training record "
                            "what the bundle's lacks: `history` (evaluation points `{steps, "
                            "return, success, wall_s}`) and `command`; never replaces what the "
                            "bundle's record holds, and the bundle is stored as it came",
                        },
                    },
                }
            }
        },
    }
}


def bundle_limits(settings: Settings) -> BundleLimits:
    """Bundle limits derived from the settings."""
    return BundleLimits(
        max_total_bytes=min(BundleLimits().max_total_bytes, 4 * settings.max_upload_bytes),
        max_ratio=settings.max_zip_ratio,
    )


@router.post(
    "/skills",
    status_code=201,
    response_model=SkillVersionRead,
    responses=error_responses(401, 403, 413, 422),
    openapi_extra=_UPLOAD_BODY,
)
@streams_upload
async def register_skill(
    request: Request,
    response: Response,
    registry: RegistryDep,
    settings: SettingsDep,
    token: WriteAccess,
) -> SkillVersionRead:
    """Register a bundle as the next version of its skill.

    The bundle is streamed to a temporary file of the registry (within the upload limit),
    verified in full (hashes, tensors, zip safety), its spec re-parsed against its world's
    signature and its FSPA rebuilt and compared, every file read as compositions read it, and
    only then stored, once this answer and the reads of the version are known to render. 201
    with the new version, 422 with the reason otherwise. The byte-identical bundle of a live
    version of the skill answers 200 with that version (nothing stored); a spec of the same
    language as another skill's of the world answers 201 with a warning naming it.

    The bundle's world must be one the server knows (422 with the id, close matches and how
    an operator adds a world), of the same world fingerprint (422 naming the parts of the
    definition that differ) unless the form field ``accept_world_mismatch`` is true; an
    accepted mismatch and different package versions are stored as the version's
    ``world_warnings``. The form field ``training_supplement`` (JSON) adds an evaluation
    ``history`` and a ``command`` to the stored training record where the bundle's lacks them.
    """
    async with receive_bundle(request, settings.max_upload_bytes, registry.scratch) as upload:
        outcome = await run_in_threadpool(
            functools.partial(
                registry.register_bundle_outcome,
                present=render_new_version,
                accept_world_mismatch=upload.accept_world_mismatch,
                training_supplement=upload.training_supplement,
            ),
            upload.path,
            principal(token),
            bundle_limits(settings),
        )
    version = outcome.version
    if outcome.created:
        wake_executor(request)  # the job computing its own exact figures, where it has any
    response.status_code = 201 if outcome.created else 200
    response.headers["Location"] = f"{request.url.path}/{version.name}/versions/{version.version}"
    warnings = [
        RegistrationWarning(
            code="equivalent_spec",
            message=f"{m.name}@{m.version} ({m.spec!r}) has a spec of the same language",
            skill=m.name,
            version=m.version,
            spec=m.spec,
        )
        for m in outcome.equivalent
    ]
    return SkillVersionRead.of(version).model_copy(update={"warnings": warnings})


@router.get(
    "/skills",
    response_model=SkillPage | SkillSearchPage,
    responses=error_responses(401, 403, 422),
)
def list_skills(
    registry: RegistryDep,
    _token: ReadAccess,
    where: SearchFilter,
    world: Annotated[str | None, Query(pattern=WORLD_ID_PATTERN)] = None,
    predicate: Annotated[str | None, Query(pattern=PREDICATE_PATTERN)] = None,
    prefix: Annotated[str | None, Query(pattern=PREFIX_PATTERN)] = None,
    offset: Annotated[int, Query(ge=0, le=1_000_000)] = 0,
    limit: Annotated[int, Query(ge=1, le=200)] = 50,
    equivalent_to: Annotated[
        str | None,
        Query(
            min_length=1,
            max_length=MAX_SPEC_CHARS,
            description="A TLTL spec: versions of `world` whose language equals its language",
        ),
    ] = None,
    implies: Annotated[
        str | None,
        Query(
            min_length=1,
            max_length=MAX_SPEC_CHARS,
            description="A TLTL spec: versions of `world` every accepted trajectory of which "
            "satisfies it",
        ),
    ] = None,
    uses: Annotated[
        str | None, Query(pattern=PREDICATE_PATTERN, description="Same as `predicate`")
    ] = None,
) -> Response | SkillSearchPage:
    """Skills by name, filtered by world, predicate used (``predicate`` or ``uses``), name
    prefix, tags (``tag=KEY=VALUE``, repeatable, all must hold), world and language
    fingerprints, creator, creation time and text in the name or spec (``q``); paginated
    (``offset``, ``limit``). With ``equivalent_to`` or ``implies`` (and ``world``), the skills
    found by the meaning of their specs, decided exactly on their automata (see
    :mod:`skillbank.registry.meaning`)."""
    if predicate is not None and uses is not None and predicate != uses:
        raise ConfigError(f"predicate {predicate!r} and uses {uses!r} disagree")
    predicate = predicate or uses
    if equivalent_to is None and implies is None:
        page = registry.list_skills(
            where, world=world, predicate=predicate, prefix=prefix, offset=offset, limit=limit
        )
        # read in one validation, written here: FastAPI would validate its items again
        return Response(render_skill_page(SkillPage.of(page)), media_type="application/json")
    if where != SkillFilter():
        raise ConfigError(
            "a search by meaning takes world, uses and prefix only: search by tag, "
            "fingerprint, creator, time or text without equivalent_to or implies"
        )
    if world is None:
        raise ConfigError("a search by meaning needs the world its spec is over: give world=")
    return search_page(
        meaning.search(
            registry,
            world,
            equivalent_to=equivalent_to,
            implies=implies,
            uses=predicate,
            prefix=prefix,
            offset=offset,
            limit=limit,
        )
    )


def search_page(found: meaning.SearchResult) -> SkillSearchPage:
    """The API view of a search by meaning."""
    return SkillSearchPage(
        data=[SkillRead.of(s) for s in found.page.data],
        count=found.page.count,
        spec=found.spec.text,
        world_id=found.spec.world_id,
        fingerprint=found.spec.fingerprint,
        matches=[SkillMatchRead.of(m) for m in found.matches],
        scanned=found.scanned,
        truncated=found.truncated,
    )


@router.get(
    "/skills/{name}", response_model=SkillRead, responses=error_responses(401, 403, 404, 422)
)
async def get_skill(name: NamePath, registry: RegistryDep, _token: ReadAccess) -> Response:
    """A skill with its versions and aliases (404 with close matches)."""
    # Read in the event loop, not in the thread pool: one indexed statement on a pooled
    # connection costs less than the hop, and a process's threads handing the GIL to each
    # other across cores cost more than the read itself (bench/registry.py).
    skill = registry.find_skill(name)
    if skill is None:
        # the 404's close matches read every skill's name: not in the event loop
        raise await run_in_threadpool(registry.skill_not_found, name)
    return model_response(SkillRead.of(skill))


@router.put(
    "/skills/{name}/aliases/{alias}",
    response_model=SkillVersionRead,
    responses=error_responses(401, 403, 404, 409, 422),
)
def set_alias(
    name: NamePath,
    alias: AliasPath,
    body: Annotated[AliasUpdate, Body()],
    registry: RegistryDep,
    _token: WriteAccess,
) -> SkillVersionRead:
    """Point an alias (e.g. ``production``) at a version; ``latest`` is reserved."""
    return SkillVersionRead.of(registry.set_alias(name, alias, body.version))


@router.delete(
    "/skills/{name}/versions/{version}",
    response_model=SkillVersionRead,
    responses=error_responses(401, 403, 404, 409, 422),
)
def archive_version(
    name: NamePath, version: VersionPath, registry: RegistryDep, _token: WriteAccess
) -> SkillVersionRead:
    """Archive a version: it stays readable by number but is no longer ``latest``.

    409 while a composition uses it.
    """
    return SkillVersionRead.of(registry.archive_version(name, version))
