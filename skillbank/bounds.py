"""Fixed bounds on untrusted input, each defined once for every parser and every query.

* :data:`MAX_NESTING_DEPTH` bounds how deeply parsed input may nest: the parentheses of a
  composition query, the syntax tree of a TLTL spec, the values of any JSON document read from
  a bundle (manifests, ``metrics.json``, safetensors headers, policy manifests) or sent as a
  request body (checked by the request guard, :mod:`skillbank.api.guard`). What is
  admitted is then handled by recursive code (printers, checkers, pydantic's serialiser, which
  stops at about 255 levels) inside Python's default recursion limit; deeper input is refused
  as invalid (422) instead of ending in a ``RecursionError`` (500).
* :data:`MAX_DB_INT` is the largest value the narrowest integer column holds (PostgreSQL
  ``INTEGER``); a number from a request beyond it is refused before it reaches a query.
"""

from __future__ import annotations

import itertools
import re

from skillbank.errors import ArtifactError, InvalidRequestError, SkillbankError

MAX_NESTING_DEPTH = 200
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
