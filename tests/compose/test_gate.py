"""The CI gate: exit codes on either side of the threshold, JUnit output, bad input."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any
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
    # a well-formed composition id is looked up on the server (text that is no id is refused
    # before: see test_a_target_that_is_nothing_says_what_is_accepted)
    unknown = "00000000-0000-4000-8000-00000000abcd"
    code = main(["validate", unknown, "--url", "http://127.0.0.1:9"])
    assert code == 2
    assert "cannot reach" in capsys.readouterr().err


def test_not_a_policy_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bogus = tmp_path / "bogus.zip"
    bogus.write_bytes(b"PK\x03\x04 not really a zip")
    assert main(["validate", str(bogus)]) == 2
    assert "is neither a composed policy nor a skill bundle: it is not a zip file" in (
        capsys.readouterr().err
    )


def _junit_error(report: Path) -> ET.Element:
    """The one test case of a JUnit report written for exit 2, and check the suite's counts."""
    suite = ET.parse(report).getroot()
    assert (suite.get("tests"), suite.get("errors"), suite.get("failures")) == ("1", "1", "0")
    error = suite.find("testcase/error")
    assert error is not None
    return error


@pytest.mark.parametrize(
    ("target", "says"),
    [
        (
            "missing/policy.zip",
            "'missing/policy.zip' is not a file, a composition id (UUID) or a skill reference "
            "NAME@VERSION; there is no file ",
        ),
        (
            "phi2",
            "'phi2' is not a file, a composition id (UUID) or a skill reference NAME@VERSION; "
            "to validate the registered skill 'phi2', give phi2@latest",
        ),
        ("not a @ thing", "'not a @ thing' is not a file, a composition id (UUID)"),
    ],
)
def test_a_target_that_is_nothing_says_what_is_accepted(
    target: str, says: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    report = tmp_path / "report.xml"
    # no server is asked: the URL would refuse connections
    argv = ["validate", target, "--junit-xml", str(report), "--url", "http://127.0.0.1:9"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {says}") and err.count("\n") == 1
    assert "pattern" not in err and "cannot reach" not in err
    error = _junit_error(report)
    assert (error.get("message") or "").startswith(says)
    case = ET.parse(report).getroot().find("testcase")
    assert case is not None and case.get("name") == target


def test_exit_2_writes_the_junit_error(stay_zip: Path, tmp_path: Path) -> None:
    report = tmp_path / "report.xml"
    assert (
        main(["validate", str(stay_zip), "--min-success", "1.5", "--junit-xml", str(report)]) == 2
    )
    assert "threshold must lie in [0, 1], got 1.5" in (_junit_error(report).get("message") or "")
    unreachable = "00000000-0000-4000-8000-000000000000"
    argv = ["validate", unreachable, "--junit-xml", str(report), "--url", "http://127.0.0.1:9"]
    assert main(argv) == 2
    assert "cannot reach http://127.0.0.1:9" in (_junit_error(report).get("message") or "")


def test_a_local_skill_bundle_is_validated(
    grid_skills: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from skillbank.skills.bundle import save_bundle
    from skillbank.skills.skill import to_bundle

    bundle = to_bundle(grid_skills["phi2"], "phi2")
    save_bundle(bundle, tmp_path / "phi2.zip")
    save_bundle(bundle, tmp_path / "phi2-dir")
    reports = []
    for target in (tmp_path / "phi2.zip", tmp_path / "phi2-dir"):
        report = tmp_path / "report.xml"
        argv = ["validate", str(target), "--episodes", "40", "--min-success", "0.5"]
        assert main([*argv, "--junit-xml", str(report), "--json"]) == 0
        reports.append(json.loads(capsys.readouterr().out))
        suite = ET.parse(report).getroot()
        assert suite.get("failures") == "0" and suite.get("errors") == "0"
    first, second = reports
    assert first["world_id"] == "skillbank/GridWorld-v0" and "F b" in first["formula"]
    assert first["episodes"] == 40 and first["successes"] >= 20 and first["passed"] is True
    # seeded episodes: the zip and the directory are the same skill, rolled out the same way
    assert first["successes"] == second["successes"]


def test_a_zip_that_is_no_bundle_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import zipfile

    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as archive:
        archive.writestr("readme.txt", "hello")
    assert main(["validate", str(other)]) == 2
    err = capsys.readouterr().err
    assert (
        f"{other} is neither a composed policy nor a skill bundle: the zip has no manifest.json"
        in err
    )
