"""GET /worlds and GET /worlds/{world_id} (world ids hold ``/``: a path parameter)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path
from fastapi.concurrency import run_in_threadpool

from skillbank.api.deps import ReadAccess, RegistryDep
from skillbank.api.errors import error_responses
from skillbank.api.schemas import WorldPage, WorldRead

router = APIRouter(tags=["worlds"])

#: A world id or alias (``namespace/Name-vN``, ``grid``): letters, digits and ``_.:/-``.
WORLD_REF_PATTERN = r"^[A-Za-z0-9_.:/\-]{1,128}$"
WorldPath = Annotated[
    str,
    Path(
        pattern=WORLD_REF_PATTERN,
        description="A world id (it holds a '/': skillbank/GridWorld-v0) or alias (grid)",
    ),
]


@router.get("/worlds", response_model=WorldPage, responses=error_responses(401, 403))
async def list_worlds(registry: RegistryDep, _token: ReadAccess) -> WorldPage:
    """Every world skills can be registered for: its state signature, world fingerprint,
    package versions, capabilities and definition."""
    return WorldPage.of_all(await run_in_threadpool(registry.list_worlds))


@router.get(
    "/worlds/{world_id:path}",
    response_model=WorldRead,
    responses=error_responses(401, 403, 404, 422),
)
async def get_world(world_id: WorldPath, registry: RegistryDep, _token: ReadAccess) -> WorldRead:
    """One world by id or alias (404 with close matches). Only the server's own worlds are
    described: nothing the id names is ever imported or opened."""
    return WorldRead.of(await run_in_threadpool(registry.get_world, world_id))
