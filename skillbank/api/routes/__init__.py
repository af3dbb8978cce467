"""The API's routers, mounted under ``/api/v1`` by :func:`skillbank.api.create_app`.

To add endpoints (compositions, jobs, validations), write a module here exposing ``router``
and append it to :data:`ROUTER_MODULES`; nothing else needs to change.
"""

from __future__ import annotations

import importlib

from fastapi import APIRouter

#: Modules of this package whose ``router`` is mounted, in this order.
ROUTER_MODULES: list[str] = [
    "skillbank.api.routes.health",
    "skillbank.api.routes.worlds",
    "skillbank.api.routes.skills",
    "skillbank.api.routes.versions",
    "skillbank.api.routes.tags",
    "skillbank.api.routes.jobs",
    "skillbank.api.routes.compositions",
    "skillbank.api.routes.validations",
    "skillbank.api.routes.trainings",
]


def routers() -> list[APIRouter]:
    """The routers of :data:`ROUTER_MODULES`."""
    return [importlib.import_module(m).router for m in ROUTER_MODULES]
