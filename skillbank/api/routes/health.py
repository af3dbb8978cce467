"""GET /healthz."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.concurrency import run_in_threadpool

from skillbank.api.deps import RegistryDep
from skillbank.api.errors import error_responses
from skillbank.api.schemas import HealthRead
from skillbank.errors import DatabaseError
from skillbank.registry import migrate

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=HealthRead, responses=error_responses(503))
async def healthz(registry: RegistryDep) -> HealthRead:
    """The database answers and its schema is at the packaged head (503 otherwise)."""

    def check() -> HealthRead:
        registry.db.ping()
        current, head = migrate.current_revision(registry.db), migrate.head_revision()
        if current != head:
            raise DatabaseError(
                f"database schema is at {current!r}, not at head {head!r}; "
                "run `skillbank db upgrade`",
                current=current,
                head=head,
            )
        return HealthRead(database=registry.db.dialect, schema_revision=current, schema_head=head)

    return await run_in_threadpool(check)
