"""The 3R studies: fixed-seed reproducibility, the studies' throws, observable clusters, the
dataset cache and the oracle's near-miss rule."""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
import pytest

from catchsim_client.cli import main
from catchsim_client.control.oracle import BoundOracle
from catchsim_client.control.sim3r import simulate_trial
from catchsim_client.control.strategies import OraclePredictor
from catchsim_client.control.trial import Trial
from catchsim_client.dataset import generate
from catchsim_client.experiments import claims
from catchsim_client.experiments.cache import cached_dataset
from catchsim_client.experiments.clusters import landing_points
from catchsim_client.experiments.stats import mcnemar, paired_difference, wilson_interval
from catchsim_client.experiments.study_config import (
    TRIAL_STREAMS,
    StudyConfig,
    add_common_arguments,
    config_from_args,
    describe,
    throw_distribution,
)
from catchsim_client.experiments.trial_data import compact
from catchsim_client.predictors.parabola import Parabola


def _quick(tmp: Path, name: str, seed: int) -> Path:
    out = tmp / name
    argv = ["experiment", "anticipation", "--quick", "--seed", str(seed), "--out", str(out)]
    argv += ["--cache", str(tmp / f"cache_{name}"), "--trials", "12", "--also-qdot"]
    assert main(argv) == 0
    return out


