"""The sections of a model card (:mod:`skillbank.registry.card`), each Markdown text.

Numbers are printed as stored: integers whole, floats to six significant digits
(:func:`num`); a value the records lack is printed as ``-``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

from skillbank.registry.domain import SkillVersion
from skillbank.registry.trainings import TrainingInfo
from skillbank.registry.validations import ValidationInfo

#: The curve points a card lists (a longer curve is listed at evenly spaced points; the
#: stored record keeps all of them).
MAX_CURVE_ROWS = 40


def num(value: Any) -> str:
    """A stored number as the card prints it (``-`` for none)."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.6g}" if math.isfinite(value) else str(value)
    return cell(str(value))


def cell(text: str) -> str:
    """Text safe inside a Markdown table cell (pipes escaped, one line)."""
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def code(text: str, language: str = "") -> str:
    """A fenced code block, its fence longer than any backtick run inside."""
    longest = max((len(run) for run in text.split("\n") if set(run) == {"`"}), default=0)
    fence = "`" * max(3, longest + 1)
    return f"{fence}{language}\n{text.rstrip()}\n{fence}"


def _json(value: Any) -> str:
    return json.dumps(value, indent=2, sort_keys=True, default=str)


def header_section(v: SkillVersion, card: Mapping[str, str]) -> str:
    """Title, description and the version's identity."""
    label = f" ({v.version_label})" if v.version_label else ""
    description = card.get("description") or "_The bundle's manifest gives no description._"
    rows = [
        ["skill", f"`{v.name}` version {v.version}{cell(label)}"],
        ["aliases", ", ".join(f"`{a}`" for a in v.aliases) or "-"],
        ["registered", f"{v.created_at.isoformat()} by {cell(v.created_by or 'anonymous')}"],
        ["archived", num(v.archived)],
        ["bundle", f"sha256 `{v.bundle_sha256}`, {v.bundle_size} bytes"],
        ["algorithm", f"`{cell(v.algorithm)}`"],
        ["critic", f"`{cell(str(v.critic.get('kind', '-')))}`"],
        ["actor", f"`{cell(str(v.actor.get('kind')))}`" if v.actor else "-"],
    ]
    return f"# {v.name} v{v.version}\n\n{description}\n\n" + table(["", ""], rows)


def _mermaid_text(text: str) -> str:
    """A guard as a Mermaid transition label (its ``:``, ``;`` and ``#`` as entities)."""
    return text.replace("#", "#35;").replace(";", "#59;").replace(":", "#58;")


def fspa_section(v: SkillVersion) -> str:
    """The spec and its FSPA: a Mermaid state diagram and the table of states."""
    doc = v.fspa
    states = [s for s in doc.get("states", ()) if isinstance(s, Mapping)]
    lines = ["stateDiagram-v2"]
    for s in states:
        q = int(s["id"])
        marks = [m for m in ("final", "trap") if s.get(m)]
        lines.append(f"    q{q} : q{q}" + (f" ({', '.join(marks)})" if marks else ""))
        if s.get("initial") or q == doc.get("initial"):
            lines.append(f"    [*] --> q{q}")
        if s.get("final"):
            lines.append(f"    q{q} --> [*]")
    for e in doc.get("edges", ()):
        guard = _mermaid_text(str(e.get("guard", "")))
        lines.append(f"    q{int(e['src'])} --> q{int(e['dst'])} : {guard}")
    rows = [
        [
            f"q{int(s['id'])}",
            num(bool(s.get("initial")) or s.get("id") == doc.get("initial")),
            num(bool(s.get("accepting"))),
            num(bool(s.get("final"))),
            num(bool(s.get("trap"))),
            cell(str(s.get("progress") or "-")),
        ]
        for s in states
    ]
    head = ["state", "initial", "accepting", "final", "trap", "progress D(q)"]
    return "\n\n".join(
        [
            "## Specification",
            code(v.spec, "text"),
            f"Canonical form: `{cell(v.canonical_spec)}`; predicates: "
            + (", ".join(f"`{p}`" for p in v.predicates) or "-")
            + f"; language fingerprint `{v.fingerprint or '-'}`.",
            f"### FSPA ({len(states)} states, {len(doc.get('edges', ()))} edges)",
            code("\n".join(lines), "mermaid"),
            table(head, rows),
        ]
    )


