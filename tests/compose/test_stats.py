import numpy as np
import pytest

from skillbank.compose.stats import SPRT, clopper_pearson_interval, wilson_interval
from skillbank.errors import ConfigError


def test_clopper_pearson_matches_known_values() -> None:
    # Reference values of the exact interval for 90/100 and 0/10 (beta-quantile tables).
    interval = clopper_pearson_interval(90, 100)
    assert interval.low == pytest.approx(0.8238, abs=5e-4)
    assert interval.high == pytest.approx(0.9510, abs=5e-4)
    assert clopper_pearson_interval(0, 10).high == pytest.approx(0.3085, abs=5e-4)
    assert clopper_pearson_interval(10, 10).low == pytest.approx(0.6915, abs=5e-4)


def test_wilson_contains_the_point_estimate() -> None:
    for k, n in [(0, 5), (3, 7), (50, 100), (200, 200)]:
        interval = wilson_interval(k, n)
        assert interval.low <= k / n <= interval.high


@pytest.mark.parametrize("interval", [wilson_interval, clopper_pearson_interval])
def test_coverage_is_close_to_nominal(interval: object) -> None:
    rng = np.random.default_rng(0)
    p, n, trials = 0.8, 60, 400
    hits = 0
    for _ in range(trials):
        k = int(rng.binomial(n, p))
        ci = interval(k, n)  # type: ignore[operator]
        hits += ci.low <= p <= ci.high
    assert hits / trials >= 0.92


def test_sprt_decides_clear_cases_and_waits_on_unclear() -> None:
    test = SPRT(threshold=0.9)
    assert test.decide(60, 60) == "accept"
    assert test.decide(30, 60) == "reject"
    assert test.decide(3, 3) == "continue"


def test_bad_counts_and_thresholds_are_refused() -> None:
    with pytest.raises(ConfigError):
        wilson_interval(1, 0)
    with pytest.raises(ConfigError):
        clopper_pearson_interval(5, 4)
    with pytest.raises(ConfigError):
        SPRT(threshold=1.5)
