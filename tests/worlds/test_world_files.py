"""World files: every error names the file, the key and (where it can be found) the line."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from skillbank.errors import WorldDefinitionError
from skillbank.worlds import World, WorldDefinition, load_world_file

GOOD = """\
id = "test/Point-v0"
entry_point = "world_envs:DictEnv"
episode_steps = 20

[observation]
keys = ["pos", "goal"]

[fields]
pos = [0, 2]
goal = [2, 4]

[constants]
A = [0.3, -0.3]
R = 0.1

[predicates]
near_a = "norm(pos - A) < R"
at_goal = { expr = "norm(pos - goal) < 0.1", actionable = false }
"""


def _write(tmp_path: Path, text: str, name: str = "world.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def _error(tmp_path: Path, text: str) -> WorldDefinitionError:
    path = _write(tmp_path, text)
    with pytest.raises(WorldDefinitionError) as info:
        World(load_world_file(path)).make().close()
    return info.value


def test_a_good_file_reads_into_its_definition(tmp_path: Path) -> None:
    d = load_world_file(_write(tmp_path, GOOD))
    assert d.id == "test/Point-v0" and d.episode_steps == 20
    assert d.observation_keys == ("pos", "goal")
    assert d.constants == (("A", (0.3, -0.3)), ("R", 0.1))
    assert d.predicates == (
        ("near_a", "norm(pos - A) < R", True),
        ("at_goal", "norm(pos - goal) < 0.1", False),
    )
    sig = World(d).signature
    # the observation's 4 values, then the constants: A at 4..6, R at 6
    assert sig.dim == 7
    assert sig.field_slots["A"] == (4, 6) and sig.field_slots["R"] == (6, None)


def test_an_unknown_top_level_key_names_the_file_the_key_and_the_line(tmp_path: Path) -> None:
    err = _error(tmp_path, GOOD.replace("episode_steps = 20", "episode_steps = 20\nepisodes = 3"))
    assert "world.toml, line 4" in str(err) and "unknown key 'episodes'" in str(err)
    assert "did you mean 'episode_steps'" in str(err)


def test_an_unknown_key_in_a_section_is_named_with_its_section(tmp_path: Path) -> None:
    err = _error(tmp_path, GOOD.replace('keys = ["pos", "goal"]', 'keys = ["pos"]\ngird = [2]'))
    assert "unknown key observation.'gird'" in str(err) and "line 7" in str(err)


def test_a_field_beyond_the_observation_is_refused_with_its_line(tmp_path: Path) -> None:
    err = _error(tmp_path, GOOD.replace("goal = [2, 4]", "goal = [2, 5]"))
    assert "field 'goal' reaches index 4, beyond the observation's 4 values" in str(err)
    assert err.details["key"] == "fields.goal" and err.details["line"] == 10


def test_a_predicate_naming_an_unknown_field_or_constant_is_refused(tmp_path: Path) -> None:
    err = _error(tmp_path, GOOD.replace("norm(pos - A) < R", "norm(pos - B) < R"))
    assert "predicate 'near_a'" in str(err) and "'B'" in str(err)
    assert err.details["key"] == "predicates.near_a" and err.details["line"] == 17


def test_a_dict_key_the_space_lacks_is_refused_with_the_keys_it_has(tmp_path: Path) -> None:
    err = _error(tmp_path, GOOD.replace('keys = ["pos", "goal"]', 'keys = ["pos", "target"]'))
    assert "['target'], which the Dict space lacks (it has ['goal', 'pos', 'vel'])" in str(err)
    assert err.details["key"] == "observation.keys" and err.details["line"] == 6


def test_an_env_id_gymnasium_does_not_know_names_the_imports_and_close_matches(
    tmp_path: Path,
) -> None:
    text = GOOD.replace(
        'entry_point = "world_envs:DictEnv"', 'env = "CartPol-v1"\nimports = ["json"]'
    )
    err = _error(tmp_path, text)
    assert "Gymnasium does not know the env 'CartPol-v1' (imports tried: json)" in str(err)
    assert "did you mean 'CartPole-v1'" in str(err) and "line 2" in str(err)


def test_an_env_that_fails_to_construct_reports_its_exception(tmp_path: Path) -> None:
    text = GOOD.replace("world_envs:DictEnv", "world_envs:BrokenEnv")
    err = _error(
        tmp_path, text.replace("episode_steps = 20", "episode_steps = 20\nkwargs = { size = 5 }")
    )
    assert "failed to construct: RuntimeError: no simulator for size 5" in str(err)


def test_a_module_to_import_that_is_not_installed_is_named(tmp_path: Path) -> None:
    err = _error(
        tmp_path,
        GOOD.replace("episode_steps = 20", 'episode_steps = 20\nimports = ["no_such_pkg_xyz"]'),
    )
    assert "cannot import 'no_such_pkg_xyz'" in str(err) and err.details["key"] == "imports"


def test_invalid_toml_gives_the_parser_s_line(tmp_path: Path) -> None:
    err = _error(tmp_path, GOOD.replace("episode_steps = 20", "episode_steps = = 20"))
    assert "not valid TOML" in str(err) and err.details["line"] == 3


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (('id = "test/Point-v0"', 'id = "Point"'), "is not namespace/Name-vN"),
        (("episode_steps = 20", "episode_steps = 0"), "episode_steps must be positive"),
        (("episode_steps = 20", 'episode_steps = 20\ntermination = "stop"'), "termination must be"),
        (("R = 0.1", 'R = "wide"'), "constant 'R': expected a number"),
        (("pos = [0, 2]", "pos = [2, 0]"), "field 'pos': expected an index or [start, stop)"),
        (
            ('entry_point = "world_envs:DictEnv"', 'entry_point = "world_envs.DictEnv"'),
            "is not 'module:attribute'",
        ),
    ],
)
def test_bad_values_are_refused_before_anything_is_made(
    tmp_path: Path, change: tuple[str, str], message: str
) -> None:
    path = _write(tmp_path, GOOD.replace(*change))
    with pytest.raises(WorldDefinitionError, match=message.replace("[", r"\[").replace(")", r"\)")):
        load_world_file(path)


def test_images_and_text_cannot_be_state_vectors(tmp_path: Path) -> None:
    base = 'id = "test/Img-v0"\nentry_point = "world_envs:ImageEnv"\nepisode_steps = 5\n'
    err = _error(tmp_path, base)
    assert "is an image (8, 8, 3) (uint8)" in str(err)
    err = _error(tmp_path, base.replace("ImageEnv", "TextEnv"))
    assert "is text" in str(err)


def test_the_same_structure_builds_a_definition_from_python() -> None:
    d = WorldDefinition.from_mapping(
        {
            "id": "test/Corridor-v0",
            "entry_point": "world_envs:CorridorEnv",
            "episode_steps": 10,
            "observation": {"grid": [3, 4]},
            "fields": {"row": 0, "col": 1},
            "predicates": {"corner": "row > 1.5 & col > 2.5"},
        }
    )
    assert World(d).signature.predicate_names == ("corner",)
    with pytest.raises(WorldDefinitionError, match="the key 'episode_steps' is required"):
        WorldDefinition.from_mapping({"id": "test/X-v0", "env": "CartPole-v1"})


def test_an_entry_point_that_cannot_be_imported_names_its_line(tmp_path: Path) -> None:
    err = _error(tmp_path, GOOD.replace("world_envs:DictEnv", "no_such_module_xyz:Env"))
    assert "cannot import 'no_such_module_xyz'" in str(err)
    assert err.details["key"] == "entry_point" and err.details["line"] == 2
    err = _error(tmp_path, GOOD.replace("world_envs:DictEnv", "world_envs:BrokenEnv"))
    assert err.details["key"] == "entry_point" and err.details["line"] == 2
