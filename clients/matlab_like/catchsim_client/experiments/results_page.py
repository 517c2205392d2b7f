"""The results page: ``docs/results.md`` regenerated from the studies' output folders.

``catchsim experiment results --from results --out docs`` reads the folders the 3R studies
wrote (``results/anticipation``, ``results/snr``, ...), copies their figures to
``docs/figures/``, publishes each study's per-trial outcomes to ``docs/data/``
(:mod:`~catchsim_client.experiments.trial_data`) and writes ``docs/results.md``: every
table beside the dissertation's numbers, the claims computed with their tests from the
published records (:mod:`~catchsim_client.experiments.claims`), and the parameters each
result depends on. A study whose folder is missing is listed as not run.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path
from typing import Any

from catchsim_client.experiments import claims
from catchsim_client.experiments.tables import markdown_table
from catchsim_client.experiments.trial_data import (
    Example,
    Records,
    compact,
    read_csv,
    readme,
    write_records,
)

STUDIES = (
    ("anticipation", "Chapter 3: networks and catching success"),
    (
        "anticipation_dissertation",
        "Chapter 3 under the dissertation's protocol (networks selected on the test set, "
        "AWGN against the mean square, noisy true velocities)",
    ),
    ("lcurve", "Chapter 3: error against L (figure 3.6)"),
    ("snr", "Chapter 4: sensor SNR"),
    ("switching", "Chapter 4: start sample m and switch sample k"),
    ("joint_speed", "Chapter 4: maximum joint velocity"),
    ("window", "Chapter 4: L = 20 against L = 30"),
    ("clusters", "Chapter 4: clustered training sets"),
    ("static_thrower", "Chapter 4: static thrower"),
    ("catch6", "Chapter 5: the 6-DOF arm catches over the wire (xArm6, DMP, camera)"),
    (
        "catch6_dissertation",
        "Chapter 5 under the dissertation's protocol (networks selected on the test set, "
        "AWGN against the mean square)",
    ),
    ("catch6_ceilings", "Chapter 5: perfect predictors with the real ones' timing"),
)
COMMANDS = (
    "catchsim experiment anticipation --out results/anticipation --cache results/cache\n"
    "catchsim experiment anticipation --out results/anticipation_dissertation \\\n"
    "  --cache results/cache --noise dissertation --selection test\n"
    "for s in lcurve snr switching joint_speed window clusters static_thrower; do\n"
    "  catchsim experiment $s --out results/$s --cache results/cache --trials 300\n"
    "done\n"
    "catchsim experiment catch6 --out results/catch6 --cache results/cache\n"
    "catchsim experiment catch6 --out results/catch6_dissertation --cache results/cache \\\n"
    "  --noise dissertation --selection test\n"
    "catchsim experiment catch6 --out results/catch6_ceilings --cache results/cache \\\n"
    "  --no-ideal --methods oracle_from_L,oracle_from_m\n"
    "catchsim experiment results --from results --out docs"
)
"""The commands of the run the page shows (chapter 4 on 300 catching throws per point, each
study on throws of its own: ``study_config.TRIAL_STREAMS``)."""
CHAPTER_4 = ("snr", "switching", "joint_speed", "window", "clusters", "static_thrower")
"""The studies that catch on throws of their own, disjoint from the headline's."""

