"""The robot worlds' pictures: end-effector paths of the episodes a validation kept.

The zoo's ``reach_green`` (PlatesEE-v0) is registered, composed alone (zero-shot) and validated
on two episodes, and the skill itself validated on two; the pages draw exactly the stored
episodes (nothing is simulated to draw them).
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from ui_html import Elements, svg_block

from skillbank.api import create_app
from skillbank.config import Settings
from skillbank.registry import tokens

pytestmark = [pytest.mark.pybullet, pytest.mark.xdist_group("ui-robot")]


def _wait(client: TestClient, job_id: str) -> None:
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        job = client.get(f"/api/v1/jobs/{job_id}").json()
        if job["status"] in ("succeeded", "failed"):
            assert job["status"] == "succeeded", job["error"]
            return
        time.sleep(0.1)
    raise TimeoutError(job_id)


@pytest.fixture(scope="module")
def robot(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[TestClient, str]]:
    """An app with ``reach_green`` composed alone and validated, and the skill validated."""
    from skillbank.zoo import zoo_entry

    tmp: Path = tmp_path_factory.mktemp("ui-robot")
    app = create_app(
        Settings(database_url=f"sqlite:///{tmp / 'r.db'}", workers=1, temp_dir=str(tmp / "t"))
    )
    secret, _ = tokens.create_token(app.state.registry.db, ["write"], "robot")
    auth = {"Authorization": f"Bearer {secret}"}
    with TestClient(app) as client:
        with zoo_entry("reach_green").path.open("rb") as f:
            assert client.post("/api/v1/skills", files={"bundle": f}, headers=auth).is_success
        submitted = client.post(
            "/api/v1/compositions",
            json={"formula": "reach_green", "validate": {"episodes": 2}},
            headers=auth,
        ).json()
        skill = client.post(
            "/api/v1/validations", json={"skill": "reach_green", "episodes": 2}, headers=auth
        ).json()
        _wait(client, submitted["job"]["id"])
        cid = submitted["composition"]["id"]
        for v in client.get(f"/api/v1/compositions/{cid}").json()["validations"]:
            _wait(client, v["job"]["id"])
        _wait(client, skill["job"]["id"])
        yield client, cid
    app.state.registry.db.dispose()


def _check_paths(picture: str, kept: list[dict[str, Any]]) -> None:
    from skillbank.sim.signatures import PLATES_FIELDS

    panels = Elements(picture).having("g", "episode")
    assert [int(p["data-seed"]) for p in panels] == [t["seed"] for t in kept]
    for panel, t in zip(panels, kept, strict=True):
        assert ("satisfied" if t["satisfied"] else "failed") in panel["class"].split()
    paths = re.findall(r'<polyline class="ee" points="([^"]+)"', picture)
    assert [len(p.split()) for p in paths] == [len(t["states"]) for t in kept]
    # the first point is the end effector's first (x, y), at 300 px a metre from (0.1, 0.45)
    for path, t in zip(paths, kept, strict=True):
        x, y = (float(v) for v in path.split()[0].split(","))
        e0, _ = PLATES_FIELDS["p_ee"]
        ee = np.array(t["states"][0][e0 : e0 + 2])
        offset = 16 + kept.index(t) * (240 + 16)
        assert x == pytest.approx(offset + (ee[0] - 0.1) * 300, abs=0.1)
        assert y == pytest.approx(22 + 16 + (0.45 - ee[1]) * 300, abs=0.1)
    for css in ("plate-r", "plate-g", "plate-b"):
        assert picture.count(f'class="{css}"') == len(kept)


def test_a_robot_composition_shows_the_kept_episodes_paths(robot: tuple[TestClient, str]) -> None:
    client, cid = robot
    api = client.get(f"/api/v1/compositions/{cid}").json()
    (validation,) = api["validations"]
    kept = validation["report"]["trajectories"]
    assert len(kept) == 2
    html = client.get(f"/compositions/{cid}").text
    _check_paths(svg_block(html, "robot-paths"), kept)
    assert "grid-policy" not in html
    assert "No exact report: this world has no model" in html
    assert len(Elements(svg_block(html, "automaton")).having("g", "state")) == 2


def test_a_robot_skill_page_shows_its_validation_episodes(robot: tuple[TestClient, str]) -> None:
    client, _ = robot
    html = client.get("/skills/reach_green").text
    assert "F psi_g" in html
    picture = svg_block(html, "robot-paths")
    ids = [
        a["href"].rsplit("/", 1)[1] for a in Elements(html).tags_with_href("/api/v1/validations/")
    ]
    (validation_id,) = ids
    kept = client.get(f"/api/v1/validations/{validation_id}").json()["report"]["trajectories"]
    _check_paths(picture, kept)
    assert "The training record holds no curve" in html  # the zoo stores none in the bundle
