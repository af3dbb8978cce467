"""The base of the API's models, the patterns of its parameters and the error shape.

Every response model is read from the registry's frozen domain values by attribute
(``from_attributes``): ``SkillVersionRead.of(version)`` takes each field from the attribute of
the same name, nested values included, so a field added to a domain value and to its model
needs no copying code. The few fields a domain value does not carry itself (a composition's
progress is its job's) are given by :func:`model_with`.
"""

from __future__ import annotations

from typing import Any, Literal, Self, TypeVar

from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, ConfigDict, Field

from skillbank.bounds import MAX_DB_INT

#: Patterns of path and query parameters (restricting them keeps control characters out).
SKILL_NAME_PATTERN = r"^[A-Za-z][A-Za-z0-9_]{0,63}$"
ALIAS_PATTERN = r"^[A-Za-z][A-Za-z0-9_\-]{0,63}$"
#: A version number has at most as many digits as MAX_DB_INT; its value is checked where it is
#: read (:func:`skillbank.bounds.db_int`), so that a longer number never reaches a query.
VERSION_REF_PATTERN = (
    rf"^(latest|[1-9][0-9]{{0,{len(str(MAX_DB_INT)) - 1}}}|[A-Za-z][A-Za-z0-9_\-]{{0,63}})$"
)
WORLD_ID_PATTERN = r"^[A-Za-z0-9_./\-]{1,128}$"
PREDICATE_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]{0,127}$"
PREFIX_PATTERN = r"^[A-Za-z0-9_]{0,64}$"
#: Job, composition and validation ids (UUIDs).
ID_PATTERN = r"^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$"

JobStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]


_M = TypeVar("_M", bound="Model")


class Model(BaseModel):
    """A frozen API model read from a domain value by attribute."""

    model_config = ConfigDict(frozen=True, from_attributes=True)

    @classmethod
    def of(cls, value: object) -> Self:
        """From a domain value: each field from its attribute of the same name."""
        return cls.model_validate(value)


class ErrorDetail(Model):
    """What went wrong: a stable code, a human message and structured details."""

    code: str = Field(examples=["skill_not_found"])
    message: str
    details: dict[str, Any] = Field(default_factory=dict)


class ErrorResponse(Model):
    """The shape of every error answer."""

    error: ErrorDetail


class HealthRead(Model):
    """The registry is up, its database reachable and its schema at head."""

    status: Literal["ok"] = "ok"
    database: str = Field(description="Database backend (sqlite or postgresql)")
    schema_revision: str | None
    schema_head: str


def render(model: BaseModel) -> bytes:
    """The body of the answer of a route returning ``model`` (its JSON dump in a
    :class:`JSONResponse`, which refuses NaN and writes UTF-8)."""
    return bytes(JSONResponse(model.model_dump(mode="json")).body)


def model_response(model: BaseModel) -> Response:
    """``model`` answered as :func:`render` writes it, without FastAPI validating it again.

    A route declaring ``response_model`` and returning the model has it validated and dumped
    a second time; the registry's hottest reads return this instead (the model is the same,
    so is the schema the route documents).
    """
    return Response(render(model), media_type="application/json")


def model_with(cls: type[_M], value: object, **given: Any) -> _M:
    """``cls`` read from ``value``'s attributes, those named in ``given`` taken from it instead."""
    fields = {
        name: given[name] if name in given else getattr(value, name) for name in cls.model_fields
    }
    return cls.model_validate(fields)
