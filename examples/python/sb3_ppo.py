"""Stable-Baselines3 PPO on racer/TimeTrial-v0, stepped in Rust on all cores.

    .deps/venv/bin/python examples/python/sb3_ppo.py [--steps 100000] [--envs 8]

The car sees its stereo cameras, scaled down to 48 × 36 so SB3's NatureCNN trains in
minutes on a CPU; the reward is racer's time-trial reward. At the end the trained policy
and a random one each drive `--eval-episodes` episodes, and the mean lap progress of both
is printed.
"""
import argparse
import time

import numpy as np
import torch
from stable_baselines3 import PPO

import racer
from racer.sb3 import make_sb3_vec_env

ENV = dict(
    track="reInvent2019_wide",
    sensor=["STEREO_CAMERAS"],
    camera={"width": 48, "height": 36, "hfov": 1.13, "pitch_deg": 15.0},
)


def mean_progress(policy, episodes: int, seed: int) -> float:
    """Mean final `progress` (%) over episodes of a single env; `policy(obs) -> action`."""
    env = racer.make(**ENV, max_steps=1500)
    out = []
    obs, _ = env.reset(seed=seed)
    while len(out) < episodes:
        obs, _, term, trunc, info = env.step(policy(obs))
        if term or trunc:
            out.append(info["episode"]["progress"])
            obs, _ = env.reset()
    return float(np.mean(out))


def train(steps: int, envs: int, seed: int = 0) -> PPO:
    torch.manual_seed(seed)
    venv = make_sb3_vec_env(envs, **ENV)
    venv.seed(seed)
    model = PPO("MultiInputPolicy", venv, n_steps=128, batch_size=256, n_epochs=4, learning_rate=3e-4,
                ent_coef=0.01, seed=seed, verbose=0, device="cpu")
    model.learn(steps)
    return model


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--eval-episodes", type=int, default=10)
    a = ap.parse_args()
    t0 = time.time()
    model = train(a.steps, a.envs)
    took = time.time() - t0
    rng = np.random.default_rng(0)
    trained = mean_progress(lambda o: int(model.predict(o, deterministic=True)[0]), a.eval_episodes, seed=1)
    random = mean_progress(lambda o: int(rng.integers(5)), a.eval_episodes, seed=1)
    print(f"SB3 PPO, {a.steps} steps in {took:.0f} s: mean progress {trained:.1f} % (random policy: {random:.1f} %)")


if __name__ == "__main__":
    main()
