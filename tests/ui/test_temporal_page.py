"""The page of a temporal composition: its plan state by state, the spec's own automaton and
the greedy action in each of its states."""

from __future__ import annotations

from pathlib import Path

from ui_html import Elements, svg_block
from ui_registry import UI, wait_job


def page(ui: UI, path: str) -> str:
    answer = ui.client.get(path)
    assert answer.status_code == 200, answer.text[:2000]
    assert answer.headers["content-type"].startswith("text/html")
    return answer.text


def test_a_temporal_composition_shows_its_plan_and_the_spec_automaton(
    ui: UI, tmp_path: Path
) -> None:
    from skillbank.skills.bundle import save_bundle
    from skillbank.skills.config import ValueIterationConfig
    from skillbank.skills.skill import to_bundle, train_skill

    auth = {"Authorization": f"Bearer {ui.data.token}"}
    for name, one in (("reach_r", "F r"), ("reach_g", "F g")):
        skill = train_skill("skillbank/GridWorld-v0", one, ValueIterationConfig(eval_episodes=4))
        save_bundle(to_bundle(skill, name), tmp_path / f"{name}.zip")
        with (tmp_path / f"{name}.zip").open("rb") as f:
            answer = ui.client.post("/api/v1/skills", files={"bundle": f}, headers=auth)
        assert answer.status_code == 201, answer.text
    spec = "F(b & F(r & F g))"
    body = {"spec": spec, "world": "grid", "temporal": True}
    answer = ui.client.post("/api/v1/compositions", json=body, headers=auth)
    assert answer.status_code == 202, answer.text
    wait_job(ui.client, answer.json()["job"]["id"])
    cid = answer.json()["composition"]["id"]
    api = ui.client.get(f"/api/v1/compositions/{cid}").json()
    plan = api["record"]["temporal"]
    html = page(ui, f"/compositions/{cid}")
    assert "Plan along the automaton" in html
    for state in plan["states"]:
        assert f'<tr class="{state["kind"]}"><th>{state["state"]}</th>' in html
    assert html.count("validated only") == plan["counts"]["option"]
    automaton = Elements(svg_block(html, "automaton")).having("g", "state")
    assert len(automaton) == api["product"]["n_states"] == 4
    panels = Elements(svg_block(html, "grid-policy")).having("g", "panel")
    assert len(panels) == api["product"]["n_states"] - api["product"]["n_final"]
