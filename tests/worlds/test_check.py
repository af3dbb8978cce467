"""``skillbank world check``: check_env on the FSPA-wrapped env, predicate frequencies under
random actions, and every world-file error named with its file, key and line (exit 1)."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

from skillbank.cli import main
from skillbank.errors import SpecError, WorldDefinitionError
from skillbank.sim import FSPAEnv
from skillbank.worlds import World, load_world_file
from skillbank.worlds.check import check_world_file

# the point of world_envs.DictEnv moves in [-1, 1]^2 from a start in [-0.5, 0.5]^2
GOOD = """\
id = "check/Point-v0"
entry_point = "world_envs:DictEnv"
episode_steps = 20

[observation]
keys = ["pos", "goal"]

[fields]
pos = [0, 2]
goal = [2, 4]

[constants]
A = [0.3, -0.3]
R = 0.25

[predicates]
near_a = "norm(pos - A) < R"
inside = "norm(pos) < 10"
far = "pos[0] > 5"
up = { expr = "pos[1] > goal[1] - 0.5", actionable = false }
"""

# an env of this file's own, for what world_envs has not: importable as check_envs:NAME
ENVS = '''
import gymnasium as gym
import numpy as np


class WideActions(gym.Env):
    """A point on a line moved by actions in [-2, 2] (check_env recommends [-1, 1])."""

    def __init__(self, fixed=False):
        low = np.array([-1.0, 0.5 if fixed else 0.0], np.float32)
        high = np.array([1.0, 0.5 if fixed else 1.0], np.float32)
        self.observation_space = gym.spaces.Box(low, high)
        self.action_space = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)
        self._x = 0.0
        self._fixed = fixed

    def _obs(self):
        return np.array([self._x, 0.5 if self._fixed else 0.0], np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._x = float(self.np_random.uniform(-0.5, 0.5))
        return self._obs(), {}

    def step(self, action):
        self._x = float(np.clip(self._x + 0.1 * float(action[0]), -1, 1))
        return self._obs(), 0.0, False, False, {}


class Forgetful(WideActions):
    """Ignores the seed of reset: check_env's determinism check fails."""

    def reset(self, *, seed=None, options=None):
        super().reset(seed=None)
        self._x = float(np.random.default_rng().uniform(-0.5, 0.5))
        return self._obs(), {}


class FailsToStep(WideActions):
    """Raises on its fifth step."""

    def step(self, action):
        self._n = getattr(self, "_n", 0) + 1
        if self._n >= 5:
            raise RuntimeError("the simulator lost its state")
        return super().step(action)
