"""Cross-validation sweep benchmark: full-sweep wall time, batched speed-up, predict cost.

    python benchmarks/mccv.py            # full sweep (two networks, 19 layouts x 50 folds)
    python benchmarks/mccv.py --quick    # a small smoke run of every figure

Data: ``catchsim_client.dataset.generate`` (1000 cross-validation throws, seed 1; 500 test
throws, seed 2), docs/method.md's defaults. Prints one table, targets beside the figures.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
import timeit
from collections.abc import Callable

import numpy as np
import torch
from machine import cpu_name

from catchsim_client.dataset import anticipation_arrays, generate
from catchsim_client.predictors.batching import batch_data, parameter_counts, select_data
from catchsim_client.predictors.fnn import MinMax, flatten_inputs
from catchsim_client.predictors.init import nguyen_widrow
from catchsim_client.predictors.mccv import run_mccv
from catchsim_client.predictors.trainer import TrainResult, train


def subset_data(
    X: np.ndarray, Y: np.ndarray, networks: int, neurons: int, dtype: torch.dtype, seed: int
) -> dict[str, torch.Tensor]:
    """Position networks of ``neurons`` neurons on ``networks`` random 75/25 splits."""
    rng = np.random.default_rng(seed)
    Xf = flatten_inputs(X)
    train_rows = np.zeros((networks, len(Xf)), dtype=bool)
    targets, scales = [], []
    for b in range(networks):
        tr = rng.permutation(len(Xf))[: int(0.75 * len(Xf))]
        train_rows[b, tr] = True
        scales.append(MinMax.fit(Xf[tr]))
        targets.append(MinMax.fit(Y[tr, :3]).transform(Y[:, :3]))
    outputs = np.full(networks, 3)
    data = batch_data(Xf, np.stack(targets), train_rows, ~train_rows, scales, outputs, dtype)
    data["n_params"] = parameter_counts(np.full(networks, neurons), outputs, Xf.shape[1])
    return data


def _timed(run: Callable[[], object]) -> tuple[object, float, float]:
    """``run()``'s result, wall time (s) and this process's CPU time (s)."""
    wall, cpu = time.perf_counter(), time.process_time()
    out = run()
    return out, time.perf_counter() - wall, time.process_time() - cpu


def speedup(
    X: np.ndarray,
    Y: np.ndarray,
    networks: int,
    neurons: int,
    iters: int,
    dtype: torch.dtype,
    threads: int,
) -> dict[str, float]:
    """Batched training of ``networks`` nets against a Python loop over single nets.

    The loop trains one network at a time through the same :func:`train` (B = 1), so
    both use the same SCG and stopping code. Patience is set above ``iters`` so both do
    exactly ``iters`` epochs per network. Both may use the whole machine: the batched run
    has ``threads`` torch threads, and the loop is timed with 1 and with ``threads``
    threads, its faster setting taken (one network's small operations gain little from
    a second thread). The batched run is timed between the halves of each loop and once
    more, and its median is taken, so both see the same load.
    """
    data = subset_data(X, Y, networks, neurons, dtype, seed=11)
    init = nguyen_widrow(
        np.random.default_rng(5), np.full(networks, neurons), np.full(networks, 3), 120
    )
    options = {"max_iter": iters, "patience": iters + 1}

    def alone(nets: range) -> list[TrainResult]:
        return [
            train(
                {k: v[b : b + 1] for k, v in init.items()},
                select_data(data, torch.tensor([b])),
                **options,
            )
            for b in nets
        ]

    def batched() -> tuple[object, float, float]:
        torch.set_num_threads(threads)
        return _timed(lambda: train(init, data, **options))

    train(init, data, max_iter=2)
    batched_runs, loops = [], {}
    for loop_threads in sorted({1, threads}):
        runs = []
        for half in (range(networks // 2), range(networks // 2, networks)):
            batched_runs.append(batched())
            torch.set_num_threads(loop_threads)
            runs.append(_timed(lambda half=half: alone(half)))
        loops[loop_threads] = runs
    batched_runs.append(batched())
    batched_result, t_batched, c_batched = sorted(batched_runs, key=lambda r: r[1])[
        len(batched_runs) // 2
    ]
    loop_threads = min(loops, key=lambda k: sum(r[1] for r in loops[k]))
    loop_runs = loops[loop_threads]
    t_loop, c_loop = sum(r[1] for r in loop_runs), sum(r[2] for r in loop_runs)
    loop_val = np.array([s.best_val[0] for r in loop_runs for s in r[0]])
    return {
        "batched_s": t_batched,
        "batched_cpu_s": c_batched,
        "loop_s": t_loop,
        "loop_cpu_s": c_loop,
        "loop_threads": loop_threads,
        "loop_s_by_threads": {k: sum(r[1] for r in v) for k, v in loops.items()},
        "speedup": t_loop / t_batched,
        "cpu_speedup": c_loop / c_batched,
        "batched_us": 1e6 * t_batched / (networks * iters),
        "loop_us": 1e6 * t_loop / (networks * iters),
        "max_val_diff": float(np.max(np.abs(loop_val - batched_result.best_val) / loop_val)),
        "val_mean": float(batched_result.best_val.mean()),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small smoke run")
    parser.add_argument("--threads", type=int, default=1, help="torch threads per sweep process")
    parser.add_argument("--workers", type=int, default=2, help="sweep processes")
    parser.add_argument(
        "--subset-threads",
        type=int,
        default=os.cpu_count(),
        help="torch threads of the batched subset runs (the loop also tries 1)",
    )
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    load = os.getloadavg()

    n_cv, n_test = (300, 150) if args.quick else (1000, 500)
    X_cv, Y_cv = anticipation_arrays(generate(n_cv, seed=1, progress=False))
    X_test, Y_test = anticipation_arrays(generate(n_test, seed=2, progress=False))

    sweep = {
        "neurons": [2, 10, 20] if args.quick else range(2, 21),
        "folds": 5 if args.quick else 50,
        "max_iter": 300 if args.quick else 5000,
    }
    before = resource.getrusage(resource.RUSAGE_CHILDREN), resource.getrusage(resource.RUSAGE_SELF)
    result = run_mccv(
        X_cv,
        Y_cv,
        X_test,
        Y_test,
        archetype="two",
        workers=args.workers,
        threads=args.threads,
        **sweep,
    )
    after = resource.getrusage(resource.RUSAGE_CHILDREN), resource.getrusage(resource.RUSAGE_SELF)
    # Worker processes have been joined, so their CPU time is in RUSAGE_CHILDREN; on a
    # shared machine it shows what the sweep would take with the cores to itself.
    cpu = sum(
        a.ru_utime + a.ru_stime - b.ru_utime - b.ru_stime
        for a, b in zip(after, before, strict=True)
    )
    layouts = len(result.neurons)

    sub_nets, sub_iters = (8, 50) if args.quick else (40, 200)
    threads = args.subset_threads
    mid = speedup(X_cv, Y_cv, sub_nets, 10, sub_iters, torch.float32, threads)
    widest = speedup(X_cv, Y_cv, sub_nets, 20, sub_iters, torch.float32, threads)
    double = speedup(X_cv, Y_cv, sub_nets, 10, sub_iters, torch.float64, threads)
    torch.set_num_threads(args.threads)
    load_end = os.getloadavg()

    x = flatten_inputs(X_test[:1])[0]
    model = result.best_model
    per_call = min(timeit.repeat(lambda: model.predict(x), number=2000, repeat=5)) / 2000

    def versus(r: dict[str, float]) -> str:
        return (
            f"{r['speedup']:.1f} x wall ({r['loop_s']:.1f} s / {r['batched_s']:.2f} s), "
            f"{r['cpu_speedup']:.1f} x CPU ({r['loop_cpu_s']:.1f} s / {r['batched_cpu_s']:.2f} s)"
        )

    def per_epoch(r: dict[str, float]) -> str:
        return f"{r['loop_us']:.0f} us loop, {r['batched_us']:.0f} us batched"

    def loop_by_threads(r: dict[str, float]) -> str:
        return ", ".join(f"{t} thr {s:.1f} s" for t, s in r["loop_s_by_threads"].items())

    subset = f"{sub_nets} nets x {{}} neurons x {sub_iters} it, float32, {threads} thr"
    rows = [
        (
            f"full sweep: two nets, {layouts} layouts x {sweep['folds']} folds, "
            f"<= {sweep['max_iter']} it",
            f"{result.wall_time:.1f} s wall",
            "<= 300 s (19 x 50 x 5000)",
        ),
        (
            f"  CPU time ({args.workers} workers x {args.threads} thread)",
            f"{cpu:.0f} s = {cpu / 2:.0f} s on 2 cores",
            "",
        ),
        (
            "  epochs per net (mean / max)",
            f"{result.epochs.mean():.0f} / {result.epochs.max()}",
            "",
        ),
        (f"batched vs loop, {subset.format(10)}", versus(mid), ">= 10 x"),
        ("  per network-epoch", per_epoch(mid), ""),
        ("  loop by torch threads (faster taken)", loop_by_threads(mid), ""),
        ("  same result (max rel. diff of best val MSE)", f"{mid['max_val_diff']:.1e}", ""),
        (f"batched vs loop, {subset.format(20)}", versus(widest), ">= 10 x"),
        ("  per network-epoch", per_epoch(widest), ""),
        ("  loop by torch threads (faster taken)", loop_by_threads(widest), ""),
        ("float64 instead (10 neurons)", versus(double), ""),
        ("  same result (max rel. diff of best val MSE)", f"{double['max_val_diff']:.1e}", ""),
        (
            "  float32 vs float64 mean best val MSE",
            f"{mid['val_mean']:.4e} vs {double['val_mean']:.4e}",
            "",
        ),
        ("numpy predict, one input (120,)", f"{per_call * 1e6:.1f} us", "microseconds"),
        (
            f"best layout (pos, vel) and test errors, {n_cv}/{n_test} throws",
            f"{result.best_layout['position']}, {result.best_layout['velocity']}: "
            f"{result.test_errors['position_error']:.3e} m, "
            f"{result.test_errors['velocity_error']:.3f} m/s",
            "dissertation 9, 7: 2.44e-2 m, 0.471 m/s",
        ),
    ]
    width = max(len(r[0]) for r in rows)
    value_width = max(len(r[1]) for r in rows)
    print(f"measured on {cpu_name()}")
    print(f"{'figure':<{width}}  {'measured':<{value_width}}  target")
    for name, value, target in rows:
        print(f"{name:<{width}}  {value:<{value_width}}  {target}")
    print(
        f"load average (1 min) {load[0]:.1f} at start, {load_end[0]:.1f} after the subsets; "
        f"{os.cpu_count()} cores, torch {torch.__version__}, python {sys.version.split()[0]}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
