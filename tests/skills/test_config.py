"""Training configs: defaults from the thesis, JSON round trip, refusal of bad values."""

from __future__ import annotations

import json

import pytest

from skillbank.errors import ConfigError
from skillbank.skills.config import (
    CONFIG_TYPES,
    DDPGConfig,
    DQNConfig,
    SACConfig,
    TabularQConfig,
    config_from_dict,
)


def test_seed_defaults() -> None:
    tab = TabularQConfig()
    assert (tab.discount, tab.learning_rate, tab.horizon) == (0.95, 0.1, 200)
    assert tab.random_automaton_reset
    assert SACConfig().net_arch == (300, 200, 100)
    assert DDPGConfig().net_arch == (300, 200, 100)


@pytest.mark.parametrize("cls", list(CONFIG_TYPES.values()))
def test_round_trip_through_json(cls: type) -> None:
    config = cls(seed=7)
    text = json.dumps(config.to_dict())
    back = config_from_dict(json.loads(text))
    assert back == config
    assert type(back) is cls


def test_unknown_key_suggests_the_right_one() -> None:
    with pytest.raises(ConfigError, match="did you mean 'budget'"):
        SACConfig.from_dict({"budgett": 10})


def test_unknown_algorithm_and_mismatch() -> None:
    with pytest.raises(ConfigError, match="did you mean 'sac'"):
        config_from_dict({"algorithm": "sacc"})
    with pytest.raises(ConfigError, match="not 'dqn'"):
        DQNConfig.from_dict({"algorithm": "sac"})


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"discount": 1.0}, "discount"),
        ({"budget": 0}, "budget"),
        ({"reward_mode": "sparse"}, "reward_mode"),
        ({"net_arch": [300, "200"]}, "net_arch"),
        ({"budget": 1.5}, "budget must be int"),
        ({"curriculum": 1}, "curriculum must be bool"),
        ({"learning_rate": -1.0}, "learning_rate"),
    ],
)
def test_bad_values_are_refused(data: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        SACConfig.from_dict(data)
