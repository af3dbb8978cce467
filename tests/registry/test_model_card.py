"""A version's model card: every figure it prints comes from the stored records, the card
fields come from the bundle's manifest, and a training supplement adds to the stored record
(never to the bundle, never over what the bundle's record holds)."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from skillbank.errors import ArtifactError
from skillbank.registry.card import card_facts, render_card, version_card
from skillbank.registry.validations import ValidationStore
from skillbank.skills.bundle import SkillBundle, save_bundle
from skillbank.skills.bundle.manifest import Lineage, LineageParent

CITATION = "@phdthesis{li2019,\n  title={Automata-guided skill composition},\n}"
HISTORY = [
    {"steps": 100, "return": 0.25, "success": 0.0, "wall_s": 1.5},
    {"steps": 200, "return": 1.125, "success": 0.5, "wall_s": 3.0},
]


def _register(registry: Any, tmp_path: Path, bundle: SkillBundle, **kwargs: Any) -> Any:
    path = tmp_path / f"{bundle.manifest.name}.zip"
    save_bundle(bundle, path)
    return registry.register_bundle(path, **kwargs)


def _with_card(bundle: SkillBundle) -> SkillBundle:
    manifest = bundle.manifest.model_copy(
        update={
            "description": "Reaches the blue region | and stays.",
            "license": "CC-BY-4.0",
            "citation": CITATION,
            "lineage": Lineage(
                method="fine_tune", parents=(LineageParent(name="reach_a", version=3),)
            ),
        }
    )
    return SkillBundle(manifest, bundle.critic, bundle.actor, bundle.replay, bundle.metrics)


def _validate(registry: Any, version_id: int, report: dict[str, Any]) -> str:
    store = ValidationStore(registry.db)
    created = store.create(options={"episodes": report["episodes"]}, version_id=version_id)
    store.record(created.id, report, report["success_rate"] >= 0.5)
    return created.id


def _report(successes: int, episodes: int, low: float, high: float) -> dict[str, Any]:
    return {
        "episodes": episodes,
        "successes": successes,
        "success_rate": successes / episodes,
        "ci_low": low,
        "ci_high": high,
        "interval": "wilson",
        "threshold": 0.5,
    }


def test_the_card_shows_the_manifest_fields_and_every_validation(
    registry: Any, tmp_path: Path, bundle_factory: Callable[..., SkillBundle]
) -> None:
    version = _register(registry, tmp_path, _with_card(bundle_factory()))
    first = _validate(registry, version.id, _report(17, 20, 0.639577, 0.947623))
    second = _validate(registry, version.id, _report(3, 40, 0.0258, 0.198651))
    card = version_card(registry, version.name, version.version)
    assert card.startswith('---\nlibrary_name: skillbank\nlicense: "CC-BY-4.0"\n')
    assert "Reaches the blue region | and stays." in card
    assert "```bibtex\n" + CITATION + "\n```" in card
    rows = [line for line in card.splitlines() if line.startswith(("| `" + first, "| `" + second))]
    assert len(rows) == 2
    assert "| 20 | 17 | 0.85 | [0.639577, 0.947623] (wilson) | 0.5 | yes |" in rows[0]
    assert "| 40 | 3 | 0.075 | [0.0258, 0.198651] (wilson) | 0.5 | no |" in rows[1]
    assert "Method: `fine_tune`." in card and "| `reach_a` v3 | parent | - |" in card
    assert f"sha256 `{version.bundle_sha256}`, {version.bundle_size} bytes" in card
    assert f"`{version.world_fingerprint}`" in card
    assert "stateDiagram-v2" in card
    for state in version.fspa["states"]:
        assert f"| q{state['id']} |" in card
    for edge in version.fspa["edges"]:
        assert f"q{edge['src']} --> q{edge['dst']} : {edge['guard']}" in card


def test_every_number_of_the_training_section_is_a_stored_one(
    registry: Any, tmp_path: Path, bundle_factory: Callable[..., SkillBundle]
) -> None:
    version = _register(
        registry,
        tmp_path,
        bundle_factory(),
        training_supplement={"history": HISTORY, "command": ["skillbank", "train", "grid"]},
    )
    assert version.training_record["history"] == HISTORY
    card = version_card(registry, version.name, version.version)
    training = card[card.index("## Training") : card.index("## Validations")]
    config = training[training.index("Config:") : training.index("### Learning curve")]
    stored = {_number(v) for v in _numbers_of(dict(version.training_record))}
    stored |= {_number(v) for v in _numbers_of(dict(version.config))}
    stored.add(_number(version.discount))
    printed = re.findall(r"(?<![\w.])-?\d+(?:\.\d+)?(?:e[-+]?\d+)?(?![\w.])", training)
    assert printed, training
    for text in printed:
        assert _number(float(text)) in stored, (text, config)
    assert "```sh\nskillbank train grid\n```" in training
    assert "| 200 | 1.125 | 0.5 | 3 |" in training


def _numbers_of(value: Any) -> list[float]:
    if isinstance(value, bool):
        return []
    if isinstance(value, int | float):
        return [float(value)]
    if isinstance(value, dict):
        return [n for v in value.values() for n in _numbers_of(v)]
    if isinstance(value, list | tuple):
        return [n for v in value for n in _numbers_of(v)]
    return []


def _number(value: float) -> str:
    return f"{value:.6g}"


def test_a_card_says_what_its_records_lack(
    registry: Any, tmp_path: Path, bundle_factory: Callable[..., SkillBundle]
) -> None:
    version = _register(registry, tmp_path, bundle_factory())
    facts = card_facts(registry, version.name, "latest")
    assert facts.card == {} and facts.validations == () and facts.trainings == ()
    card = render_card(facts)
    for missing in (
        "_The bundle's manifest gives no description._",
        "_The bundle's manifest states no licence._",
        "_The bundle's manifest gives no citation._",
        "_This version has not been validated._",
        "_The records hold no lineage._",
    ):
        assert missing in card
    assert "license:" not in card.split("---")[1]


@pytest.mark.parametrize(
    ("supplement", "needle"),
    [
        ({"history": HISTORY, "curve": []}, "not \\['curve'\\]"),
        ({"history": [{"steps": -1}]}, "steps must be an integer >= 0"),
        ({"history": [{"steps": 5, "success": 1.5}]}, "success must lie in"),
        ({"history": [{"steps": 5, "return": float("nan")}]}, "finite number"),
        ({"history": [{"steps": 5}, {"steps": 4}]}, "must not decrease"),
        ({"history": [{"steps": 5, "loss": 1.0}]}, "an object with 'steps'"),
        ({"command": {"argv": []}}, "a training command must be text"),
    ],
)
def test_bad_supplements_are_refused_and_nothing_is_stored(
    registry: Any,
    tmp_path: Path,
    bundle_factory: Callable[..., SkillBundle],
    supplement: dict[str, Any],
    needle: str,
) -> None:
    with pytest.raises(ArtifactError, match=needle):
        _register(registry, tmp_path, bundle_factory(), training_supplement=supplement)
    assert registry.find_skill("reach_b") is None


def test_a_supplement_never_replaces_the_bundles_record(
    registry: Any, tmp_path: Path, bundle_factory: Callable[..., SkillBundle]
) -> None:
    bundle = bundle_factory()
    record = {**bundle.manifest.training_record, "history": HISTORY}
    manifest = bundle.manifest.model_copy(update={"training_record": record})
    own = SkillBundle(manifest, bundle.critic, bundle.actor, bundle.replay, bundle.metrics)
    with pytest.raises(ArtifactError, match="already holds \\['history'\\]"):
        _register(registry, tmp_path, own, training_supplement={"history": HISTORY[:1]})


def test_a_version_the_registry_trained_shows_how_it_was_asked_for(
    registry: Any, tmp_path: Path, bundle_factory: Callable[..., SkillBundle]
) -> None:
    import sqlalchemy as sa

    from skillbank.registry.training_models import TrainingRow
    from skillbank.registry.trainings import TrainingStore

    version = _register(registry, tmp_path, bundle_factory())
    request = {"name": "reach_b", "world": "grid", "spec": "F b", "budget": 1234}
    training = TrainingStore(registry.db).create(
        name="reach_b",
        world_id=version.world_id,
        spec_text="F b",
        algorithm="tabular_q",
        config={"algorithm": "tabular_q"},
        budget=1234,
        seeds=[7],
        request=request,
    )
    with registry.db.session(write=True) as s:  # as succeed_in marks it, without a worker
        s.execute(
            sa.update(TrainingRow)
            .where(TrainingRow.id == training.id)
            .values(status="succeeded", version_id=version.id)
        )
    card = version_card(registry, "reach_b", 1)
    assert f"training `{training.id}`, succeeded, seeds 7" in card
    assert '"budget": 1234' in card
