"""Path and query parameters shared by the routes."""

from __future__ import annotations

from typing import Annotated

from fastapi import Path

from skillbank.api.schemas import ALIAS_PATTERN, SKILL_NAME_PATTERN, VERSION_REF_PATTERN

NamePath = Annotated[
    str, Path(pattern=SKILL_NAME_PATTERN, description="Skill name", examples=["reach_b"])
]
VersionPath = Annotated[
    str,
    Path(
        pattern=VERSION_REF_PATTERN,
        description="Version number, `latest` or an alias",
        examples=["latest", "1", "production"],
    ),
]
AliasPath = Annotated[
    str, Path(pattern=ALIAS_PATTERN, description="Alias name", examples=["production"])
]
#: Checked by the registry (:func:`skillbank.registry.tags.check_key`), whose 422 says what a
#: key may hold.
TagKeyPath = Annotated[
    str,
    Path(
        min_length=1,
        max_length=200,
        description="Tag key: a letter, then letters, digits, `_`, `.` or `-` (64 at most)",
        examples=["team", "robot.arm"],
    ),
]
