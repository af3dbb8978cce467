"""Validation statistics: binomial confidence intervals and the sequential ratio test.

Pure Python (no scipy): validation results must be reproducible from the counts alone.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

from skillbank.errors import ConfigError

_Z95 = 1.959963984540054


@dataclass(frozen=True, slots=True)
class Interval:
    """A confidence interval ``[low, high]`` for a success probability."""

    low: float
    high: float


def _check_counts(successes: int, n: int) -> None:
    if n <= 0:
        raise ConfigError(f"need at least one episode, got {n}")
    if not 0 <= successes <= n:
        raise ConfigError(f"successes must lie in [0, {n}], got {successes}")


def wilson_interval(successes: int, n: int, z: float = _Z95) -> Interval:
    """Wilson score interval: ``(p + z^2/2n +- z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)``."""
    _check_counts(successes, n)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return Interval(max(0.0, centre - half), min(1.0, centre + half))


def _log_binom_pmf(k: int, n: int, p: float) -> float:
    if p <= 0.0:
        return 0.0 if k == 0 else -math.inf
    if p >= 1.0:
        return 0.0 if k == n else -math.inf
    return (
        math.lgamma(n + 1)
        - math.lgamma(k + 1)
        - math.lgamma(n - k + 1)
        + k * math.log(p)
        + (n - k) * math.log1p(-p)
    )


def _binom_cdf(k: int, n: int, p: float) -> float:
    """P(X <= k) for X ~ Binomial(n, p)."""
    return min(1.0, sum(math.exp(_log_binom_pmf(i, n, p)) for i in range(k + 1)))


def _bisect(f: Callable[[float], float], target: float, increasing: bool) -> float:
    """The ``p`` in [0, 1] where the monotone ``f(p)`` crosses ``target``."""
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = (lo + hi) / 2
        if (f(mid) < target) == increasing:
            lo = mid
        else:
            hi = mid
    return (lo + hi) / 2


def clopper_pearson_interval(successes: int, n: int, confidence: float = 0.95) -> Interval:
    """Exact (Clopper-Pearson) interval: the binomial tails each hold ``(1 - confidence) / 2``."""
    _check_counts(successes, n)
    tail = (1.0 - confidence) / 2
    if successes == 0:
        low = 0.0
    else:
        # low: P(X >= k | p) = tail, increasing in p.
        low = _bisect(lambda p: 1.0 - _binom_cdf(successes - 1, n, p), tail, increasing=True)
    if successes == n:
        high = 1.0
    else:
        # high: P(X <= k | p) = tail, decreasing in p.
        high = _bisect(lambda p: _binom_cdf(successes, n, p), tail, increasing=False)
    return Interval(low, high)


SPRTDecision = Literal["accept", "reject", "continue"]


@dataclass(frozen=True, slots=True)
class SPRT:
    """Wald's sequential probability ratio test of ``p >= p1`` against ``p <= p0``.

    ``p0 = threshold - delta`` and ``p1 = threshold + delta``; ``alpha`` and ``beta`` are the
    error rates. The log-likelihood ratio after ``k`` successes in ``n`` trials is
    ``k log(p1/p0) + (n-k) log((1-p1)/(1-p0))``; it accepts (success rate at least ``p1``)
    above ``log((1-beta)/alpha)`` and rejects below ``log(beta/(1-alpha))``.
    """

    threshold: float
    delta: float = 0.05
    alpha: float = 0.05
    beta: float = 0.05

    def __post_init__(self) -> None:
        if not 0.0 <= self.threshold <= 1.0:
            raise ConfigError(f"threshold must lie in [0, 1], got {self.threshold}")
        if not 0.0 < self.delta < 0.5:
            raise ConfigError(f"delta must lie in (0, 0.5), got {self.delta}")

    @property
    def bounds(self) -> tuple[float, float]:
        """``(p0, p1) = (threshold - delta, threshold + delta)``, clamped inside ``(0, 1)``."""
        p0 = min(max(self.threshold - self.delta, 1e-6), 1 - 2e-6)
        p1 = min(max(self.threshold + self.delta, p0 + 1e-6), 1 - 1e-6)
        return p0, p1

    def decide(self, successes: int, n: int) -> SPRTDecision:
        """The verdict after ``k = successes`` in ``n`` trials.

        With ``llr = k log(p1/p0) + (n-k) log((1-p1)/(1-p0))``: ``"accept"`` when
        ``llr >= log((1-beta)/alpha)``, ``"reject"`` when ``llr <= log(beta/(1-alpha))``, else
        ``"continue"``.
        """
        p0, p1 = self.bounds
        llr = successes * math.log(p1 / p0) + (n - successes) * math.log((1 - p1) / (1 - p0))
        if llr >= math.log((1 - self.beta) / self.alpha):
            return "accept"
        if llr <= math.log(self.beta / (1 - self.alpha)):
            return "reject"
        return "continue"
