"""The API documentation page works offline: every asset it loads comes from this server."""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

from fastapi.testclient import TestClient

V1 = "/api/v1"


def test_docs_redirects_to_the_api_documentation(client: TestClient) -> None:
    response = client.get("/docs", follow_redirects=False)
    assert response.status_code == 308
    assert response.headers["location"] == f"{V1}/docs"
    assert client.get("/docs").status_code == 200


def test_docs_page_loads_nothing_from_outside(client: TestClient) -> None:
    page = client.get(f"{V1}/docs")
    assert page.status_code == 200
    assert "text/html" in page.headers["content-type"]
    references = re.findall(r'(?:src|href)\s*=\s*["\']([^"\']+)["\']', page.text)
    references += re.findall(r"url:\s*'([^']+)'", page.text)
    assert references, "the page should refer to its script, style sheet and schema"
    for ref in references:
        assert ref.startswith("/"), f"{ref} is not served by this server"
        assert client.get(ref).status_code == 200, ref
    assert f"{V1}/openapi.json" in references
    assert not re.search(r"https?://", page.text)


def test_docs_assets_are_real_swagger_ui(client: TestClient) -> None:
    script = client.get(f"{V1}/docs/assets/swagger-ui-bundle.js")
    assert script.status_code == 200
    assert "javascript" in script.headers["content-type"]
    assert "SwaggerUIBundle" in script.text
    css = client.get(f"{V1}/docs/assets/swagger-ui.css")
    assert css.status_code == 200 and "swagger-ui" in css.text


def test_unknown_docs_asset_is_a_404_with_the_error_shape(
    client: TestClient, error_of: Callable[[Any], dict[str, Any]]
) -> None:
    response = client.get(f"{V1}/docs/assets/..%2F..%2Fetc%2Fpasswd")
    assert response.status_code == 404
    error_of(response)
    response = client.get(f"{V1}/docs/assets/nothing.js")
    assert response.status_code == 404
    assert "nothing.js" in error_of(response)["message"]


def test_the_schema_documents_the_bearer_token_and_the_session_cookie(
    client: TestClient,
) -> None:
    schema = client.get(f"{V1}/openapi.json").json()
    schemes = schema["components"]["securitySchemes"]
    assert schemes["HTTPBearer"]["scheme"] == "bearer"
    cookie = schemes["session"]
    assert (cookie["type"], cookie["in"], cookie["name"]) == (
        "apiKey",
        "cookie",
        "skillbank_session",
    )
    assert "X-CSRF-Token" in cookie["description"]
    compose = schema["paths"][f"{V1}/compositions"]["post"]["security"]
    # a write: the bearer token or the session, never neither
    assert {"HTTPBearer": []} in compose and {"session": []} in compose and {} not in compose
    # a read: either, or (anonymous reads are on by default) neither
    read = schema["paths"][f"{V1}/skills"]["get"]["security"]
    assert {"HTTPBearer": []} in read and {"session": []} in read and {} in read
