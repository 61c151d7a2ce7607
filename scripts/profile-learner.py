"""Where one PPO iteration of racer's learner spends its time, by libtorch op.

racer's training half (the racer_train native module) links the libtorch of this Python
environment's torch, so torch.profiler records the ops racer's own Rust learner issues:
the same network, rollout and update as `racer train`, not a re-implementation.

    .deps/venv/bin/python scripts/profile-learner.py [--threads 2] [--trace trace.json]

Prints the iteration's wall time with and without the profiler, then the ops by self time
(grouped by input shape, so each convolution layer is its own row). Only the calling
thread's ops are recorded: the simulator's worker threads show as the gap between the
profiled wall time and the ops' total. docs/benchmarks.md ("Where the time goes") has a
reading of it.
"""

import argparse
import time

import torch
from torch.profiler import ProfilerActivity, profile

import racer

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--threads", type=int, default=2)
ap.add_argument("--precision", default="fp32", choices=["fp32", "bf16", "auto"])
ap.add_argument("--rows", type=int, default=45, help="rows of the op table")
ap.add_argument("--trace", help="also write a Chrome trace (chrome://tracing, Perfetto)")
args = ap.parse_args()

torch.set_num_threads(args.threads)
trainer = racer.Trainer(
    {
        "seed": 0,
        "num_envs": 8,
        "threads": args.threads,
        "device": "cpu",
        "policy": {"precision": args.precision},
        "env": {"world_name": "reInvent2019_wide"},
    }
)
trainer.train_iteration()  # warm-up: oneDNN primitives, allocator
t0 = time.perf_counter()
trainer.train_iteration()
plain = time.perf_counter() - t0
with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
    t0 = time.perf_counter()
    trainer.train_iteration()
    profiled = time.perf_counter() - t0
print(f"one PPO iteration (2048 steps, 8 envs): {plain:.2f} s, {profiled:.2f} s under the profiler")
table = prof.key_averages(group_by_input_shape=True).table(
    sort_by="self_cpu_time_total", row_limit=args.rows, max_name_column_width=32, max_shapes_column_width=64
)
print(table)
if args.trace:
    prof.export_chrome_trace(args.trace)
