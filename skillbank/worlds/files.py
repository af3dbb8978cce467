"""World files: TOML (Python's own ``tomllib``), errors with the file, key and line."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from skillbank.errors import WorldDefinitionError
from skillbank.worlds.definition import WorldDefinition
from skillbank.worlds.lines import line_of

_TOML_LINE = re.compile(r"\(at line (\d+), column (\d+)\)")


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
            exc.reason, origin=origin, key=key, line=line_of(text, key)
        ) from None


def world_files(entry: str | Path) -> list[Path]:
    """The world files an entry of ``SKILLBANK_WORLD_PATH`` names: the file itself, or every
    ``*.toml`` of a directory, sorted."""
    p = Path(entry)
    if p.is_dir():
        return sorted(p.glob("*.toml"))
    return [p]
