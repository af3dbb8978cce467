"""The CI gate: exit codes on either side of the threshold, JUnit output, bad input."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

from skillbank.cli import main


@pytest.fixture(scope="module")
def stay_zip(tmp_path_factory: pytest.TempPathFactory, stay_policy: Callable[[str], bytes]) -> Path:
    path = tmp_path_factory.mktemp("gate") / "stay.zip"
    path.write_bytes(stay_policy("F b"))  # exact success about 0.22
    return path


def _run(stay_zip: Path, tmp_path: Path, *extra: str) -> tuple[int, ET.Element]:
    report = tmp_path / "report.xml"
    code = main(["validate", str(stay_zip), "--episodes", "60", "--junit-xml", str(report), *extra])
    return code, ET.parse(report).getroot()


def test_gate_passes_below_and_fails_above(stay_zip: Path, tmp_path: Path) -> None:
    code, suite = _run(stay_zip, tmp_path, "--min-success", "0.05")
    assert code == 0
    assert suite.get("failures") == "0" and suite.find("testcase/failure") is None
    code, suite = _run(stay_zip, tmp_path, "--min-success", "0.6")
    assert code == 1
    assert suite.get("failures") == "1"
    failure = suite.find("testcase/failure")
    assert failure is not None and "lower bound" in (failure.get("message") or "")


def test_gate_with_sprt_rejects(
    stay_zip: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _ = _run(stay_zip, tmp_path, "--min-success", "0.9", "--sprt")
    assert code == 1
    assert "SPRT: reject" in capsys.readouterr().out


@pytest.mark.parametrize(
    "extra",
    [["--min-success", "1.5"], ["--episodes", "0"], ["--min-success", "-0.2"]],
)
def test_bad_input_exits_2_with_one_line(
    stay_zip: Path, extra: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["validate", str(stay_zip), *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1


def test_unknown_composition_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["validate", "no-such-composition", "--url", "http://127.0.0.1:9"])
    assert code == 2
    assert "cannot reach" in capsys.readouterr().err


def test_not_a_policy_exits_2(tmp_path: Path) -> None:
    bogus = tmp_path / "bogus.zip"
    bogus.write_bytes(b"PK\x03\x04 not really a zip")
    assert main(["validate", str(bogus)]) == 2