'''

LINE = """\
id = "check/Line-v0"
entry_point = "check_envs:{env}"
episode_steps = 10
{extra}
[fields]
x = 0
[predicates]
right = "x > 0.2"
"""


@pytest.fixture
def check_envs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``check_envs`` importable from a folder of this test's own."""
    folder = tmp_path / "modules"
    folder.mkdir()
    (folder / "check_envs.py").write_text(ENVS)
    monkeypatch.syspath_prepend(str(folder))
    monkeypatch.delitem(__import__("sys").modules, "check_envs", raising=False)


def _write(tmp_path: Path, text: str, name: str = "world.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def _line(text: str, start: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if line.startswith(start))


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    status = main(["world", "check", *argv])
    out, err = capsys.readouterr()
    return status, out, err


def _replayed_states(path: Path, steps: int, seed: int) -> np.ndarray:
    """The states the check's random steps visit, replayed here by the same seeds."""
    env = World(load_world_file(path)).make()
    env.action_space.seed(seed)
    states = [env.reset(seed=seed)[0]]
    for step in range(1, steps + 1):
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        states.append(obs)
        if (terminated or truncated) and step < steps:
            states.append(env.reset()[0])
    env.close()
    return np.asarray(states, dtype=np.float64)


def test_a_good_file_is_checked_and_reports_how_often_each_predicate_held(
    tmp_path: Path,
) -> None:
    path = _write(tmp_path, GOOD)
    report = check_world_file(path, wrap=FSPAEnv, steps=300, seed=3)
    assert report.world_id == "check/Point-v0" and report.passed
    # one check_env per actionable predicate, each on the FSPA-wrapped env
    assert [c.spec for c in report.checks] == ["F far", "F inside", "F near_a"]
    assert all(c.passed for c in report.checks)
    states = _replayed_states(path, 300, 3)
    assert report.steps == 300 and report.episodes == 300 // 20
    freq = {f.name: f for f in report.frequencies}
    assert {f.states for f in report.frequencies} == {len(states)}
    assert freq["inside"].held == len(states) and freq["far"].held == 0
    near = np.linalg.norm(states[:, 0:2] - np.array([0.3, -0.3]), axis=1) < 0.25
    assert 0 < freq["near_a"].held == int(near.sum()) < len(states)
    assert freq["near_a"].rate == pytest.approx(near.mean())
    assert freq["up"].actionable is False and freq["near_a"].definition.startswith("norm(")
    # the predicate that never held is flagged, with how close it came (pos[0] - 5 < 0)
    assert report.never_held == ("far",)
    assert -5.0 < freq["far"].max_robustness < -3.9


def test_the_cli_prints_the_checks_and_flags_a_predicate_that_never_held(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, GOOD)
    status, out, err = _cli(capsys, str(path), "--steps", "200")
    assert status == 0, err
    assert "the world wrapped with the FSPA of 'F near_a': passed" in out
    far = next(line for line in out.splitlines() if line.startswith("far "))
    assert "0/" in far and "NEVER HELD" in far
    inside = next(line for line in out.splitlines() if line.startswith("inside "))
    assert "NEVER HELD" not in inside and "1.000" in inside
    assert "note: far never held in 200 random steps" in out
    # the constants' fixed bounds are the world's own: check_env's warning about them is not
    assert "maximum and minimum values are equal" not in out
    status, out, _ = _cli(capsys, str(path), "--steps", "50", "--json")
    data = json.loads(out)
    assert status == 0 and data["passed"] and data["never_held"] == ["far"]
    assert {f["name"] for f in data["frequencies"]} == {"near_a", "inside", "far", "up"}


def test_given_specs_replace_the_default_ones(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, GOOD)
    report = check_world_file(path, wrap=FSPAEnv, specs=["near_a U up"], steps=10)
    assert [c.spec for c in report.checks] == ["near_a U up"]
    with pytest.raises(SpecError, match="nera_a"):
        check_world_file(path, wrap=FSPAEnv, specs=["F nera_a"], steps=10)
    status, _, err = _cli(capsys, str(path), "--spec", "F nera_a")
    assert status == 1 and "nera_a" in err and "did you mean 'near_a'" in err


def test_check_env_warnings_are_printed(
    tmp_path: Path, check_envs: None, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, LINE.format(env="WideActions", extra=""))
    status, out, err = _cli(capsys, str(path), "--steps", "20")
    assert status == 0, err
    assert "warning: " in out and "symmetric and normalized" in out
    # a fixed value that is no constant of the world is check_env's to warn of
    fixed = _write(tmp_path, LINE.format(env="WideActions", extra="kwargs = { fixed = true }"))
    status, out, _ = _cli(capsys, str(fixed), "--steps", "20")
    assert status == 0 and "maximum and minimum values are equal" in out


def test_an_env_failing_check_env_exits_non_zero_with_the_reason(
    tmp_path: Path, check_envs: None, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, LINE.format(env="Forgetful", extra=""))
    report = check_world_file(path, wrap=FSPAEnv, steps=20)
    error = report.checks[0].error
    assert (
        not report.passed and error.startswith("AssertionError: ") and "determinis" in error.lower()
    )
    status, out, _ = _cli(capsys, str(path), "--steps", "20")
    assert status == 1 and "'F right': FAILED: AssertionError" in out


def test_an_env_raising_during_the_random_steps_is_reported(
    tmp_path: Path, check_envs: None, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, LINE.format(env="FailsToStep", extra=""))
    status, _, err = _cli(capsys, str(path), "--steps", "20")
    assert status == 1
    assert "check/Line-v0" in err and "RuntimeError: the simulator lost its state" in err


def test_a_known_world_is_checked_by_its_alias(capsys: pytest.CaptureFixture[str]) -> None:
    status, out, err = _cli(capsys, "grid", "--steps", "100")
    assert status == 0, err
    assert "world skillbank/GridWorld-v0 (built-in)" in out
    for spec in ("F r", "F g", "F b"):
        assert f"the world wrapped with the FSPA of {spec!r}: passed" in out


# ---- world-file errors: each names the file, the key and the line, and exits 1 ---------------


def _refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str
) -> tuple[WorldDefinitionError, str]:
    path = _write(tmp_path, text)
    with pytest.raises(WorldDefinitionError) as info:
        check_world_file(path, wrap=FSPAEnv, steps=10)
    status, out, err = _cli(capsys, str(path), "--steps", "10")
    assert status == 1 and out == ""
    assert err.startswith(f"error: {path}") and err.count("\n") == 1
    assert str(info.value) in err
    return info.value, err


def test_an_unknown_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = GOOD.replace("episode_steps = 20", "episode_steps = 20\nepisodes = 3")
    exc, err = _refused(tmp_path, capsys, text)
    assert f"line {_line(text, 'episodes')}" in err and "unknown key 'episodes'" in err
    assert "did you mean 'episode_steps'" in err and exc.details["key"] == "episodes"


def test_a_field_beyond_the_observation(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = GOOD.replace("goal = [2, 4]", "goal = [2, 6]")
    exc, err = _refused(tmp_path, capsys, text)
    assert exc.details["key"] == "fields.goal" and exc.details["line"] == _line(text, "goal =")
    assert "beyond the observation's 4 values" in err and f"line {exc.details['line']}" in err


@pytest.mark.parametrize(("old", "new", "unknown"), [("- A)", "- B)", "B"), ("< R", "< RR", "RR")])
def test_a_predicate_naming_an_unknown_field_or_constant(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], old: str, new: str, unknown: str
) -> None:
    text = GOOD.replace(old, new)
    exc, err = _refused(tmp_path, capsys, text)
    assert exc.details["key"] == "predicates.near_a"
    assert exc.details["line"] == _line(text, "near_a")
    assert f"unknown field {unknown!r}" in err


def test_a_dict_key_the_space_lacks(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = GOOD.replace('keys = ["pos", "goal"]', 'keys = ["pos", "target"]')
    exc, err = _refused(tmp_path, capsys, text)
    assert exc.details["key"] == "observation.keys" and exc.details["line"] == _line(text, "keys")
    assert "['target'], which the Dict space lacks" in err


def test_an_env_id_gymnasium_does_not_know(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = LINE.format(env="x", extra="").replace(
        'entry_point = "check_envs:x"', 'env = "CartPol-v1"'
    )
    exc, err = _refused(tmp_path, capsys, text)
    assert exc.details["key"] == "env" and exc.details["line"] == 2
    assert "Gymnasium does not know the env 'CartPol-v1'" in err
    assert "did you mean 'CartPole-v1'" in err


def test_an_env_that_fails_to_construct(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = GOOD.replace("world_envs:DictEnv", "world_envs:BrokenEnv")
    exc, err = _refused(tmp_path, capsys, text)
    assert exc.details["key"] == "entry_point" or exc.details["key"] == "env"
    assert "failed to construct: RuntimeError: no simulator for size 3" in err
