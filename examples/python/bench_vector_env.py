"""Steps/s of racer's gymnasium VectorEnv from Python next to `racer bench-sim` (Rust).

    .deps/venv/bin/python examples/python/bench_vector_env.py [--seconds 3] [--envs 8]

Both step 8 time-trial envs with stereo cameras and LiDAR on all cores with random discrete
actions; the Python figure includes copying the observations into numpy arrays.
"""
import argparse
import os
import re
import subprocess
import time

import numpy as np

import racer

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def python_rate(envs: int, seconds: float, copy: bool) -> float:
    env = racer.VectorEnv(envs, copy=copy)
    env.reset(seed=1)
    rng = np.random.default_rng(9)
    table = rng.integers(0, 5, (4096, envs))
    k, t_end = 0, time.perf_counter() + 0.3
    while time.perf_counter() < t_end:  # warm-up
        env.step(table[k % 4096])
        k += 1
    start, steps = time.perf_counter(), 0
    while time.perf_counter() - start < seconds:
        for _ in range(16):
            env.step(table[k % 4096])
            k += 1
        steps += 16 * envs
    return steps / (time.perf_counter() - start)


def rust_rate(envs: int, seconds: float) -> float:
    exe = os.environ.get("RACER_BIN", os.path.join(ROOT, "target", "release", "racer"))
    out = subprocess.run([exe, "bench-sim", "--seconds", str(seconds), "--envs", str(envs)],
                         capture_output=True, text=True, check=True).stdout
    row = next(line for line in out.splitlines() if line.startswith("| (b)"))
    return float(re.split(r"\s*\|\s*", row.strip("| "))[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--envs", type=int, default=8)
    a = ap.parse_args()
    rust = rust_rate(a.envs, a.seconds)
    py_copy = python_rate(a.envs, a.seconds, copy=True)
    py_view = python_rate(a.envs, a.seconds, copy=False)
    print(f"time trial, stereo + LiDAR, {a.envs} envs, all cores ({os.cpu_count()} cores)")
    print(f"| stepped from | env steps/s | vs Rust |")
    print(f"|---|---|---|")
    print(f"| Rust (racer bench-sim, scenario b) | {rust:.0f} | 100 % |")
    print(f"| Python, racer.VectorEnv (copy=True) | {py_copy:.0f} | {100 * py_copy / rust:.0f} % |")
    print(f"| Python, racer.VectorEnv (copy=False) | {py_view:.0f} | {100 * py_view / rust:.0f} % |")


if __name__ == "__main__":
    main()