def test_quick_anticipation_is_reproducible(tmp_path: Path) -> None:
    # Separate caches, so the second run trains and simulates again instead of reloading.
    a, b = _quick(tmp_path, "a", 7), _quick(tmp_path, "b", 7)
    for name in ("success.csv", "table_3_1_one.csv", "table_3_2_two.csv", "trials.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    with (a / "success.csv").open() as fh:
        table = list(csv.DictReader(fh))
    rows = {r["method"]: float(r["success"]) for r in table}
    with (a / "mccv_summary.csv").open() as fh:
        layouts = {
            r["protocol"]: r["best_layout"] for r in csv.DictReader(fh) if r["archetype"] == "two"
        }
    # the dissertation's protocol gets a row of its own when it chose another network
    extra = {"anticipation (test-selected)"} if layouts["test"] != layouts["clean"] else set()
    assert set(rows) == {"classical", "anticipation", "oracle", "fused"} | extra
    assert rows["oracle"] >= max(rows["classical"], rows["anticipation"])
    for r in table:
        n, caught = int(r["n"]), int(r["caught"])
        assert n == 12
        assert (float(r["ci_low"]), float(r["ci_high"])) == wilson_interval(caught, n)
    with (a / "trials.csv").open() as fh:
        log = list(csv.DictReader(fh))
    assert list(log[0]) == ["qdot_max", "method", "trial", "seed", "caught"]
    for r in table:
        mine = [t for t in log if t["method"] == r["method"]]
        assert len(mine) == 12 and sum(t["caught"] == "1" for t in mine) == int(r["caught"])
    # The throw seeds are the dataset's, in trial order.
    dist, _ = throw_distribution()
    seeds = generate(12, StudyConfig(seed=7).seeds["trials"], dist, 40.0).seeds
    assert [int(t["seed"]) for t in log[:12]] == [int(x) for x in seeds]
    # The page computes the paired test and the archetype comparison from these files.
    lines = claims.claims(a, compact("anticipation", a))
    archetypes = [line for line in lines if line.startswith("- Two networks beat one")]
    rates = [line for line in lines if line.startswith("- At 3 rad/s")]
    assert [("`clean`" in a, "`test`" in a) for a in archetypes] == [(True, False), (False, True)]
    assert all("paired t-test over the 100 test throws" in a for a in archetypes)
    assert len(rates) == 1 and "exact McNemar p" in rates[0] and "n = 12" in rates[0]


def test_chapter4_studies_catch_on_throws_of_their_own() -> None:
    parser = argparse.ArgumentParser()
    add_common_arguments(parser)
    args = parser.parse_args([])
    args.seed, args.quick = 2, False
    seeds = {name: config_from_args(args, name).seeds for name in TRIAL_STREAMS}
    head = seeds["anticipation"]
    assert head == {"cv": 2001, "test": 2002, "trials": 2003, "mccv": 2004}
    chapter4 = ("snr", "switching", "joint_speed", "window", "clusters", "static_thrower")
    trials = [seeds[n]["trials"] for n in chapter4]
    # Apart from each other, from the headline's, from the fused method's calibration
    # throws (+ 5) and from the next base seed's data.
    assert len(set(trials)) == len(trials)
    assert set(trials).isdisjoint({2001, 2002, 2003, 2004, 2005})
    assert all(2000 < t < 3000 for t in trials)
    # The networks' data are shared.
    for name in chapter4:
        assert {k: v for k, v in seeds[name].items() if k != "trials"} == {
            k: v for k, v in head.items() if k != "trials"
        }
    with pytest.raises(ValueError, match="no catching-throw stream"):
        config_from_args(args, "no_such_study")


def test_clusters_landing_point_of_a_release_is_the_throwers() -> None:
    dist, _ = throw_distribution()
    ds = generate(25, 11, dist, 40.0)
    np.testing.assert_allclose(landing_points(ds.release), ds.landing[:, :2], atol=1e-9)


@pytest.mark.slow
def test_quick_clusters_assigns_by_truth_and_by_prediction(tmp_path: Path) -> None:
    out = tmp_path / "clusters"
    argv = ["experiment", "clusters", "--quick", "--out", str(out), "--cache"]
    assert main([*argv, str(tmp_path / "cache"), "--trials", "12", "--workers", "1"]) == 0
    with (out / "clusters.csv").open() as fh:
        table = list(csv.DictReader(fh))
    with (out / "trials.csv").open() as fh:
        log = list(csv.DictReader(fh))
    assert (
        {r["assignment"] for r in table} == {r["assignment"] for r in log} == {"true", "observed"}
    )
    true_cluster = {
        (r["feature"], r["trial"]): r["cluster"]
        for r in log
        if r["assignment"] == "true" and r["method"] == "classical"
    }
    for feature in ("release_velocity", "landing_point"):
        for assignment in ("true", "observed"):
            mine = [
                r
                for r in log
                if (r["feature"], r["assignment"], r["method"])
                == (feature, assignment, "classical")
            ]
            # Every throw once, under its study-wide number, in one cluster.
            assert sorted(int(r["trial"]) for r in mine) == list(range(12))
            for row in (
                r for r in table if (r["feature"], r["assignment"]) == (feature, assignment)
            ):
                here = [r for r in mine if r["cluster"] == row["cluster"]]
                moved = sum(true_cluster[feature, r["trial"]] != row["cluster"] for r in here)
                assert int(row["n"]) == len(here)
                assert int(row["other_true_cluster"]) == moved
    assert (out / "clusters.png").is_file()


def test_wilson_interval_matches_textbook_values() -> None:
    # Wilson (1927) score interval, z = 1.96: 0/10 -> [0, 0.2775], 5/10 -> [0.2366, 0.7634]
    # (e.g. Brown, Cai and DasGupta 2001; Newcombe 1998 table I).
    low, high = wilson_interval(0, 10)
    assert low == 0.0 and abs(high - 0.2775) < 5e-5
    low, high = wilson_interval(5, 10)
    assert abs(low - 0.2366) < 5e-5 and abs(high - 0.7634) < 5e-5
    for caught in range(11):
        low, high = wilson_interval(caught, 10)
        assert 0.0 <= low <= caught / 10 <= high <= 1.0


def test_wilson_interval_rejects_impossible_counts() -> None:
    with pytest.raises(ValueError, match="caught"):
        wilson_interval(11, 10)
    with pytest.raises(ValueError, match="n:"):
        wilson_interval(0, 0)


def test_mcnemar_counts_discordant_pairs_and_exact_p() -> None:
    # 10 throws: both catch 4, only the first catches 5, only the second catches 1.
    first = [1] * 4 + [1] * 5 + [0] * 1
    second = [1] * 4 + [0] * 5 + [1] * 1
    test = mcnemar(first, second)
    assert (test.b, test.c) == (5, 1)
    # Two-sided exact: 2 * P(X <= 1 | 6, 0.5) = 2 * 7 / 64.
    assert abs(test.p - 14 / 64) < 1e-12
    assert mcnemar([1, 0], [1, 0]).p == 1.0
    with pytest.raises(ValueError, match="second"):
        mcnemar([1, 0], [1])


def test_paired_difference_sees_a_shift_the_scatter_hides() -> None:
    rng = np.random.default_rng(3)
    base = rng.uniform(0.05, 0.15, 200)
    # A 2 mm shift under 1 mm scatter is clear although the throws spread over 100 mm.
    shifted = paired_difference(base + 0.002 + rng.normal(0, 0.001, 200), base)
    assert shifted.significant and shifted.low < 0.002 < shifted.high
    noise = paired_difference(base + rng.normal(0, 0.01, 200), base)
    assert not noise.significant and noise.low < noise.mean < noise.high
    with pytest.raises(ValueError, match="second"):
        paired_difference([0.1, 0.2], [0.1])
    # Identical predictors: no scatter, no t-test; the interval is the difference itself.
    same = paired_difference(base, base)
    assert (same.mean, same.low, same.high, same.p) == (0.0, 0.0, 0.0, 1.0)
    assert not same.significant
    offset = paired_difference([2.0, 3.0, 5.0], [1.0, 2.0, 4.0])
    assert (offset.low, offset.high, offset.p) == (1.0, 1.0, 0.0) and offset.significant


def test_dataset_cache_keys_on_parameters(tmp_path: Path) -> None:
    dist, _ = throw_distribution()
    first = cached_dataset(tmp_path, 5, 1, dist, 40.0)
    again = cached_dataset(tmp_path, 5, 1, dist, 40.0)
    other = cached_dataset(tmp_path, 5, 2, dist, 40.0)
    old = cached_dataset(tmp_path, 5, 1, dist, 40.0, noise="dissertation")
    np.testing.assert_array_equal(first.flight, again.flight)
    assert not np.array_equal(first.release, other.release)
    assert first.noise["setting"] == "sensor" and old.noise["setting"] == "dissertation"
    assert not np.array_equal(first.flight, old.flight)
    assert len(list((tmp_path / "datasets").iterdir())) == 3


def test_the_noise_flag_reaches_the_study_config_and_its_description() -> None:
    parser = argparse.ArgumentParser()
    add_common_arguments(parser)
    configs = {}
    for argv in ([], ["--noise", "dissertation"]):
        args = parser.parse_args(argv)
        args.seed, args.quick = 0, False
        configs[tuple(argv)] = config_from_args(args)
    assert configs[()].noise == "sensor" and "variance" in describe(configs[()], "here")
    old = configs[("--noise", "dissertation")]
    assert old.noise == "dissertation" and "mean square" in describe(old, "here")
    with pytest.raises(ValueError, match="sensor"):
        StudyConfig(noise="camera")  # type: ignore[arg-type]
    with pytest.raises(SystemExit):
        parser.parse_args(["--noise", "camera"])


def _grazing_trial(offset: float) -> Trial:
    """A ball crossing sideways in front of the shoulder, ``0.6 + offset`` m away."""
    vz = 9.810665 * 0.25  # at shoulder height (1.1 m) when it passes y = 0 at t = 0.5 s
    truth = Parabola.from_release([0.6 + offset, -1.5, 1.1], [0.0, 3.0, vz], 0.0)
    t = np.arange(1, int(truth.time_at_height(0.0) * 100)) / 100.0
    return Trial(truth, 0.0, np.zeros((0, 6)), np.zeros(0), truth.position(t), t)


def test_bound_oracle_catches_a_near_miss_the_plain_oracle_cannot() -> None:
    trial = _grazing_trial(0.03)
    assert not simulate_trial(trial, OraclePredictor()).success
    result = simulate_trial(trial, BoundOracle())
    assert result.success
    assert np.linalg.norm(result.target[-1] - [0.6, 0.0, 1.1]) < 0.02


def test_bound_oracle_leaves_out_of_radius_misses_alone() -> None:
    trial = _grazing_trial(0.2)
    result = simulate_trial(trial, BoundOracle())
    assert not result.success
    assert np.isnan(result.start_time)
