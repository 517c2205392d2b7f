"""The 3R catching study closed over the real server: ``catchsim experiment server_catch``.

The counterpart of ``catchsim experiment anticipation`` (kinematic, no server) on the
served ``catch_3r`` scene (PyBullet, velocity-controlled joint motors, the scene's ideal
tracker at 100 Hz with the method's 40 dB AWGN, against each series' running variance or,
with ``--noise dissertation``, its running mean square). Each throw runs through
:func:`~catchsim_client.experiments.server_trial.run_server_trial` over zenoh in
synchronous mode; success is the server's ``catch`` event before ``floor``.

Methods: ``classical`` (start sample m), ``anticipation`` (the kinematic study's
two-network FNN, trained on the datasets' velocities: the 5-sample line fit under the
default ``--noise sensor``, noisy truth under ``dissertation``), ``anticipation_fit`` (the
same sweep trained on the server tracker's 5-sample line-fit velocities,
:mod:`~catchsim_client.experiments.fit_velocity`; the same network as ``anticipation``
under ``sensor``) and ``oracle``
(:class:`~catchsim_client.control.oracle.BoundOracle` on the true flight from
``get_ground_truth``). Beside each, the kinematic simulation of the same throws
(``generate(1, seed)`` is the server's ``throw`` after ``reset {seed}``; its own noise).

Writes ``trials.csv`` (per trial and method), ``success.{csv,md}``, ``trial_path.png``,
``summary.json`` (timing, network errors, release detection), ``config.json`` and the
scene file ``catch_3r_snr40.yaml`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml
from tqdm import tqdm

from catchsim_client.dataset import noise_rules
from catchsim_client.experiments.cache import cached_dataset, cached_training
from catchsim_client.experiments.figures import save_figure
from catchsim_client.experiments.kinematic_trials import FNNRelease, simulate
from catchsim_client.experiments.server_trial import ServerTrial, ServerTrialWorker, TrialLog
from catchsim_client.experiments.shards import add_shard_arguments
from catchsim_client.experiments.stats import wilson_interval
from catchsim_client.experiments.study import standard_strategies
from catchsim_client.experiments.study_config import (
    SCENE,
    StudyConfig,
    add_common_arguments,
    config_from_args,
    throw_distribution,
    write_config,
)
from catchsim_client.experiments.tables import write_table, write_trials

if TYPE_CHECKING:
    from catchsim_client.control.strategies import Strategy
    from catchsim_client.experiments.shards import Opener
    from catchsim_client.predictors.fnn import NumpyFNN
    from catchsim_server.thrower import ThrowDistribution
    from catchsim_server.tracker.noise import NoisePower

SCENE_FILE = "catch_3r_snr40.yaml"
CAMERA_POSITION = [2.0, -6.0, 1.5]
"""m: the scene's default camera (2, -4, 1.5) moved 2 m back along its axis. From 4 m the
thrower's backswing (x > 4.1 m) and the last 0.1 s before the catch leave the view,
which the kinematic study never has; from 6 m both stay in view."""
SEED_STRIDE = 100_000
"""Reset seed of trial i: ``(1000 seed + 5) * SEED_STRIDE + i`` (kept below 2**63)."""
QUICK_TRIALS = 10
DEFAULT_TRIALS = 200
DEFLECTED = 0.05
"""m: a floor event this far (horizontally) from the undisturbed flight at the same
height means the ball hit the arm's links on the way."""
METHODS = ("classical", "anticipation", "anticipation_fit", "fused", "oracle")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``catchsim experiment server_catch``."""
    add_common_arguments(parser)
    parser.add_argument(
        "--connect",
        metavar="ENDPOINT",
        help=f"zenoh endpoint of a running catch_3r server (default: start --servers embedded "
        f"ones with {SCENE_FILE})",
    )
    parser.add_argument(
        "--command",
        choices=("velocity", "position"),
        default="velocity",
        help="joint targets sent each step (default: velocity)",
    )
    add_shard_arguments(parser)


def trial_seeds(seed: int, n: int) -> list[int]:
    """Reset seeds of the ``n`` trials of base seed ``seed``."""
    base = (1000 * seed + 5) * SEED_STRIDE
    return [base + i for i in range(n)]


def write_scene(out: Path, power: NoisePower = "variation") -> Path:
    """``catch_3r`` with SNR noise at 40 dB against each series' ``power`` and the camera
    moved back, as a file in ``out``."""
    from catchsim_server.scene import scene_path, scenes_dir

    data = yaml.safe_load(scene_path(SCENE).read_text())
    data["robot"]["urdf"] = str((scenes_dir() / data["robot"]["urdf"]).resolve())
    data["camera"]["noise"] = {"model": "snr", "snr_db": 40.0, "power": power}
    data["camera"]["position"] = CAMERA_POSITION
    out.mkdir(parents=True, exist_ok=True)
    path = out / SCENE_FILE
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def train_models(
    cfg: StudyConfig, cache: Path, dist: ThrowDistribution, ray: str | None = None
) -> tuple[dict[str, NumpyFNN], dict[str, Any], Strategy]:
    """The two-network FNNs on the datasets' own velocities (``cfg.noise``) and on line-fit
    velocities (cached; trained on the Ray cluster at ``ray`` if given), their errors, and
    the fused method on the line-fit network (what the server's tracker measures). Under
    ``"sensor"`` noise the datasets' velocities are that line fit, so both are one network."""
    from catchsim_client.experiments.fit_velocity import with_fit_velocities
    from catchsim_client.experiments.fused_method import fused_from

    s = cfg.seeds
    snr, rate, noise = cfg.train_snr_db, cfg.rate_hz, cfg.noise
    cv = cached_dataset(cache, cfg.n_cv, s["cv"], dist, snr, rate, noise)
    test = cached_dataset(cache, cfg.n_test, s["test"], dist, snr, rate, noise)
    data = {
        "anticipation": (cv, test),
        "anticipation_fit": tuple(map(with_fit_velocities, (cv, test))),
    }
    models, errors, trainings = {}, {}, {}
    for name, (train, held_out) in data.items():
        print(f"two-network FNN for {name} (cached under {cache})")
        t = cached_training(
            cache, train, held_out, "two", cfg.L, cfg.sweep(), cfg.train_workers, ray, cfg.selection
        )
        models[name], trainings[name] = t.model, t
        errors[name] = {"best_layout": t.best_layout, **t.test_errors}
    fit, fit_cv = trainings["anticipation_fit"], data["anticipation_fit"][0]
    # the server's tracker can drop phase-A frames: then the flight samples alone, from m
    fused = fused_from(fit, fit_cv, dist, cfg, cache, without_prior_after=cfg.classical_m)
    return models, errors, fused


def strategies(
    cfg: StudyConfig, models: dict[str, NumpyFNN], fused: Strategy
) -> dict[str, Strategy]:
    """The five methods, built once (they are stateless); ``fused`` from
    :func:`train_models`."""
    from catchsim_client.control.strategies import AnticipationStrategy

    base = standard_strategies(cfg, models["anticipation"])
    fit = AnticipationStrategy(FNNRelease(models["anticipation_fit"]), cfg.switch_k, start_on=cfg.L)
    return {
        "classical": base["classical"],
        "anticipation": base["anticipation"],
        "anticipation_fit": fit,
        "fused": fused,
        "oracle": base["oracle"],
    }


def kinematic_success(
    seeds: list[int],
    dist: ThrowDistribution,
    cfg: StudyConfig,
    methods: dict[str, Strategy],
) -> dict[str, list[bool]]:
    """The kinematic simulation of the server's throws (dataset noise ``cfg.noise`` at 40 dB)."""
    from catchsim_client.control.trial import trials_from_dataset
    from catchsim_client.dataset import generate
    from catchsim_client.experiments.fit_velocity import with_fit_velocities

    sets = [
        generate(1, s, dist, cfg.catch_snr_db, cfg.rate_hz, progress=False, noise=cfg.noise)
        for s in seeds
    ]
    trials = [trials_from_dataset(ds)[0] for ds in sets]
    fit_trials = [trials_from_dataset(with_fit_velocities(ds))[0] for ds in sets]
    out = {}
    for name, strategy in methods.items():
        chosen = fit_trials if name in ("anticipation_fit", "fused") else trials
        results = simulate(chosen, strategy, cfg, f"kinematic {name}")
        out[name] = [bool(r.success) for r in results]
    return out


def run_server(
    openers: Sequence[Opener[ServerTrial, TrialLog]], methods: Sequence[str], seeds: list[int]
) -> dict[str, list[TrialLog]]:
    """Every method on every seed, sharded over the servers of ``openers``
    (:func:`~catchsim_client.experiments.shards.gather`; the same logs for any number)."""
    from catchsim_client.experiments.shards import describe, gather

    trials = [ServerTrial(m, s) for m in methods for s in seeds]
    bar = tqdm(total=len(trials), desc=f"server trials ({describe(openers)})", unit="trial")
    logs = gather(trials, openers, on_result=lambda _i, _log: bar.update())
    bar.close()
    return {m: logs[i * len(seeds) : (i + 1) * len(seeds)] for i, m in enumerate(methods)}


def deflected(log: TrialLog, ball_radius: float = 0.035) -> bool:
    """The ball reached the floor away from its undisturbed flight: it hit the arm."""
    if log.outcome != "floor" or log.truth is None:
        return False
    t = log.truth.time_at_height(max(float(log.event_position[2]), ball_radius))
    offset = log.event_position[:2] - log.truth.position(t)[:2]
    return bool(np.linalg.norm(offset) > DEFLECTED)


def trial_rows(
    logs: dict[str, list[TrialLog]], kinematic: dict[str, list[bool]]
) -> list[dict[str, Any]]:
    """One CSV row per method and trial (no wall-clock values, so reruns compare equal)."""
    rows = []
    for name, method_logs in logs.items():
        for i, log in enumerate(method_logs):
            rows.append(
                {
                    "method": name,
                    "trial": i,
                    "seed": log.seed,
                    "throw_seed": log.throw_seed,
                    "inside_aim": int(log.inside_aim),
                    "outcome": log.outcome,
                    "caught": int(log.success),
                    "event_time": log.event_time,
                    "event_distance": log.event_distance,
                    "release_time": log.release_time,
                    "detected_release": log.detected_release,
                    "detect_delay": log.detected_at - log.release_time,
                    "start_time": log.start_time,
                    "steps": len(log.t),
                    "missing_samples": log.missing,
                    "deflected": int(deflected(log)),
                    "kinematic_caught": int(kinematic[name][i]),
                }
            )
    return rows


def success_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per method: trials, catches, rate and its 95 % Wilson interval, on the server and in
    the kinematic simulation."""
    table = []
    for name in dict.fromkeys(r["method"] for r in rows):
        sub = [r for r in rows if r["method"] == name]
        n = len(sub)
        caught = sum(r["caught"] for r in sub)
        kin = sum(r["kinematic_caught"] for r in sub)
        low, high = wilson_interval(caught, n)
        kin_low, kin_high = wilson_interval(kin, n)
        table.append(
            {
                "method": name,
                "n": n,
                "caught": caught,
                "success": caught / n,
                "ci_low": low,
                "ci_high": high,
                "kinematic_caught": kin,
                "kinematic_success": kin / n,
                "kinematic_ci_low": kin_low,
                "kinematic_ci_high": kin_high,
                "deflected_by_arm": sum(r["deflected"] for r in sub),
            }
        )
    return table


def plot_trial(log: TrialLog, title: str, path: Path) -> Path:
    """Side (x-z) and top (x-y) views of the end-effector path against the ball."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from catchsim_client.control.arm3r import Arm3R

    ee = Arm3R().forward(log.q)
    truth = log.truth
    assert truth is not None, "every played throw records its true flight"
    t_end = log.event_time if np.isfinite(log.event_time) else log.t[-1]
    t = np.linspace(truth.t0, t_end, 200)
    ball = truth.position(t)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, (j, label) in zip(axes, ((2, "z (m)"), (1, "y (m)")), strict=True):
        ax.plot(ball[:, 0], ball[:, j], color="tab:orange", label="ball (true flight)")
        ax.plot(log.ball[:, 0], log.ball[:, j], ".", ms=3, color="tab:red", label="ball samples")
        ax.plot(ee[:, 0], ee[:, j], color="tab:blue", label="end-effector")
        ax.plot(*ee[0, [0, j]], "o", color="tab:blue")
        if np.all(np.isfinite(log.event_position)):
            ax.plot(*log.event_position[[0, j]], "x", color="k", ms=8, label=log.outcome)
        ax.set(xlabel="x (m)", ylabel=label)
        ax.grid(alpha=0.3)
    axes[0].set_aspect("equal", adjustable="datalim")
    axes[0].legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    return save_figure(fig, path)


def timing(logs: dict[str, list[TrialLog]]) -> dict[str, float]:
    """Mean wall time per control step: on the wire (step call) and in the client."""
    all_logs = [log for method_logs in logs.values() for log in method_logs]
    steps = sum(len(log.t) for log in all_logs)
    wire = sum(log.wire_s for log in all_logs)
    compute = sum(log.compute_s for log in all_logs)
    return {
        "steps": steps,
        "step_call_ms": 1e3 * wire / steps,
        "client_ms": 1e3 * compute / steps,
        "per_step_ms": 1e3 * (wire + compute) / steps,
    }


def run(args: argparse.Namespace) -> int:
    """``catchsim experiment server_catch``."""
    from catchsim_client.experiments.shards import ServerSpec, open_shards
    from catchsim_server.scene import load_scene

    start = time.perf_counter()
    out, cache = Path(args.out), Path(args.cache)
    cfg = config_from_args(args)
    n = args.trials if args.trials is not None else QUICK_TRIALS if args.quick else DEFAULT_TRIALS
    scene = write_scene(out, noise_rules(cfg.noise)[0])
    dist = load_scene(scene).throws
    train_dist, source = throw_distribution()
    write_config(cfg, dist, str(scene), out)
    models, errors, fused = train_models(cfg, cache, train_dist, args.ray)
    methods = strategies(cfg, models, fused)
    seeds = trial_seeds(cfg.seed, n)

    worker = ServerTrialWorker(methods, cfg.qdot_max, args.command)
    tic = time.perf_counter()
    spec = ServerSpec(str(scene), cfg.seed)
    with open_shards(args, spec, worker, len(methods) * n, SCENE) as openers:
        startup = time.perf_counter() - tic
        print(f"{len(openers)} server(s) ({scene.name}) ready in {startup:.1f} s")
        logs = run_server(openers, list(methods), seeds)
    kinematic = kinematic_success(seeds, dist, cfg, methods)

    rows = trial_rows(logs, kinematic)
    write_trials(out, rows)
    table = success_rows(rows)
    title = f"Catching success over the server, {n} throws per method, seeds {seeds[0]}.."
    success_md = write_table(table, out, "success", title)
    caught = [i for i, log in enumerate(logs["anticipation_fit"]) if log.success]
    shown = caught[0] if caught else 0
    plot_trial(
        logs["anticipation_fit"][shown],
        f"anticipation_fit, trial {shown} (seed {seeds[shown]})",
        out / "trial_path.png",
    )
    detect = np.array([r["detect_delay"] for r in rows])
    release_error = np.array([r["detected_release"] - r["release_time"] for r in rows])
    summary = {
        "trials_per_method": n,
        "seeds": [seeds[0], seeds[-1]],
        "command": args.command,
        "scene": str(scene),
        "connect": args.connect,
        "servers": len(openers),
        "server_startup_s": startup,
        "timing": timing(logs),
        "networks": errors,
        "release_detection": {
            "missed": int(np.isnan(detect).sum()),
            "delay_mean_s": float(np.nanmean(detect)),
            "delay_max_s": float(np.nanmax(detect)),
            "estimate_error_mean_s": float(np.nanmean(release_error)),
            "estimate_error_abs_max_s": float(np.nanmax(np.abs(release_error))),
        },
        "wall_s": time.perf_counter() - start,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(success_md)
    t = summary["timing"]
    print(
        f"per control step: {t['per_step_ms']:.2f} ms ({t['step_call_ms']:.2f} ms step call, "
        f"{t['client_ms']:.2f} ms client) over {t['steps']} steps"
    )
    print(f"{summary['wall_s']:.1f} s -> {out}")
    return 0
