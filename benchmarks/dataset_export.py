"""Time to export the method's training data: 1500 throws, ideal tracker, SNR 35-45 dB, 100 Hz.

Usage: ``python benchmarks/dataset_export.py [--throws N] [--seed S] [--repeat R]``. Prints a
table of the measured wall time (best of R runs, generation plus NPZ/JSON save) against the
target of one minute.
"""

from __future__ import annotations

import argparse
import tempfile
import time

from catchsim_client.dataset import generate

TARGET_S = 60.0


def export_time(n_throws: int, seed: int) -> tuple[float, float]:
    """Seconds to generate and to save ``n_throws`` throws."""
    start = time.perf_counter()
    ds = generate(n_throws, seed, progress=False)
    generated = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        ds.save(folder)
        saved = time.perf_counter()
    return generated - start, saved - generated


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--throws", type=int, default=1500)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    runs = [export_time(args.throws, args.seed) for _ in range(args.repeat)]
    gen, save = min(runs, key=sum)
    total = gen + save
    rows = [
        ("generate (thrower + ideal tracker)", f"{gen:.2f} s", ""),
        ("save (NPZ + manifest)", f"{save:.2f} s", ""),
        (
            f"export {args.throws} throws, best of {args.repeat}",
            f"{total:.2f} s",
            f"< {TARGET_S:.0f} s",
        ),
        ("verdict", "pass" if total < TARGET_S else "FAIL", ""),
    ]
    print(f"| {'what':<40} | {'measured':>9} | {'target':>7} |")
    print(f"|{'-' * 42}|{'-' * 11}|{'-' * 9}|")
    for what, measured, target in rows:
        print(f"| {what:<40} | {measured:>9} | {target:>7} |")


if __name__ == "__main__":
    main()
