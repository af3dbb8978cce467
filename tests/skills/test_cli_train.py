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
