"""Property-based run over the OpenAPI document: no 5xx, no response outside the schema."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import schemathesis
from fastapi import FastAPI
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis.checks import positive_data_acceptance

from skillbank.api import create_app
from skillbank.config import Settings
from skillbank.registry import tokens
from skillbank.skills.bundle import save_bundle


@pytest.fixture
def seeded_app(tmp_path: Path, bundle_factory: Any) -> FastAPI:
    """An app on SQLite with one registered skill (``reach_b`` v1, alias ``production``)."""
    app = create_app(
        Settings(database_url=f"sqlite:///{tmp_path / 'fuzz.db'}", max_upload_bytes=1 << 20)
    )
    save_bundle(bundle_factory(), tmp_path / "b.zip")
    app.state.registry.register_bundle(tmp_path / "b.zip")
    app.state.registry.set_alias("reach_b", "production", 1)
    return app


@pytest.mark.slow
def test_api_conforms_to_its_schema(seeded_app: FastAPI) -> None:
    schema = schemathesis.openapi.from_asgi("/api/v1/openapi.json", seeded_app)
    secret = tokens.create_token(seeded_app.state.registry.db, ["write"], "fuzz")[0]
    operations = [result.ok() for result in schema.get_all_operations()]
    assert len(operations) >= 9
    for operation in operations:

        @given(case=operation.as_strategy(), authenticated=st.booleans())
        @settings(
            max_examples=25,
            deadline=None,
            suppress_health_check=list(HealthCheck),
            derandomize=True,
        )
        def run(case: Any, authenticated: bool) -> None:
            headers = {"Authorization": f"Bearer {secret}"} if authenticated else {}
            # a random body can be schema-valid yet not a bundle: 422 is then the right answer
            case.call_and_validate(headers=headers, excluded_checks=[positive_data_acceptance])

        run()


def test_openapi_documents_the_error_shape(seeded_app: FastAPI) -> None:
    with TestClient(seeded_app) as c:
        doc = c.get("/api/v1/openapi.json").json()
    assert "ErrorResponse" in doc["components"]["schemas"]
    assert "HTTPValidationError" not in doc["components"]["schemas"]
    for path, item in doc["paths"].items():
        for method, op in item.items():
            if op.get("parameters") or op.get("requestBody"):
                assert "422" in op["responses"], (method, path)
            for status, response in op["responses"].items():
                if status.startswith(("4", "5")):
                    ref = response["content"]["application/json"]["schema"]["$ref"]
                    assert ref.endswith("/ErrorResponse"), (method, path, status)
