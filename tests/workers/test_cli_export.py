"""``skillbank skill card`` and ``skillbank policy export`` against a live server."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import skillbank.cli as cli
from skillbank.runtime import load_policy
from skillbank.skills.bundle import SkillBundle
from tests.workers.test_cli_compose import _serve, _server


def test_card_is_written_from_the_server(
    tmp_path: Path, grid_bundles: dict[str, SkillBundle], capsys: pytest.CaptureFixture[str]
) -> None:
    app, _, secret = _server(tmp_path, grid_bundles, workers=0)
    for base in _serve(app):
        client = ["--url", base, "--token", secret]
        readme = tmp_path / "README.md"
        assert cli.main(["skill", "card", "phi1@1", "-o", str(readme), *client]) == 0
        capsys.readouterr()
        expected = app.state.registry.get_version("phi1", 1)
        card = readme.read_text()
        assert card.startswith("---\nlibrary_name: skillbank\n")
        assert "# phi1 v1" in card and f"`{expected.bundle_sha256}`" in card
        assert cli.main(["skill", "card", "phi1", *client]) == 0
        assert capsys.readouterr().out == card  # latest is version 1
        assert cli.main(["skill", "card", "nope@1", *client]) == 1
        assert "nope" in capsys.readouterr().err
        assert cli.main(["skill", "card", "phi1@", *client]) != 0


def test_policy_export_writes_graphs_that_act_like_the_policy(
    tmp_path: Path, grid_bundles: dict[str, SkillBundle], capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("onnxscript")
    from skillbank.runtime.onnx import load_onnx_policy

    app, _, secret = _server(tmp_path, grid_bundles, workers=1)
    for base in _serve(app):
        client = ["--url", base, "--token", secret, "--json"]
        assert cli.main(["compose", "phi1 & phi2", "--method", "max", "--wait", *client]) == 0
        composition = json.loads(capsys.readouterr().out)
        out = tmp_path / "onnx"
        argv = ["policy", "export", composition["id"], "--format", "onnx", "-o", str(out)]
        assert cli.main([*argv, *client]) == 0
        listed = json.loads(capsys.readouterr().out)
        assert listed["files"] == ["critic_0.onnx", "critic_1.onnx", "onnx_policy.json"]
        assert cli.main([*argv, *client]) == 1  # not an empty directory any more
        assert "not an empty directory" in capsys.readouterr().err
        download = ["policy", "download", composition["id"], "-o", str(tmp_path)]
        assert cli.main([*download, *client]) == 0
        zipped = Path(json.loads(capsys.readouterr().out)["path"])
    policy, exported = load_policy(zipped), load_onnx_policy(out)
    cells = np.array([[x, y] for y in range(10) for x in range(8)], dtype=np.float64)
    policy.reset(cells)
    exported.reset(cells)
    np.testing.assert_array_equal(exported.act(cells), policy.act(cells))