NOTES = Path(__file__).with_name("results_notes.md")
"""Hand-written discussion, inserted as is (the numbers it cites come from a full run)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``catchsim experiment results``."""
    parser.add_argument("--from", dest="source", default="results", help="study folders")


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
    chosen = {
        "clean": "the lowest mean validation error over its folds (`--selection clean`; the "
        "test set is used once, afterwards, for the errors)",
        "test": "the lowest test error of the layout's best fold (`--selection test`, the "
        "dissertation's protocol)",
    }[cfg.get("selection", "test")]
    noise = {
        "sensor": "`--noise sensor`: the SNR taken against each series' variance, so the "
        "noise does not depend on where the world origin is, and velocities fitted from the "
        "noisy positions (5-sample causal line)",
        "dissertation": "`--noise dissertation`: the SNR taken against each series' mean "
        "square, and velocities = true velocity + AWGN, as the dissertation's data",
    }[cfg.get("noise", "dissertation")]
    return [
        f"- Arm: 3R, base {arm['base']} m, links {arm['l1']}/{arm['l2']}/{arm['l3']} m, "
        f"joint limits {[round(q, 4) for q in arm['q_min']]} to "
        f"{[round(q, 4) for q in arm['q_max']]} rad, joint speed limit {cfg['qdot_max']} rad/s "
        "(swept in the joint-speed study), start in the best-manipulability posture; "
        "Jacobian IK at 100 Hz, stop within 2 mm.",
        f"- Catch: ball within {cfg['catch_radius']} m of the end-effector during the flight.",
        f"- Tracker: ideal (truth + AWGN per coordinate series), {cfg['rate_hz']} Hz; SNR "
        f"{cfg['train_snr_db']} dB for training and test throws, {cfg['catch_snr_db']} dB "
        f"for the catching trials; {noise}.",
        f"- Throws: {data['throws_source']}: "
        + ", ".join(f"{k} {throws[k]}" for k in keep if k in throws)
        + ".",
        f"- Data: {cfg['n_cv']} cross-validation, {cfg['n_test']} test, {cfg['n_trials']} "
        f"catching throws; seeds {data['seeds']} (base seed {cfg['seed']}).",
        f"- Networks: L = {cfg['L']}, neurons {cfg['neurons'][0]} to {cfg['neurons'][-1]}, "
        f"K = {cfg['folds']} folds (75/25), SCG <= {cfg['max_iter']} iterations, early stop "
        f"after {cfg['patience']}.",
        f"- Layout selection: per sub-network, the layout with {chosen}. The layouts are "
        "catchsim's own pick, not the dissertation's, which reports 5 neurons for one "
        f"network and 9 (position) and 7 (velocity) for two; {one_network(folder)}.",
        f"- Methods: classical starts after m = {cfg['classical_m']} flight samples; "
        f"anticipation starts at phase-A sample L and switches to the classical fit after "
        f"k = {cfg['switch_k']} flight samples; oracle = true flight with the near-miss rule "
        "(`control/oracle.py`), an empirical bound, not one by construction: its near-miss "
        "search is local, it never targets a flight passing 4.8 to 5 cm from the reachable "
        "space and it does not check that the arm gets there in time, so every study with "
        "an oracle counts the trials that break it (a method caught, the oracle missed).",
        "- Errors: position (m) and velocity (m/s) error = mean Euclidean distance between "
        "predicted and true release over the test throws, assumed to be the dissertation's "
        "measure (it does not define it); `pos_rms`/`vel_rms` in the layout tables = root of "
        "the summed per-axis test MSE of that sub-network.",
        "- Static thrower: distance 3.5 m, lateral 0 m, other ranges as above, its own data "
        "with base seed + 100; clusters: scikit-learn KMeans, 3 clusters, n_init 10, "
        "random_state = base seed, fitted on the true features of the cross-validation "
        "throws; test and catching throws assigned by the true feature and by the observed "
        "one (the full-data network's predicted release from the first L samples; landing "
        "point by ballistic flight to z = 0).",
        f"- Quick mode: {cfg['quick']}.",
    ]


def one_network(folder: Path) -> str:
    """The one-network layout(s) the run picked, against the dissertation's 5 neurons."""
    path = folder / "mccv_summary.csv"
    if not path.is_file():
        return "this run's picks are not recorded (no `mccv_summary.csv`)"
    rows = [r for r in read_csv(path) if r["archetype"] == "one" and r.get("best_layout")]
    if not rows:
        return "this run's one-network pick is not recorded"
    picks = []
    for r in rows:
        neurons = r["best_layout"].split()[-1]
        named = f" (protocol `{r['protocol']}`)" if r.get("protocol") else ""
        same = "the dissertation's" if neurons == "5" else "not the dissertation's 5"
        picks.append(f"{neurons} neurons{named}, {same}")
    return "for one network this run picked " + "; ".join(picks)


def _seeds(records: Records) -> set[str]:
    return {r["seed"] for r in records if r["seed"]}


def throw_lines(source: Path, records: dict[str, Records]) -> list[str]:
    """Which catching throws each chapter-4 study ran on, against the headline's, from
    the studies' ``config.json`` and the throw seeds of their published records."""
    head_cfg = source / "anticipation" / "config.json"
    if not head_cfg.is_file():
        return []
    head = json.loads(head_cfg.read_text())["seeds"]["trials"]
    head_seeds = _seeds(records.get("anticipation", []))
    parts, shared = [], []
    for name in CHAPTER_4:
        cfg_path = source / name / "config.json"
        if not cfg_path.is_file():
            continue
        seed = json.loads(cfg_path.read_text())["seeds"]["trials"]
        mine = _seeds(records.get(name, []))
        if mine and head_seeds:
            shared.append(len(mine & head_seeds))
            parts.append(f"{name} {seed} ({shared[-1]} of its {len(mine)} throws shared)")
        else:
            shared.append(-1)
            parts.append(f"{name} {seed} (throw seeds not recorded)")
    if not parts:
        return []
    verdict = (
        "**disjoint from the headline's** (no throw seed in common)"
        if all(n == 0 for n in shared)
        else "**not all shown disjoint from the headline's**"
    )
    return [
        f"- Catching throws: the headline study's dataset seed {head}; the chapter-4 "
        f"studies' own, {verdict}: " + ", ".join(parts) + ". Cross-validation and test "
        "throws, and so the networks, are shared."
    ]


