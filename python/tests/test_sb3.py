"""Stable-Baselines3 trains on racer (the short version of examples/python/sb3_ppo.py)."""

import importlib.util
import pathlib

import numpy as np

EXAMPLE = pathlib.Path(__file__).resolve().parents[2] / "examples" / "python" / "sb3_ppo.py"


def load_example():
    spec = importlib.util.spec_from_file_location("sb3_ppo", EXAMPLE)
    m = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(m)
    return m


def test_sb3_ppo_beats_a_random_policy():
    ex = load_example()
    model = ex.train(steps=40_000, envs=8, seed=0)
    rng = np.random.default_rng(0)
    trained = ex.mean_progress(lambda o: int(model.predict(o, deterministic=True)[0]), episodes=10, seed=1)
    random = ex.mean_progress(lambda o: int(rng.integers(5)), episodes=10, seed=1)
    # Measured on an AVX-512 EPYC (2026-12-19), 10 episodes each: 40 000 steps give
    # 100.0 % (seed 0) and 85.8 % (seed 1) against the random policy's 8.5 %. 20 000 steps,
    # the earlier size, were a lottery there (seed 0: 13.9 % over 5 episodes; seeds 1 and
    # 2: 4.6 and 58.4 % over 10), since libtorch's kernels differ by CPU and so does the
    # training run. A policy that learned nothing drives about as far as the random one.
    assert trained > random + 20.0, (trained, random)


def test_the_sb3_adapter_gives_sb3_s_episode_infos():
    from racer.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env(4, sensor=["LIDAR"])
    venv.seed(3)
    obs = venv.reset()
    assert obs["LIDAR"].shape == (4, 64)
    ended = 0
    rng = np.random.default_rng(1)
    for _ in range(300):
        obs, rew, dones, infos = venv.step(rng.integers(0, 5, 4))
        assert rew.dtype == np.float32 and dones.shape == (4,)
        for i in np.flatnonzero(dones):
            ended += 1
            assert infos[i]["terminal_observation"]["LIDAR"].shape == (64,)
            assert infos[i]["episode"]["l"] > 1 and "TimeLimit.truncated" in infos[i]
    assert ended > 0
