"""``GET .../versions/{v}/card`` and the upload's ``training_supplement`` field over HTTP."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from fastapi.testclient import TestClient

from skillbank.skills.bundle import save_bundle

V1 = "/api/v1"
HISTORY = [{"steps": 10, "return": 0.5}, {"steps": 20, "return": 0.75, "success": 0.25}]


def _upload(
    client: TestClient, path: Path, headers: dict[str, str], supplement: str | None = None
) -> Any:
    data = None if supplement is None else {"training_supplement": supplement}
    with open(path, "rb") as fh:
        return client.post(
            f"{V1}/skills",
            files={"bundle": ("b.zip", fh, "application/zip")},
            data=data,
            headers=headers,
        )


def test_the_card_is_markdown_of_the_stored_record(
    client: TestClient, auth: dict[str, dict[str, str]], bundle_factory: Any, tmp_path: Path
) -> None:
    save_bundle(bundle_factory(), tmp_path / "b.zip")
    answer = _upload(client, tmp_path / "b.zip", auth["write"], json.dumps({"history": HISTORY}))
    assert answer.status_code == 201, answer.text
    assert answer.json()["training_record"]["history"] == HISTORY
    card = client.get(f"{V1}/skills/reach_b/versions/1/card", headers=auth["read"])
    assert card.status_code == 200
    assert card.headers["content-type"].startswith("text/markdown")
    assert "# reach_b v1" in card.text
    assert "| 20 | 0.75 | 0.25 | - |" in card.text  # the stored point, wall time not recorded
    assert client.get(f"{V1}/skills/reach_b/versions/latest/card").text == card.text
    missing = client.get(f"{V1}/skills/reach_b/versions/9/card", headers=auth["read"])
    assert missing.status_code == 404


def test_a_malformed_supplement_is_422_and_stores_nothing(
    client: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: Any,
) -> None:
    save_bundle(bundle_factory(), tmp_path / "b.zip")
    for bad, needle in [
        ("{not json", "not valid JSON"),
        ("[1, 2]", "must be a JSON object"),
        (json.dumps({"history": [{"steps": "ten"}]}), "steps must be an integer"),
        (json.dumps({"history": HISTORY * 2000}), "too long"),
    ]:
        answer = _upload(client, tmp_path / "b.zip", auth["write"], bad)
        assert answer.status_code in (413, 422), answer.text
        assert needle in error_of(answer)["message"]
    assert client.get(f"{V1}/skills/reach_b", headers=auth["read"]).status_code == 404
