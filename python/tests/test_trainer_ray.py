"""racer.Trainer, Ray Tune population based training over it, and RLlib on racer."""

import os
import pathlib

import numpy as np
import pytest

import racer

from helpers import TINY
from helpers import load_example as load


def test_trainer_iterates_saves_and_restores(tmp_path):
    t = racer.Trainer(TINY)
    for k in (1, 2):
        m = t.train_iteration()
        assert m["iteration"] == k and m["global_step"] == 64 * k
        assert np.isfinite(m["train/approx_kl"]) and np.isfinite(m["train/value_loss"])
    path = t.save(tmp_path)
    assert pathlib.Path(path).is_file() and (tmp_path / "checkpoint.safetensors").is_file()
    other = racer.Trainer(TINY, seed=7)  # another start: other weights
    assert other.evaluate(4) != t.evaluate(4)
    other.restore(tmp_path)
    assert (other.iteration, other.global_step) == (2, 128)
    assert other.evaluate(4) == t.evaluate(4)  # the same weights drive the same episodes
    other.set_hyperparameters(learning_rate=1e-4, ent_coef=0.0)
    assert other.hyperparameters["learning_rate"] == 1e-4
    assert other.train_iteration()["iteration"] == 3
    with pytest.raises(ValueError, match="not a \\[ppo\\] key"):
        other.set_hyperparameters(learning_rat=1e-4)
    with pytest.raises(RuntimeError, match="learning_rate"):
        other.set_hyperparameters(learning_rate=1e30)
    lidar = racer.Trainer({**TINY, "env": {"sensor": ["LIDAR"]}})
    with pytest.raises(ValueError, match="does not fit"):
        lidar.restore(tmp_path)


def test_trainer_reads_an_experiment_toml(tmp_path):
    (tmp_path / "exp.toml").write_text(
        'name = "tiny"\nnum_envs = 2\nthreads = 1\niterations = 2\neval_episodes = 0\nrace_type = "object_avoidance"\n'
        # Keys of a `racer train` run, not of the learner: accepted and ignored.
        'final_checkpoint = "best"\ntraining_simtrace = false\neval_interval = 2\ncheckpoint_interval = 2\n'
        '[env]\nsensor = ["LIDAR"]\n[ppo]\nrollout_steps = 64\nminibatch_size = 32\nepochs = 1\n'
    )
    t = racer.Trainer(tmp_path / "exp.toml")
    assert t.train_iteration()["iteration"] == 1


def test_population_based_training_exploits_a_checkpoint(tmp_path):
    ray = pytest.importorskip("ray")
    pbt = load("pbt_tune")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        # Synchronous PBT: asynchronous PBT skips an exploit when the other trial has not
        # reported yet at that point, which on a loaded CI machine happened at every point.
        results = pbt.run(population=2, iterations=6, interval=2, storage=str(tmp_path), base=TINY, synch=True)
    finally:
        ray.shutdown()
    assert not results.errors, results.errors
    assert all(r.metrics["training_iteration"] == 6 for r in results)
    # Tune's own record of every exploit (target, source, iterations, configs) ...
    log = list(tmp_path.rglob("pbt_global.txt"))
    assert log and log[0].read_text().strip(), "no exploit step happened"
    # ... and a trainable really loaded another trial's racer checkpoint.
    assert max(r.metrics["restores"] for r in results) >= 1


# RLlib with two env runners is tested on a two-node cluster (test_ray_cluster.py), one runner
# per node.
