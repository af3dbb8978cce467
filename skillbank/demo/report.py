"""The demo's results table (text for the terminal, Markdown for the README) and JSON."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

COLUMNS = (
    "task",
    "kind",
    "success",
    "95% CI",
    "exact",
    "optimum",
    "gap",
    "exact <=20",
    "optimum <=20",
    "value gap",
)


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def row(task: str, kind: str, report: dict[str, Any], exact: dict[str, Any] | None) -> list[str]:
    """One table row from a validation report and an exact optimality report (or None)."""
    ci = f"[{report['ci_low']:.3f}, {report['ci_high']:.3f}]"
    return [
        task,
        kind,
        f"{report['successes']}/{report['episodes']} = {report['success_rate']:.3f}",
        ci,
        _fmt(report.get("exact_success"), 4),
        _fmt(exact["optimal_success"], 4) if exact else "-",
        _fmt(exact["success_gap"], 4) if exact else "-",
        _fmt(exact.get("success_short"), 4) if exact else "-",
        _fmt(exact.get("optimal_success_short"), 4) if exact else "-",
        _fmt(exact["value_gap"], 4) if exact else "-",
    ]


def text_table(rows: list[list[str]]) -> str:
    """The rows as a plain-text table under :data:`COLUMNS`, columns padded to width."""
    widths = [max(len(c), *(len(r[i]) for r in rows)) for i, c in enumerate(COLUMNS)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(COLUMNS, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(lines)


def markdown_table(rows: list[list[str]]) -> str:
    """The rows as a Markdown table under :data:`COLUMNS` (``|`` in cells escaped)."""
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in r) + " |" for r in rows]
    return "\n".join(lines)


def write_results(out: Path, rows: list[list[str]], details: dict[str, Any]) -> None:
    """Write ``results.md`` (the table) and ``results.json`` (the details) into ``out``."""
    (out / "results.md").write_text(markdown_table(rows) + "\n", encoding="utf-8")
    (out / "results.json").write_text(
        json.dumps(details, indent=2, sort_keys=True, default=str), encoding="utf-8"
    )
