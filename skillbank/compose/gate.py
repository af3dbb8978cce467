"""The CI gate: a validation report judged against a minimum success rate.

A build fails when the lower bound of the success rate's 95% interval is below the threshold
(or the sequential test rejects). :func:`junit_xml` writes the verdict as a JUnit report that
CI systems display, :func:`junit_error_xml` a target that could not be validated (a test case
in error with the reason); :func:`summary` is the one-screen text the command prints.
"""

from __future__ import annotations

from xml.etree import ElementTree as ET

from skillbank.compose.validate import ValidationReport


def passed(report: ValidationReport) -> bool:
    """The verdict: the report's own when it had a threshold, else True."""
    return report.passed is not False


def summary(report: ValidationReport, target: str) -> str:
    """A one-screen summary of a validation report."""
    verdict = {True: "PASS", False: "FAIL", None: "no threshold"}[report.passed]
    lines = [
        f"validation of {target} in {report.world_id}",
        f"  formula        {report.formula}",
        f"  episodes       {report.episodes}"
        + (f" (SPRT: {report.sprt_decision})" if report.sprt_decision else ""),
        f"  success        {report.successes}/{report.episodes} = {report.success_rate:.3f}"
        f"  95% {report.interval} [{report.ci_low:.3f}, {report.ci_high:.3f}]",
    ]
    if report.exact_success is not None:
        lines.append(f"  exact success  {report.exact_success:.4f} (from the world's model)")
    lines.append(f"  mean length    {report.mean_length:.1f} steps (max {report.max_length})")
    if report.robustness_mean is not None:
        lines.append(f"  robustness     {report.robustness_mean:.4f} (mean over episodes)")
    if report.failures:
        worst = sorted(report.failures.items(), key=lambda kv: -kv[1])[:5]
        where = ", ".join(f"q={q}: {n}" for q, n in worst)
        lines.append(f"  failures end   {where} ({report.traps} in a trap)")
    if report.threshold is not None:
        lines.append(f"  threshold      {report.threshold:.3f} on the lower bound -> {verdict}")
    lines.append(f"  wall time      {report.wall_time_s:.1f} s")
    return "\n".join(lines)


def junit_xml(report: ValidationReport, target: str) -> str:
    """A JUnit document with one test case: the success rate against the threshold."""
    failed = report.passed is False
    suite = ET.Element(
        "testsuite",
        name="skillbank.validate",
        tests="1",
        failures="1" if failed else "0",
        errors="0",
        time=f"{report.wall_time_s:.3f}",
    )
    case = ET.SubElement(
        suite,
        "testcase",
        classname=f"skillbank.{report.world_id}",
        name=f"{target}: {report.formula}",
        time=f"{report.wall_time_s:.3f}",
    )
    if failed:
        failure = ET.SubElement(
            case,
            "failure",
            message=(
                f"success lower bound {report.ci_low:.3f} < threshold {report.threshold:.3f}"
                if report.sprt_decision != "reject"
                else f"sequential test rejected success >= {report.threshold:.3f}"
            ),
            type="ValidationFailure",
        )
        failure.text = summary(report, target)
    out = ET.SubElement(case, "system-out")
    out.text = summary(report, target)
    return ET.tostring(suite, encoding="unicode", xml_declaration=True)


def junit_error_xml(target: str, message: str) -> str:
    """A JUnit document with one test case in error: the target could not be validated."""
    suite = ET.Element(
        "testsuite", name="skillbank.validate", tests="1", failures="0", errors="1", time="0"
    )
    case = ET.SubElement(suite, "testcase", classname="skillbank.validate", name=target, time="0")
    error = ET.SubElement(case, "error", message=message, type="CannotValidate")
    error.text = message
    return ET.tostring(suite, encoding="unicode", xml_declaration=True)
