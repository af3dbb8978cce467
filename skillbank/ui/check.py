"""``GET /ui/check``: the compose form's syntax check while one types, read-only.

It runs the first steps ``POST /api/v1/compositions`` runs before it queues anything (parse the
query, count its skills, resolve every reference, bound the product's size) and answers what
that request would answer for them: the pinned formula, or the API's error shape with the
same status and message (a syntax error carries its ``column``). Nothing is written.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query
from fastapi.responses import JSONResponse

from skillbank.api.deps import RegistryDep
from skillbank.api.errors import error_response
from skillbank.compose.query import parse_query
from skillbank.compose.service import resolve_query
from skillbank.errors import ConfigError, ConflictError, SkillbankError
from skillbank.registry import Registry
from skillbank.ui.routes import PageAccess
from skillbank.workers.submit import MAX_OPERANDS, check_product_bound

router = APIRouter(include_in_schema=False)


def check_formula(registry: Registry, formula: str) -> dict[str, Any]:
    """The pinned formula and operands of ``formula``, or the error submitting it would raise."""
    query = parse_query(formula)
    if len(query.refs) > MAX_OPERANDS:
        raise ConfigError(
            f"a composition combines at most {MAX_OPERANDS} distinct skills; this query names "
            f"{len(query.refs)}",
            limit=MAX_OPERANDS,
            count=len(query.refs),
        )
    versions = [registry.get_version(ref.name, ref.selector) for ref in query.refs]
    archived = [f"{v.name}@{v.version}" for v in versions if v.archived]
    if archived:
        raise ConflictError(f"archived version(s) cannot be composed: {', '.join(archived)}")
    resolved = [(r, v.version) for r, v in zip(query.refs, versions, strict=True)]
    pinned, order = resolve_query(query, resolved)
    operands = [versions[i] for i in order]
    check_product_bound(registry.limits, operands)
    return {
        "formula": str(pinned),
        "operands": [
            {"skill": v.name, "version": v.version, "world_id": v.world_id, "spec": v.spec}
            for v in operands
        ],
    }


@router.get("/ui/check")
def check(
    registry: RegistryDep,
    _token: PageAccess,
    formula: Annotated[str, Query(max_length=4000)] = "",
) -> JSONResponse:
    """200 with the pinned formula, or the API's error answer for this formula."""
    try:
        return JSONResponse(check_formula(registry, formula))
    except SkillbankError as exc:
        return error_response(exc)
