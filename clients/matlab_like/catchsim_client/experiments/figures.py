"""The studies' matplotlib figures (Agg): shared axes, interval error bars, legends outside."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def new_figure(width: float = 6.0, height: float = 3.6) -> tuple[Figure, Any]:
    """A matplotlib figure (Agg backend, no display needed) and its axes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=(width, height))


def save_figure(fig: Figure, path: Path) -> Path:
    """Save at 100 dpi (figures stay well under 200 KB) and close."""
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def rate_errorbars(rows: Sequence[dict[str, Any]]) -> NDArray[np.float64]:
    """Error bar lengths ``(2, len(rows))`` below and above ``success`` from the Wilson
    interval columns, for ``Axes.errorbar``/``Axes.bar`` ``yerr``."""
    return np.array(
        [[r["success"] - r["ci_low"] for r in rows], [r["ci_high"] - r["success"] for r in rows]]
    )


def trial_counts(rows: Sequence[dict[str, Any]]) -> str:
    """``n = 300`` when every row has the same trial count, else ``n = 96 to 110``."""
    counts = sorted({int(r["n"]) for r in rows})
    return f"n = {counts[0]}" if len(counts) == 1 else f"n = {counts[0]} to {counts[-1]}"


def legend_outside(ax: Any, title: str | None = None) -> None:
    """Legend to the right of the axes, where it can cover no data."""
    ax.legend(
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        fontsize=8,
        title=title,
        title_fontsize=8,
        borderaxespad=0.0,
    )


def plot_lines(
    rows: Sequence[dict[str, Any]],
    x: str,
    path: Path,
    xlabel: str,
    group: str = "method",
) -> Path:
    """Success rate against ``x``, one line per value of ``group``, with 95 % Wilson
    interval error bars and each line's trial count in the legend."""
    fig, ax = new_figure(7.5)
    groups = list(dict.fromkeys(r[group] for r in rows))
    # Lines at the same x are nudged apart so their error bars do not hide each other.
    xs = sorted({r[x] for r in rows})
    step = 0.012 * (xs[-1] - xs[0]) if len(xs) > 1 else 0.0
    for j, name in enumerate(groups):
        sub = [r for r in rows if r[group] == name]
        shift = (j - (len(groups) - 1) / 2) * step
        ax.errorbar(
            [r[x] + shift for r in sub],
            [r["success"] for r in sub],
            yerr=rate_errorbars(sub),
            marker="o",
            ms=4,
            capsize=3,
            label=f"{name} ({trial_counts(sub)})",
        )
    ax.set(xlabel=xlabel, ylabel="success rate (95 % Wilson CI)", ylim=(0, 1.05))
    ax.grid(alpha=0.3)
    legend_outside(ax)
    return save_figure(fig, path)
