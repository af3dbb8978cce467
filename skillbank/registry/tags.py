"""Tags: ``key = value`` labels on skills (``skill_tags``) and on versions (``tags``).

A tag is set (created or its value replaced) and removed by key; a skill's and a version's
tags are shown with them and a search (:mod:`skillbank.registry.search`) filters on them.
Keys and values are checked here, so that every caller (API, CLI, UI) refuses the same
things with the same message.
"""

from __future__ import annotations

import re
from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import Session

from skillbank.errors import InvalidRequestError, NotFoundError, close_matches
from skillbank.registry import queries
from skillbank.registry.domain import Skill, SkillVersion
from skillbank.registry.models import SkillTagRow, TagRow
from skillbank.registry.store import Registry

#: A key: a letter, then letters, digits, ``_``, ``.`` or ``-`` (64 at most).
TAG_KEY_PATTERN = r"^[A-Za-z][A-Za-z0-9_.\-]{0,63}$"
#: A value: 1 to 256 of letters, digits and ``_ . : / @ + -`` (no space, no ``=``).
TAG_VALUE_PATTERN = r"^[A-Za-z0-9_.:/@+\-]{1,256}$"
#: How many tags one skill, or one version, may hold.
MAX_TAGS = 64

_KEY = re.compile(TAG_KEY_PATTERN)
_VALUE = re.compile(TAG_VALUE_PATTERN)


def check_key(key: str) -> str:
    """``key`` if it is a valid tag key; :class:`InvalidRequestError` saying why otherwise."""
    if _KEY.fullmatch(key) is None:
        raise InvalidRequestError(
            f"invalid tag key {key[:80]!r}: a letter, then letters, digits, '_', '.' or '-' "
            "(64 characters at most)",
            key=key[:80],
        )
    return key


def check_value(value: str) -> str:
    """``value`` if it is a valid tag value; :class:`InvalidRequestError` otherwise."""
    if _VALUE.fullmatch(value) is None:
        raise InvalidRequestError(
            f"invalid tag value {value[:80]!r}: 1 to 256 letters, digits or '_', '.', ':', "
            "'/', '@', '+', '-' (no spaces, no '=')",
            value=value[:80],
        )
    return value


def parse_tag(text: str) -> tuple[str, str]:
    """``KEY=VALUE`` (as ``tag=`` filters and ``skillbank skill tag`` write it), checked."""
    key, eq, value = text.partition("=")
    if not eq:
        raise InvalidRequestError(f"invalid tag {text[:80]!r}: write it KEY=VALUE", tag=text[:80])
    return check_key(key), check_value(value)


def _too_many(what: str) -> InvalidRequestError:
    return InvalidRequestError(f"{what} already holds {MAX_TAGS} tags, the most it may hold")


def _put(
    s: Session, model: Any, owner: Any, owner_id: int, key: str, value: str, holder: str
) -> None:
    """Create or replace tag ``key`` of the row ``owner == owner_id`` in the tags ``model``."""
    row = s.get(model, (owner_id, key))
    if row is not None:
        row.value = value
        return
    held = s.execute(sa.select(sa.func.count()).where(owner == owner_id)).scalar_one()
    if held >= MAX_TAGS:
        raise _too_many(holder)
    s.add(model(**{owner.key: owner_id, "key": key, "value": value}))


def _drop(s: Session, model: Any, owner: Any, owner_id: int, key: str, holder: str) -> None:
    """Delete tag ``key`` of the row ``owner == owner_id``; :class:`NotFoundError` without."""
    row = s.get(model, (owner_id, key))
    if row is None:
        keys = s.execute(sa.select(model.key).where(owner == owner_id)).scalars()
        raise _no_tag(key, holder, list(keys))
    s.delete(row)


def set_skill_tag(registry: Registry, name: str, key: str, value: str) -> Skill:
    """Set tag ``key`` of skill ``name`` to ``value`` (creating or replacing it)."""
    check_key(key)
    check_value(value)
    with registry.db.session(write=True) as s:
        skill = registry.locate_skill(s, name)
        _put(s, SkillTagRow, SkillTagRow.skill_id, skill.id, key, value, f"skill {name!r}")
    return registry.get_skill(name)


def remove_skill_tag(registry: Registry, name: str, key: str) -> Skill:
    """Remove tag ``key`` of skill ``name``; :class:`NotFoundError` when it has none."""
    check_key(key)
    with registry.db.session(write=True) as s:
        skill = registry.locate_skill(s, name)
        _drop(s, SkillTagRow, SkillTagRow.skill_id, skill.id, key, f"skill {name!r}")
    return registry.get_skill(name)


def set_version_tag(
    registry: Registry, name: str, ref: str | int, key: str, value: str
) -> SkillVersion:
    """Set tag ``key`` of version ``ref`` (number, ``latest`` or alias) of ``name``."""
    check_key(key)
    check_value(value)
    with registry.db.session(write=True) as s:
        _, version = registry.locate_version(s, name, ref)
        holder = f"{name} v{version.version}"
        _put(s, TagRow, TagRow.version_id, version.id, key, value, holder)
        s.flush()
        return queries.version_to_domain(s, version, name)


def remove_version_tag(registry: Registry, name: str, ref: str | int, key: str) -> SkillVersion:
    """Remove tag ``key`` of a version; :class:`NotFoundError` when it has none."""
    check_key(key)
    with registry.db.session(write=True) as s:
        _, version = registry.locate_version(s, name, ref)
        _drop(s, TagRow, TagRow.version_id, version.id, key, f"{name} v{version.version}")
        s.flush()
        return queries.version_to_domain(s, version, name)


def _no_tag(key: str, holder: str, keys: list[str]) -> NotFoundError:
    """The :class:`NotFoundError` of a tag ``holder`` lacks, with close matches among its keys."""
    return NotFoundError(f"{holder} has no tag {key!r}", close=close_matches(key, keys), key=key)
