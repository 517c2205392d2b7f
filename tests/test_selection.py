"""The two selection protocols: the rules on hand-made errors, the clean protocol's
blindness to the test targets, and the model cache keeping both protocols' models."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from catchsim_client.dataset import anticipation_arrays
from catchsim_client.experiments.cache import cached_dataset, cached_training
from catchsim_client.experiments.study_config import throw_distribution
from catchsim_client.predictors.mccv import run_mccv
from catchsim_client.predictors.selection import (
    best_folds,
    check_protocol,
    layouts_on_test,
    layouts_on_validation,
)

# (layouts 3, sub-networks 2, folds 3). Sub-network 0: layout 0 has the single best fold
# (0.10) but scatters (mean 0.50); layout 1 is steady (mean 0.30), the honest pick.
# Sub-network 1: layout 2 is best by both measures.
VAL_MSE = np.array(
    [
        [[0.10, 0.70, 0.70], [0.9, 0.9, 0.9]],
        [[0.31, 0.29, 0.30], [0.8, 0.8, 0.8]],
        [[0.40, 0.40, 0.40], [0.5, 0.2, 0.3]],
    ]
)


def test_best_fold_is_the_lowest_validation_error_of_each_layout() -> None:
    np.testing.assert_array_equal(best_folds(VAL_MSE), [[0, 0], [1, 0], [0, 1]])


def test_clean_layout_is_the_lowest_mean_not_the_best_of_k() -> None:
    best_of_k = VAL_MSE.min(axis=2).argmin(axis=0)
    np.testing.assert_array_equal(best_of_k, [0, 2])
    np.testing.assert_array_equal(layouts_on_validation(VAL_MSE), [1, 2])


def test_test_set_layout_is_the_lowest_test_error() -> None:
    test_mse = np.array([[0.2, 0.9], [0.5, 0.1], [0.3, 0.4]])
    np.testing.assert_array_equal(layouts_on_test(test_mse), [0, 1])


def test_ties_go_to_the_smallest_layout() -> None:
    np.testing.assert_array_equal(layouts_on_validation(np.ones((3, 1, 2))), [0])
    np.testing.assert_array_equal(layouts_on_test(np.ones((3, 1))), [0])


@pytest.mark.parametrize(
    ("rule", "bad"),
    [
        (layouts_on_validation, np.ones((2, 2))),
        (layouts_on_validation, np.ones((0, 2, 3))),
        (best_folds, np.full((2, 1, 3), np.nan)),
        (layouts_on_test, np.ones((2, 2, 1))),
        (layouts_on_test, np.array([[0.1], [np.nan]])),
    ],
)
def test_rules_reject_bad_errors(rule, bad) -> None:
    with pytest.raises(ValueError):
        rule(bad)


def test_unknown_protocol_is_refused() -> None:
    assert check_protocol("test") == "test"
    with pytest.raises(ValueError, match="clean"):
        check_protocol("best")


def test_clean_protocol_never_reads_the_test_targets(linear_throws: Callable) -> None:
    """With every test target NaN the clean protocol still selects, exactly as with the
    real targets; the dissertation's protocol, which selects on the test set, cannot."""
    Xc, Yc = linear_throws(120, 7)
    Xt, Yt = linear_throws(60, 8)
    sweep = {"archetype": "two", "neurons": [2, 4, 6], "folds": 3, "max_iter": 150}
    real = run_mccv(Xc, Yc, Xt, Yt, **sweep)
    blind = run_mccv(Xc, Yc, Xt, np.full_like(Yt, np.nan), **sweep)

    assert blind.best_layout == real.best_layout
    np.testing.assert_array_equal(blind.best_fold, real.best_fold)
    np.testing.assert_array_equal(blind.best_model.predict(Xt), real.best_model.predict(Xt))
    assert np.isfinite(list(real.test_errors.values())).all()
    # The test set was touched once, for the report: with no targets there is no error.
    assert np.isnan(blind.test_errors["position_error"])

    assert real.test_selected_layout is not None and real.test_selected_model is not None
    assert np.isnan(blind.test_mse).all()
    assert blind.test_selected_layout is None and blind.test_selected_model is None
    with pytest.raises(ValueError, match="NaN"):
        layouts_on_test(blind.test_mse)
    assert not any(r["selected_test"] for r in blind.to_rows())


def test_cached_training_keeps_both_protocols(tmp_path: Path) -> None:
    dist, _ = throw_distribution()
    cv = cached_dataset(tmp_path, 80, 1, dist, (35.0, 45.0))
    test = cached_dataset(tmp_path, 40, 2, dist, (35.0, 45.0))
    sweep = {"neurons": (2, 3, 4), "folds": 2, "max_iter": 40, "patience": 10, "seed": 4}
    trained = cached_training(tmp_path, cv, test, "two", 20, sweep, workers=1)
    (folder,) = (tmp_path / "models").iterdir()
    assert {p.name for p in folder.iterdir()} == {
        "model_clean.npz",
        "model_test.npz",
        "summary.json",
    }
    assert set(json.loads((folder / "summary.json").read_text())["protocols"]) == {
        "clean",
        "test",
    }
    loaded = cached_training(tmp_path, cv, test, "two", 20, sweep, workers=1, selection="test")
    assert trained.selection == "clean" and loaded.selection == "test"
    X, _ = anticipation_arrays(test, 20)
    for protocol in ("clean", "test"):
        a, b = trained.protocols[protocol], loaded.protocols[protocol]
        assert a.best_layout == b.best_layout and a.test_errors == b.test_errors
        np.testing.assert_array_equal(a.model.predict(X), b.model.predict(X))
        assert b.model.metadata["selection"] == protocol
        assert b.model.metadata["layouts"] == b.best_layout
        picked = {r["subnet"]: r["neurons"] for r in loaded.using(protocol).selected_rows()}
        assert picked == b.best_layout
    np.testing.assert_array_equal(
        loaded.model.predict(X), trained.protocols["test"].model.predict(X)
    )
    assert loaded.using("clean").test_errors == trained.test_errors
    assert loaded.rows == trained.rows
    with pytest.raises(ValueError):
        cached_training(tmp_path, cv, test, "two", 20, sweep, workers=1, selection="best")
