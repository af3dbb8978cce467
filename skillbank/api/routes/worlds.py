"""GET /worlds."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.concurrency import run_in_threadpool

from skillbank.api.deps import ReadAccess, RegistryDep
from skillbank.api.errors import error_responses
from skillbank.api.schemas import WorldPage

router = APIRouter(tags=["worlds"])


@router.get("/worlds", response_model=WorldPage, responses=error_responses(401, 403))
async def list_worlds(registry: RegistryDep, _token: ReadAccess) -> WorldPage:
    """Every world skills can be registered for, with its state signature."""
    return WorldPage.of_all(await run_in_threadpool(registry.list_worlds))
