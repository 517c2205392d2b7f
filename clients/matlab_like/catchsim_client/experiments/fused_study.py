"""The fused estimator's own study: consistency, catch-point error over time, the comparisons.

``catchsim experiment fused --out results/fused [--from results] [--quick]``:

1. **Consistency.** The prior covariance (held-out residuals,
   :mod:`~catchsim_client.experiments.fused_method`) against the network's errors on the
   500 test throws: the mean normalised estimation error squared (NEES) and its 95 %
   chi-square band, for the covariance used and two other choices; and the posterior's
   NEES on the catching trials (40 dB) after 1, 3, 5, 10 and 30 flight samples.
2. **Catch-point error against time since release**, on the catching trials: for the
   classical fit (start m), the anticipation network alone (no switch), the
   anticipation method with its switch to the fit (switch k) and the fused estimator,
   the distance from the true catch point (the true flight's point nearest the
   shoulder) to the predicted path, every 10 ms from the release to 0.3 s after; median
   and interquartile band in ``catch_point_error.png``, numbers in
   ``catch_point_error.{csv,md}``, and the paired comparison at 0.1 s.
3. **Comparisons**, when ``--from`` holds the anticipation and SNR studies' outputs (run
   with the fused method): per joint speed and per SNR, fused against the better of
   anticipation and classical, with 95 % Wilson intervals and exact McNemar tests on the
   same throws, and the share of the gap to the oracle the fused method closes.

Writes ``consistency.{csv,md}``, ``posterior_nees.{csv,md}``, ``catch_point_error.*``,
``error_at_0.1s.{csv,md}``, ``comparison.{csv,md}``, ``summary.json`` and
``config.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from catchsim_client.control.arm3r import Arm3R
from catchsim_client.control.strategies import (
    AnticipationStrategy,
    ClassicalStrategy,
    FusedStrategy,
    Strategy,
)
from catchsim_client.control.trial import Trial
from catchsim_client.dataset import anticipation_arrays
from catchsim_client.experiments import stats
from catchsim_client.experiments.figures import legend_outside, new_figure, save_figure
from catchsim_client.experiments.fused_method import fused_strategy, prior_covariance
from catchsim_client.experiments.kinematic_trials import FNNRelease
from catchsim_client.experiments.study import begin
from catchsim_client.experiments.study_config import add_common_arguments
from catchsim_client.experiments.tables import write_table
from catchsim_client.experiments.trial_data import read_csv
from catchsim_client.predictors.parabola import Parabola

TIMES = np.round(np.arange(0.0, 0.301, 0.01), 3)
"""Times since release (s) at which the predictions are compared."""
AT = 0.1
"""The time since release (s) of the headline error comparison."""
NEES_SAMPLES = (1, 3, 5, 10, 30)
PATH_DT = 2e-3
"""Sampling of a predicted path, s (the catch-point search's step)."""
HORIZON = 2.0
"""How far ahead a predicted path is followed, s."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``catchsim experiment fused``."""
    add_common_arguments(parser)
    parser.add_argument(
        "--from",
        dest="source",
        default=None,
        help="folder holding anticipation/ and snr/ outputs to compare (optional)",
    )


def _nees(err: NDArray[np.float64], cov: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per-row ``e^T P^-1 e`` of errors (N, d) against one covariance or one per row."""
    if cov.ndim == 2:
        return np.einsum("ki,ij,kj->k", err, np.linalg.inv(cov), err)
    return np.einsum("ki,kij,kj->k", err, np.linalg.inv(cov), err)


def _band(n: int, dof: int) -> tuple[float, float]:
    """95 % band of a mean of ``n`` chi-square(dof) values."""
    return (chi2.ppf(0.025, n * dof) / n, chi2.ppf(0.975, n * dof) / n)


def nees_row(name: str, nees: NDArray[np.float64], dof: int = 6, **columns: Any) -> dict[str, Any]:
    """Mean NEES, its band and verdict, and the tail share beyond the 99 % quantile."""
    low, high = _band(len(nees), dof)
    mean = float(np.mean(nees))
    return {
        **columns,
        "covariance": name,
        "n": len(nees),
        "mean_nees": mean,
        "band_low": low,
        "band_high": high,
        "within": bool(low <= mean <= high),
        "median_nees": float(np.median(nees)),
        "median_expected": float(chi2.ppf(0.5, dof)),
        "beyond_99pct": float(np.mean(nees > chi2.ppf(0.99, dof))),
    }


def consistency_rows(
    covariances: dict[str, NDArray[np.float64]], errors: NDArray[np.float64]
) -> list[dict[str, Any]]:
    """The prior's NEES on the test throws under each candidate covariance."""
    return [nees_row(name, _nees(errors, cov)) for name, cov in covariances.items()]


def _state_at(truth: Parabola, t: float) -> NDArray[np.float64]:
    return np.concatenate([truth.position(t), truth.velocity(t)])


def posterior_nees_rows(fused: FusedStrategy, trials: list[Trial]) -> list[dict[str, Any]]:
    """The posterior's NEES after ``NEES_SAMPLES`` flight samples, over the trials."""
    rows = []
    for n in NEES_SAMPLES:
        values = []
        for trial in trials:
            if len(trial.flight_t) < n:
                continue
            obs = trial.observations(float(trial.flight_t[n - 1]))
            post = fused.posterior(obs)
            if post is None:
                continue
            e = post.mean - _state_at(trial.truth, post.t)
            values.append(float(e @ np.linalg.solve(post.cov, e)))
        rows.append(nees_row("posterior", np.asarray(values), flight_samples=n))
    return rows


def catch_point(truth: Parabola, shoulder: NDArray[np.float64], t_release: float) -> NDArray:
    """The true flight's point nearest the shoulder, before the floor."""
    t = np.arange(t_release, truth.time_at_height(0.0), PATH_DT)
    p = truth.position(t)
    return p[np.argmin(np.linalg.norm(p - shoulder, axis=1))]


def path_error(prediction: Parabola | None, t: float, target: NDArray[np.float64]) -> float:
    """Distance (m) from ``target`` to the predicted path from ``t`` on; NaN without one."""
    if prediction is None:
        return float("nan")
    p = prediction.position(t + np.arange(0.0, HORIZON, PATH_DT))
    above = p[:, 2] >= 0.0
    if not above.any():
        return float("nan")
    return float(np.min(np.linalg.norm(p[above] - target, axis=1)))


def error_curves(
    strategies: dict[str, Strategy], trials: list[Trial]
) -> dict[str, NDArray[np.float64]]:
    """Catch-point error (m), shape (trials, times), per strategy."""
    shoulder = Arm3R().shoulder
    out = {name: np.full((len(trials), TIMES.size), np.nan) for name in strategies}
    for i, trial in enumerate(trials):
        target = catch_point(trial.truth, shoulder, trial.release_time)
        for j, s in enumerate(TIMES):
            t = trial.release_time + float(s)
            obs = trial.observations(t)
            for name, strategy in strategies.items():
                out[name][i, j] = path_error(strategy(0, obs), t, target)
    return out


def error_rows(curves: dict[str, NDArray[np.float64]]) -> list[dict[str, Any]]:
    """Median, quartiles and coverage of the error per strategy and time since release."""
    rows = []
    for name, err in curves.items():
        for j, s in enumerate(TIMES):
            col = err[:, j]
            ok = col[np.isfinite(col)]
            q = np.percentile(ok, [25, 50, 75]) if ok.size else [np.nan] * 3
            rows.append(
                {
                    "method": name,
                    "since_release_s": float(s),
                    "predicting": int(ok.size),
                    "median_m": float(q[1]),
                    "q25_m": float(q[0]),
                    "q75_m": float(q[2]),
                    "mean_m": float(np.mean(ok)) if ok.size else np.nan,
                }
            )
    return rows


def plot_errors(curves: dict[str, NDArray[np.float64]], path: Path) -> Path:
    """Median and interquartile band of the catch-point error against time since release."""
    fig, ax = new_figure(7.5)
    for name, err in curves.items():
        with np.errstate(all="ignore"):
            # A column where a method has no prediction yet is left out, not drawn as 0.
            q = np.array(
                [
                    np.nanpercentile(c, [25, 50, 75]) if np.isfinite(c).any() else [np.nan] * 3
                    for c in err.T
                ]
            )
        (line,) = ax.plot(1e3 * TIMES, 100 * q[:, 1], marker="o", ms=3, label=name)
        ax.fill_between(
            1e3 * TIMES, 100 * q[:, 0], 100 * q[:, 2], alpha=0.2, color=line.get_color()
        )
    ax.axvline(1e3 * AT, color="grey", lw=0.8, ls=":")
    ax.set(
        xlabel="time since release (ms)",
        ylabel="catch-point error (cm), median and IQR",
        yscale="log",
    )
    ax.grid(alpha=0.3, which="both")
    legend_outside(ax)
    return save_figure(fig, path)


def at_rows(curves: dict[str, NDArray[np.float64]]) -> list[dict[str, Any]]:
    """Errors at ``AT`` s after release, and fused minus each other method, paired."""
    j = int(np.argmin(np.abs(TIMES - AT)))
    fused = curves["fused"][:, j]
    rows = []
    for name, err in curves.items():
        col = err[:, j]
        row: dict[str, Any] = {
            "method": name,
            "predicting": int(np.isfinite(col).sum()),
            "median_cm": 100 * float(np.nanmedian(col)),
            "mean_cm": 100 * float(np.nanmean(col)),
            "p90_cm": 100 * float(np.nanpercentile(col, 90)),
        }
        if name != "fused":
            both = np.isfinite(col) & np.isfinite(fused)
            d = stats.paired_difference(list(fused[both]), list(col[both]))
            row |= {
                "fused_minus_cm": 100 * d.mean,
                "ci_low_cm": 100 * d.low,
                "ci_high_cm": 100 * d.high,
                "p": float(f"{d.p:.2g}"),
                "fused_lower_in": f"{int(np.sum(fused[both] < col[both]))} of {int(both.sum())}",
            }
        rows.append(row)
    return rows


def _caught(log: list[dict[str, str]], key: str, value: str, method: str) -> list[bool]:
    return [r["caught"] == "1" for r in log if r[key] == value and r["method"] == method]


def comparison_rows(source: Path) -> list[dict[str, Any]]:
    """Fused against the better of anticipation and classical, per joint speed and SNR."""
    rows = []
    for study, key in (("anticipation", "qdot_max"), ("snr", "snr_db")):
        path = source / study / "trials.csv"
        if not path.is_file():
            continue
        log = read_csv(path)
        config = json.loads((source / study / "config.json").read_text())["config"]
        oracle_any = [r["caught"] == "1" for r in log if r["method"] == "oracle"]
        for value in dict.fromkeys(r[key] for r in log if r["method"] == "fused"):
            got = {m: _caught(log, key, value, m) for m in ("classical", "anticipation", "fused")}
            oracle = _caught(log, key, value, "oracle") or oracle_any[: len(got["fused"])]
            n = len(got["fused"])
            rate = {m: sum(v) / n for m, v in got.items()}
            best = max(("anticipation", "classical"), key=lambda m: rate[m])
            lo, hi = stats.wilson_interval(sum(got["fused"]), n)
            b_lo, b_hi = stats.wilson_interval(sum(got[best]), n)
            test = stats.mcnemar(got["fused"], got[best])
            o = sum(oracle) / n if oracle else float("nan")
            gap = o - rate[best]
            rows.append(
                {
                    "study": study,
                    "qdot_max": float(value) if key == "qdot_max" else config["qdot_max"],
                    "snr_db": float(value) if key == "snr_db" else config["catch_snr_db"],
                    "n": n,
                    "fused": rate["fused"],
                    "fused_ci": f"[{lo:.3f}, {hi:.3f}]",
                    "better_other": best,
                    "other": rate[best],
                    "other_ci": f"[{b_lo:.3f}, {b_hi:.3f}]",
                    "difference_points": round(100 * (rate["fused"] - rate[best]), 1),
                    "b": test.b,
                    "c": test.c,
                    "p": float(f"{test.p:.2g}"),
                    "at 5 %": "significant" if test.p < 0.05 else "within noise",
                    "oracle": o,
                    "gap_closed": (rate["fused"] - rate[best]) / gap if gap > 0 else np.nan,
                }
            )
    return rows


def run(args: argparse.Namespace) -> int:
    """``catchsim experiment fused``."""
    study = begin(args, "fused")
    out, cfg, data = study.out, study.cfg, study.data
    training = study.training()
    cov, counts = prior_covariance(training, data.cv, cfg)
    full, _ = prior_covariance(training, data.cv, cfg, cross=True)
    candidates = {
        "position / velocity blocks (used)": cov,
        "full 6 x 6 (cross block from rows held out from both)": full,
        "per axis (diagonal)": np.diag(np.diag(cov)),
    }
    X, Y = anticipation_arrays(data.test, cfg.L)
    consistency = consistency_rows(candidates, training.model.predict(X) - Y)
    print(write_table(consistency, out, "consistency", "Prior NEES on the test throws"))

    fused = fused_strategy(training, data, cfg, study.cache)
    nees = posterior_nees_rows(fused, data.trials)
    print(write_table(nees, out, "posterior_nees", "Posterior NEES on the catching trials"))

    release = FNNRelease(training.model)
    strategies: dict[str, Strategy] = {
        "classical": ClassicalStrategy(cfg.classical_m),
        "anticipation (network only)": AnticipationStrategy(release, 10**9, start_on=cfg.L),
        "switching (anticipation, switch k)": AnticipationStrategy(
            release, cfg.switch_k, start_on=cfg.L
        ),
        "fused": fused,
    }
    curves = error_curves(strategies, data.trials)
    write_table(error_rows(curves), out, "catch_point_error", "Catch-point error")
    plot_errors(curves, out / "catch_point_error.png")
    at = at_rows(curves)
    print(write_table(at, out, "error_at_0.1s", f"Catch-point error {AT} s after release"))

    comparison = comparison_rows(Path(args.source)) if args.source else []
    if comparison:
        print(write_table(comparison, out, "comparison", "Fused against the better other"))
    summary = {
        "prior_sd": np.sqrt(np.diag(cov)).tolist(),
        "prior_corr": (cov / np.outer(np.sqrt(np.diag(cov)), np.sqrt(np.diag(cov)))).tolist(),
        "held_out_rows": counts,
        "gate_samples": fused.gate_samples,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    return 0
