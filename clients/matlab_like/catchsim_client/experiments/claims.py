"""The results page's comparisons, each computed with its test and stated tolerance.

* Methods on the same throws: exact McNemar test (:data:`PAIRS`), significant at
  :data:`ALPHA` or "not significant".
* The oracle is an empirical bound (:mod:`~catchsim_client.control.oracle`), so every
  study with an oracle counts the throws that break it: a method caught, the oracle missed.
* Archetypes on the same test throws: paired t interval of the error difference, "level"
  when it includes 0 or when the difference is under :data:`POSITION_TOLERANCE_M`
  (:data:`VELOCITY_TOLERANCE_MPS`).

Per-trial records are the published ones (:func:`~catchsim_client.experiments.trial_data.compact`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from catchsim_client.experiments import stats
from catchsim_client.experiments.trial_data import GROUPS, Records, read_csv

ALPHA = 0.05
"""Level of every test on the page (two-sided, each test on its own)."""
POSITION_TOLERANCE_M = 1e-3
"""Release position errors closer than this are level, whatever the test says."""
VELOCITY_TOLERANCE_MPS = 1e-2
"""Release velocity errors closer than this are level, whatever the test says."""
ORACLE = "oracle"
ANY = "any"
"""Group value of records that hold for every value of the group (the snr study's oracle)."""

Match = dict[str, str]
Pair = tuple[tuple[str, ...], Match, Match]
CATCH6_PAIRS: tuple[Pair, ...] = (
    (("perception",), {"method": "anticipation"}, {"method": "classical"}),
    (("perception",), {"method": "fused"}, {"method": "anticipation"}),
    (("perception",), {"method": "fused"}, {"method": "classical"}),
)
"""The 6-DOF study's comparisons, under either protocol."""
PAIRS: dict[str, tuple[Pair, ...]] = {
    "anticipation": (
        (("qdot_max",), {"method": "anticipation"}, {"method": "classical"}),
        (("qdot_max",), {"method": "fused"}, {"method": "anticipation"}),
        (("qdot_max",), {"method": "fused"}, {"method": "classical"}),
        (("qdot_max",), {"method": "anticipation (test-selected)"}, {"method": "anticipation"}),
    ),
    "anticipation_dissertation": (
        (("qdot_max",), {"method": "anticipation"}, {"method": "classical"}),
        (("qdot_max",), {"method": "fused"}, {"method": "anticipation"}),
        (("qdot_max",), {"method": "anticipation (clean)"}, {"method": "anticipation"}),
    ),
    "joint_speed": (
        (("qdot_max",), {"method": "anticipation"}, {"method": "classical"}),
        (("qdot_max",), {"method": "fused"}, {"method": "anticipation"}),
        (("qdot_max",), {"method": "fused"}, {"method": "classical"}),
    ),
    "snr": (
        (("snr_db",), {"method": "anticipation"}, {"method": "classical"}),
        (("snr_db",), {"method": "fused"}, {"method": "anticipation"}),
        (("snr_db",), {"method": "fused"}, {"method": "classical"}),
    ),
    "switching": (
        (("samples",), {"method": "anticipation (switch k)"}, {"method": "classical (start m)"}),
        (
            ("samples",),
            {"method": "classical (start m)"},
            {"method": "classical (start m)", "samples": "5"},
        ),
        (
            ("samples",),
            {"method": "anticipation (switch k)"},
            {"method": "anticipation (switch k)", "samples": "10"},
        ),
        (
            (),
            {"method": "anticipation (switch k)", "samples": "10"},
            {"method": "classical (start m)", "samples": "30"},
        ),
        (
            (),
            {"method": "fused (no switch)", "samples": ANY},
            {"method": "anticipation (switch k)", "samples": "10"},
        ),
        (
            (),
            {"method": "fused (no switch)", "samples": ANY},
            {"method": "classical (start m)", "samples": "5"},
        ),
    ),
    "window": (((), {"L": "30"}, {"L": "20"}),),
    "clusters": (
        (
            ("feature", "assignment", "cluster"),
            {"method": "anticipation (cluster)"},
            {"method": "anticipation (all data)"},
        ),
        (
            ("feature", "assignment"),
            {"method": "anticipation (cluster)"},
            {"method": "anticipation (all data)"},
        ),
        (
            ("feature",),
            {"method": "anticipation (cluster)", "assignment": "observed"},
            {"method": "anticipation (cluster)", "assignment": "true"},
        ),
    ),
    "static_thrower": (
        (
            ("thrower",),
            {"method": "anticipation (static net)"},
            {"method": "anticipation (varied net)"},
        ),
        (("thrower",), {"method": "anticipation (static net)"}, {"method": "classical"}),
        (("thrower",), {"method": "anticipation (varied net)"}, {"method": "classical"}),
    ),
    "catch6": CATCH6_PAIRS,
    "catch6_dissertation": CATCH6_PAIRS,
    "catch6_ceilings": (
        (("perception",), {"method": "oracle_from_L"}, {"method": "oracle_from_m"}),
    ),
}
"""Per study: the columns that group the throws, and the two methods compared in each group.

A match may fix a group column itself (``samples = 5``): that method's records at that
value are compared with the other's in every group. A group with fewer columns than the
study's pools its throws (each throw once: ``clusters`` over its clusters)."""


def significance(p: float) -> str:
    """``significant`` below :data:`ALPHA`, else ``not significant``."""
    return "significant" if p < ALPHA else "not significant"


def outcomes(log: Records, match: Match) -> dict[int, bool]:
    """Trial number -> caught, of the records matching every column of ``match``."""
    return {
        int(r["trial"]): r["caught"] == "1"
        for r in log
        if all(r.get(k) == v for k, v in match.items())
    }


def paired(log: Records, first: Match, second: Match) -> tuple[list[bool], list[bool]]:
    """The two selections' outcomes on their common throws, in trial order ([] if either
    is empty).

    Raises
    ------
    ValueError
        If both are present but ran on different throws: they would not be paired.
    """
    a, b = outcomes(log, first), outcomes(log, second)
    if not a or not b:
        return [], []
    if a.keys() != b.keys():
        raise ValueError(f"{first} and {second}: {len(a)} and {len(b)} trials, not the same throws")
    order = sorted(a)
    return [a[t] for t in order], [b[t] for t in order]


def _groups(log: Records, group: Sequence[str]) -> list[Match]:
    values = dict.fromkeys(tuple(r[g] for g in group) for r in log)
    return [dict(zip(group, v, strict=True)) for v in values]


def _label(match: Match) -> str:
    return ", ".join(v if k == "method" else f"{k} = {v}" for k, v in match.items())


def _shown(column: str, where: Match, first: Match, second: Match) -> str:
    """A group column's cell in a paired row: its value, blank where the two methods' own
    labels fix it, ``all`` where the pair pools the column's values."""
    if column in where:
        return where[column]
    return "" if column in first or column in second else "all"


@dataclass(frozen=True)
class PairedTest:
    """One exact McNemar test of two selections of a study's records.

    Attributes
    ----------
    first, second : dict of str to str
        The full column values selecting each side's records (its group included).
    row : dict
        The page's table row (group cells, labels, n, difference, b, c, p, verdict).
    """

    first: Match
    second: Match
    row: dict[str, Any]


def paired_tests(name: str, log: Records) -> list[PairedTest]:
    """Exact McNemar tests of study ``name``'s compared methods (:data:`PAIRS`), group by
    group; pairs whose columns the records lack (an older run) are left out."""
    tests: list[PairedTest] = []
    columns = set(log[0]) if log else set()
    shown_groups = GROUPS.get(name, ())
    for group, first, second in PAIRS.get(name, ()):
        if not set(group) | set(first) | set(second) | set(shown_groups) <= columns:
            continue
        for where in _groups(log, group):
            one, two = {**where, **first}, {**where, **second}
            a, b = paired(log, one, two)
            if not a:
                continue
            test = stats.mcnemar(a, b)
            row = {
                **{g: _shown(g, where, first, second) for g in shown_groups},
                "first": _label(first),
                "second": _label(second),
                "n": len(a),
                "difference_points": round(100 * (sum(a) - sum(b)) / len(a), 1),
                "b": test.b,
                "c": test.c,
                "p": float(f"{test.p:.2g}"),
                "at 5 %": significance(test.p),
            }
            tests.append(PairedTest(one, two, row))
    return tests


def paired_rows(name: str, log: Records) -> list[dict[str, Any]]:
    """The page's table of :func:`paired_tests`."""
    return [t.row for t in paired_tests(name, log)]


def oracle_rows(name: str, log: Records) -> list[dict[str, Any]]:
    """Per group and method: the throws it caught that the oracle missed (``breaks``).

    The oracle's records are those of the same group, or of the group whose values are
    all ``any`` (an oracle that does not depend on the swept setting and ran once).
    Empty when the study has no oracle.
    """
    if not any(r["method"] == ORACLE for r in log):
        return []
    group = [g for g in GROUPS.get(name, ()) if g in log[0]]
    everywhere = {g: ANY for g in group}
    rows: list[dict[str, Any]] = []
    for where in _groups(log, group):
        oracle = {**where, "method": ORACLE}
        if not outcomes(log, oracle):
            oracle = {**everywhere, "method": ORACLE}
        methods = dict.fromkeys(
            r["method"]
            for r in log
            if r["method"] != ORACLE and all(r[g] == v for g, v in where.items())
        )
        for method in methods:
            a, o = paired(log, {**where, "method": method}, oracle)
            if not a:
                continue
            test = stats.mcnemar(a, o)
            rows.append(
                {
                    **where,
                    "method": method,
                    "n": len(a),
                    "method_caught": sum(a),
                    "oracle_caught": sum(o),
                    "breaks": test.b,
                    "oracle_only": test.c,
                    "p": float(f"{test.p:.2g}"),
                }
            )
    return rows


def oracle_summary(rows: Sequence[dict[str, Any]]) -> str:
    """One sentence: per method, the throws that broke the oracle over all groups."""
    per: dict[str, list[int]] = {}
    for r in rows:
        total = per.setdefault(str(r["method"]), [0, 0])
        total[0] += r["breaks"]
        total[1] += r["n"]
    broken = sum(b for b, _ in per.values())
    return (
        f"Oracle (empirical bound) broken on **{broken}** trial{'' if broken == 1 else 's'}, "
        "a throw counted once per "
        "group it ran in (caught by the method, missed by the oracle on the same throw): "
        + ", ".join(f"{m} {b} of {n}" for m, (b, n) in per.items())
        + "."
    )


def protocols(rows: Records) -> list[str]:
    """Values of a ``protocol`` column, ``clean`` first, else ``[""]`` (one protocol)."""
    if not rows or "protocol" not in rows[0]:
        return [""]
    found = list(dict.fromkeys(r["protocol"] for r in rows))
    return sorted(found, key=lambda p: (p != "clean", found.index(p)))


def difference_verdict(
    d: stats.PairedDifference, tolerance: float, first: str, second: str, unit: str
) -> str:
    """Verdict on ``first - second`` errors (lower is better) with its tolerance."""
    if d.low == d.high == 0.0:
        return "level (the same error on every throw)"
    if not d.significant:
        return "level within noise (not significant: the 95 % CI includes 0)"
    if abs(d.mean) < tolerance:
        return f"level (significant, but under the {unit} tolerance)"
    return f"{first if d.mean < 0 else second} better (significant, beyond the {unit} tolerance)"


ERRORS = (
    ("position_error_m", "position", POSITION_TOLERANCE_M, 1e3, "mm"),
    ("velocity_error_mps", "velocity", VELOCITY_TOLERANCE_MPS, 1.0, "m/s"),
)
"""Per-throw error columns of ``test_errors.csv``: name, tolerance, page scale and unit."""
ARCHETYPE_PAIRS = (("two", "one"), ("four", "two"), ("four", "one"))


def _per_throw(errors: Records, archetype: str, column: str) -> dict[int, float]:
    return {int(r["throw"]): float(r[column]) for r in errors if r["archetype"] == archetype}


def archetype_difference(
    errors: Records, first: str, second: str, column: str
) -> stats.PairedDifference | None:
    """Paired t interval of ``first - second`` on ``column`` over the common test throws,
    ``None`` when either archetype has no errors.

    Raises
    ------
    ValueError
        If the two archetypes' errors are not on the same throws.
    """
    a, b = _per_throw(errors, first, column), _per_throw(errors, second, column)
    if not a or not b:
        return None
    if a.keys() != b.keys():
        raise ValueError(f"test_errors.csv: {first} and {second} are not on the same throws")
    order = sorted(a)
    return stats.paired_difference([a[t] for t in order], [b[t] for t in order])


def _tolerance_text(tolerance: float, scale: float, unit: str) -> str:
    return f"{scale * tolerance:g} {unit}"


def archetype_rows(folder: Path) -> list[dict[str, Any]]:
    """Paired differences of the archetypes' per-throw test errors, per protocol."""
    if not (folder / "test_errors.csv").is_file():
        return []
    errors = read_csv(folder / "test_errors.csv")
    rows: list[dict[str, Any]] = []
    for protocol in protocols(errors):
        mine = [r for r in errors if r.get("protocol", "") == protocol]
        for first, second in ARCHETYPE_PAIRS:
            for column, error, tolerance, scale, unit in ERRORS:
                d = archetype_difference(mine, first, second, column)
                if d is None:
                    continue
                tol = _tolerance_text(tolerance, scale, unit)
                rows.append(
                    {
                        **({"protocol": protocol} if protocol else {}),
                        "error": error,
                        "first - second": f"{first} - {second}",
                        "n": d.n,
                        "mean": scale * d.mean,
                        "ci_low": scale * d.low,
                        "ci_high": scale * d.high,
                        "unit": unit,
                        "p": float(f"{d.p:.2g}"),
                        "tolerance": tol,
                        "verdict": difference_verdict(d, tolerance, first, second, tol),
                    }
                )
    return rows


def archetype_claim(folder: Path) -> list[str]:
    """ "Two networks beat one" on position error, per protocol: paired t-test over the
    test throws with the :data:`POSITION_TOLERANCE_M` tolerance."""
    summary = read_csv(folder / "mccv_summary.csv")
    errors = read_csv(folder / "test_errors.csv") if (folder / "test_errors.csv").is_file() else []
    tol = _tolerance_text(POSITION_TOLERANCE_M, 1e3, "mm")
    lines = []
    for protocol in protocols(summary):
        row = {r["archetype"]: r for r in summary if r.get("protocol", "") == protocol}
        one, two = (float(row[a]["position_error_m"]) for a in ("one", "two"))
        named = f" (selection protocol `{protocol}`)" if protocol else ""
        head = (
            f"- Two networks beat one{named}? Position error {two:.4f} m against {one:.4f} m "
            "(dissertation 2.44e-2 against 3.55e-2)"
        )
        mine = [r for r in errors if r.get("protocol", "") == protocol]
        d = archetype_difference(mine, "two", "one", "position_error_m") if mine else None
        if d is None:
            lines.append(f"{head}: **not tested** (no per-throw errors in `test_errors.csv`).")
            continue
        verdict = difference_verdict(d, POSITION_TOLERANCE_M, "two", "one", tol)
        lines.append(
            f"{head}: **{verdict}** (two - one = {1e3 * d.mean:+.2f} mm, 95 % CI "
            f"[{1e3 * d.low:+.2f}, {1e3 * d.high:+.2f}] mm, paired t-test over the {d.n} test "
            f"throws, p = {d.p:.2g}; tolerance {tol})."
        )
    return lines


def _rate(row: dict[str, str]) -> str:
    """``0.928 [0.903, 0.947], n = 500`` from a success-table row."""
    return (
        f"{float(row['success']):.3f} [{float(row['ci_low']):.3f}, {float(row['ci_high']):.3f}], "
        f"n = {row['n']}"
    )


def _overlap(first: dict[str, str], second: dict[str, str]) -> bool:
    """Whether two rows' 95 % Wilson intervals overlap."""
    return float(first["ci_low"]) <= float(second["ci_high"]) and float(second["ci_low"]) <= float(
        first["ci_high"]
    )


def _oracle_verdict(log: Records, where: Match, methods: Sequence[str]) -> str:
    """``oracle (empirical bound) above both: yes/no`` (at least as many catches as each
    method), with each paired test and the throws that break it."""
    oracle = outcomes(log, {**where, "method": ORACLE})
    if not oracle:
        return "oracle (empirical bound) above both: **not tested** (no oracle records)"
    parts, above, broken = [], True, set()
    for method in methods:
        o, m = paired(log, {**where, "method": ORACLE}, {**where, "method": method})
        caught = outcomes(log, {**where, "method": method})
        broken |= {t for t, c in caught.items() if c and not oracle[t]}
        test = stats.mcnemar(o, m)
        above &= sum(o) >= sum(m)
        parts.append(
            f"oracle - {method} = {100 * (sum(o) - sum(m)) / len(o):+.1f} points, "
            f"p = {test.p:.2g}, {significance(test.p)}"
        )
    return (
        f"oracle (empirical bound) above both: **{'yes' if above else 'no'}** "
        f"({len(broken)} {'trial breaks' if len(broken) == 1 else 'trials break'} it, "
        "caught by a method and missed by the oracle; " + "; ".join(parts) + ")"
    )


def claims(folder: Path, log: Records) -> list[str]:
    """The headline study's claims: the archetypes, then per joint speed anticipation
    against classical and the oracle above both, every rate with its 95 % Wilson interval.

    ``log`` is the study's published per-trial records.
    """
    lines = archetype_claim(folder)
    rows = read_csv(folder / "success.csv")
    for qdot in dict.fromkeys(r["qdot_max"] for r in rows):
        row = {r["method"]: r for r in rows if r["qdot_max"] == qdot}
        a, c = (float(row[m]["success"]) for m in ("anticipation", "classical"))
        rel = (a - c) / c if c else float("nan")
        intervals = (
            "the 95 % intervals overlap"
            if _overlap(row["anticipation"], row["classical"])
            else "outside each other's 95 % intervals"
        )
        where = {"qdot_max": qdot}
        first, second = paired(
            log, {**where, "method": "anticipation"}, {**where, "method": "classical"}
        )
        if first:
            test = stats.mcnemar(first, second)
            paired_text = (
                f"; paired on the same throws: {test.text()}, **{significance(test.p)}** at 5 %; "
                + _oracle_verdict(log, where, ("anticipation", "classical"))
            )
        else:
            paired_text = "; no per-trial records, so no paired test: **not tested**"
        lines.append(
            f"- At {float(qdot):g} rad/s: anticipation {_rate(row['anticipation'])}; classical "
            f"{_rate(row['classical'])}; oracle {_rate(row['oracle'])}. Anticipation - "
            f"classical = {100 * (a - c):+.1f} points ({100 * rel:+.1f} % relative), "
            f"{intervals}{paired_text}."
        )
    return lines
