"""The results page: ``docs/results.md`` regenerated from the studies' output folders.

``catchsim experiment results --from results --out docs`` reads the folders the 3R studies
wrote (``results/anticipation``, ``results/snr``, ...), copies their figures to
``docs/figures/`` and writes ``docs/results.md``: every table beside the dissertation's
numbers, the checks of the qualitative claims computed from the tables, and the
parameters each result depends on. A study whose folder is missing is listed as not run.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
from pathlib import Path

from catchsim_client.experiments import stats
from catchsim_client.experiments.tables import markdown_table

STUDIES = (
    ("anticipation", "Chapter 3: networks and catching success"),
    ("lcurve", "Chapter 3: error against L (figure 3.6)"),
    ("snr", "Chapter 4: sensor SNR"),
    ("switching", "Chapter 4: start sample m and switch sample k"),
    ("joint_speed", "Chapter 4: maximum joint velocity"),
    ("window", "Chapter 4: L = 20 against L = 30"),
    ("clusters", "Chapter 4: clustered training sets"),
    ("static_thrower", "Chapter 4: static thrower"),
    ("catch6", "Chapter 5: the 6-DOF arm catches over the wire (xArm6, DMP, camera)"),
    ("catch6_ceilings", "Chapter 5: perfect predictors with the real ones' timing"),
)
COMMANDS = (
    "catchsim experiment anticipation --out results/anticipation --cache results/cache\n"
    "for s in lcurve snr switching joint_speed window clusters static_thrower; do\n"
    "  catchsim experiment $s --out results/$s --cache results/cache --trials 300\n"
    "done\n"
    "catchsim experiment catch6 --out results/catch6 --cache results/cache\n"
    "catchsim experiment catch6 --out results/catch6_ceilings --cache results/cache \\\n"
    "  --no-ideal --methods oracle_from_L,oracle_from_m\n"
    "catchsim experiment results --from results --out docs"
)
"""The commands of the run the page shows (chapter 4 on 300 catching throws per point)."""

NOTES = Path(__file__).with_name("results_notes.md")
"""Hand-written discussion, inserted as is (the numbers it cites come from a full run)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``catchsim experiment results``."""
    parser.add_argument("--from", dest="source", default="results", help="study folders")


def read_csv(path: Path) -> list[dict[str, str]]:
    """Rows of a CSV file as dicts of strings."""
    with path.open() as fh:
        return list(csv.DictReader(fh))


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


def outcomes(log: list[dict[str, str]], match: dict[str, str]) -> list[bool]:
    """Caught or not, in trial order, of the ``trials.csv`` records matching ``match``."""
    sub = [r for r in log if all(r[k] == v for k, v in match.items())]
    return [r["caught"] == "1" for r in sorted(sub, key=lambda r: int(r["trial"]))]


def archetype_claim(folder: Path) -> str:
    """Two against one network on position error, paired over the test throws."""
    summary = {r["archetype"]: r for r in read_csv(folder / "mccv_summary.csv")}
    one, two = (float(summary[a]["position_error_m"]) for a in ("one", "two"))
    head = (
        f"- Two networks against one on position error: {two:.4f} m against {one:.4f} m "
        "(dissertation 2.44e-2 against 3.55e-2)"
    )
    if not (folder / "test_errors.csv").is_file():
        return head + "; no per-throw errors (`test_errors.csv`), so no test of the difference."
    errors = read_csv(folder / "test_errors.csv")
    per = {
        a: [float(r["position_error_m"]) for r in errors if r["archetype"] == a]
        for a in ("one", "two")
    }
    d = stats.paired_difference(per["two"], per["one"])
    if not d.significant:
        verdict = "**level within noise**"
    else:
        verdict = f"**{'two' if d.mean < 0 else 'one'} better**"
    return (
        f"{head}: {verdict} (two - one = {1e3 * d.mean:+.2f} mm, 95 % CI "
        f"[{1e3 * d.low:+.2f}, {1e3 * d.high:+.2f}] mm, paired t-test over the {d.n} test "
        f"throws, p = {d.p:.2g})."
    )


def claims(folder: Path) -> list[str]:
    """The issue's qualitative claims, checked against the anticipation study's tables.

    Rates carry their 95 % Wilson interval and throw count; anticipation against classical
    is tested pairwise on the shared throws (exact McNemar) when ``trials.csv`` is there.
    """
    lines = [archetype_claim(folder)]
    rows = read_csv(folder / "success.csv")
    log = read_csv(folder / "trials.csv") if (folder / "trials.csv").is_file() else []
    for qdot in dict.fromkeys(r["qdot_max"] for r in rows):
        row = {r["method"]: r for r in rows if r["qdot_max"] == qdot}
        a, c, o = (float(row[m]["success"]) for m in ("anticipation", "classical", "oracle"))
        rel = (a - c) / c if c else float("nan")
        intervals = (
            "the 95 % intervals overlap"
            if _overlap(row["anticipation"], row["classical"])
            else "outside each other's 95 % intervals"
        )
        paired = ""
        if log:
            test = stats.mcnemar(
                outcomes(log, {"qdot_max": qdot, "method": "anticipation"}),
                outcomes(log, {"qdot_max": qdot, "method": "classical"}),
            )
            paired = f"; paired on the same throws: {test.text()}, **{_verdict(test.p)}** at 5 %"
        lines.append(
            f"- At {float(qdot):g} rad/s: anticipation {_rate(row['anticipation'])}; classical "
            f"{_rate(row['classical'])}; oracle {_rate(row['oracle'])}. Anticipation - "
            f"classical = {100 * (a - c):+.1f} points ({100 * rel:+.1f} % relative), "
            f"{intervals}{paired}; oracle bounds both: "
            f"**{'yes' if o >= max(a, c) else 'no'}**."
        )
    checks = json.loads((folder / "summary.json").read_text())["bound_checks"]
    beyond = sum(checks.values())
    lines.append(
        f"- Trials a method caught that the oracle missed (all speeds): {beyond} "
        f"({', '.join(f'{k}: {v}' for k, v in checks.items())})."
    )
    return lines


Pair = tuple[tuple[str, ...], dict[str, str], dict[str, str]]
PAIRS: dict[str, tuple[Pair, ...]] = {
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
        (
            ("samples",),
            {"method": "anticipation (switch k)"},
            {"method": "classical (start m)"},
        ),
    ),
    "window": (((), {"L": "30"}, {"L": "20"}),),
    "clusters": (
        (
            ("feature", "cluster"),
            {"method": "anticipation (cluster)"},
            {"method": "anticipation (all data)"},
        ),
    ),
    "catch6": (
        (("perception",), {"method": "anticipation"}, {"method": "classical"}),
        (("perception",), {"method": "fused"}, {"method": "anticipation"}),
        (("perception",), {"method": "fused"}, {"method": "classical"}),
    ),
    "static_thrower": (
        (
            ("thrower",),
            {"method": "anticipation (static net)"},
            {"method": "anticipation (varied net)"},
        ),
        (("thrower",), {"method": "anticipation (static net)"}, {"method": "classical"}),
    ),
}
"""Per study: the columns that group the throws, and the two methods compared in each group."""


def _label(match: dict[str, str]) -> str:
    return ", ".join(v if k == "method" else f"{k} = {v}" for k, v in match.items())


def paired_rows(name: str, folder: Path) -> list[dict[str, object]]:
    """Exact McNemar tests of a study's compared methods, group by group."""
    if name not in PAIRS or not (folder / "trials.csv").is_file():
        return []
    log = read_csv(folder / "trials.csv")
    rows: list[dict[str, object]] = []
    for group, first, second in PAIRS[name]:
        for values in dict.fromkeys(tuple(r[g] for g in group) for r in log):
            where = dict(zip(group, values, strict=True))
            a, b = outcomes(log, {**where, **first}), outcomes(log, {**where, **second})
            if not a or len(a) != len(b):
                continue
            test = stats.mcnemar(a, b)
            rows.append(
                {
                    **where,
                    "first": _label(first),
                    "second": _label(second),
                    "n": len(a),
                    "difference_points": round(100 * (sum(a) - sum(b)) / len(a), 1),
                    "b": test.b,
                    "c": test.c,
                    "p": float(f"{test.p:.2g}"),
                    "at 5 %": _verdict(test.p),
                }
            )
    return rows


