"""Lineage on the pages: a composition's references, staleness, recompositions and fine-tuned
skills, and a version's origin, each drawn as linked boxes (skill -> composition -> skill)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pytest
from ui_html import Elements, svg_block
from ui_registry import UI

from skillbank.registry.store import Origin
from skillbank.skills.bundle import Lineage, LineageParent, load_bundle, save_bundle

# one worker, in this order: each test adds to the module's registry
pytestmark = pytest.mark.xdist_group("ui-lineage")


def page(ui: UI, path: str, status: int = 200) -> str:
    answer = ui.client.get(path)
    assert answer.status_code == status, answer.text[:2000]
    assert answer.headers["content-type"].startswith("text/html")
    return answer.text


def register_copy(ui: UI, bundle: Path, tmp: Path, label: str, **manifest: Any) -> Any:
    """Register another bundle of the same skill (a new version) with manifest changes."""
    loaded = load_bundle(bundle)
    changed = loaded.manifest.model_copy(update={"version_label": label, **manifest})
    path = tmp / f"{label}.zip"
    save_bundle(dataclasses.replace(loaded, manifest=changed), path)
    return path


def nodes(svg: str) -> dict[str, dict[str, str]]:
    return {n["data-ref"]: n for n in Elements(svg).having("g", "node")}


def links(svg: str, kind: str) -> int:
    return len(Elements(svg).having("g", kind))


def test_an_up_to_date_composition_shows_its_references_and_its_chain(ui: UI) -> None:
    cid = ui.data.composition_id
    html = page(ui, f"/compositions/{cid}")
    assert 'id="fresh"' in html and 'id="stale"' not in html
    assert not Elements(page(ui, "/compositions")).having("span", "stale")
    assert '<code class="reference">phi1</code>' in html
    assert '<code class="written">phi1 &amp; phi2</code>' in html
    svg = svg_block(html, "lineage")
    found = nodes(svg)
    assert set(found) == {"phi1@1", "phi2@1", "phi1@1 & phi2@1"}
    assert "here" in found["phi1@1 & phi2@1"]["class"].split()
    hrefs = {a["href"] for a in Elements(svg).tags_with_href("/")}
    assert hrefs == {"/skills/phi1/versions/1", "/skills/phi2/versions/1", f"/compositions/{cid}"}
    assert links(svg, "component") == 2 and links(svg, "finetuned") == 0
    version = page(ui, "/skills/phi1/versions/1")
    assert 'data-method="unrecorded"' in version and "Not recorded" in version


def test_a_finetuned_newer_version_makes_the_composition_stale_and_both_pages_link(
    ui: UI, demo_bundles: dict[str, Path], tmp_path: Path
) -> None:
    cid = ui.data.composition_id
    registry = ui.client.app.state.registry  # type: ignore[attr-defined]
    recorded = {
        "method": "fine_tune",
        "composition": cid,
        "components": [{"skill": "phi1", "version": 1}, {"skill": "phi2", "version": 1}],
        "config": {"n_updates": 1000},
    }
    path = register_copy(ui, demo_bundles["phi2"], tmp_path, "tuned")
    tuned = registry.register_bundle(path, origin=Origin(finetuned_from=cid, lineage=recorded))
    assert tuned.version == 2

    html = page(ui, f"/compositions/{cid}")
    (moved,) = Elements(html).having("li", "moved")
    assert moved["data-reference"] == "phi2"
    notice = html[html.index('id="stale"') : html.index("</div>", html.index('id="stale"'))]
    assert 'href="/skills/phi2/versions/1"' in notice and 'href="/skills/phi2/versions/2"' in notice
    assert f"/compositions/{cid}/recompose" in notice
    listed = page(ui, "/compositions")
    assert len(Elements(listed).having("span", "stale")) == 1
    assert [a["href"] for a in Elements(html).having("a", "finetuned")] == [
        "/skills/phi2/versions/2"
    ]
    svg = svg_block(html, "lineage")
    assert set(nodes(svg)) == {"phi1@1", "phi2@1", "phi1@1 & phi2@1", "phi2@2"}
    assert links(svg, "finetuned") == 1

    version = page(ui, "/skills/phi2/versions/2")
    assert 'data-method="fine-tuned"' in version
    (origin,) = Elements(version).having("a", "origin")
    assert origin["href"] == f"/compositions/{cid}"
    components = [a["href"] for a in Elements(version).having("a", "component")]
    assert components == ["/skills/phi1/versions/1", "/skills/phi2/versions/1"]
    assert '<table class="facts lineage-config">' in version and "n_updates" in version
    chain = svg_block(version, "lineage")
    found = nodes(chain)
    assert set(found) == {"phi1@1", "phi2@1", "phi1@1 & phi2@1", "phi2@2"}
    assert "here" in found["phi2@2"]["class"].split()
    assert links(chain, "component") == 2 and links(chain, "finetuned") == 1


def test_a_recomposition_links_both_compositions(ui: UI) -> None:
    cid = ui.data.composition_id
    auth = {"Authorization": f"Bearer {ui.data.token}"}
    answer = ui.client.post(f"/api/v1/compositions/{cid}/recompose", headers=auth)
    assert answer.status_code == 202, answer.text
    new = answer.json()["composition"]["id"]
    html = page(ui, f"/compositions/{new}")
    assert 'id="fresh"' in html
    (source,) = Elements(html).having("a", "recomposed-from")
    assert source["href"] == f"/compositions/{cid}"
    svg = svg_block(html, "lineage")
    assert links(svg, "recomposed") == 1
    assert f'href="/compositions/{cid}"' in svg and 'href="/skills/phi2/versions/2"' in svg
    old = page(ui, f"/compositions/{cid}")
    assert [a["href"] for a in Elements(old).having("a", "recomposed-as")] == [
        f"/compositions/{new}"
    ]
    assert links(svg_block(old, "lineage"), "recomposed") == 1


def test_a_version_shows_the_lineage_its_bundle_or_its_training_recorded(
    ui: UI, demo_bundles: dict[str, Path], tmp_path: Path
) -> None:
    registry = ui.client.app.state.registry  # type: ignore[attr-defined]
    lineage = Lineage(
        method="distilled",
        parents=(LineageParent(name="phi2", version=1, role="teacher"),),
        details={"epochs": 3},
    )
    path = register_copy(ui, demo_bundles["phi1"], tmp_path, "distilled", lineage=lineage)
    version = registry.register_bundle(path)
    html = page(ui, f"/skills/phi1/versions/{version.version}")
    assert 'data-method="registered"' in html and "<code>distilled</code>" in html
    (parent,) = Elements(html).having("a", "parent")
    assert parent["href"] == "/skills/phi2/versions/1"
    assert "epochs" in html
    svg = svg_block(html, "lineage")
    assert set(nodes(svg)) == {"phi2@1", f"phi1@{version.version}"}
    assert links(svg, "parent") == 1

    trained = {"method": "train", "request": {"spec": "F b", "budget": 10}, "config": {"seed": 7}}
    path = register_copy(ui, demo_bundles["phi2"], tmp_path, "scratch")
    version = registry.register_bundle(path, origin=Origin(lineage=trained))
    html = page(ui, f"/skills/phi2/versions/{version.version}")
    assert 'data-method="trained"' in html and "Trained from scratch" in html
    assert "seed" in html and "How it was asked for" in html
    assert "<svg" not in html.split('id="lineage"', 1)[1].split("</section>", 1)[0]
