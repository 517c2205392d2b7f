"""The 3R studies: fixed-seed reproducibility, the dataset cache and the oracle's near-miss rule."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from catchsim_client.cli import main
from catchsim_client.control.oracle import BoundOracle
from catchsim_client.control.sim3r import simulate_trial
from catchsim_client.control.strategies import OraclePredictor
from catchsim_client.control.trial import Trial
from catchsim_client.experiments import common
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
        rows = {r["method"]: float(r["success"]) for r in csv.DictReader(fh)}
    assert set(rows) == {"classical", "anticipation", "oracle"}
    assert rows["oracle"] >= max(rows["classical"], rows["anticipation"])


def test_dataset_cache_keys_on_parameters(tmp_path: Path) -> None:
    dist, _ = common.throw_distribution()
    first = common.cached_dataset(tmp_path, 5, 1, dist, 40.0)
    again = common.cached_dataset(tmp_path, 5, 1, dist, 40.0)
    other = common.cached_dataset(tmp_path, 5, 2, dist, 40.0)
    np.testing.assert_array_equal(first.flight, again.flight)
    assert not np.array_equal(first.release, other.release)
    assert len(list((tmp_path / "datasets").iterdir())) == 2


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
