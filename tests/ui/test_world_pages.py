"""The worlds pages: every world ``GET /api/v1/worlds`` serves, one world's entry, the links
from skills and compositions to their world, and the path pictures read off a world's
definition (its ``training.path_field``), not its id."""

from __future__ import annotations

import json
import re
from typing import Any

import numpy as np
import pytest
from ui_html import Elements, svg_block
from ui_registry import GRID, UI

from skillbank.worlds import get_world, known_worlds

pytestmark = pytest.mark.xdist_group("ui-worlds")


def page(ui: UI, path: str, status: int = 200) -> str:
    answer = ui.client.get(path)
    assert answer.status_code == status, answer.text[:2000]
    assert answer.headers["content-type"].startswith("text/html")
    return answer.text


def test_the_worlds_page_lists_every_world_the_api_serves(ui: UI) -> None:
    html = page(ui, "/worlds")
    api = ui.client.get("/api/v1/worlds").json()["data"]
    rows = Elements(html).having("tr", "world")
    assert [r["data-world"] for r in rows] == [w["id"] for w in api]
    assert {w.id for w in known_worlds()} <= {r["data-world"] for r in rows}
    grid = get_world("grid")
    row = html[html.index(f'data-world="{GRID}"') :].split("</tr>", 1)[0]
    assert f'href="/worlds/{GRID}"' in row and '<span class="tag">grid</span>' in row
    assert f'title="{grid.fingerprint}">{grid.fingerprint[:12]}</code>' in row
    assert re.findall(r'<span class="tag capability">(\w+)</span>', row) == [
        k for k, on in grid.capabilities().items() if on
    ]
    assert re.findall(r'<code class="predicate"[^>]*>(\w+)</code>', row) == ["b", "g", "r"]
    # the demo's two skills are of the grid world, linked to the skills list's filter
    assert f'<a href="/?world={GRID}">2</a>' in row


def test_a_world_s_entry_shows_its_definition(ui: UI) -> None:
    grid = get_world("grid")
    html = page(ui, f"/worlds/{GRID}")
    assert f'<code class="fingerprint">{grid.fingerprint}</code>' in html
    fields = [f["data-field"] for f in Elements(html).having("tr", "field")]
    assert fields == ["x", "y"]
    predicates = Elements(html).having("tr", "predicate")
    assert [p["data-predicate"] for p in predicates] == ["b", "g", "r"]
    assert "<code>1 &lt; x &lt; 3 &amp; 6 &lt; y &lt; 8</code>" in html
    capabilities = {
        c["data-capability"]: "on" in c["class"].split()
        for c in Elements(html).having("span", "capability")
    }
    assert capabilities == grid.capabilities()
    assert "skillbank.sim.gridworld:GridWorldEnv" in html and "200 steps" in html
    assert f'href="/api/v1/worlds/{GRID}"' in html
    # an alias names the same world
    assert page(ui, "/worlds/grid").count(grid.fingerprint) == html.count(grid.fingerprint)


def test_an_unknown_world_is_a_404_page_with_close_matches(ui: UI) -> None:
    html = page(ui, "/worlds/skillbank/GridWorld-v9", status=404)
    assert "no world &#39;skillbank/GridWorld-v9&#39;" in html
    assert "did you mean &#39;skillbank/GridWorld-v0&#39;" in html


def test_skills_and_compositions_link_to_their_world(ui: UI) -> None:
    for path in ("/", "/skills/phi1", f"/compositions/{ui.data.composition_id}"):
        links = [a["href"] for a in Elements(page(ui, path)).having("a", "world")]
        assert links and set(links) == {f"/worlds/{GRID}"}, path
    assert 'href="/worlds" class="here"' in page(ui, "/worlds").replace("\n", " ")


def test_a_world_s_constants_are_shown_with_their_values(ui: UI) -> None:
    pytest.importorskip("panda_gym")
    panda = get_world("panda/Reach-v3")
    html = page(ui, f"/worlds/{panda.id}")
    for name, value in panda.definition.constants:
        row = html.split(f'data-field="{name}"', 1)[1].split("</tr>", 1)[0]
        assert "<td>constant</td>" in row and f"<code>{json.dumps(list(value))}</code>" in row
    row = html.split('data-field="p_ee"', 1)[1].split("</tr>", 1)[0]
    assert "<td>observation</td>" in row and "<td>[0, 3)</td>" in row


# ---- path pictures from the world's definition -------------------------------------------------


def test_the_plates_worlds_pictures_come_from_their_definitions() -> None:
    from skillbank.ui.pictures import path_layout

    for world_id in ("skillbank/PlatesEE-v0", "skillbank/Plates-v0"):
        layout = path_layout(world_id)
        assert layout is not None and layout.label == "p_ee"
        slots = get_world(world_id).signature.field_slots
        assert layout.path == slots["p_ee"] and layout.hand == slots["p_h"][0]
        assert [(n, css) for n, _, css in layout.targets] == [
            ("p_r", "plate-r"),
            ("p_g", "plate-g"),
            ("p_b", "plate-b"),
        ]
    assert path_layout(GRID) is None  # no path field: the grid draws its greedy actions
    assert path_layout("lab/Unknown-v0") is None


def _episode(states: np.ndarray, seed: int) -> dict[str, Any]:
    return {"seed": seed, "satisfied": True, "states": states.tolist()}


def test_a_world_s_paths_outside_the_arm_s_reach_are_drawn_around_their_points() -> None:
    from skillbank.ui.pictures import PathLayout, robot_paths_svg

    # a path field at 0..3 and a target constant at 3..6, around the origin (a panda's table)
    layout = PathLayout(dim=6, path=(0, 3), targets=(("A", 3, "target"),), hand=None, label="p")
    t = np.linspace(0.0, 1.0, 11)[:, None]
    states = np.hstack([t * [0.2, -0.3, 0.1] - [0.1, 0.0, 0.0], np.tile([0.3, 0.2, 0.1], (11, 1))])
    picture = robot_paths_svg([_episode(states, 5)], layout)
    assert picture is not None
    frame = Elements(picture).having("rect", "frame")[0]
    x0, y0 = float(frame["x"]), float(frame["y"])
    x1, y1 = x0 + float(frame["width"]), y0 + float(frame["height"])
    (points,) = re.findall(r'<polyline class="ee" points="([^"]+)"', picture)
    drawn = [tuple(map(float, p.split(","))) for p in points.split()]
    assert len(drawn) == 11
    assert all(x0 < x < x1 and y0 < y < y1 for x, y in drawn)
    (target,) = Elements(picture).having("circle", "target")
    assert x0 < float(target["cx"]) < x1 and y0 < float(target["cy"]) < y1
    # seen from above: the path goes right (x grows) and down the page (y falls)
    assert drawn[-1][0] > drawn[0][0] and drawn[-1][1] > drawn[0][1]
    assert 'circle class="hand"' not in picture and 'class="sight"' not in picture
    assert svg_block(f"<div>{picture}</div>", "robot-paths") == picture
