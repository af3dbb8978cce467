"""The shared bounds on untrusted input: JSON nesting counted without parsing, database ints."""

from __future__ import annotations

import json
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from skillbank.bounds import MAX_DB_INT, MAX_NESTING_DEPTH, check_json_depth, db_int, json_depth
from skillbank.errors import ArtifactError, InvalidRequestError


def _depth(value: Any) -> int:
    if isinstance(value, list):
        return 1 + max((_depth(v) for v in value), default=0)
    if isinstance(value, dict):
        return 1 + max((_depth(v) for v in value.values()), default=0)
    return 0


_JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.text('[]{}"\\,: ab\n'),
    lambda inner: (
        st.lists(inner, max_size=3)
        | st.dictionaries(st.text('[]{}"\\ab', max_size=4), inner, max_size=3)
    ),
    max_leaves=20,
)


@given(_JSON)
def test_json_depth_agrees_with_the_parsed_value(value: Any) -> None:
    assert json_depth(json.dumps(value)) == _depth(value)
    assert json_depth(json.dumps(value, ensure_ascii=False, indent=1)) == _depth(value)


@pytest.mark.parametrize(
    ("text", "depth"),
    [("1", 0), ("[]", 1), ('[{"a": [1]}]', 3), ('["[[[", "\\"]]]"]', 1), ('{"\\\\": [[]]}', 3)],
)
def test_json_depth_ignores_brackets_in_strings(text: str, depth: int) -> None:
    assert json_depth(text) == depth


def test_check_json_depth_counts_below_the_document_and_refuses_beyond_the_bound() -> None:
    def document(levels: int) -> str:
        return '{"a": ' + "[" * levels + "]" * levels + "}"

    check_json_depth(document(MAX_NESTING_DEPTH), "x")
    for levels in (MAX_NESTING_DEPTH + 1, 100_000):
        with pytest.raises(ArtifactError, match=f"x nests {levels} levels deep") as info:
            check_json_depth(document(levels), "x")
        assert info.value.details == {"depth": levels, "max_depth": MAX_NESTING_DEPTH}


def test_db_int_accepts_what_an_integer_column_holds() -> None:
    assert db_int(str(MAX_DB_INT), "v") == MAX_DB_INT
    assert db_int("0007", "v") == 7
    assert db_int("0", "v") == 0


@pytest.mark.parametrize("digits", [str(MAX_DB_INT + 1), "9999999999", "9" * 30, "1" * 10_000])
def test_db_int_refuses_beyond_the_bound(digits: str) -> None:
    with pytest.raises(InvalidRequestError, match="out of range") as info:
        db_int(digits, "version number")
    assert info.value.details == {"max": MAX_DB_INT}
    assert len(info.value.message) < 100


def test_the_admission_check_and_the_runtime_reader_bound_safetensors_headers_alike() -> None:
    """One bound for both readers: what admission lets through, the runtime reads."""
    import struct

    from skillbank.bounds import MAX_SAFETENSORS_HEADER
    from skillbank.errors import ArtifactError
    from skillbank.runtime.tensors import read_safetensors
    from skillbank.skills.bundle.checks import _safetensors_header

    def file_with_header(n: int) -> bytes:
        return struct.pack("<Q", n) + b"{}" + b" " * (n - 2)

    at_bound = file_with_header(MAX_SAFETENSORS_HEADER)
    assert read_safetensors(at_bound) == {}
    assert _safetensors_header("x.safetensors", at_bound, len(at_bound)) == {}
    beyond = file_with_header(MAX_SAFETENSORS_HEADER + 1)
    with pytest.raises(ArtifactError):
        read_safetensors(beyond)
    with pytest.raises(ArtifactError):
        _safetensors_header("x.safetensors", beyond, len(beyond))
