"""``skillbank train`` writes a bundle and reports the evaluated success rate."""

from __future__ import annotations

from pathlib import Path

import pytest

from skillbank.cli import main
from skillbank.skills.bundle import load_bundle


def test_train_prints_the_evaluated_success_rate(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "phi2.zip"
    config = '{"n_updates": 200000, "eval_episodes": 20, "seed": 0}'
    code = main(["train", "grid", "F b", "--name", "phi2", "--config", config, "-o", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    rate = load_bundle(out).manifest.training_record["eval_success_rate"]
    assert rate is not None
    assert f"success rate {rate:.3f} (20 evaluation episodes)" in printed
    assert "None" not in printed


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (
            ["grid", "F b", "--name", "phi 2"],
            "error: --name 'phi 2' is not a skill name: a letter, then letters, digits or _ "
            "(64 characters at most), e.g. reach_b\n",
        ),
        (["grid", "F zz", "--name", "phi2"], "error: unknown predicate for world"),
        (["nowhere", "F b", "--name", "phi2"], "error: unknown world 'nowhere'"),
        (["grid", "F b", "--name", "phi2", "--algorithm", "ppo"], "unknown training algorithm"),
        (["grid", "F b", "--name", "phi2", "--config", '{"n_updates": "x"}'], "n_updates"),
        (["grid", "F b", "--name", "phi2", "-o", "no/such/dir/b.zip"], "does not exist"),
    ],
)
def test_arguments_are_refused_before_training(
    argv: list[str],
    says: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    import skillbank.skills.skill as skill_module

    def no_training(*_args: object, **_kwargs: object) -> None:
        raise AssertionError("training started")

    monkeypatch.setattr(skill_module, "train_skill", no_training)
    monkeypatch.chdir(tmp_path)
    if "-o" not in argv:
        argv = [*argv, "-o", str(tmp_path / "b.zip")]
    assert main(["train", *argv]) == 1
    err = capsys.readouterr().err
    assert err.startswith(says) if says.startswith("error:") else says in err
    assert err.count("\n") == 1 and "pydantic" not in err and "validation error" not in err
    assert not (tmp_path / "b.zip").exists()


def test_a_name_the_manifest_refuses_is_field_and_message() -> None:
    from skillbank.errors import ArtifactError
    from skillbank.skills.config import ValueIterationConfig
    from skillbank.skills.skill import to_bundle, train_skill

    skill = train_skill("grid", "F b", ValueIterationConfig(eval_episodes=2))
    with pytest.raises(ArtifactError) as refused:
        to_bundle(skill, "9lives")
    assert str(refused.value) == (
        "the skill does not fit a bundle manifest: name: String should match pattern "
        "'^[A-Za-z][A-Za-z0-9_]{0,63}$', got '9lives'"
    )


def test_the_bundle_records_the_command_and_the_config_it_was_trained_with(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "phi2.zip"
    argv = ["train", "grid", "F b", "--name", "phi2", "--algorithm", "value_iteration"]
    argv += ["--config", '{"eval_episodes": 4}', "--steps", "500", "--seed", "7", "-o", str(out)]
    assert main(argv) == 0, capsys.readouterr().err
    manifest = load_bundle(out).manifest
    assert manifest.config["max_iterations"] == 500 and manifest.config["seed"] == 7
    assert manifest.lineage is not None and manifest.lineage.method == "train"
    assert manifest.lineage.parents == ()
    assert manifest.lineage.details == {"command": ["skillbank", *argv], "config": manifest.config}


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--alias", "prod"], "error: --alias: only with --remote\n"),
        (["--no-wait"], "error: --no-wait: only with --remote\n"),
        (["--remote"], "error: -o writes a local bundle; --remote registers the skill instead\n"),
        (["--steps", "10", "--config", '{"n_updates": 20}'], "budget 10 disagrees with"),
    ],
)
def test_remote_options_and_a_contradicted_budget_are_refused(
    argv: list[str], says: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = str(tmp_path / "b.zip")
    assert main(["train", "grid", "F b", "--name", "phi2", "-o", out, *argv]) == 1
    err = capsys.readouterr().err
    assert err == says if says.endswith("\n") else says in err
    assert not (tmp_path / "b.zip").exists()


def test_a_local_training_needs_an_output(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "grid", "F b", "--name", "phi2"]) == 1
    assert capsys.readouterr().err == (
        "error: give -o OUT (the bundle to write), or --remote to train on the server\n"
    )
