"""The 3R catching study over the real server: determinism over the wire, the oracle catches,
and the release is found in the tracker samples."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from catchsim_client.cli import main
from catchsim_client.experiments.server_trial import ReleaseDetector


def _quick(tmp: Path, name: str) -> Path:
    out = tmp / name
    argv = ["experiment", "server_catch", "--quick", "--seed", "0", "--trials", "4"]
    # one cache: the second run loads the networks the first trained, so the comparison
    # is of the server runs
    assert main([*argv, "--out", str(out), "--cache", str(tmp / "cache")]) == 0
    return out


def test_quick_server_catch_is_deterministic_and_the_oracle_catches(tmp_path: Path) -> None:
    a, b = _quick(tmp_path, "a"), _quick(tmp_path, "b")
    assert (a / "trials.csv").read_bytes() == (b / "trials.csv").read_bytes()
    with (a / "trials.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    methods = {r["method"] for r in rows}
    assert methods == {"classical", "anticipation", "anticipation_fit", "fused", "oracle"}
    assert len(rows) == 20
    oracle_inside = [r for r in rows if r["method"] == "oracle" and r["inside_aim"] == "1"]
    assert any(r["caught"] == "1" for r in oracle_inside)
    assert (a / "trial_path.png").stat().st_size > 0
    with (a / "success.csv").open() as fh:
        table = list(csv.DictReader(fh))
    for row in table:
        n, caught = int(row["n"]), int(row["caught"])
        assert n == 4 and float(row["ci_low"]) <= caught / n <= float(row["ci_high"])


def _sample(hand: np.ndarray, ball: np.ndarray, velocity: np.ndarray) -> dict:
    return {
        "hand": hand.tolist(),
        "ball": ball.tolist(),
        "hand_valid": True,
        "ball_valid": True,
        "ball_velocity": velocity.tolist(),
    }


@pytest.mark.parametrize("growing", [False, True])
def test_release_detector_finds_the_release_within_a_few_samples(growing: bool) -> None:
    """Against steady noise (the mean-square SNR rule) and against noise that grows from
    nothing as the hand starts to move (the running variance, the default rule)."""
    rng = np.random.default_rng(4)
    release, speed, dt = 0.5, np.array([-5.5, 0.0, 1.0]), 0.01
    detector = ReleaseDetector()
    point = np.array([3.5, 0.0, 1.6])
    for k in range(100):
        t = k * dt
        sigma = 0.003 * min(t / release, 1.0) ** 2 if growing else 0.02
        ball = point + (max(t - release, 0.0) * speed)
        detector.add(
            t,
            _sample(
                point + sigma * rng.standard_normal(3), ball + sigma * rng.standard_normal(3), speed
            ),
        )
    assert detector.release_time is not None
    assert release < detector.detected_at <= release + 0.06
    assert abs(detector.release_time - release) < 0.02
