"""Per-trial outcomes as the results page publishes them: ``docs/data/<study>_trials.csv``.

Each study's ``trials.csv`` holds one record per trial and method; the published copy keeps
only what a paired test needs: the columns that group the throws (joint speed, SNR,
cluster, ...), ``method``, ``trial`` (the throw's number in the study), ``seed`` (the
throw's seed) and ``caught`` (0/1). The page's paired tests are computed from these
records, and ``docs/data/README.md`` shows how to recompute one.
"""

from __future__ import annotations

import csv
import gzip
import io
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

Records = list[dict[str, str]]
"""Rows of a CSV file as dicts of strings, in file order."""

GROUPS: dict[str, tuple[str, ...]] = {
    "anticipation": ("qdot_max",),
    "anticipation_dissertation": ("qdot_max",),
    "snr": ("snr_db",),
    "switching": ("samples",),
    "joint_speed": ("qdot_max",),
    "window": ("L",),
    "clusters": ("feature", "assignment", "cluster"),
    "static_thrower": ("thrower",),
    "catch6": ("perception",),
    "catch6_dissertation": ("perception",),
    "catch6_ceilings": ("perception",),
}
"""Per study with per-trial records: the columns that group its throws."""

COLUMNS = ("method", "trial", "seed", "caught")
"""The published columns after a study's group columns."""

GZIP_ABOVE = 1_000_000
"""A published file larger than this (bytes) is written gzip-compressed (``.csv.gz``)."""


def read_csv(path: Path) -> Records:
    """Rows of a CSV file (plain or ``.gz``) as dicts of strings."""
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", newline="") as fh:
        return list(csv.DictReader(fh))


def compact(name: str, folder: Path) -> Records:
    """The published records of study ``name`` from ``folder/trials.csv`` ([] if absent).

    ``seed`` is the throw's seed: the 3R studies' ``seed`` column, or the 6-DOF studies'
    ``throw_seed`` (their ``seed`` is the server's reset seed). Group columns a study's
    file lacks (an older run) are left out; records without a seed get an empty one.
    """
    path = folder / "trials.csv"
    if not path.is_file():
        return []
    log = read_csv(path)
    if not log:
        return []
    group = [g for g in GROUPS.get(name, ()) if g in log[0]]
    seed = "throw_seed" if "throw_seed" in log[0] else "seed"
    return [
        {
            **{g: r[g] for g in group},
            "method": r["method"],
            "trial": r["trial"],
            "seed": r.get(seed, ""),
            "caught": r["caught"],
        }
        for r in log
    ]


def write_records(records: Records, path: Path, gzip_above: int = GZIP_ABOVE) -> Path:
    """Write ``records`` as CSV to ``path`` (``.csv``), or to ``path.csv.gz`` compressed
    when the text is over ``gzip_above`` bytes; returns the path written (and removes the
    other form, left by an earlier run)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, list(records[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(records)
    text = buffer.getvalue()
    path.parent.mkdir(parents=True, exist_ok=True)
    if len(text) > gzip_above:
        target = path.with_suffix(".csv.gz")
        # mtime=0: the same records give the same bytes, so reruns leave git clean.
        target.write_bytes(gzip.compress(text.encode(), mtime=0))
    else:
        target = path
        target.write_text(text)
    for stale in {path, path.with_suffix(".csv.gz")} - {target}:
        stale.unlink(missing_ok=True)
    return target


@dataclass(frozen=True)
class Example:
    """One paired test on the page, for the README to recompute.

    Attributes
    ----------
    file : str
        Published file name (in ``docs/data``).
    first, second : dict of str to str
        Column values selecting the two methods' records.
    b, c : int
        Throws only the first caught, only the second.
    p : float
        Exact McNemar p-value as the page gives it.
    """

    file: str
    first: dict[str, str]
    second: dict[str, str]
    b: int
    c: int
    p: float


def readme(files: Sequence[tuple[str, Path, Records]], example: Example | None) -> str:
    """``docs/data/README.md``: what each published file holds, and a paired test in Python.

    Parameters
    ----------
    files : sequence of (study, path written, records)
    example : Example, optional
        A test from the page that the snippet recomputes.
    """
    lines = [
        "# Per-trial outcomes of the studies on the results page",
        "",
        "Written by `catchsim experiment results` with [results.md](../results.md); the",
        "page's paired tests (exact McNemar) and its oracle counts are computed from these",
        "records. One row per throw and method:",
        "",
        "- the study's group columns (below): the setting the throws ran under;",
        "- `method`: the catching method, as in the page's tables;",
        "- `trial`: the throw's number in the study; records of two methods with the same "
        "group values and the same `trial` are the same throw with the same noise;",
        "- `seed`: the throw's seed (`throw_from_seed(seed, distribution)`, "
        "`catchsim_server.thrower`; the distribution is on the page), so a throw can be "
        "drawn again and compared across studies;",
        "- `caught`: 1 if the method caught it, else 0.",
        "",
        "| file | study | group columns | rows |",
        "|---|---|---|---|",
    ]
    for name, path, records in files:
        group = [k for k in records[0] if k not in COLUMNS]
        cells = ", ".join(f"`{g}`" for g in group) or "-"
        lines.append(f"| [{path.name}]({path.name}) | {name} | {cells} | {len(records)} |")
    names = {name for name, _, _ in files}
    notes = {
        "snr": "In `snr` the oracle, which reads the true flight, ran once with "
        "`snr_db = any`: pair it with every SNR's records by `trial`.",
        "switching": "In `switching` the fused method has no switch and ran once, with "
        "`samples = any`.",
        "clusters": "In `clusters`, `trial` numbers the study's catching throws, so a "
        "throw keeps its number in both assignments (`true`, `observed`) and in whichever "
        "cluster each puts it.",
        "catch6": "In the `catch6` studies, `seed` is the thrower's seed of the "
        "throw (the study's `trials.csv` also has the server's reset seed).",
    }
    lines += [f"\n{text}" for name, text in notes.items() if name in names]
    if example is not None:
        opener = (
            f'gzip.open("{example.file}", "rt")'
            if example.file.endswith(".gz")
            else f'open("{example.file}")'
        )
        imports = "import csv\nimport gzip\n" if example.file.endswith(".gz") else "import csv\n"
        lines += [
            "",
            "A paired test from the page, recomputed (Python, run in this folder; needs scipy):",
            "",
            "```python",
            imports + "from scipy.stats import binomtest",
            "",
            f"with {opener} as fh:",
            "    rows = list(csv.DictReader(fh))",
            "",
            "",
            "def caught(match):",
            '    """Trial number -> caught, for the records matching every column in match."""',
            "    return {",
            '        r["trial"]: r["caught"] == "1" for r in rows if all(r[k] == v for k, v in '
            "match.items())",
            "    }",
            "",
            "",
            # JSON's quoting is the code style's, so the page's snippet stays formatted
            f"first = caught({json.dumps(example.first)})",
            f"second = caught({json.dumps(example.second)})",
            "assert first.keys() == second.keys()  # the same throws",
            "b = sum(first[t] and not second[t] for t in first)  # only the first caught",
            "c = sum(second[t] and not first[t] for t in first)  # only the second caught",
            "p = binomtest(b, b + c, 0.5).pvalue if b + c else 1.0",
            'print(f"b = {b}, c = {c}, exact McNemar p = {p:.2g}")',
            "```",
            "",
            f"It prints `b = {example.b}, c = {example.c}, exact McNemar p = {example.p:.2g}`, "
            "as on the page.",
        ]
    return "\n".join(lines) + "\n"
