"""The results page on hand-made study folders: each claim's verdict with its test (a
significant and a non-significant case, so a verdict can fail), the oracle's breaks, the
published per-trial records and the README's recomputation of a paired test."""

from __future__ import annotations

import csv
import json
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from catchsim_client.experiments import claims, results_page
from catchsim_client.experiments.stats import wilson_interval
from catchsim_client.experiments.study_config import StudyConfig, throw_distribution, write_config
from catchsim_client.experiments.trial_data import compact, read_csv, write_records

N = 40
"""Throws of every hand-made group."""


def _write(path: Path, rows: Sequence[dict[str, object]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)


def _study(
    folder: Path,
    caught: dict[tuple[str, str], set[int]],
    group: str = "qdot_max",
    stream: int = 0,
) -> None:
    """``trials.csv``, ``success.csv`` and ``config.json`` of a study whose throws ``0..N-1``
    were caught as ``caught[group value, method]`` says; throw i has seed ``1000 stream + i``."""
    log, table = [], []
    for (value, method), hits in caught.items():
        log += [
            {
                group: value,
                "method": method,
                "trial": i,
                "seed": 1000 * stream + i,
                "caught": int(i in hits),
            }
            for i in range(N)
        ]
        low, high = wilson_interval(len(hits), N)
        table.append(
            {
                group: value,
                "method": method,
                "n": N,
                "caught": len(hits),
                "success": len(hits) / N,
                "ci_low": low,
                "ci_high": high,
            }
        )
    _write(folder / "trials.csv", log)
    _write(folder / "success.csv", table)
    dist, source = throw_distribution()
    write_config(StudyConfig(trials_stream=stream), dist, source, folder)


def _errors(
    folder: Path, shift_m: dict[str, float], spread_m: float, protocols: Sequence[str] = ("",)
) -> None:
    """``mccv_summary.csv`` and ``test_errors.csv``: per protocol, two's position error is
    one's plus ``shift_m[protocol]`` plus an alternating +-``spread_m`` (mean exactly the
    shift); four equals two."""
    base = np.linspace(0.05, 0.15, 2 * N)
    wobble = spread_m * np.where(np.arange(base.size) % 2 == 0, 1.0, -1.0)
    errors, summary = [], []
    for protocol in protocols:
        tag = {"protocol": protocol} if protocol else {}
        per = {"one": base, "two": base + shift_m[protocol] + wobble}
        per["four"] = per["two"]
        for archetype, values in per.items():
            errors += [
                {
                    **tag,
                    "archetype": archetype,
                    "throw": i,
                    "position_error_m": v,
                    "velocity_error_mps": 0.4,
                }
                for i, v in enumerate(values)
            ]
            summary.append(
                {
                    **tag,
                    "archetype": archetype,
                    "best_layout": f"all {19 if archetype == 'one' else 5}",
                    "position_error_m": float(values.mean()),
                }
            )
    _write(folder / "test_errors.csv", errors)
    _write(folder / "mccv_summary.csv", summary)


def _headline(folder: Path, only_anticipation: set[int], oracle: set[int]) -> None:
    """Classical catches throws 0..17; anticipation those and ``only_anticipation``."""
    classical = set(range(18))
    _study(
        folder,
        {
            ("3.0", "classical"): classical,
            ("3.0", "anticipation"): classical | only_anticipation,
            ("3.0", "oracle"): oracle,
        },
    )


def test_results_claims_significant_gain_and_oracle_above(tmp_path: Path) -> None:
    head = tmp_path / "anticipation"
    _headline(head, set(range(18, 38)), set(range(N)))
    _errors(head, {"": -0.005}, 1e-4)
    lines = claims.claims(head, compact("anticipation", head))
    assert "**two better (significant, beyond the 1 mm tolerance)**" in lines[0]
    assert "two - one = -5.00 mm" in lines[0]
    # b = 20, c = 0: p = 2 / 2^20.
    assert "b = 20, c = 0, exact McNemar p = 1.9e-06, **significant**" in lines[1]
    assert "0.950 [0.835, 0.986], n = 40" in lines[1]  # anticipation, 38 of 40
    assert "above both: **yes** (0 trials break it" in lines[1]


def test_results_claims_not_significant_and_oracle_broken(tmp_path: Path) -> None:
    head = tmp_path / "anticipation"
    # Anticipation alone catches 31 and 32, classical alone none: b = 2, c = 0, p = 0.5.
    # The oracle misses 32 and 17 (which both methods caught): three breaks of two throws.
    _headline(head, {31, 32}, (set(range(N)) - {17, 32}))
    _errors(head, {"": 0.0}, 0.01)
    lines = claims.claims(head, compact("anticipation", head))
    assert "**level within noise (not significant: the 95 % CI includes 0)**" in lines[0]
    assert "b = 2, c = 0, exact McNemar p = 0.5, **not significant**" in lines[1]
    assert "above both: **yes** (2 trials break it" in lines[1]
    # Now below anticipation's 20: the verdict turns.
    _headline(head, set(range(18, 38)), set(range(19)))
    lines = claims.claims(head, compact("anticipation", head))
    assert "above both: **no** (19 trials break it" in lines[1]


def test_results_archetype_claim_tolerance_and_protocols(tmp_path: Path) -> None:
    # The file lists "test" first; the page reports "clean" first. Under "test" two is
    # 0.2 mm better with a tiny scatter: significant, yet under the 1 mm tolerance.
    _errors(tmp_path, {"test": -2e-4, "clean": -0.005}, 1e-5, protocols=("test", "clean"))
    lines = claims.archetype_claim(tmp_path)
    assert len(lines) == 2
    assert "`clean`" in lines[0] and "two better" in lines[0]
    assert "`test`" in lines[1]
    assert "**level (significant, but under the 1 mm tolerance)**" in lines[1]
    rows = claims.archetype_rows(tmp_path)
    assert [r["protocol"] for r in rows[:2]] == ["clean", "clean"]
    (tmp_path / "test_errors.csv").unlink()
    assert all("**not tested**" in line for line in claims.archetype_claim(tmp_path))


def test_results_paired_rows_cover_pairs_and_refuse_unpaired_throws(tmp_path: Path) -> None:
    speeds = tmp_path / "joint_speed"
    _study(
        speeds,
        {
            ("1.0", "classical"): set(range(5)),
            ("1.0", "anticipation"): set(range(25)),
            ("1.0", "oracle"): set(range(30)),
            ("6.0", "classical"): set(range(30)),
            ("6.0", "anticipation"): set(range(31)),
            ("6.0", "oracle"): set(range(30)),
        },
        stream=3,
    )
    log = compact("joint_speed", speeds)
    rows = {r["qdot_max"]: r for r in claims.paired_rows("joint_speed", log)}
    assert (rows["1.0"]["b"], rows["1.0"]["c"], rows["1.0"]["at 5 %"]) == (20, 0, "significant")
    assert (rows["6.0"]["b"], rows["6.0"]["at 5 %"]) == (1, "not significant")
    breaks = {
        (r["qdot_max"], r["method"]): r["breaks"] for r in claims.oracle_rows("joint_speed", log)
    }
    assert breaks == {
        ("1.0", "classical"): 0,
        ("1.0", "anticipation"): 0,
        ("6.0", "classical"): 0,
        ("6.0", "anticipation"): 1,
    }
    with pytest.raises(ValueError, match="not the same throws"):
        claims.paired(
            log[:-1],
            {"qdot_max": "6.0", "method": "anticipation"},
            {"qdot_max": "6.0", "method": "oracle"},
        )


def test_results_page_publishes_records_and_the_readme_recomputes_its_test(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    source, out = tmp_path / "results", tmp_path / "docs"
    _headline(source / "anticipation", set(range(18, 38)), set(range(N)) - {37})
    _errors(source / "anticipation", {"": -0.005}, 1e-4)
    _study(
        source / "joint_speed",
        {
            ("3.0", "classical"): set(range(20)),
            ("3.0", "anticipation"): set(range(23)),
            ("3.0", "oracle"): set(range(22)),
        },
        stream=3,
    )
    page = results_page.render(source, out)
    for name in ("anticipation", "joint_speed"):
        with (out / "data" / f"{name}_trials.csv").open() as fh:
            assert fh.readline().strip() == "qdot_max,method,trial,seed,caught"
    assert "Oracle (empirical bound) broken on **1** trial," in page  # anticipation's 37
    assert "anticipation 1 of 40" in page  # joint_speed: the oracle missed 22
    assert "**disjoint from the headline's** (no throw seed in common)" in page
    assert "joint_speed 33 (0 of its 40 throws shared)" in page
    assert "for one network this run picked 19 neurons, not the dissertation's 5" in page
    readme = (out / "data" / "README.md").read_text()
    (code,) = re.findall(r"```python\n(.*?)```", readme, re.S)
    monkeypatch.chdir(out / "data")
    exec(compile(code, "README.md", "exec"), {})
    printed = capsys.readouterr().out.strip()
    assert printed == "b = 20, c = 0, exact McNemar p = 1.9e-06"
    assert f"It prints `{printed}`" in readme
    # The headline's throws again under a chapter-4 name: not disjoint.
    _study(source / "snr", {("40.0", "classical"): set(range(3))}, group="snr_db")
    assert "**not all shown disjoint" in results_page.render(source, out)
    assert json.loads((source / "snr" / "config.json").read_text())["seeds"]["trials"] == 3


def test_results_records_gzip_above_the_threshold(tmp_path: Path) -> None:
    records = [{"method": "a", "trial": str(i), "seed": "7", "caught": "1"} for i in range(50)]
    plain = write_records(records, tmp_path / "s_trials.csv")
    assert plain.name == "s_trials.csv" and read_csv(plain) == records
    packed = write_records(records, tmp_path / "s_trials.csv", gzip_above=100)
    assert packed.name == "s_trials.csv.gz" and read_csv(packed) == records
    assert not plain.exists()
