"""Fixed bounds on untrusted input, each defined once for every parser and every query.

* :data:`MAX_NESTING_DEPTH` bounds how deeply parsed input may nest: the parentheses of a
  composition query, the syntax tree of a TLTL spec, the values of any JSON document read from
  a bundle (manifests, ``metrics.json``, safetensors headers, policy manifests) or sent as a
  request body (checked by the request guard, :mod:`skillbank.api.guard`). What is
  admitted is then handled by recursive code (printers, checkers, pydantic's serialiser, which
  stops at about 255 levels) inside Python's default recursion limit; deeper input is refused
  as invalid (422) instead of ending in a ``RecursionError`` (500).
* :data:`MAX_SAFETENSORS_HEADER` bounds the JSON header of a safetensors file, for the
  bundle checks at admission and for the runtime's reader alike, so that whatever is admitted
  the runtime reads.
* :data:`MAX_DB_INT` is the largest value the narrowest integer column holds (PostgreSQL
  ``INTEGER``); a number from a request beyond it is refused before it reaches a query.
* :func:`finite_float` and :func:`check_json_text` admit only the JSON values every store and
  every answer can hold: finite numbers (``1e999`` parses to infinity, which PostgreSQL's
  JSONB refuses and a strict JSON answer cannot write) and text without U+0000 (PostgreSQL
  stores no NUL) or lone surrogates (``"\\ud800"``, which UTF-8 cannot encode).
"""

from __future__ import annotations

import itertools
import math
import re
from typing import NoReturn

from skillbank.errors import ArtifactError, InvalidRequestError, SkillbankError

MAX_NESTING_DEPTH = 200
MAX_SAFETENSORS_HEADER = 16 * 1024 * 1024
MAX_DB_INT = 2**31 - 1

_JSON_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"', re.DOTALL)
_NOT_BRACKET = re.compile(r"[^\[\]{}]+")
_STEP = {"[": 1, "{": 1, "]": -1, "}": -1}


def json_depth(text: str) -> int:
    """How deeply JSON ``text`` nests arrays and objects (``[{"a": [1]}]`` is 3).

    Counted on the brackets outside strings, without parsing, so that it is safe to call on
    input the parser would recurse into without bound.
    """
    brackets = _NOT_BRACKET.sub("", _JSON_STRING.sub("", text))
    return max(itertools.accumulate(map(_STEP.__getitem__, brackets)), default=0)


def check_json_depth(text: str, what: str, error: type[SkillbankError] = ArtifactError) -> None:
    """Refuse (``error``) a JSON document whose values nest deeper than :data:`MAX_NESTING_DEPTH`.

    The document's own object (a manifest, a header, a request body) is not counted, so that a
    document may hold what a query or a spec nested to the bound becomes (an acceptance tree).
    """
    depth = json_depth(text) - 1
    if depth > MAX_NESTING_DEPTH:
        raise error(
            f"{what} nests {depth} levels deep; at most {MAX_NESTING_DEPTH} are accepted",
            depth=depth,
            max_depth=MAX_NESTING_DEPTH,
        )


def db_int(digits: str, what: str) -> int:
    """The decimal ``digits`` as an int an integer column holds; InvalidRequestError otherwise.

    The length is checked before converting, so that no conversion of a huge number is tried.
    """
    significant = digits.lstrip("0")
    if len(significant) > len(str(MAX_DB_INT)) or int(significant or "0") > MAX_DB_INT:
        shown = digits if len(digits) <= 32 else f"{digits[:16]}...({len(digits)} digits)"
        raise InvalidRequestError(
            f"{what} {shown} is out of range (at most {MAX_DB_INT})", max=MAX_DB_INT
        )
    return int(significant or "0")


#: A run of backslashes before ``u0000`` or a surrogate's ``uXXXX``: an escape of that
#: character when the run is odd (an even run is escaped backslashes, then plain text).
_ESCAPE = re.compile(r"(\\+)u(0000|[dD][89a-fA-F][0-9a-fA-F]{2})")


def finite_float(text: str) -> float:
    """A JSON number as a float (``parse_float`` of :func:`json.loads`); ValueError when it is
    out of the range of a double (``1e999`` would be infinity)."""
    value = float(text)
    if not math.isfinite(value):
        shown = text if len(text) <= 32 else f"{text[:16]}...({len(text)} characters)"
        raise ValueError(f"the number {shown} is out of the range of a double")
    return value


def check_json_text(text: str, what: str) -> None:
    """Refuse JSON ``text`` whose strings (values or keys) would hold U+0000 or a lone
    surrogate once parsed; ArtifactError with the line and column of the escape.

    Both can only come from ``\\u`` escapes (raw control characters are not JSON, and decoded
    UTF-8 holds no surrogates), so the escapes are checked on the text, without a walk of the
    parsed value; a surrogate pair (``\\ud83d\\ude00``) is one character and is accepted.
    """
    if "\\u0000" not in text and "\\ud" not in text and "\\uD" not in text:
        return  # the common case, found by substring search alone
    pending: re.Match[str] | None = None  # a high surrogate waiting for its low half
    for match in _ESCAPE.finditer(text):
        if len(match.group(1)) % 2 == 0:
            continue
        code = int(match.group(2), 16)
        at = match.end(1) - 1
        if pending is not None:
            if at == pending.end() and 0xDC00 <= code <= 0xDFFF:
                pending = None
                continue
            _refuse_escape(text, what, pending.end(1) - 1, "a lone surrogate")
        if code == 0:
            _refuse_escape(text, what, at, "U+0000")
        if code >= 0xDC00:
            _refuse_escape(text, what, at, "a lone surrogate")
        pending = match
    if pending is not None:
        _refuse_escape(text, what, pending.end(1) - 1, "a lone surrogate")


def _refuse_escape(text: str, what: str, at: int, holds: str) -> NoReturn:
    line = text.count("\n", 0, at) + 1
    column = at - (text.rfind("\n", 0, at) + 1) + 1
    raise ArtifactError(
        f"{what} holds {holds} ({text[at : at + 6]} at line {line}, column {column}), which "
        "the registry cannot store or serve",
        line=line,
        column=column,
    )
