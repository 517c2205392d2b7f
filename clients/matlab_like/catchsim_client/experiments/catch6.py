"""The 6-DOF arm catches over the wire: ``catchsim experiment catch6`` (chapter 5's validation).

The xArm6 of the ``catch_6dof`` scene, remote-controlled in the server: the client sees the
ball only through the tracker samples of the ``step`` replies (the scene's rendered depth
camera, 160 x 120 at 30 Hz with depth noise, by default), predicts its flight, chooses the
catch point with the server's IK and drives the joints along a DMP to its posture
(:mod:`~catchsim_client.control.catch6`, loop in
:mod:`~catchsim_client.experiments.catch6_trial`). Success is the server's ``catch``
event before ``floor``.

Methods: ``classical`` (flight fit from start sample m), ``anticipation`` (two-network FNN
trained on this scene's thrower, sampled at the camera's rate, with line-fit velocities as
the server's tracker gives them; the in-flight fit from switch sample k on) and ``oracle``
(the true flight from ``get_ground_truth``, same controller). Perception rows: ``camera``
(the scene as it is) and, for comparison, ``ideal`` (``--camera ideal``: true positions,
same ray-test dropouts, method.md's 40 dB AWGN instead of the depth-noise model).

Writes ``trials.csv``, ``success.{csv,md}`` (n, catches, rate, 95 % Wilson interval),
``timing.md``, ``example_path.png`` (3-D), ``joints.png``, ``dmp_goals.png``,
``success.png``, ``summary.json``, ``config.json`` and the ideal-tracker scene file.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml
from tqdm import tqdm

from catchsim_client.dataset import DepthCamera, noise_rules
from catchsim_client.experiments.cache import cached_dataset, cached_training
from catchsim_client.experiments.catch6_trial import Catch6Log, Catch6Trial, Catch6Worker
from catchsim_client.experiments.figures import legend_outside, save_figure, trial_counts
from catchsim_client.experiments.kinematic_trials import FNNRelease
from catchsim_client.experiments.shards import add_shard_arguments
from catchsim_client.experiments.stats import wilson_interval
from catchsim_client.experiments.study_config import (
    StudyConfig,
    add_common_arguments,
    config_from_args,
    write_config,
)
from catchsim_client.experiments.tables import write_table, write_trials

if TYPE_CHECKING:
    from catchsim_client.control.strategies import Strategy
    from catchsim_client.dataset import ThrowDataset
    from catchsim_client.experiments.cache import Training
    from catchsim_client.experiments.shards import Opener
    from catchsim_server.scene import Scene
    from catchsim_server.thrower import ThrowDistribution
    from catchsim_server.tracker.noise import NoisePower

SCENE = "catch_6dof"
IDEAL_SCENE_FILE = "catch_6dof_ideal40.yaml"
SEED_STUDY = 6
"""Study number in the reset seeds (``server_catch`` uses 5), so the two draw other throws."""
QUICK_TRIALS = 20
DEFAULT_TRIALS = 200
L_CAMERA = 10
"""Phase-A samples of the network input at 30 Hz: phase A lasts 0.4 to 0.7 s, 12 to 21
frames, so 10 (0.33 s) is the longest window every throw has (method.md's L = 20 is at 100 Hz)."""
SWITCH_K_CAMERA = 6
"""Flight samples after which anticipation switches to the in-flight fit at 30 Hz, chosen on
the validation throws (``--validation --trials 100 --no-ideal``, camera: k = 5, 6, 7, 8
caught 47, 49, 44, 39; classical 46): past the sixth sample the fit knows more than the
network (release error ~10 cm, 0.65 m/s). The 3R studies' k = 10 is 0.1 s at 100 Hz but
0.33 s, half a flight, at 30 Hz."""
METHODS = ("classical", "anticipation", "fused", "oracle")
CEILINGS = ("oracle_from_L", "oracle_from_m")
"""Opt-in methods: the true flight from when anticipation (L phase-A samples) or the
in-flight fit (m flight samples) first predicts; what perfect predictors would catch with
the real ones' timing."""
PERCEPTIONS = ("camera", "ideal")
TRAIN_NOISES = ("snr", "camera")
"""The network's training noise: the SNR of ``--noise``, or the scene camera's depth model."""
DEFAULT_TRAIN_NOISE = "snr"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``catchsim experiment catch6``."""
    add_common_arguments(parser)
    parser.add_argument(
        "--connect",
        metavar="ENDPOINT",
        help="zenoh endpoint of a running catch_6dof server (default: start --servers "
        "embedded ones per perception row); only that server's tracker is measured",
    )
    parser.add_argument(
        "--no-ideal", action="store_true", help="skip the ideal-tracker comparison rows"
    )
    parser.add_argument(
        "--methods",
        default=",".join(METHODS),
        help=f"comma-separated subset of {','.join(METHODS + CEILINGS)} (default: "
        f"{','.join(METHODS)})",
    )
    parser.add_argument(
        "--validation",
        action="store_true",
        help="throw the validation block (the next base seed's throws, never the study's) "
        "to choose parameters such as --switch-k",
    )
    parser.add_argument(
        "--view", action="store_true", help="show every throw live in rerun (one server)"
    )
    parser.add_argument(
        "--record", metavar="FILE.rrd", help="record every throw for rerun (one server)"
    )
    parser.add_argument(
        "--phase-a-samples",
        type=int,
        default=L_CAMERA,
        metavar="L",
        help=f"phase-A samples the network takes (default {L_CAMERA}, at the camera's rate)",
    )
    parser.add_argument(
        "--train-noise",
        choices=TRAIN_NOISES,
        default=DEFAULT_TRAIN_NOISE,
        help="the network's training data: the ideal tracker's SNR noise (--noise) or the "
        f"scene camera's depth noise at its pose (default {DEFAULT_TRAIN_NOISE})",
    )
    add_shard_arguments(parser)
    parser.set_defaults(switch_k=None)


def trial_seeds(seed: int, n: int, validation: bool = False) -> list[int]:
    """Reset seeds of the ``n`` throws of base seed ``seed``.

    The validation block of base seed ``s`` is the study block of ``s + 1``: disjoint from
    ``s``'s study throws, so a parameter chosen on it is not chosen on the throws that
    report it.
    """
    from catchsim_client.experiments.server_catch import SEED_STRIDE

    base = (1000 * (seed + int(validation)) + SEED_STUDY) * SEED_STRIDE
    return [base + i for i in range(n)]


def write_ideal_scene(out: Path, power: NoisePower = "variation") -> Path:
    """``catch_6dof`` with the ideal tracker and 40 dB SNR noise against each series'
    ``power``, as a file in ``out``."""
    from catchsim_server.scene import scene_path

    data = yaml.safe_load(scene_path(SCENE).read_text())
    data["camera"]["mode"] = "ideal"
    data["camera"]["noise"] = {"model": "snr", "snr_db": 40.0, "power": power}
    out.mkdir(parents=True, exist_ok=True)
    path = out / IDEAL_SCENE_FILE
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def study_config(args: argparse.Namespace, scene: Scene) -> StudyConfig:
    """The shared study configuration at this scene's camera rate and window."""
    switch_k = SWITCH_K_CAMERA if args.switch_k is None else args.switch_k
    cfg = config_from_args(argparse.Namespace(**{**vars(args), "switch_k": switch_k}))
    if args.phase_a_samples < 1:
        raise SystemExit(f"--phase-a-samples: at least 1, got {args.phase_a_samples}")
    return replace(cfg, rate_hz=float(scene.camera.rate_hz), L=args.phase_a_samples)


def train_model(
    cfg: StudyConfig,
    cache: Path,
    dist: ThrowDistribution,
    ray: str | None = None,
    camera: DepthCamera | None = None,
) -> tuple[Training, ThrowDataset]:
    """The two-network FNN on this thrower at the camera rate, line-fit velocities (cached;
    trained on the Ray cluster at ``ray`` if given), and the cross-validation set it was
    trained on (the fused prior's held-out residuals come from it). The ``"sensor"``
    datasets have these velocities already; the ``"dissertation"`` ones get them from
    :func:`~catchsim_client.experiments.fit_velocity.with_fit_velocities`. With ``camera``
    the data carry that camera's depth noise instead of the SNR's."""
    from catchsim_client.experiments.fit_velocity import with_fit_velocities

    s = cfg.seeds
    snr, rate, noise = cfg.train_snr_db, cfg.rate_hz, cfg.noise
    if camera is not None and noise_rules(noise)[1] != "fit":
        raise SystemExit(f"--train-noise camera: needs --noise sensor, not {noise}")
    cv = cached_dataset(cache, cfg.n_cv, s["cv"], dist, snr, rate, noise, camera)
    test = cached_dataset(cache, cfg.n_test, s["test"], dist, snr, rate, noise, camera)
    print(f"two-network FNN for {SCENE} at {cfg.rate_hz:g} Hz, L = {cfg.L} (cache {cache})")
    cv_fit = with_fit_velocities(cv)
    t = cached_training(
        cache,
        cv_fit,
        with_fit_velocities(test),
        "two",
        cfg.L,
        cfg.sweep(),
        cfg.train_workers,
        ray,
        cfg.selection,
    )
    return t, cv_fit


def fused_noise(scene: Scene, perception: str, power: NoisePower = "variation") -> Any:
    """The fused filter's measurement noise for a perception row: the depth camera's model
    at the scene's camera pose (``camera``, ``connected``), or 40 dB AWGN against each
    series' ``power`` at the camera's rate (``ideal``, :func:`write_ideal_scene`)."""
    from catchsim_client.predictors.fused import CameraNoise, SnrNoise

    cam = scene.camera
    if perception == "ideal":
        return SnrNoise(40.0, float(cam.rate_hz), power=power)
    (px, py, pz), (tx, ty, tz), noise = cam.position, cam.target, cam.noise
    return CameraNoise((px, py, pz), (tx, ty, tz), noise.sigma0, noise.k, noise.lateral_k)


def strategies(
    cfg: StudyConfig, training: Training, cv: ThrowDataset, noise: Any
) -> dict[str, Strategy]:
    """Classical, anticipation, fused, the true flight and its timing ceilings (stateless,
    shared by every throw of a perception row; ``noise``: the fused filter's measurement
    model, :func:`fused_noise`)."""
    from catchsim_client.control.strategies import (
        AnticipationStrategy,
        ClassicalStrategy,
        DelayedOracle,
        FusedStrategy,
        OraclePredictor,
    )
    from catchsim_client.experiments.fused_method import GATE_SAMPLES, prior_covariance

    release = FNNRelease(training.model)
    prior_cov, _ = prior_covariance(training, cv, cfg)
    return {
        "classical": ClassicalStrategy(cfg.classical_m),
        "anticipation": AnticipationStrategy(release, cfg.switch_k, start_on=cfg.L),
        "fused": FusedStrategy(
            release,
            prior_cov,
            noise,
            start_on=cfg.L,
            gate_samples=GATE_SAMPLES,
            without_prior_after=cfg.classical_m,
        ),
        "oracle": OraclePredictor(),
        "oracle_from_L": DelayedOracle(cfg.L, cfg.switch_k),
        "oracle_from_m": DelayedOracle(None, cfg.classical_m),
    }


def idle_steps(scene: Scene) -> int:
    """Control steps at rest before a throw: the tracker's whole velocity window of frames."""
    frames = scene.camera.velocity_window / scene.camera.rate_hz
    return math.ceil(frames / scene.physics.control_dt - 1e-9) + 1


@dataclass
class ServerRun:
    """The throws of one perception row: logs per method and the row's wall time (s)."""

    logs: dict[str, list[Catch6Log]]
    wall_s: float
    startup_s: float
    servers: int = 1


def run_server(
    openers: Sequence[Opener[Catch6Trial, Catch6Log]],
    methods: Sequence[str],
    seeds: list[int],
    label: str,
) -> dict[str, list[Catch6Log]]:
    """Every method on every seed, sharded over the servers of ``openers``
    (:func:`~catchsim_client.experiments.shards.gather`; the same logs for any number)."""
    from catchsim_client.experiments.shards import describe, gather

    trials = [
        Catch6Trial(m, s, count_reachable=i == 0) for i, m in enumerate(methods) for s in seeds
    ]
    bar = tqdm(total=len(trials), desc=f"catch6 {label} ({describe(openers)})", unit="throw")
    logs = gather(trials, openers, on_result=lambda _i, _log: bar.update())
    bar.close()
    share_reachable(logs)
    return {m: logs[i * len(seeds) : (i + 1) * len(seeds)] for i, m in enumerate(methods)}


def share_reachable(logs: Sequence[Catch6Log]) -> None:
    """Give every log of a throw the reachable-sample count its first method's trial took."""
    per_seed = {log.seed: log.flight_reachable for log in logs if log.flight_reachable >= 0}
    for log in logs:
        log.flight_reachable = per_seed.get(log.seed, -1)


def trial_rows(runs: dict[str, ServerRun]) -> list[dict[str, Any]]:
    """One CSV row per perception, method and throw."""
    rows = []
    for perception, run in runs.items():
        for name, method_logs in run.logs.items():
            for i, log in enumerate(method_logs):
                target = log.target
                rows.append(
                    {
                        "perception": perception,
                        "method": name,
                        "trial": i,
                        "seed": log.seed,
                        "throw_seed": log.throw_seed,
                        "inside_aim": int(log.inside_aim),
                        "flight_reachable_samples": log.flight_reachable,
                        "outcome": log.outcome,
                        "caught": int(log.success),
                        "event_time_s": log.event_time,
                        "closest_approach_m": log.closest_approach(),
                        "catch_time_s": float("nan") if target is None else target.time,
                        "catch_on_time": "" if target is None else int(target.on_time),
                        "prediction_error_m": log.prediction_error(),
                        "release_time_s": log.release_time,
                        "detected_release_s": log.detected_release,
                        "start_time_s": log.start_time,
                        "plans": len(log.plan_t),
                        "steps": len(log.client_step_s),
                        "missing_samples": log.missing,
                        "client_step_ms": 1e3 * float(np.median(log.client_step_s)),
                        "step_call_ms": 1e3 * float(np.median(log.wire_step_s)),
                    }
                )
    return rows


def success_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per perception and method: n, catches, rate and its 95 % Wilson interval."""
    table = []
    for key in dict.fromkeys((r["perception"], r["method"]) for r in rows):
        sub = [r for r in rows if (r["perception"], r["method"]) == key]
        n, caught = len(sub), sum(r["caught"] for r in sub)
        low, high = wilson_interval(caught, n)
        inside = [r for r in sub if r["inside_aim"]]
        reachable = [r for r in sub if r["flight_reachable_samples"] > 0]
        approach = np.array([r["closest_approach_m"] for r in sub])
        error = np.array([r["prediction_error_m"] for r in sub])
        table.append(
            {
                "perception": key[0],
                "method": key[1],
                "n": n,
                "caught": caught,
                "success": caught / n,
                "ci95_low": low,
                "ci95_high": high,
                "inside_aim_n": len(inside),
                "inside_aim_caught": sum(r["caught"] for r in inside),
                "reachable_n": len(reachable),
                "reachable_caught": sum(r["caught"] for r in reachable),
                "median_closest_m": float(np.nanmedian(approach)),
                "median_prediction_error_m": float(np.nanmedian(error))
                if np.isfinite(error).any()
                else float("nan"),
            }
        )
    return table


def timing_rows(runs: dict[str, ServerRun]) -> list[dict[str, Any]]:
    """Per perception row: client and wire time per step, ``solve_ik`` cost, throughput."""
    table = []
    for perception, run in runs.items():
        logs = [log for method_logs in run.logs.values() for log in method_logs]
        client = np.concatenate([log.client_step_s for log in logs])
        wire = np.concatenate([log.wire_step_s for log in logs])
        ik = np.concatenate([log.ik_call_s for log in logs])
        table.append(
            {
                "perception": perception,
                "steps": len(client),
                "client_median_ms": 1e3 * float(np.median(client)),
                "client_p95_ms": 1e3 * float(np.percentile(client, 95)),
                "step_call_median_ms": 1e3 * float(np.median(wire)),
                "solve_ik_calls": len(ik),
                "solve_ik_median_ms": 1e3 * float(np.median(ik)) if len(ik) else float("nan"),
                "per_step_mean_ms": 1e3 * (client.sum() + wire.sum() + ik.sum()) / len(client),
                "throws_per_min": 60.0 * len(logs) / run.wall_s,
                "wall_s": run.wall_s,
            }
        )
    return table


def cpu_name() -> str:
    """The CPU's model name (``/proc/cpuinfo``), for the timing table's header."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _example(runs: dict[str, ServerRun]) -> tuple[str, str, int, Catch6Log]:
    """A caught throw to draw: the first anticipation catch with the camera, else any."""
    order = sorted(runs.items(), key=lambda kv: kv[0] != "camera")
    for perception, run in order:
        for name in ("anticipation", *run.logs):
            for i, log in enumerate(run.logs.get(name, [])):
                if log.success:
                    return perception, name, i, log
    perception, run = order[0]
    name = next(iter(run.logs))
    return perception, name, 0, run.logs[name][0]


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_path(log: Catch6Log, title: str, path: Path) -> Path:
    """The end-effector path with the ball's true flight and samples, in 3-D."""
    plt = _pyplot()
    fig = plt.figure(figsize=(7, 5.5))
    ax = fig.add_subplot(projection="3d")
    truth = log.truth
    assert truth is not None, "every played throw records its true flight"
    t_end = log.event_time if math.isfinite(log.event_time) else log.t[-1]
    t = np.linspace(truth.t0, t_end, 200)
    ball = truth.position(t)
    ax.plot(*ball.T, color="tab:orange", label="ball (true flight)")
    if len(log.ball):
        ax.plot(*log.ball.T, ".", ms=4, color="tab:red", label="ball samples (tracker)")
    ax.plot(*log.ee.T, color="tab:blue", lw=2, label="end-effector (catch-zone centre)")
    ax.plot(*log.ee[0], "o", color="tab:blue")
    if len(log.goals):
        ax.plot(*log.goals.T, "^", ms=4, color="tab:green", label="catch points (re-plans)")
    if np.all(np.isfinite(log.event_position)):
        ax.plot(*log.event_position, "x", color="k", ms=9, label=log.outcome)
    ax.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
    ax.set_box_aspect(
        (np.ptp(ball[:, 0]) + 0.2, np.ptp(ball[:, 1]) + 0.6, np.ptp(ball[:, 2]) + 0.6)
    )
    ax.view_init(elev=18, azim=-60)
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title(title, fontsize=9)
    return save_figure(fig, path)


def plot_joints(log: Catch6Log, title: str, path: Path) -> Path:
    """Measured joint positions of the example throw, with the catch time."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for j in range(log.q.shape[1]):
        ax.plot(log.t, log.q[:, j], label=f"joint {j + 1}")
    if log.target is not None:
        ax.axvline(log.target.time, color="k", ls="--", lw=0.8, label="planned catch")
    if math.isfinite(log.release_time):
        ax.axvline(log.release_time, color="gray", ls=":", lw=0.8, label="release")
    ax.set(xlabel="time since the throw (s)", ylabel="joint position (rad)", title=title)
    ax.title.set_fontsize(9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return save_figure(fig, path)


def plot_goals(log: Catch6Log, title: str, path: Path) -> Path:
    """The DMP's re-targeted goal (catch point) and its catch time at every re-plan."""
    plt = _pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
    for j, axis in enumerate("xyz"):
        a.step(log.plan_t, log.goals[:, j], where="post", marker=".", label=axis)
    a.set(xlabel="re-plan time (s)", ylabel="goal (m)")
    a.legend(fontsize=7)
    b.step(log.plan_t, log.goal_times, where="post", marker=".", color="k")
    b.set(xlabel="re-plan time (s)", ylabel="planned catch time (s)")
    for ax in (a, b):
        ax.grid(alpha=0.3)
        if math.isfinite(log.release_time):
            ax.axvline(log.release_time, color="gray", ls=":", lw=0.8)
    fig.suptitle(title, fontsize=9)
    return save_figure(fig, path)


def plot_success(table: list[dict[str, Any]], path: Path) -> Path:
    """Success rate per method and perception row, with 95 % Wilson intervals."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.6))
    perceptions = list(dict.fromkeys(r["perception"] for r in table))
    methods = list(dict.fromkeys(r["method"] for r in table))
    width = 0.8 / len(perceptions)
    for p, perception in enumerate(perceptions):
        rows = {r["method"]: r for r in table if r["perception"] == perception}
        x = np.arange(len(methods)) + (p - (len(perceptions) - 1) / 2) * width
        y = np.array([rows[m]["success"] if m in rows else np.nan for m in methods])
        low = np.array([rows[m]["ci95_low"] if m in rows else np.nan for m in methods])
        high = np.array([rows[m]["ci95_high"] if m in rows else np.nan for m in methods])
        ax.bar(x, y, width, yerr=[y - low, high - y], capsize=3, label=perception)
    ax.set_xticks(np.arange(len(methods)), methods)
    ax.set(ylabel="catch success", ylim=(0, 1.05))
    ax.grid(alpha=0.3, axis="y")
    legend_outside(ax, f"throws per bar: {trial_counts(table)}")
    return save_figure(fig, path)


def run(args: argparse.Namespace) -> int:
    """``catchsim experiment catch6``."""
    from catchsim_client.experiments.shards import ServerSpec, open_shards
    from catchsim_server.scene import load_scene

    start = time.perf_counter()
    out, cache = Path(args.out), Path(args.cache)
    scene = load_scene(SCENE)
    cfg = study_config(args, scene)
    n = args.trials if args.trials is not None else QUICK_TRIALS if args.quick else DEFAULT_TRIALS
    chosen = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = sorted(set(chosen) - set(METHODS + CEILINGS))
    if unknown or not chosen:
        raise SystemExit(
            f"--methods: unknown {unknown or 'empty list'}; choose from {METHODS + CEILINGS}"
        )
    write_config(cfg, scene.throws, f"scenes/{SCENE}.yaml", out)
    camera = DepthCamera.from_scene(scene.camera) if args.train_noise == "camera" else None
    training, cv = train_model(cfg, cache, scene.throws, args.ray, camera)
    errors = {"best_layout": training.best_layout, **training.test_errors}
    seeds = trial_seeds(cfg.seed, n, args.validation)

    # perception row -> (scene NAME or PATH, extra server flags); one connected row when
    # the servers are the user's
    power = noise_rules(cfg.noise)[0]
    ideal_scene = write_ideal_scene(out, power)
    rows_to_run: dict[str, tuple[str, tuple[str, ...]]]
    if args.connect is not None or args.discover is not None:
        rows_to_run = {"connected": (SCENE, ())}
    else:
        rows_to_run = {"camera": (SCENE, ())}
        if not args.no_ideal:
            rows_to_run["ideal"] = (str(ideal_scene), ("--camera", "ideal"))
    viewing = args.view or args.record is not None
    if viewing and args.servers not in (None, 1):
        raise SystemExit("--view/--record: one view follows one server; drop --servers")
    runs: dict[str, ServerRun] = {}
    for perception, (scene_arg, extra) in rows_to_run.items():
        record = args.record
        if record is not None and len(rows_to_run) > 1:
            record = str(Path(record).with_suffix(f".{perception}.rrd"))
        every = strategies(cfg, training, cv, fused_noise(scene, perception, power))
        methods = {k: v for k, v in every.items() if k in chosen}
        worker = Catch6Worker(methods, scene, (record, bool(args.view)))
        tic = time.perf_counter()
        spec = ServerSpec(scene_arg, cfg.seed, extra)
        shard_args = argparse.Namespace(**{**vars(args), "servers": 1}) if viewing else args
        with open_shards(shard_args, spec, worker, len(methods) * n, SCENE) as openers:
            startup = time.perf_counter() - tic
            print(f"{perception}: {len(openers)} server(s) ready in {startup:.1f} s")
            tic = time.perf_counter()
            logs = run_server(openers, list(methods), seeds, perception)
            runs[perception] = ServerRun(logs, time.perf_counter() - tic, startup, len(openers))

    rows = trial_rows(runs)
    write_trials(out, rows)
    table = success_rows(rows)
    block = "validation throws" if args.validation else "throws"
    title = f"6-DOF catching over the server, {n} {block} per method, seeds {seeds[0]}.."
    success_md = write_table(table, out, "success", title)
    timing = timing_rows(runs)
    cpu = f"{cpu_name()}, {os.cpu_count()} logical cores"
    timing_md = write_table(timing, out, "timing", f"Per control step ({cpu})")
    perception, name, i, log = _example(runs)
    label = f"{name}, {perception}, throw {i} (seed {log.seed}): {log.outcome}"
    plot_path(log, label, out / "example_path.png")
    plot_joints(log, label, out / "joints.png")
    plot_goals(log, label, out / "dmp_goals.png")
    plot_success(table, out / "success.png")
    summary = {
        "trials_per_method": n,
        "seeds": [seeds[0], seeds[-1]],
        "validation": args.validation,
        "switch_k": cfg.switch_k,
        "train_noise": args.train_noise,
        "connect": args.connect,
        "cpu": cpu,
        "camera_rate_hz": cfg.rate_hz,
        "L": cfg.L,
        "network": errors,
        "servers": {
            p: {"n": r.servers, "wall_s": r.wall_s, "startup_s": r.startup_s}
            for p, r in runs.items()
        },
        "timing": timing,
        "example": {"perception": perception, "method": name, "trial": i, "seed": log.seed},
        "wall_s": time.perf_counter() - start,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(success_md)
    print(timing_md)
    print(f"{summary['wall_s']:.1f} s -> {out}")
    return 0
