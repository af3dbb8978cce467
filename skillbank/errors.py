"""The one error tree of skillbank.

Every error a user can cause derives from :class:`SkillbankError`. ``api/errors.py`` maps these
classes to HTTP statuses in one table; nothing below ``api/`` knows about HTTP.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from typing import Any


def close_matches(name: str, candidates: Iterable[str], n: int = 3) -> list[str]:
    """Names among ``candidates`` that look like ``name`` (for "did you mean" messages)."""
    return difflib.get_close_matches(name, list(candidates), n=n, cutoff=0.5)


def validation_problems(exc: Any) -> str:
    """``field: message; ...`` of a pydantic ``ValidationError`` (with short inputs)."""
    parts: list[str] = []
    for err in exc.errors(include_url=False):
        loc = ".".join(str(p) for p in err.get("loc", ()))
        text = str(err.get("msg", "invalid"))
        value = err.get("input")
        if isinstance(value, str | int | float) and not isinstance(value, bool):
            shown = repr(value)
            if len(shown) <= 60 and err.get("type") != "missing":
                text += f", got {shown}"
        parts.append(f"{loc}: {text}" if loc else text)
    return "; ".join(parts or ["invalid"])


def format_validation_error(exc: Any, what: str | None = None) -> str:
    """One line of a pydantic ``ValidationError``: ``invalid WHAT: field: message; ...``.

    Only each error's location and message (and a short input) are kept, never pydantic's own
    multi-line text with its links; ``what`` defaults to the model's title.
    """
    title = what or getattr(exc, "title", None) or "value"
    return f"invalid {title}: {validation_problems(exc)}"


class SkillbankError(Exception):
    """Base class of every error skillbank raises on purpose."""

    code: str = "skillbank_error"

    def __init__(self, message: str, **details: Any) -> None:
        super().__init__(message)
        self.message = message
        self.details: dict[str, Any] = details

    def __str__(self) -> str:
        return self.message


class SpecError(SkillbankError):
    """A TLTL specification or predicate expression is invalid."""

    code = "spec_error"


class SpecSyntaxError(SpecError):
    """Text that does not parse. ``line`` and ``column`` are 1-based."""

    code = "spec_syntax_error"

    def __init__(self, message: str, text: str, line: int, column: int) -> None:
        lines = text.splitlines() or [""]
        source_line = lines[line - 1] if 0 < line <= len(lines) else ""
        snippet = f"{source_line}\n{' ' * (column - 1)}^"
        super().__init__(
            f"{message} at line {line}, column {column}:\n{snippet}",
            line=line,
            column=column,
            reason=message,
        )
        self.line = line
        self.column = column
        self.snippet = snippet
        self.reason = message


class UnknownPredicateError(SpecError):
    """A name that the state signature does not define."""

    code = "unknown_predicate"

    def __init__(self, name: str, known: Iterable[str], kind: str = "predicate") -> None:
        known_list = sorted(known)
        matches = close_matches(name, known_list)
        hint = f"; did you mean {', '.join(repr(m) for m in matches)}?" if matches else ""
        super().__init__(
            f"unknown {kind} {name!r}{hint} (known: {', '.join(known_list) or 'none'})",
            name=name,
            close_matches=matches,
            known=known_list,
        )
        self.name = name
        self.close_matches = matches


class SignatureError(SpecError):
    """A state signature is malformed, or does not fit the data given to it."""

    code = "signature_error"


class ShapeError(SpecError):
    """An array given to the semantics has the wrong shape."""

    code = "shape_error"


class AutomatonError(SkillbankError):
    """An FSPA document or product request is malformed or inconsistent."""

    code = "automaton_error"


class WorldError(SkillbankError):
    """An unknown world, or a spec that does not fit a world."""

    code = "world_error"


class WorldDefinitionError(WorldError):
    """A world definition (a TOML file, an entry point, a Python mapping) that is wrong.

    ``origin`` is where it came from (a file's path), ``key`` the dotted key at fault and
    ``line`` its line in the file where one is known.
    """

    code = "world_definition_error"

    def __init__(self, message: str, *, origin: str = "", key: str = "", line: int = 0) -> None:
        where = origin + (f", line {line}" if line else "") if origin else ""
        prefix = f"{where}: " if where else ""
        keyed = f"{key}: " if key and not message.startswith(("unknown key", key)) else ""
        super().__init__(f"{prefix}{keyed}{message}", origin=origin, key=key, line=line)
        self.reason = message


class ConfigError(SkillbankError):
    """A training or composition configuration is invalid."""

    code = "config_error"


class ArtifactError(SkillbankError):
    """A bundle, blob or artifact is missing, corrupt or not what its manifest says."""

    code = "artifact_error"


class NotFoundError(SkillbankError):
    """Something looked up by name or id does not exist."""

    code = "not_found"

    def __init__(self, message: str, *, close: Iterable[str] = (), **details: Any) -> None:
        matches = list(close)
        hint = f"; did you mean {', '.join(repr(m) for m in matches)}?" if matches else ""
        super().__init__(message + hint, close_matches=matches, **details)
        self.close_matches = matches


class SkillNotFoundError(NotFoundError):
    """No skill (or version, or alias) of that name."""

    code = "skill_not_found"


class ConflictError(SkillbankError):
    """The request conflicts with the registry's state (e.g. a version still in use)."""

    code = "conflict"


class IncompatibleSkillsError(SkillbankError):
    """Skills that cannot be composed, naming the offending ones."""

    code = "incompatible_skills"


class SpecNotCoveredError(IncompatibleSkillsError):
    """No combination of stored skills has a specification's language; ``details["uncovered"]``
    names each sub-formula without a skill, with the closest stored specs."""

    code = "spec_not_covered"


class QuerySyntaxError(SkillbankError):
    """A composition query (``a & (b | c@2)``) that does not parse."""

    code = "query_syntax_error"

    def __init__(self, message: str, text: str, column: int) -> None:
        snippet = f"{text}\n{' ' * (column - 1)}^"
        super().__init__(f"{message} at column {column}:\n{snippet}", column=column)
        self.column = column


class AuthError(SkillbankError):
    """Missing or invalid credentials."""

    code = "unauthorized"


class PermissionDeniedError(SkillbankError):
    """Valid credentials without the scope the action needs."""

    code = "forbidden"


class CSRFError(PermissionDeniedError):
    """A write authenticated by the browser's session cookie without its page's CSRF token
    (missing or wrong), or a sign-in or sign-out posted from another site."""

    code = "csrf_failed"


class LimitExceededError(SkillbankError):
    """An upload or request beyond a configured limit."""

    code = "limit_exceeded"


class RequestHeadTooLargeError(LimitExceededError):
    """A request line and headers longer than the configured limit."""

    code = "request_header_fields_too_large"


class WorkLimitError(SkillbankError):
    """Work beyond a configured bound: too many automaton states, or past a deadline."""

    code = "work_limit_exceeded"


class JobError(SkillbankError):
    """A job failed or cannot be run."""

    code = "job_error"


class DatabaseError(SkillbankError):
    """The registry database is unreachable or its schema is not the one this code needs."""

    code = "database_error"


class InvalidRequestError(SkillbankError):
    """A request that is malformed as such (bad parameters, bad multipart body)."""

    code = "validation_error"
