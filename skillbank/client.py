"""Python client of the skillbank REST API.

Results are the API's own pydantic models (:mod:`skillbank.api.schemas`); error answers are
raised as the domain error classes the server raised (mapped by their ``code``), so that
``except SkillNotFoundError`` works the same locally and over HTTP.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
import time
import zipfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import httpx

from skillbank import errors
from skillbank.api.schemas import (
    CompositionPage,
    CompositionPlanRead,
    CompositionRead,
    CompositionSubmitted,
    HealthRead,
    JobRead,
    SkillRead,
    SkillSearchPage,
    SkillVersionRead,
    TrainingPage,
    TrainingRead,
    ValidationRead,
    WorldPage,
    WorldRead,
)
from skillbank.api.waiting import MAX_JOB_WAIT_S
from skillbank.client_search import SearchCalls

logger = logging.getLogger(__name__)

ProgressFn = Callable[[JobRead], None]
TrainingProgressFn = Callable[[TrainingRead], None]

API_PREFIX = "/api/v1"
_HTTP_CODES: dict[str, type[errors.SkillbankError]] = {
    "not_found": errors.NotFoundError,
    "unauthorized": errors.AuthError,
    "forbidden": errors.PermissionDeniedError,
    "validation_error": errors.InvalidRequestError,
    "limit_exceeded": errors.LimitExceededError,
}


def _error_classes() -> dict[str, type[errors.SkillbankError]]:
    """Every SkillbankError subclass by code (those defined anywhere in skillbank)."""
    found: dict[str, type[errors.SkillbankError]] = {}
    stack: list[type[errors.SkillbankError]] = [errors.SkillbankError]
    while stack:
        cls = stack.pop()
        found.setdefault(cls.code, cls)
        stack.extend(cls.__subclasses__())
    return {**found, **_HTTP_CODES}


def error_from_response(response: httpx.Response) -> errors.SkillbankError:
    """The domain error an error answer stands for (with ``status_code`` set)."""
    try:
        body = response.json()["error"]
        code, message, details = str(body["code"]), str(body["message"]), body.get("details")
    except (ValueError, KeyError, TypeError):
        code, message, details = "http_error", f"HTTP {response.status_code}", {}
    cls = _error_classes().get(code, errors.SkillbankError)
    details = details if isinstance(details, dict) else {}
    # subclasses have their own constructors; rebuild the common state without them
    exc = cls.__new__(cls)
    errors.SkillbankError.__init__(exc, message, **details)
    for key, value in details.items():
        if not hasattr(exc, key):
            setattr(exc, key, value)
    exc.status_code = response.status_code  # type: ignore[attr-defined]
    return exc


def zip_directory(directory: Path, dest: Path) -> Path:
    """Zip a bundle directory's files (stored, flat) for upload."""
    with zipfile.ZipFile(dest, "w", compression=zipfile.ZIP_STORED) as zf:
        for path in sorted(directory.iterdir()):
            if path.is_file() and not path.is_symlink():
                zf.write(path, arcname=path.name)
    return dest


