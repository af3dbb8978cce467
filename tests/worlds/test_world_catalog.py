"""Where worlds come from: packages' entry points, the world path, and nothing else."""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import pytest

from skillbank.errors import WorldDefinitionError, WorldError
from skillbank.worlds import ENTRY_POINT_GROUP, load_catalog, resolve_world
from skillbank.worlds.catalog import default_catalog

WORLD_TOML = """\
id = "{id}"
entry_point = "world_envs:CorridorEnv"
episode_steps = 12
[observation]
grid = [3, 4]
[fields]
row = 0
col = 1
[predicates]
corner = "row > 1.5 & col > 2.5"
"""


def _install_distribution(root: Path, name: str, body: str) -> None:
    """A real (if tiny) distribution on ``sys.path``: a module and its dist-info, whose
    ``entry_points.txt`` declares worlds as a package's pyproject would."""
    (root / f"{name}.py").write_text(textwrap.dedent(body))
    info = root / f"{name}-0.3.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.3.1\n")
    (info / "entry_points.txt").write_text(
        f"[{ENTRY_POINT_GROUP}]\ncorridor = {name}:WORLD\nmore = {name}:more_worlds\n"
    )
    (info / "top_level.txt").write_text(f"{name}\n")


def test_a_package_declares_worlds_through_its_entry_points(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _install_distribution(
        tmp_path,
        "lab_worlds_pkg",
        """
        WORLD = {
            "id": "lab/Corridor-v0",
            "entry_point": "world_envs:CorridorEnv",
            "episode_steps": 12,
            "observation": {"grid": [3, 4]},
            "fields": {"row": 0, "col": 1},
            "predicates": {"corner": "row > 1.5 & col > 2.5"},
        }

        def more_worlds():
            return [dict(WORLD, id="lab/Corridor-v1", episode_steps=30)]
        """,
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    catalog = load_catalog()
    world = catalog.get("lab/Corridor-v0")
    assert world.source == "entry point corridor (lab_worlds_pkg:WORLD)"
    assert catalog.get("lab/Corridor-v1").definition.episode_steps == 30
    assert "skillbank/GridWorld-v0" in catalog.ids()
    env = world.make()
    assert list(env.reset(seed=0)[0]) == [0.0, 0.0]


def test_an_entry_point_that_fails_to_load_is_named(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _install_distribution(tmp_path, "broken_worlds_pkg", "raise ImportError('missing sim')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(WorldDefinitionError, match=r"entry point corridor .*missing sim"):
        load_catalog()


def test_the_world_path_reads_directories_and_files(tmp_path: Path) -> None:
    folder = tmp_path / "worlds"
    folder.mkdir()
    (folder / "a.toml").write_text(WORLD_TOML.format(id="path/A-v0"))
    (folder / "notes.txt").write_text("not a world")
    single = tmp_path / "b.toml"
    single.write_text(WORLD_TOML.format(id="path/B-v0"))
    catalog = load_catalog(f"{folder}:{single}", entry_points=False)
    assert {"path/A-v0", "path/B-v0"} <= set(catalog.ids())
    assert catalog.get("path/B-v0").source == f"file {single}"


def test_two_definitions_of_one_id_are_refused_naming_both(tmp_path: Path) -> None:
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text(WORLD_TOML.format(id="path/Twice-v0"))
    b.write_text(
        WORLD_TOML.format(id="path/Twice-v0").replace("episode_steps = 12", "episode_steps = 13")
    )
    with pytest.raises(
        WorldDefinitionError, match=r"defined twice: by file .*a.toml and by file .*b.toml"
    ):
        load_catalog(f"{a}:{b}", entry_points=False)


def test_a_world_file_is_local_work_only(tmp_path: Path) -> None:
    path = tmp_path / "local.toml"
    path.write_text(WORLD_TOML.format(id="local/Corridor-v0"))
    with pytest.raises(
        WorldError, match="is a world file; here the world must be one the server knows"
    ):
        resolve_world(str(path))
    assert "local/Corridor-v0" not in default_catalog().ids()
    world = resolve_world(str(path), files=True)
    assert world.id == "local/Corridor-v0" and world.source == f"file {path}"


def test_looking_a_world_up_imports_nothing() -> None:
    """World ids that look like code are names to look up, never modules to import."""
    before = set(sys.modules)
    for name in ("os:system", "json.tool", "evil_world_module_xyz", "subprocess:run"):
        with pytest.raises(WorldError):
            resolve_world(name)
    assert set(sys.modules) == before