def _verdict(p: float) -> str:
    return "significant" if p < 0.05 else "within noise"


def parameters(folder: Path) -> list[str]:
    """The parameters a study's results depend on, from its ``config.json``."""
    data = json.loads((folder / "config.json").read_text())
    cfg, arm, throws = data["config"], data["arm"], data["throws"]
    keep = (
        "distance",
        "lateral",
        "release_height",
        "speed",
        "flight_time",
        "aim_center",
        "aim_radius",
        "outside_fraction",
        "outside_radius",
        "aim_min_height",
    )
    return [
        f"- Arm: 3R, base {arm['base']} m, links {arm['l1']}/{arm['l2']}/{arm['l3']} m, "
        f"joint limits {[round(q, 4) for q in arm['q_min']]} to "
        f"{[round(q, 4) for q in arm['q_max']]} rad, joint speed limit {cfg['qdot_max']} rad/s "
        "(swept in the joint-speed study), start in the best-manipulability posture; "
        "Jacobian IK at 100 Hz, stop within 2 mm.",
        f"- Catch: ball within {cfg['catch_radius']} m of the end-effector during the flight.",
        f"- Tracker: ideal (truth + AWGN per coordinate series), {cfg['rate_hz']} Hz; SNR "
        f"{cfg['train_snr_db']} dB for training and test throws, {cfg['catch_snr_db']} dB "
        "for the catching trials.",
        f"- Throws: {data['throws_source']}: "
        + ", ".join(f"{k} {throws[k]}" for k in keep if k in throws)
        + ".",
        f"- Data: {cfg['n_cv']} cross-validation, {cfg['n_test']} test, {cfg['n_trials']} "
        f"catching throws; seeds {data['seeds']} (base seed {cfg['seed']}).",
        f"- Networks: L = {cfg['L']}, neurons {cfg['neurons'][0]} to {cfg['neurons'][-1]}, "
        f"K = {cfg['folds']} folds (75/25), SCG <= {cfg['max_iter']} iterations, early stop "
        f"after {cfg['patience']}.",
        f"- Methods: classical starts after m = {cfg['classical_m']} flight samples; "
        f"anticipation starts at phase-A sample L and switches to the classical fit after "
        f"k = {cfg['switch_k']} flight samples; oracle = true flight with the near-miss rule.",
        "- Errors: position (m) and velocity (m/s) error = mean Euclidean distance between "
        "predicted and true release over the test throws; `pos_rms`/`vel_rms` in the layout "
        "tables = root of the summed per-axis test MSE of that sub-network.",
        "- Static thrower: distance 3.5 m, lateral 0 m, other ranges as above, its own data "
        "with base seed + 100; clusters: scikit-learn KMeans, 3 clusters, n_init 10, "
        "random_state = base seed.",
        f"- Quick mode: {cfg['quick']}.",
    ]


