"""RLlib PPO on racer through `register_env`, with env runners on a local Ray instance.

    .deps/venv/bin/python examples/python/rllib_ppo.py [--iterations 20] [--env-runners 2]

The car sees its LiDAR and a small stereo pair flattened into one vector
(`gymnasium.wrappers.FlattenObservation`), so RLlib's default MLP applies.
"""
import argparse

import gymnasium as gym
import ray
from ray.rllib.algorithms.ppo import PPOConfig
from ray.tune.registry import register_env

import racer

ENV_CONFIG = {"track": "reInvent2019_wide", "sensor": ["LIDAR"], "race_type": "object_avoidance"}


def make_env(cfg):
    return gym.wrappers.FlattenObservation(racer.make(**cfg))


def build(env_runners: int, train_batch: int = 1000):
    register_env("racer", make_env)
    config = (
        PPOConfig()
        .environment("racer", env_config=ENV_CONFIG)
        .env_runners(num_env_runners=env_runners, num_envs_per_env_runner=1, rollout_fragment_length="auto")
        .training(train_batch_size_per_learner=train_batch, minibatch_size=250, num_epochs=2, lr=3e-4)
        .resources(num_cpus_for_main_process=0)
        .debugging(seed=0)
    )
    return config.build_algo()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--env-runners", type=int, default=2)
    a = ap.parse_args()
    ray.init()
    algo = build(a.env_runners)
    for i in range(a.iterations):
        r = algo.train()
        print(i + 1, r["env_runners"].get("episode_return_mean"))
    algo.stop()


if __name__ == "__main__":
    main()