def _table_block(title: str, caption: str, rows: list[dict[str, Any]]) -> list[str]:
    """A titled table with its caption, as page lines."""
    return [f"### {title}", "", caption, "", markdown_table(rows, list(rows[0])), ""]


def study_section(
    name: str, title: str, folder: Path, figures: Path, log: Records
) -> tuple[list[str], list[claims.PairedTest]]:
    """A study's tables (its ``*.md`` files), paired tests, oracle counts and figures
    (copied next to the page); also its paired tests."""
    lines = [f"## {title}", ""]
    if not folder.is_dir():
        return lines + [f"Not run (no `{folder}`).", ""], []
    for md in sorted(folder.glob("*.md")):
        text = md.read_text().replace("## ", "### ", 1)
        lines += [text, ""]
    archetypes = claims.archetype_rows(folder) if name.startswith("anticipation") else []
    if archetypes:
        lines += _table_block(
            "Paired differences of the archetypes on the test throws",
            "Per-throw test errors of first minus second (lower is better); 95 % paired t "
            "interval and p-value; level when the interval includes 0 or the difference is "
            "under the tolerance.",
            archetypes,
        )
    tests = claims.paired_tests(name, log)
    pairs = [t.row for t in tests]
    if pairs:
        lines += _table_block(
            "Paired tests on the same throws",
            "first - second in points; b = throws only the first caught, c = only the "
            "second; exact McNemar p (binomial test of b out of b + c at 0.5), significant "
            "below 5 %. Group columns read `all` where the test pools their values.",
            pairs,
        )
    oracle = claims.oracle_rows(name, log)
    if oracle:
        lines += ["### Oracle (empirical bound)", "", claims.oracle_summary(oracle), ""]
        broken = [r for r in oracle if r["breaks"]]
        if broken:
            lines += [
                "Groups where it broke (breaks = caught by the method, missed by the oracle; "
                "oracle_only the reverse):",
                "",
                markdown_table(broken, list(broken[0])),
                "",
            ]
    for png in sorted(folder.glob("*.png")):
        target = figures / f"{name}_{png.name}"
        shutil.copyfile(png, target)
        lines += [f"![{name}: {png.stem}](figures/{target.name})", ""]
    return lines, tests


def publish(source: Path) -> dict[str, Records]:
    """Every study's published per-trial records (studies without any left out)."""
    records: dict[str, Records] = {}
    for name, _ in STUDIES:
        log = compact(name, source / name)
        if log:
            records[name] = log
    return records


def render(source: Path, out: Path) -> str:
    """The whole page as Markdown (figures copied to ``out/figures``, per-trial records
    written to ``out/data``, with its ``README.md``)."""
    figures, data = out / "figures", out / "data"
    figures.mkdir(parents=True, exist_ok=True)
    records = publish(source)
    written = [(n, write_records(r, data / f"{n}_trials.csv"), r) for n, r in records.items()]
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
        "test on the throws where they disagree): two overlapping intervals do not by "
        "themselves mean the difference is noise. Each test is two-sided at 5 % on its own "
        "(no correction for the number of tests on the page); a verdict says "
        '"not significant" where p >= 0.05. The per-trial outcomes the tests use are '
        "published in [data/](data/README.md), with a few lines of Python that recompute "
        "a test. Chapter 4's studies catch on throws of their own "
        "(`study_config.TRIAL_STREAMS`), and Parameters checks from the published throw "
        "seeds that none of them is among the headline study's.",
        "",
    ]
    if head.is_dir():
        lines += [
            "## Parameters",
            "",
            *parameters(head),
            *throw_lines(source, records),
            "",
            "## Claims",
            "",
            *claims.claims(head, records.get("anticipation", [])),
            "",
        ]
    if NOTES.is_file():
        lines += [NOTES.read_text(), ""]
    example: Example | None = None
    for name, title in STUDIES:
        section, tests = study_section(name, title, source / name, figures, records.get(name, []))
        lines += section
        if example is None and tests:
            path = next(p for n, p, _ in written if n == name)
            t = tests[0]
            example = Example(path.name, t.first, t.second, t.row["b"], t.row["c"], t.row["p"])
    if written:
        (data / "README.md").write_text(readme(written, example))
    return "\n".join(lines).rstrip() + "\n"


def run(args: argparse.Namespace) -> int:
    """Write ``results.md`` into ``--out``."""
    out = Path(args.out)
    page = render(Path(args.source), out)
    path = out / "results.md"
    path.write_text(page)
    print(f"-> {path}")
    return 0
