"""Python client of the compositions, jobs and validations endpoints.

:class:`CompositionClient` is :class:`skillbank.client.Client` plus these endpoints; results
are the API's own models and error answers are raised as domain errors, as in the base class.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from skillbank import errors
from skillbank.api.routes.compositions import (
    CompositionPage,
    CompositionRead,
    CompositionSubmitted,
)
from skillbank.api.routes.jobs import JobRead
from skillbank.api.routes.validations import ValidationRead
from skillbank.client import Client, error_from_response, save_verified

ProgressFn = Callable[[JobRead], None]


class CompositionClient(Client):
    """A client that also composes, follows jobs, validates and downloads policies."""

    def compose(
        self,
        formula: str | None = None,
        *,
        method: str | None = None,
        extraction: str | None = None,
        options: Mapping[str, Any] | None = None,
        validate: bool | Mapping[str, Any] | None = None,
        spec: str | None = None,
        world: str | None = None,
    ) -> CompositionSubmitted:
        """POST /compositions: the composition, and its job when one was queued.

        Give ``formula`` (skills by name), or ``spec`` and ``world`` (the stored skills whose
        product has the spec's language are found by the server)."""
        body: dict[str, Any] = (
            {"formula": formula} if spec is None else {"spec": spec, "world": world}
        )
        if method is not None:
            body["method"] = method
        if extraction is not None:
            body["extraction"] = extraction
        if options:
            body["options"] = dict(options)
        if validate is not None and validate is not False:
            body["validate"] = True if validate is True else dict(validate)
        response = self._request("POST", "/compositions", json=body)
        return CompositionSubmitted.model_validate(response.json())

    def get_composition(self, composition_id: str) -> CompositionRead:
        """GET /compositions/{id}."""
        response = self._request("GET", f"/compositions/{composition_id}")
        return CompositionRead.model_validate(response.json())

    def list_compositions(self, *, offset: int = 0, limit: int = 50) -> CompositionPage:
        """GET /compositions: a page of compositions, newest first, and their total count."""
        params = {"offset": offset, "limit": limit}
        response = self._request("GET", "/compositions", params=params)
        return CompositionPage.model_validate(response.json())

    def get_product_fspa(self, composition_id: str) -> dict[str, Any]:
        """The composition's product automaton: components' FSPAs and acceptance."""
        data: dict[str, Any] = self._request("GET", f"/compositions/{composition_id}/fspa").json()
        return data

    def get_job(self, job_id: str) -> JobRead:
        """GET /jobs/{id}."""
        return JobRead.model_validate(self._request("GET", f"/jobs/{job_id}").json())

    def wait_job(
        self,
        job_id: str,
        *,
        timeout: float = 3600.0,
        poll: float = 0.5,
        progress: ProgressFn | None = None,
    ) -> JobRead:
        """Poll a job until it succeeded or failed; :class:`JobError` after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while True:
            job = self.get_job(job_id)
            if progress is not None:
                progress(job)
            if job.status in ("succeeded", "failed"):
                return job
            if time.monotonic() > deadline:
                raise errors.JobError(
                    f"job {job_id} still {job.status} after {timeout:g} s", job_id=job_id
                )
            time.sleep(poll)

    def create_validation(
        self,
        *,
        composition_id: str | None = None,
        skill: str | None = None,
        version: str | int | None = None,
        **options: Any,
    ) -> ValidationRead:
        """POST /validations (options: episodes, seed, threshold, sprt, interval, n_envs)."""
        body: dict[str, Any] = dict(options)
        if composition_id is not None:
            body["composition_id"] = composition_id
        if skill is not None:
            body["skill"] = skill
        if version is not None:
            body["version"] = str(version)
        response = self._request("POST", "/validations", json=body)
        return ValidationRead.model_validate(response.json())

    def get_validation(self, validation_id: str) -> ValidationRead:
        """GET /validations/{id}."""
        response = self._request("GET", f"/validations/{validation_id}")
        return ValidationRead.model_validate(response.json())

    def download_policy(self, composition_id: str, dest: str | os.PathLike[str]) -> Path:
        """Stream a composition's policy zip to ``dest``, checked against its ETag (sha256).

        :class:`JobError` (409) while the policy is not ready; nothing is left behind on a
        mismatch or an error.
        """
        target = Path(dest)
        url = f"/compositions/{composition_id}/policy"
        with self._http.stream("GET", url) as response:
            if response.status_code >= 400:
                response.read()
                raise error_from_response(response)
            if target.is_dir():
                target = target / f"composition-{composition_id}.zip"
            return save_verified(response, target, "policy")
