"""Uncertainty of success rates: Wilson score intervals and the exact McNemar test.

A success rate from n throws is a binomial proportion; the Wilson score interval stays
inside [0, 1] and keeps close to its nominal coverage near 0 and 1, where the normal
(Wald) interval fails. Methods compared on the same throws are paired: the exact McNemar
test uses only the throws where they disagree, which is far more sensitive than comparing
two independent intervals.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import binomtest, ttest_rel

CONFIDENCE = 0.95
"""Level of every interval on the results page."""


def wilson_interval(caught: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval of a success rate.

    Parameters
    ----------
    caught : int
        Successes, ``0 <= caught <= n``.
    n : int
        Trials, ``n >= 1``.
    confidence : float
        Two-sided level, in (0, 1).

    Returns
    -------
    low, high : float
        Bounds of the interval on the rate, within [0, 1].

    Raises
    ------
    ValueError
        If ``n < 1`` or ``caught`` is outside ``[0, n]``.
    """
    if n < 1:
        raise ValueError(f"n: needs at least one trial, got {n}")
    if not 0 <= caught <= n:
        raise ValueError(f"caught: must lie in [0, n={n}], got {caught}")
    ci = binomtest(int(caught), int(n)).proportion_ci(confidence, method="wilson")
    return float(ci.low), float(ci.high)


@dataclass(frozen=True)
class McNemar:
    """Exact McNemar test of two methods on the same throws.

    Attributes
    ----------
    b : int
        Throws the first method caught and the second missed.
    c : int
        Throws the second method caught and the first missed.
    p : float
        Two-sided exact p-value of ``b`` out of ``b + c`` under p = 0.5 (1 when b + c = 0).
    """

    b: int
    c: int
    p: float

    def text(self) -> str:
        """``b = 25, c = 6, p = 0.0011`` for the page."""
        return f"b = {self.b}, c = {self.c}, exact McNemar p = {self.p:.2g}"


def mcnemar(first: Sequence[bool], second: Sequence[bool]) -> McNemar:
    """Exact McNemar test on paired outcomes of two methods.

    Parameters
    ----------
    first, second : sequence of bool, length n
        Caught or not, throw by throw, in the same throw order.

    Raises
    ------
    ValueError
        If the two sequences differ in length.
    """
    a, s = np.asarray(first, dtype=bool), np.asarray(second, dtype=bool)
    if a.shape != s.shape:
        raise ValueError(f"second: {s.shape[0]} outcomes against {a.shape[0]} in first")
    b, c = int(np.sum(a & ~s)), int(np.sum(~a & s))
    p = 1.0 if b + c == 0 else float(binomtest(b, b + c, 0.5).pvalue)
    return McNemar(b, c, p)


@dataclass(frozen=True)
class PairedDifference:
    """Mean of paired per-throw differences with its confidence interval.

    Attributes
    ----------
    mean, low, high : float
        Mean difference (first - second) and its t interval, in the data's unit.
    p : float
        Two-sided paired t-test p-value.
    n : int
        Pairs.
    """

    mean: float
    low: float
    high: float
    p: float
    n: int

    @property
    def significant(self) -> bool:
        """Whether the interval excludes zero."""
        return self.low > 0 or self.high < 0


def paired_difference(
    first: Sequence[float], second: Sequence[float], confidence: float = CONFIDENCE
) -> PairedDifference:
    """Paired t interval of ``first - second`` (per-throw errors of two predictors).

    Parameters
    ----------
    first, second : sequence of float, length n >= 2
        The same throws' values under two methods.

    Returns
    -------
    PairedDifference
        When every pair differs by the same amount (two identical predictors, say) the
        interval is that amount and p is 1 if it is 0, else 0; the t-test is undefined.

    Raises
    ------
    ValueError
        If the lengths differ or fewer than two pairs are given.
    """
    a, s = np.asarray(first, dtype=float), np.asarray(second, dtype=float)
    if a.shape != s.shape:
        raise ValueError(f"second: {s.shape[0]} values against {a.shape[0]} in first")
    if a.size < 2:
        raise ValueError(f"first: needs at least two pairs, got {a.size}")
    d = a - s
    if np.all(d == d[0]):
        return PairedDifference(float(d[0]), float(d[0]), float(d[0]), float(d[0] == 0), a.size)
    test = ttest_rel(a, s)
    ci = test.confidence_interval(confidence)
    return PairedDifference(
        float(np.mean(a - s)), float(ci.low), float(ci.high), float(test.pvalue), a.size
    )