def world_section(v: SkillVersion) -> str:
    """The world: id, fingerprint, package versions and what registration accepted."""
    packages = ", ".join(f"`{k}=={val}`" for k, val in sorted(v.world_package_versions.items()))
    rows = [
        ["world", f"`{cell(v.world_id)}`"],
        ["world fingerprint", f"`{v.world_fingerprint}`" if v.world_fingerprint else "-"],
        ["package versions", packages or "-"],
        ["observation space", f"`{cell(json.dumps(dict(v.observation_space), sort_keys=True))}`"],
        ["action space", f"`{cell(json.dumps(dict(v.action_space), sort_keys=True))}`"],
    ]
    out = "## World\n\n" + table(["", ""], rows)
    for w in v.world_warnings:
        out += f"\n\n> registration warning `{cell(str(w.get('code', '')))}`: "
        out += cell(str(w.get("message", "")))
    return out


def _command(v: SkillVersion) -> list[str]:
    """Where the records say how the skill was trained: the lineage's and the training
    record's command."""
    found = []
    details = (v.lineage or {}).get("details") or {}
    for source in (details.get("command"), v.training_record.get("command")):
        if isinstance(source, list) and source:
            found.append(" ".join(str(part) for part in source))
        elif isinstance(source, str) and source:
            found.append(source)
    return found


_RECORD_LABELS = {
    "budget": "budget",
    "steps_run": "steps run",
    "wall_time_s": "wall time (s)",
    "eval_episodes": "evaluation episodes",
    "eval_success_rate": "evaluation success rate",
    "eval_mean_return": "evaluation mean return",
}


def training_section(v: SkillVersion, trainings: Sequence[TrainingInfo]) -> str:
    """How the skill was trained: command or request, config, record and curve."""
    r = v.training_record
    parts = ["## Training"]
    commands = _command(v)
    if commands:
        parts.append("Command:\n\n" + "\n\n".join(code(c, "sh") for c in commands))
    for t in trainings:
        parts.append(
            f"Trained by the registry (training `{t.id}`, {t.status}, seeds "
            f"{', '.join(map(str, t.seeds))}), requested as:\n\n" + code(_json(t.request), "json")
        )
    if not commands and not trainings:
        parts.append("_The records hold no training command._")
    rows = [
        ["algorithm", f"`{cell(str(r.get('algorithm', v.algorithm)))}`"],
        ["discount", num(v.discount)],
        ["reward", f"`{cell(v.reward_mode)}`"],
    ]
    for key, label in _RECORD_LABELS.items():
        if key in r:
            rows.append([label, num(r[key])])
    for key, value in sorted(dict(r.get("metrics") or {}).items()):
        rows.append([f"metric `{cell(str(key))}`", num(value)])
    parts.append(table(["", ""], rows))
    parts.append("Config:\n\n" + code(_json(dict(v.config)), "json"))
    parts.append(curve_section(r))
    return "\n\n".join(parts)


def _evenly(points: Sequence[Any], limit: int = MAX_CURVE_ROWS) -> list[Any]:
    if len(points) <= limit:
        return list(points)
    picks = sorted({round(i * (len(points) - 1) / (limit - 1)) for i in range(limit)})
    return [points[i] for i in picks]