class Client(SearchCalls):
    """Client of a skillbank registry at ``base_url`` (e.g. ``http://127.0.0.1:8000``).

    A registry that refuses the connection (one still starting, as right after
    ``skillbank serve &``) is tried again for up to ``connect_wait`` seconds (60 by default: a
    server's start imports torch and its job handlers, which took up to 16 s on a busy 2-core
    machine); every other error is raised at once.
    """

    def __init__(
        self,
        base_url: str,
        token: str | None = None,
        transport: httpx.BaseTransport | None = None,
        timeout: float = 300.0,
        connect_wait: float = 60.0,
    ) -> None:
        self.connect_wait = float(connect_wait)
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self._http = httpx.Client(
            base_url=base_url.rstrip("/") + API_PREFIX,
            headers=headers,
            transport=transport,
            timeout=timeout,
        )

    def close(self) -> None:
        """Close the connection pool."""
        self._http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def _send(self, method: str, url: str, **kwargs: Any) -> httpx.Response:
        deadline = time.monotonic() + self.connect_wait
        delay = 0.05
        while True:
            try:
                return self._http.request(method, url, **kwargs)
            except httpx.ConnectError:
                # nothing was sent: the server is not (yet) listening
                if time.monotonic() + delay > deadline:
                    raise
                if delay == 0.05:
                    logger.info("waiting for the registry at %s", self._http.base_url)
                time.sleep(delay)
                delay = min(delay * 2, 1.0)
                for value in kwargs.get("files", {}).values():
                    handle = value[1] if isinstance(value, tuple) else value
                    if hasattr(handle, "seek"):
                        handle.seek(0)

    def _request(self, method: str, url: str, **kwargs: Any) -> httpx.Response:
        response = self._send(method, url, **kwargs)
        if response.status_code >= 400:
            raise error_from_response(response)
        return response

    def health(self) -> HealthRead:
        """GET /healthz."""
        return HealthRead.model_validate(self._request("GET", "/healthz").json())

    def list_worlds(self) -> WorldPage:
        """GET /worlds."""
        return WorldPage.model_validate(self._request("GET", "/worlds").json())

    def get_world(self, world_id: str) -> WorldRead:
        """GET /worlds/{world_id} (an id, ``skillbank/GridWorld-v0``, or an alias)."""
        return WorldRead.model_validate(self._request("GET", f"/worlds/{world_id}").json())

    def register_skill(
        self,
        path: str | os.PathLike[str],
        *,
        accept_world_mismatch: bool = False,
        training_supplement: Mapping[str, Any] | None = None,
    ) -> SkillVersionRead:
        """Upload a bundle (a zip, or a directory zipped on the fly) as a new version.

        ``accept_world_mismatch``: register it even if its world fingerprint is not the
        server's (the version then carries the mismatch in ``world_warnings``).
        ``training_supplement``: ``history`` and ``command`` to add to the stored training
        record where the bundle's lacks them (the bundle is uploaded as it is).
        """
        source = Path(path)
        data: dict[str, str] = {}
        if accept_world_mismatch:
            data["accept_world_mismatch"] = "true"
        if training_supplement is not None:
            data["training_supplement"] = json.dumps(dict(training_supplement))
        with tempfile.TemporaryDirectory() as tmp:
            if source.is_dir():
                source = zip_directory(source, Path(tmp) / "bundle.zip")
            with open(source, "rb") as fh:
                files = {"bundle": (source.name, fh, "application/zip")}
                response = self._request("POST", "/skills", files=files, data=data or None)
        return SkillVersionRead.model_validate(response.json())

    def get_card(self, name: str, version: str | int = "latest") -> str:
        """The version's model card as Markdown (GET .../card)."""
        return self._request("GET", f"/skills/{name}/versions/{version}/card").text

    def find_skills(
        self,
        world: str,
        *,
        equivalent_to: str | None = None,
        implies: str | None = None,
        uses: str | None = None,
        prefix: str | None = None,
        offset: int = 0,
        limit: int = 50,
    ) -> SkillSearchPage:
        """GET /skills by meaning: versions of ``world`` whose spec's language equals
        ``equivalent_to``'s or implies ``implies``."""
        params: dict[str, Any] = {"world": world, "offset": offset, "limit": limit}
        for key, value in (
            ("equivalent_to", equivalent_to),
            ("implies", implies),
            ("uses", uses),
            ("prefix", prefix),
        ):
            if value:
                params[key] = value
        response = self._request("GET", "/skills", params=params)
        return SkillSearchPage.model_validate(response.json())

    def get_skill(self, name: str) -> SkillRead:
        """GET /skills/{name}."""
        return SkillRead.model_validate(self._request("GET", f"/skills/{name}").json())

    def get_version(self, name: str, version: str | int = "latest") -> SkillVersionRead:
        """GET /skills/{name}/versions/{version} (number, ``latest`` or alias)."""
        response = self._request("GET", f"/skills/{name}/versions/{version}")
        return SkillVersionRead.model_validate(response.json())

    def get_fspa(self, name: str, version: str | int = "latest") -> dict[str, Any]:
        """The version's FSPA JSON."""
        data: dict[str, Any] = self._request(
            "GET", f"/skills/{name}/versions/{version}/fspa"
        ).json()
        return data

    def get_fspa_dot(self, name: str, version: str | int = "latest") -> str:
        """The version's FSPA as Graphviz DOT."""
        url = f"/skills/{name}/versions/{version}/fspa"
        return self._request("GET", url, params={"format": "dot"}).text

    def set_alias(self, name: str, alias: str, version: int) -> SkillVersionRead:
        """PUT /skills/{name}/aliases/{alias}."""
        url = f"/skills/{name}/aliases/{alias}"
        response = self._request("PUT", url, json={"version": version})
        return SkillVersionRead.model_validate(response.json())

    def archive_version(self, name: str, version: str | int) -> SkillVersionRead:
        """DELETE /skills/{name}/versions/{version} (archives it)."""
        response = self._request("DELETE", f"/skills/{name}/versions/{version}")
        return SkillVersionRead.model_validate(response.json())

    def download_bundle(self, name: str, version: str | int, dest: str | os.PathLike[str]) -> Path:
        """Stream a version's bundle zip to ``dest`` (a file, or a directory to put it in).

        The bytes are checked against the ETag (the bundle's sha256) before the file is moved
        into place; a mismatch raises :class:`ArtifactError` and leaves nothing behind.
        """
        target = Path(dest)
        with self._http.stream("GET", f"/skills/{name}/versions/{version}/bundle") as response:
            if response.status_code >= 400:
                response.read()
                raise error_from_response(response)
            if target.is_dir():
                target = target / _attachment_name(response, name, version)
            return save_verified(response, target, "bundle")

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
        temporal: bool = False,
    ) -> CompositionSubmitted:
        """POST /compositions: the composition, and its job when one was queued.

        Give ``formula`` (skills by name), or ``spec`` and ``world`` (the stored skills whose
        product has the spec's language are found by the server; with ``temporal``, composed
        along the spec's automaton when no Boolean combination exists)."""
        body: dict[str, Any] = (
            {"formula": formula} if spec is None else {"spec": spec, "world": world}
        )
        if temporal:
            body["temporal"] = True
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

    def plan(self, spec: str, world: str, *, temporal: bool = False) -> CompositionPlanRead:
        """POST /compositions as a dry run: which stored skills would serve ``spec`` (and, with
        ``temporal``, which states of its automaton are exact and which options)."""
        body = {"spec": spec, "world": world, "temporal": temporal, "dry_run": True}
        response = self._request("POST", "/compositions", json=body)
        return CompositionPlanRead.model_validate(response.json())

    def recompose(
        self, composition_id: str, *, validate: bool | Mapping[str, Any] | None = None
    ) -> CompositionSubmitted:
        """POST /compositions/{id}/recompose: compose a stale composition's references again
        (a new composition recording ``recomposed_from``, or the existing one of the versions
        they resolve to now); :class:`ConflictError` when nothing moved."""
        body: dict[str, Any] = {}
        if validate is not None and validate is not False:
            body["validate"] = True if validate is True else dict(validate)
        url = f"/compositions/{composition_id}/recompose"
        response = self._request("POST", url, json=body or None)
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

    def get_job(self, job_id: str, *, wait: float = 0.0) -> JobRead:
        """GET /jobs/{id}; with ``wait``, the server answers once the job has finished or after
        ``wait`` seconds (at most :data:`~skillbank.api.waiting.MAX_JOB_WAIT_S`)."""
        params = {"wait": min(wait, MAX_JOB_WAIT_S)} if wait > 0 else None
        return JobRead.model_validate(self._request("GET", f"/jobs/{job_id}", params=params).json())

    def wait_job(
        self,
        job_id: str,
        *,
        timeout: float = 3600.0,
        poll: float = 0.5,
        progress: ProgressFn | None = None,
    ) -> JobRead:
        """Follow a job until it succeeded, failed or was cancelled; :class:`JobError` after
        ``timeout`` s.

        Each request waits on the server up to ``poll`` seconds (``GET /jobs/{id}?wait=``), so
        the job's end is seen as soon as it comes and ``progress`` is called every ``poll``
        seconds meanwhile; a server that answers at once is asked again ``poll`` s later.
        """
        deadline = time.monotonic() + timeout
        while True:
            asked = time.monotonic()
            job = self.get_job(job_id, wait=min(poll, max(deadline - asked, 0.0)))
            if progress is not None:
                progress(job)
            if job.status in ("succeeded", "failed", "cancelled"):
                return job
            if time.monotonic() > deadline:
                raise errors.JobError(
                    f"job {job_id} still {job.status} after {timeout:g} s", job_id=job_id
                )
            rest = poll - (time.monotonic() - asked)
            if rest > 0:
                time.sleep(rest)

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

    # -- trainings ----------------------------------------------------------------------

    def train(
        self,
        world: str | None,
        spec: str | None,
        name: str,
        *,
        algorithm: str | None = None,
        config: Mapping[str, Any] | None = None,
        budget: int | None = None,
        seed: int | None = None,
        seeds: Sequence[int] | None = None,
        version_label: str | None = None,
        alias: str | None = None,
        from_composition: str | None = None,
        validate: bool | Mapping[str, Any] | None = None,
    ) -> TrainingRead:
        """POST /trainings: queue the training of ``name`` for ``spec`` on ``world`` (or
        fine-tuned from the composition ``from_composition``; one job per seed of ``seeds``,
        the best registered); the training as queued."""
        body: dict[str, Any] = {"name": name}
        given: dict[str, Any] = {
            "world": world,
            "spec": spec,
            "algorithm": algorithm,
            "config": None if config is None else dict(config),
            "budget": budget,
            "seed": seed,
            "seeds": None if seeds is None else [int(x) for x in seeds],
            "version_label": version_label,
            "alias": alias,
            "from_composition": from_composition,
            "validate": validate if not isinstance(validate, Mapping) else dict(validate),
        }
        body.update({k: v for k, v in given.items() if v is not None})
        response = self._request("POST", "/trainings", json=body)
        return TrainingRead.model_validate(response.json())

    def get_training(self, training_id: str) -> TrainingRead:
        """GET /trainings/{id}."""
        response = self._request("GET", f"/trainings/{training_id}")
        return TrainingRead.model_validate(response.json())

    def list_trainings(self, *, offset: int = 0, limit: int = 50) -> TrainingPage:
        """GET /trainings: a page of trainings, newest first, and their total count."""
        params = {"offset": offset, "limit": limit}
        response = self._request("GET", "/trainings", params=params)
        return TrainingPage.model_validate(response.json())

    def cancel_training(self, training_id: str) -> TrainingRead:
        """POST /trainings/{id}/cancel; :class:`ConflictError` (409) once it finished."""
        response = self._request("POST", f"/trainings/{training_id}/cancel")
        return TrainingRead.model_validate(response.json())

    def wait_training(
        self,
        training_id: str,
        *,
        timeout: float = 4 * 3600.0,
        poll: float = 0.5,
        progress: TrainingProgressFn | None = None,
    ) -> TrainingRead:
        """Follow a training until it succeeded, failed or was cancelled (its runs' jobs
        waited for as :meth:`wait_job` does); :class:`JobError` after ``timeout`` s.
        ``progress`` gets the training every ``poll`` seconds meanwhile."""
        deadline = time.monotonic() + timeout
        while True:
            training = self.get_training(training_id)
            if progress is not None:
                progress(training)
            if training.status in ("succeeded", "failed", "cancelled"):
                return training
            if time.monotonic() > deadline:
                raise errors.JobError(
                    f"training {training_id} still {training.status} after {timeout:g} s",
                    training_id=training_id,
                )
            asked = time.monotonic()
            live = [r.job.id for r in training.runs if r.status in ("queued", "running")]
            if live:
                self.get_job(live[0], wait=min(poll, max(deadline - asked, 0.0)))
            rest = poll - (time.monotonic() - asked)
            if rest > 0:
                time.sleep(rest)


def save_verified(response: httpx.Response, target: Path, what: str) -> Path:
    """Stream ``response`` to ``target`` through a temporary file, checked against its ETag.

    The file is moved into place only when its sha256 matches the announced one; otherwise
    :class:`ArtifactError` is raised and nothing is left behind.
    """
    expected = response.headers.get("etag", "").strip('"')
    digest = hashlib.sha256()
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=".download-")
    try:
        with os.fdopen(fd, "wb") as out:
            for chunk in response.iter_bytes(1024 * 1024):
                digest.update(chunk)
                out.write(chunk)
        if expected and digest.hexdigest() != expected:
            raise errors.ArtifactError(
                f"downloaded {what} has sha256 {digest.hexdigest()}, the registry "
                f"announced {expected}"
            )
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def _attachment_name(response: httpx.Response, name: str, version: str | int) -> str:
    disposition = str(response.headers.get("content-disposition", ""))
    if 'filename="' in disposition:
        candidate: str = disposition.split('filename="', 1)[1].split('"', 1)[0]
        if candidate and "/" not in candidate and not candidate.startswith("."):
            return candidate
    return f"{name}-v{version}.zip"
