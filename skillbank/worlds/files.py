"""World files: TOML (Python's own ``tomllib``), errors with the file, key and line."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from skillbank.errors import WorldDefinitionError
from skillbank.worlds.definition import WorldDefinition

_TOML_LINE = re.compile(r"\(at line (\d+), column (\d+)\)")


def _line_of(text: str, key: str) -> int:
    """The line where dotted ``key`` is written (0 when it cannot be found)."""
    if not key:
        return 0
    parts = key.split(".")
    section, name = (parts[0], parts[-1]) if len(parts) > 1 else ("", parts[0])
    current = ""
    section_line = 0
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        header = re.match(r"^\[([^\[\]]+)\]", stripped)
        if header:
            current = header.group(1).strip()
            if current == section:
                section_line = number
            continue
        if current == section and re.match(rf'^"?{re.escape(name)}"?\s*=', stripped):
            return number
        if not section and current == "" and re.match(rf"^{re.escape(name)}\s*=", stripped):
            return number
        # inline tables: `kwargs = { name = ... }` on the section's key line
        if section and current == "" and re.match(rf"^{re.escape(section)}\s*=", stripped):
            return number
    return section_line


def load_world_file(path: str | Path) -> WorldDefinition:
    """Read a world definition from a TOML file.

    :raises WorldDefinitionError: the file is unreadable, not TOML, or a key in it is wrong
        (the message names the file, the key and, where it can be found, the line).
    """
    p = Path(path)
    origin = str(p)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise WorldDefinitionError(f"cannot read the world file: {exc}", origin=origin) from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        match = _TOML_LINE.search(str(exc))
        line = int(match.group(1)) if match else 0
        raise WorldDefinitionError(f"not valid TOML: {exc}", origin=origin, line=line) from None
    try:
        return WorldDefinition.from_mapping(doc, origin=origin)
    except WorldDefinitionError as exc:
        key = str(exc.details.get("key", ""))
        raise WorldDefinitionError(
            exc.reason, origin=origin, key=key, line=_line_of(text, key)
        ) from None


def world_files(entry: str | Path) -> list[Path]:
    """The world files an entry of ``SKILLBANK_WORLD_PATH`` names: the file itself, or every
    ``*.toml`` of a directory, sorted."""
    p = Path(entry)
    if p.is_dir():
        return sorted(p.glob("*.toml"))
    return [p]
