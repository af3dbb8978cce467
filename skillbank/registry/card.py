"""A skill version's model card: a Markdown document of what the registry stored about it.

The card (what a model hub keeps as ``README.md`` beside a model) gathers, for one version:
the description, licence and citation its bundle's manifest carries; its spec and FSPA (a
Mermaid state diagram and the table of states); the world it was trained in (id,
fingerprint, package versions, what registration accepted about it); how it was trained (the
command or training request, the config, the training record and its learning curve); every
validation of the version with its interval; and its lineage. Every figure is read from the
stored records (the version row, its bundle's manifest, its trainings and validations) and
printed as stored, floats to six significant digits: nothing is recomputed, and a part the
records lack is said to be missing, not filled in.

:func:`card_facts` reads the records, :func:`render_card` writes the Markdown
(:mod:`skillbank.registry.card_sections`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import sqlalchemy as sa

from skillbank.errors import ArtifactError, SkillNotFoundError
from skillbank.registry.card_sections import (
    fspa_section,
    header_section,
    lineage_section,
    text_sections,
    training_section,
    validations_section,
    world_section,
)
from skillbank.registry.domain import SkillVersion
from skillbank.registry.training_models import TrainingRow
from skillbank.registry.trainings import TrainingInfo, TrainingStore
from skillbank.registry.validations import ValidationInfo, ValidationStore
from skillbank.skills.bundle.manifest import MANIFEST_FILE, parse_manifest

CARD_FIELDS = ("description", "license", "citation")


@dataclass(frozen=True)
class CardFacts:
    """What a card shows: the version, the card fields of its bundle's manifest, the
    trainings of the registry that made it and its validations (oldest first)."""

    version: SkillVersion
    card: Mapping[str, str] = field(default_factory=dict)
    trainings: tuple[TrainingInfo, ...] = ()
    validations: tuple[ValidationInfo, ...] = ()


def manifest_card(registry: Any, version: SkillVersion) -> dict[str, str]:
    """The ``description``, ``license`` and ``citation`` of the version's stored manifest
    (empty ones left out; a schema-1 manifest has none)."""
    try:
        data = registry.read_artifact(version, MANIFEST_FILE)
    except SkillNotFoundError:
        raise ArtifactError(
            f"{version.name} v{version.version}: the stored bundle has no {MANIFEST_FILE}"
        ) from None
    manifest = parse_manifest(data)
    return {k: str(getattr(manifest, k)) for k in CARD_FIELDS if getattr(manifest, k, "")}


def card_facts(registry: Any, name: str, ref: str | int = "latest") -> CardFacts:
    """The records of version ``ref`` of skill ``name`` that its card shows."""
    version = registry.get_version(name, ref)
    with registry.db.session() as s:
        ids = s.execute(
            sa.select(TrainingRow.id)
            .where(TrainingRow.version_id == version.id)
            .order_by(TrainingRow.created_at, TrainingRow.id)
        ).scalars()
        training_ids = [str(i) for i in ids]
    store = TrainingStore(registry.db)
    return CardFacts(
        version=version,
        card=manifest_card(registry, version),
        trainings=tuple(store.get(i) for i in training_ids),
        validations=ValidationStore(registry.db).of_version(version.id),
    )


def render_card(facts: CardFacts) -> str:
    """The card as Markdown: front matter (``license``, ``tags``), then one section per part."""
    v = facts.version
    front = ["---", "library_name: skillbank"]
    if facts.card.get("license"):
        front.append(f"license: {_yaml_scalar(facts.card['license'])}")
    front += [
        "tags:",
        "  - skillbank",
        "  - reinforcement-learning",
        "  - temporal-logic",
        f"  - {_yaml_scalar(v.world_id)}",
        "---",
        "",
    ]
    parts = [
        header_section(v, facts.card),
        fspa_section(v),
        world_section(v),
        training_section(v, facts.trainings),
        validations_section(facts.validations),
        lineage_section(v),
        *text_sections(facts.card),
    ]
    return "\n".join(front) + "\n\n".join(p.rstrip("\n") for p in parts) + "\n"


def version_card(registry: Any, name: str, ref: str | int = "latest") -> str:
    """The Markdown card of version ``ref`` of skill ``name``."""
    return render_card(card_facts(registry, name, ref))


def _yaml_scalar(text: str) -> str:
    """A YAML double-quoted scalar (safe for any text on one line)."""
    escaped = text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", " ")
    return f'"{escaped}"'
