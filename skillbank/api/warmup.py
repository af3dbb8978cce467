"""A server's warm-up: what its first requests would build, built when it starts.

The first composition after a start paid for work that later ones find done: FastAPI builds
each route's request and response models (Pydantic adapters) the first time a request is
matched against the route's router, and reads each endpoint's source position on its first
request; SQLAlchemy compiles each statement on its first execution (and caches it by its
shape) and each engine opens its first connections; the query parser's lexer builds its
scanners on first use; the composition modules (torch) are imported on first use; and the
garbage all of this leaves makes a later allocation start a full collection.

:func:`warm_up` does these at start: it builds the OpenAPI document (which walks every route
and builds its models) and reads the endpoints' positions, parses a query, runs once the reads
of a composition's submission, job and read (a token's, the operands' ``latest`` versions, the
composition's, its validations', its job's, its policy's), each matching nothing and writing
nothing (:meth:`~skillbank.registry.Registry.warm_reads`,
:meth:`~skillbank.registry.compositions.CompositionStore.warm_reads`), imports the
submissions' module when the server runs jobs, and collects the garbage. What it cannot do
without writing stays a first-use cost: the compilation of the composition's INSERT and UPDATE
statements.

:func:`warm_up_within` bounds it (``settings.warm_up_seconds``) and never fails the start: a
warm-up that raises is logged and the server starts without it; one that runs past its bound is
logged and left to finish in the background while the server starts.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import logging
import time

import fastapi.routing
from fastapi import FastAPI

from skillbank.compose.query import parse_query
from skillbank.errors import AuthError, NotFoundError
from skillbank.registry import tokens
from skillbank.registry.compositions import PROBE_ID, CompositionStore
from skillbank.registry.jobs import JobStore
from skillbank.registry.validations import ValidationStore

logger = logging.getLogger(__name__)


def _endpoint_contexts(app: FastAPI) -> None:
    """FastAPI reads each endpoint's source position (for its error messages) on the
    endpoint's first request, tokenising its source file; read them now (where this FastAPI
    has that cache)."""
    extract = getattr(fastapi.routing, "_extract_endpoint_context", None)
    walk = getattr(fastapi.routing, "iter_route_contexts", None)
    if extract is None or walk is None:
        return
    for route in walk(app.routes):
        endpoint = getattr(route.original_route, "endpoint", None)
        if endpoint is not None:
            extract(endpoint)


def warm_up(app: FastAPI, *, runs_jobs: bool) -> None:
    """Build what the first requests would build; ``runs_jobs``: also import what a
    submission imports (torch, the composition service), which a server without workers does
    not load at all."""
    app.openapi()  # builds every route's models on the way
    _endpoint_contexts(app)
    parse_query("a & (b | c@1)")  # the query parser's lexer builds its scanners on first use
    registry = app.state.registry
    with contextlib.suppress(AuthError):  # the event loop's read of every token (its pool)
        tokens.authenticate(registry.db, "")
    registry.warm_reads()
    CompositionStore(registry).warm_reads()
    ValidationStore(registry.db).of_composition(PROBE_ID)  # a composition's inline list
    with contextlib.suppress(NotFoundError):  # a job's read, as its waiters make it
        JobStore(registry.db).get(PROBE_ID)
    if runs_jobs:
        import skillbank.api.submit  # noqa: F401, PLC0415 (the jobs' modules, loaded now)
    gc.collect()


async def warm_up_within(app: FastAPI, seconds: float, *, runs_jobs: bool) -> bool:
    """:func:`warm_up` in a thread, for at most ``seconds`` (0: not at all); whether it
    finished. Whatever it raises is logged, never raised."""
    if seconds <= 0:
        return False
    start = time.perf_counter()
    try:
        await asyncio.wait_for(asyncio.to_thread(warm_up, app, runs_jobs=runs_jobs), seconds)
    except TimeoutError:
        logger.warning(
            "the warm-up took more than %g s (SKILLBANK_WARM_UP_SECONDS); starting while it "
            "goes on",
            seconds,
        )
        return False
    except Exception:
        logger.warning("the warm-up failed; starting without it", exc_info=True)
        return False
    logger.info("warmed up in %.3f s", time.perf_counter() - start)
    return True
