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
from skillbank.errors import SkillbankError
from skillbank.registry import Registry
from skillbank.ui.routes import PageAccess

router = APIRouter(include_in_schema=False)


def check_formula(registry: Registry, formula: str) -> dict[str, Any]:
    """The pinned formula and operands of ``formula``, or the error submitting it would raise."""
    # the submission's own resolution (syntax, operand count, references, archived versions),
    # so that the check can never disagree with the POST it stands in for; imported on first
    # use, as the routes do: the submission's options import torch
    from skillbank.api.submit import check_product_bound, resolve_formula  # noqa: PLC0415

    pinned, operands = resolve_formula(registry, formula)
    check_product_bound(registry.limits, operands)
    return {
        "formula": pinned,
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
