"""The trainings pages: the list, a training with its curve, links and cancel button."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from ui_html import Elements, svg_block

from skillbank.api import create_app
from skillbank.config import Settings
from skillbank.registry import tokens


@pytest.fixture
def served(tmp_path: Path) -> Iterator[tuple[FastAPI, TestClient, dict[str, str]]]:
    settings = Settings(
        database_url=f"sqlite:///{tmp_path / 'ui.db'}", workers=1, temp_dir=str(tmp_path / "t")
    )
    app = create_app(settings)
    secret = tokens.create_token(app.state.registry.db, ["write"], "ui")[0]
    with TestClient(app) as client:
        yield app, client, {"Authorization": f"Bearer {secret}"}
    app.state.registry.db.dispose()


def _train(client: TestClient, headers: dict[str, str], **body: Any) -> dict[str, Any]:
    base = {"world": "grid", "spec": "F b", "name": "reach_b", "validate": False}
    answer = client.post("/api/v1/trainings", json={**base, **body}, headers=headers)
    assert answer.status_code == 202, answer.text
    training: dict[str, Any] = answer.json()
    return training


def _done(client: TestClient, training_id: str) -> dict[str, Any]:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        t: dict[str, Any] = client.get(f"/api/v1/trainings/{training_id}").json()
        if t["status"] not in ("queued", "running"):
            return t
        time.sleep(0.05)
    raise AssertionError(f"training {training_id} did not finish")


def test_a_finished_training_shows_its_curve_its_version_and_no_cancel_button(
    served: tuple[FastAPI, TestClient, dict[str, str]],
) -> None:
    _, client, headers = served
    config = {"n_envs": 256, "eval_episodes": 10}
    t = _done(client, _train(client, headers, budget=20_000, config=config, alias="prod")["id"])
    assert t["status"] == "succeeded"
    html = client.get(f"/trainings/{t['id']}").text
    plot = svg_block(html, "plot")
    assert "mean return" in plot and "evaluated success" in plot
    assert len(Elements(plot).having("g", "series")) == 2
    assert 'id="version-link" href="/skills/reach_b/versions/1"' in html
    assert "alias <code>prod</code>" in html and '"n_updates": 20000' in html
    assert 'id="cancel"' not in html and "data-poll" not in html
    assert [r["data-status"] for r in Elements(html).having("tr", "run")] == ["succeeded"]

    listing = client.get("/trainings").text
    [row] = Elements(listing).having("tr", "training")
    assert (row["data-id"], row["data-status"]) == (t["id"], "succeeded")
    assert f'href="/trainings/{t["id"]}"' in listing
    assert 'href="/skills/reach_b/versions/1">reach_b@1</a>' in listing
    assert 'href="/trainings" class="here"' in listing


def test_a_running_training_has_a_live_status_and_a_cancel_button_then_shows_why_it_ended(
    served: tuple[FastAPI, TestClient, dict[str, str]],
) -> None:
    app, client, headers = served
    app.state.executor.stop()  # nothing runs: it stays queued
    t = _train(client, headers, budget=1000)
    html = client.get(f"/trainings/{t['id']}").text
    [form] = Elements(html).having("form", "cancel")
    assert (form["data-id"], form["data-api"]) == (t["id"], "/api/v1")
    assert f'data-poll="/api/v1/trainings/{t["id"]}"' in html
    assert "No progress reported yet." in html and "reach_b, not registered yet" in html
    assert 'data-poll="/api/v1/trainings"' in client.get("/trainings").text
    client.post(f"/api/v1/trainings/{t['id']}/cancel", headers=headers)
    after = client.get(f"/trainings/{t['id']}").text
    assert 'id="cancel"' not in after and "cancelled by ui" in after
    jobs = client.get("/jobs").text
    assert '<section class="jobs-cancelled">' in jobs
    assert f'href="/trainings/{t["id"]}">training</a>' in jobs


def test_an_unknown_or_malformed_training_is_a_404_page(
    served: tuple[FastAPI, TestClient, dict[str, str]],
) -> None:
    client = served[1]
    for ident in ("0b6f1c2e-5d4a-4f3e-9c8b-7a6d5e4f3a2b", "nope"):
        answer = client.get(f"/trainings/{ident}")
        assert answer.status_code == 404 and f"no training &#39;{ident}&#39;" in answer.text


def test_the_list_shows_each_seed_and_its_curve_and_the_page_each_seed_s_attempts(
    served: tuple[FastAPI, TestClient, dict[str, str]],
) -> None:
    _, client, headers = served
    config = {"n_envs": 64, "eval_episodes": 10}
    body = {"budget": 6000, "config": config, "seeds": [4, 7], "validate": {"episodes": 10}}
    t = _done(client, _train(client, headers, **body)["id"])
    assert t["status"] == "succeeded", t["error"]
    chosen = [r["seed"] for r in t["runs"] if r["result"].get("selected")]
    listing = client.get("/trainings").text
    assert len(Elements(listing).having("tr", "training")) == 1
    assert [s["data-seed"] for s in Elements(listing).having("div", "seed")] == ["4", "7"]
    line = svg_block(listing, "sparkline")
    assert len(Elements(line).having("g", "series")) == 2
    assert "seed 4: evaluated success" in line or "seed 4: return" in line
    assert "seed 7:" in line and listing.count("<strong>registered</strong>") == 1
    page = client.get(f"/trainings/{t['id']}").text
    plot = svg_block(page, "plot")
    assert "(seed 4)" in plot and "(seed 7)" in plot
    assert len(Elements(page).having("tr", "run")) == 2
    assert page.count("<strong>registered</strong>") == 1 and chosen
    assert len(Elements(page).having("div", "attempt")) == 2  # one attempt each, on this host
