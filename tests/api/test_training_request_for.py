"""The training request made for a piece a composition by spec lacks: ready to POST, and
accepted as it is."""

from __future__ import annotations

import re
from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from skillbank.api.submit_training import skill_name_for, training_request_for
from skillbank.registry import tokens
from skillbank.skills.bundle.manifest import NAME_PATTERN
from tests.api.test_trainings import make_app


@pytest.fixture
def idle(database_url: str) -> Iterator[tuple[TestClient, dict[str, str]]]:
    app = make_app(database_url, workers=0)  # accepted and queued; nothing trains here
    with TestClient(app) as client:
        secret = tokens.create_token(app.state.registry.db, ["write"], "composer")[0]
        yield client, {"Authorization": f"Bearer {secret}"}
    app.state.registry.db.dispose()


@pytest.mark.parametrize(
    ("spec", "world", "algorithm"),
    [("F r & F g", "grid", "tabular_q"), ("F psi_g", "skillbank/PlatesEE-v0", "sac")],
)
def test_the_request_for_a_missing_piece_is_accepted_as_it_is(
    idle: tuple[TestClient, dict[str, str]], spec: str, world: str, algorithm: str
) -> None:
    client, headers = idle
    body = training_request_for(spec, world)
    assert body["spec"] == spec and body["algorithm"] == algorithm
    answer = client.post("/api/v1/trainings", json=body, headers=headers)
    assert answer.status_code == 202, answer.text
    queued = answer.json()
    assert queued["name"] == body["name"] and queued["spec"] == spec
    assert queued["seeds"] == [0, 1, 2, 3] and len(queued["runs"]) == 4
    assert queued["world_id"] == body["world"] and queued["status"] == "queued"


def test_names_made_from_specs_are_skill_names() -> None:
    assert skill_name_for("F r & F g") == "f_r_and_f_g"
    assert skill_name_for("!b U (r | g)") == "not_b_u_r_or_g"
    long = skill_name_for("F r & " * 40 + "F g")
    other = skill_name_for("F r & " * 40 + "F b")
    assert len(long) <= 64 and long != other
    for name in (long, skill_name_for("0"), skill_name_for("&")):
        assert re.match(NAME_PATTERN, name), name
