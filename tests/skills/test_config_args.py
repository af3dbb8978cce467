"""Command lines derived from the training configs: every field, its type, its default, its
documentation; the bench's command line is SACConfig's, and the zoo's flags give the zoo's
stored configs."""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import shlex
import sys
import zipfile
from pathlib import Path

import pytest

from skillbank.skills.config import (
    DDPGConfig,
    DQNConfig,
    SACConfig,
    TD3Config,
    config_from_dict,
)
from skillbank.skills.config_args import add_config_arguments, config_from_args, field_docs
from skillbank.zoo import ZOO_DIR

ROOT = Path(__file__).resolve().parents[2]
DEEP = [DQNConfig, SACConfig, TD3Config, DDPGConfig]


def _parser(cls: type) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser()
    add_config_arguments(parser, cls)
    return parser


@pytest.mark.parametrize("cls", DEEP)
def test_every_field_is_documented(cls: type) -> None:
    docs = field_docs(cls)
    missing = [f.name for f in dataclasses.fields(cls) if not docs.get(f.name)]
    assert not missing


@pytest.mark.parametrize("cls", DEEP)
def test_no_options_give_the_config_defaults(cls: type) -> None:
    assert config_from_args(cls, _parser(cls).parse_args([])) == cls()


def test_options_set_every_field_with_its_type() -> None:
    changed = SACConfig(
        net_arch=(8, 4),
        budget=123,
        learning_rate=1e-3,
        curriculum=True,
        random_automaton_reset=True,
        reward_mode="dense",
        ent_coef="auto",
        shaping=True,
        shaping_clip=2.5,
        hindsight=2,
    )
    argv: list[str] = []
    for key, value in changed.to_dict().items():
        if key == "algorithm":
            continue
        flag = "--" + key.replace("_", "-")
        if isinstance(value, bool):
            argv.append(flag if value else "--no-" + flag[2:])
        elif isinstance(value, list):
            argv += [flag, ",".join(map(str, value))]
        else:
            argv += [flag, str(value)]
    assert config_from_args(SACConfig, _parser(SACConfig).parse_args(argv)) == changed
    with pytest.raises(SystemExit):
        _parser(SACConfig).parse_args(["--reward-mode", "sparse"])
    with pytest.raises(SystemExit):
        _parser(SACConfig).parse_args(["--net-arch", "3,x"])


def _bench_parser() -> argparse.ArgumentParser:
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import train_plates
    finally:
        sys.path.remove(str(ROOT / "bench"))
    parser: argparse.ArgumentParser = train_plates.build_parser()
    return parser


def test_bench_options_are_sac_config_fields_with_its_defaults() -> None:
    args = _bench_parser().parse_args([])
    assert config_from_args(SACConfig, args) == SACConfig()
    own = {"tasks", "chunk", "target", "threads", "json", "save_skills"}
    own |= {"trainer", "background_eval", "per_transition"}  # the trainer and evaluation options
    assert set(vars(args)) == own | {f.name for f in dataclasses.fields(SACConfig)}


def test_zoo_flags_give_the_zoo_configs() -> None:
    """``bench/zoo_train.sh``'s shared options, with each task's budget, parse to the config
    stored in the zoo's bundle of that task: the zoo stays reproducible from its script. A
    bundle fine-tuned from itself (``bench/finetune_zoo.py``, its lineage says so and names the
    command) holds that config with the fine-tuning's budget and seed."""
    # both zoo scripts (bench/train_zoo.sh, bench/train_primitives.sh) source these options
    script = (ROOT / "bench" / "zoo_train.sh").read_text()
    match = re.search(r"^common=\((.*?)\)", script, re.MULTILINE | re.DOTALL)
    assert match is not None
    common = shlex.split(match.group(1).replace('"$out"', "out"))
    for name in ("train_zoo.sh", "train_primitives.sh"):
        assert "source bench/zoo_train.sh" in (ROOT / "bench" / name).read_text(), name
    parser = _bench_parser()
    manifests = {}
    for bundle in sorted(Path(ZOO_DIR, "skills").glob("*.zip")):
        with zipfile.ZipFile(bundle) as zf:
            manifests[bundle.name] = json.loads(zf.read("manifest.json"))
    # the plates skills (the panda world's have a script of their own)
    plates = {n: m for n, m in manifests.items() if m["world_id"].startswith("skillbank/Plates")}
    assert len(plates) == 8
    for name, manifest in plates.items():
        stored = config_from_dict(manifest["config"])
        argv = [*common, "--budget", str(stored.budget)]
        lineage = manifest.get("lineage")
        if lineage is not None and lineage["method"] == "fine_tune":
            assert "bench/finetune_zoo.py" in lineage["details"]["command"], name
            assert [p["name"] for p in lineage["parents"]] == [name.removesuffix(".zip")]
            argv = [*argv, "--seed", str(stored.seed)]
        assert config_from_args(SACConfig, parser.parse_args(argv)) == stored, name