def study_section(name: str, title: str, folder: Path, figures: Path) -> list[str]:
    """A study's tables (its ``*.md`` files) and figures (copied next to the page)."""
    lines = [f"## {title}", ""]
    if not folder.is_dir():
        return lines + [f"Not run (no `{folder}`).", ""]
    for md in sorted(folder.glob("*.md")):
        text = md.read_text().replace("## ", "### ", 1)
        lines += [text, ""]
    pairs = paired_rows(name, folder)
    if pairs:
        lines += [
            "### Paired tests on the same throws",
            "",
            "first - second in points; b = throws only the first caught, c = only the "
            "second; exact McNemar p (binomial test of b out of b + c at 0.5).",
            "",
            markdown_table(pairs, list(pairs[0])),
            "",
        ]
    for png in sorted(folder.glob("*.png")):
        target = figures / f"{name}_{png.name}"
        shutil.copyfile(png, target)
        lines += [f"![{name}: {png.stem}](figures/{target.name})", ""]
    return lines


def render(source: Path, out: Path) -> str:
    """The whole page as Markdown (figures copied to ``out/figures``)."""
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    head = source / "anticipation"
    lines = [
        "# Results: the 3R catching study (chapters 3 and 4) and the 6-DOF catch (chapter 5)",
        "",
        "Generated by `catchsim experiment results`; regenerate everything with",
        "",
        "```",
        COMMANDS,
        "```",
        "",
        "(add `--quick` to each study for a smoke run). Tables are copies of the CSV/Markdown "
        "files each study writes; the dissertation's numbers are those of "
        "[method.md](method.md). "
        "Every success rate comes with its trial count `n` and its 95 % Wilson score "
        "interval (`ci_low`, `ci_high`; error bars in the figures). Methods run on the same "
        "throws and noise, so differences between them are tested pairwise (exact McNemar "
        "test on the throws where they disagree, `trials.csv` of each study): two "
        "overlapping intervals do not by themselves mean the difference is noise.",
        "",
    ]
    if head.is_dir():
        lines += ["## Parameters", "", *parameters(head), "", "## Claims", "", *claims(head), ""]
    if NOTES.is_file():
        lines += [NOTES.read_text(), ""]
    for name, title in STUDIES:
        lines += study_section(name, title, source / name, figures)
    return "\n".join(lines).rstrip() + "\n"


def run(args: argparse.Namespace) -> int:
    """Write ``results.md`` into ``--out``."""
    out = Path(args.out)
    page = render(Path(args.source), out)
    path = out / "results.md"
    path.write_text(page)
    print(f"-> {path}")
    return 0
