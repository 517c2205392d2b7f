"""Success summaries and the CSV + Markdown tables and per-trial files the studies write."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from catchsim_client.control.sim3r import TrialResult
from catchsim_client.experiments.stats import wilson_interval


def success_summary(name: str, results: Sequence[TrialResult], **columns: Any) -> dict[str, Any]:
    """One table row: method, trials, caught, success rate with its 95 % Wilson interval
    (``ci_low``, ``ci_high``), mean start time after the release (s)."""
    success = np.array([r.success for r in results])
    start = np.array([r.start_time - r.release_time for r in results])
    low, high = wilson_interval(int(success.sum()), len(results))
    return {
        **columns,
        "method": name,
        "n": len(results),
        "caught": int(success.sum()),
        "success": float(success.mean()),
        "ci_low": low,
        "ci_high": high,
        "start_after_release_s": float(np.nanmean(start)) if np.isfinite(start).any() else np.nan,
    }


def write_table(
    rows: Sequence[dict[str, Any]], out: Path, name: str, title: str, digits: int = 4
) -> str:
    """Write ``name.csv`` and ``name.md`` into ``out``; return the Markdown table.

    Columns are the union of the rows' keys in first-seen order; floats in the Markdown
    copy are shown with ``digits`` significant digits, the CSV keeps full precision.
    """
    out.mkdir(parents=True, exist_ok=True)
    columns: list[str] = []
    for row in rows:
        columns.extend(k for k in row if k not in columns)
    with (out / f"{name}.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, columns, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    table = markdown_table(rows, columns, digits)
    (out / f"{name}.md").write_text(f"## {title}\n\n{table}\n")
    return table


def _cell(value: Any, digits: int) -> str:
    if isinstance(value, float | np.floating):
        return "nan" if np.isnan(value) else f"{value:.{digits}g}"
    return "" if value is None else str(value)


def markdown_table(rows: Sequence[dict[str, Any]], columns: Sequence[str], digits: int = 4) -> str:
    """A GitHub Markdown table of ``rows`` over ``columns``."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for row in rows:
        lines.append("| " + " | ".join(_cell(row.get(c), digits) for c in columns) + " |")
    return "\n".join(lines)


def write_trials(out: Path, log: Sequence[dict[str, Any]]) -> Path:
    """``trials.csv``: one row per trial and method (see :func:`run_methods`)."""
    columns = list(dict.fromkeys(k for record in log for k in record))
    path = out / "trials.csv"
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, columns, lineterminator="\n")
        writer.writeheader()
        writer.writerows(log)
    return path
