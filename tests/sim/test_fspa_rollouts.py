"""The FSPA-augmented env gives the observations, rewards and counterfactual transitions it
gave before its training aids and its reward moved into their own modules, on seeded rollouts
with every aid on (recorded in ``fspa_rollouts.json`` by ``fspa_rollouts.py``)."""

from __future__ import annotations

import json
from typing import Any

import pytest
from fspa_rollouts import CASES, EXPECTED, rollout


def _same(got: Any, want: Any, where: str) -> None:
    if isinstance(want, dict):
        assert set(got) == set(want), where
        for key in want:
            _same(got[key], want[key], f"{where}.{key}")
    elif isinstance(want, list):
        assert len(got) == len(want), where
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            _same(g, w, f"{where}[{i}]")
    elif isinstance(want, float):
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12), where
    else:
        assert type(got) is type(want) and got == want, where


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(name, marks=[pytest.mark.pybullet] if "plates" in name else [])
        for name in CASES
    ],
)
def test_seeded_rollouts_match_the_recorded_ones(name: str) -> None:
    expected = json.loads(EXPECTED.read_text())[name]
    _same(rollout(name), expected, name)
