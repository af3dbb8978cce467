"""The composition methods come from one definition, and one check refuses the others."""

from __future__ import annotations

import pytest

from skillbank.errors import ArtifactError, ConfigError
from skillbank.methods import METHODS, check_method


def test_every_boundary_offers_exactly_the_defined_methods() -> None:
    from skillbank.api.routes.compositions import CompositionCreate
    from skillbank.cli import build_parser

    schema = CompositionCreate.model_json_schema()["properties"]["method"]
    offered = next(s["enum"] for s in schema["anyOf"] if "enum" in s)
    assert tuple(offered) == METHODS == ("max", "average", "soft")
    parser = build_parser()
    compose = next(
        a
        for a in parser._subparsers._group_actions[0].choices["compose"]._actions
        if "--method" in a.option_strings
    )
    assert tuple(compose.choices) == METHODS


@pytest.mark.parametrize("error", [ConfigError, ArtifactError])
def test_an_unknown_method_is_refused_naming_the_known_ones(error: type[Exception]) -> None:
    assert check_method("soft") == "soft"
    with pytest.raises(
        error, match=r"unknown composition method 'min' \(use one of max, average, soft\)"
    ):
        check_method("min", error)