def curve_section(record: Mapping[str, Any]) -> str:
    """The learning curve: the record's ``return_curve`` and its evaluation ``history``."""
    parts = ["### Learning curve"]
    curve = [p for p in record.get("return_curve") or () if isinstance(p, list | tuple)]
    history = [h for h in record.get("history") or () if isinstance(h, Mapping)]
    if curve:
        rows = [[num(p[0]), num(p[1])] for p in _evenly(curve)]
        parts.append("Mean episode return while training:\n\n" + table(["steps", "return"], rows))
        parts.append(_chart("mean return", [(p[0], p[1]) for p in _evenly(curve)]))
    if history:
        head = ["steps", "evaluation return", "evaluation success", "wall time (s)"]
        rows = [
            [num(h.get("steps")), num(h.get("return")), num(h.get("success")), num(h.get("wall_s"))]
            for h in _evenly(history)
        ]
        parts.append("Evaluations during training:\n\n" + table(head, rows))
        points = [(h.get("steps"), h.get("success")) for h in _evenly(history)]
        parts.append(_chart("evaluation success", points))
    if len(parts) == 1:
        parts.append("_The training record holds no curve._")
    return "\n\n".join(parts)


def _chart(name: str, points: Sequence[tuple[Any, Any]]) -> str:
    """A Mermaid line chart of stored points (those with both numbers)."""
    kept = [
        (x, y)
        for x, y in points
        if all(isinstance(n, int | float) and not isinstance(n, bool) for n in (x, y))
    ]
    if len(kept) < 2:
        return ""
    xs = ", ".join(num(x) for x, _ in kept)
    ys = ", ".join(num(y) for _, y in kept)
    body = f'xychart-beta\n    title "{name}"\n    x-axis "steps" [{xs}]\n    line [{ys}]'
    return code(body, "mermaid")


def validations_section(validations: Sequence[ValidationInfo]) -> str:
    """Every validation of the version, oldest first, with its interval."""
    if not validations:
        return "## Validations\n\n_This version has not been validated._"
    rows = []
    for val in validations:
        rep = val.report or {}
        interval = "-"
        if rep.get("ci_low") is not None and rep.get("ci_high") is not None:
            method = f" ({cell(str(rep['interval']))})" if rep.get("interval") else ""
            interval = f"[{num(rep['ci_low'])}, {num(rep['ci_high'])}]{method}"
        rows.append(
            [
                f"`{val.id}`",
                val.created_at.date().isoformat(),
                cell(val.status),
                num(rep.get("episodes")),
                num(rep.get("successes")),
                num(rep.get("success_rate")),
                interval,
                num(rep.get("threshold")),
                num(val.passed),
            ]
        )
    head = ["id", "date", "status", "episodes", "successes", "success rate", "interval"]
    return "## Validations\n\n" + table([*head, "threshold", "passed"], rows)


def lineage_section(v: SkillVersion) -> str:
    """Where the version came from: its lineage's method, parents and details."""
    parts = ["## Lineage"]
    lineage = v.lineage or {}
    if v.finetuned_from:
        parts.append(f"Fine-tuned from composition `{v.finetuned_from}`.")
    if not lineage:
        parts.append("_The records hold no lineage._" if not v.finetuned_from else "")
        return "\n\n".join(p for p in parts if p)
    parts.append(f"Method: `{cell(str(lineage.get('method', '-')))}`.")
    parents = [p for p in lineage.get("parents") or () if isinstance(p, Mapping)]
    if parents:
        rows = [
            [
                f"`{cell(str(p.get('name')))}` v{num(p.get('version'))}",
                cell(str(p.get("role", ""))),
                f"`{p['bundle_sha256']}`" if p.get("bundle_sha256") else "-",
            ]
            for p in parents
        ]
        parts.append(table(["parent", "role", "bundle sha256"], rows))
    details = {k: val for k, val in dict(lineage.get("details") or {}).items() if k != "command"}
    if details:
        parts.append("Details:\n\n" + code(_json(details), "json"))
    return "\n\n".join(parts)


def text_sections(card: Mapping[str, str]) -> list[str]:
    """Licence and citation, as the bundle's manifest gives them."""
    licence = card.get("license")
    out = [
        "## Licence\n\n"
        + (f"`{cell(licence)}`" if licence else "_The bundle's manifest states no licence._")
    ]
    citation = card.get("citation")
    if citation:
        language = "bibtex" if citation.lstrip().startswith("@") else "text"
        out.append("## Citation\n\n" + code(citation, language))
    else:
        out.append("## Citation\n\n_The bundle's manifest gives no citation._")
    return out
