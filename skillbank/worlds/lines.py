"""Where a dotted key of a TOML world file is written, for error messages."""

from __future__ import annotations

import re
from pathlib import Path


def line_of(text: str, key: str) -> int:
    """The line where dotted ``key`` (``id``, ``fields.p_ee``) is written; for a key of an
    inline table, the line of the table; 0 when it cannot be found."""
    if not key:
        return 0
    parts = key.split(".")
    section, name = (parts[0], parts[-1]) if len(parts) > 1 else ("", parts[0])
    current, section_line = "", 0
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        header = re.match(r"^\[([^\[\]]+)\]", stripped)
        if header:
            current = header.group(1).strip()
            section_line = number if current == section else section_line
            continue
        if current == section and re.match(rf'^"?{re.escape(name)}"?\s*=', stripped):
            return number
        if current == "" and section and re.match(rf"^{re.escape(section)}\s*=", stripped):
            return number  # an inline table: `kwargs = { ... }`
    return section_line


def line_in_file(origin: str, key: str) -> int:
    """:func:`line_of` in the world file ``origin`` (0 when ``origin`` is not a TOML file)."""
    if not key or not origin.endswith(".toml"):
        return 0
    try:
        return line_of(Path(origin).read_text(encoding="utf-8"), key)
    except (OSError, UnicodeDecodeError):
        return 0
