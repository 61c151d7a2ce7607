"""racer: a fast, deterministic AWS DeepRacer simulator for Python.

    import gymnasium as gym
    import racer  # registers racer/TimeTrial-v0, racer/ObjectAvoidance-v0, racer/HeadToBot-v0

    env = gym.make("racer/TimeTrial-v0", track="reInvent2019_wide")
    env = gym.make("racer/DeepRacer-v0", agent_config=..., track_config=...)  # the deepracer package's API
    envs = racer.VectorEnv(8, track="reInvent2019_wide", sensor=["LIDAR"])

Reward functions are the AWS ones: `def reward_function(params): ... return float(reward)`,
passed as `reward_function=` or named in a config (`reward_function = "my_reward.py"`).

`racer.Trainer` and `racer.Policy` (racer's PPO on libtorch) need the training part,
`pip install "racer-deepracer[train]"`, which uses this environment's torch; the envs do not.
"""

import gymnasium as gym

from racer import _racer
from racer import deepracer
from racer.env import RACE_TYPES, RacerEnv, RacerVectorEnv, env_config, render_frame
from racer.trainer import Trainer
from racer.wrappers import SeedObservation

VectorEnv = RacerVectorEnv

__all__ = [
    "RACE_TYPES",
    "RacerEnv",
    "RacerVectorEnv",
    "SeedObservation",
    "Trainer",
    "VectorEnv",
    "env_config",
    "make",
    "make_vec",
    "render_frame",
    "track_names",
]

_IDS = {
    "racer/TimeTrial-v0": "time_trial",
    "racer/ObjectAvoidance-v0": "object_avoidance",
    "racer/HeadToBot-v0": "head_to_bot",
}


def __getattr__(name: str):
    # racer.Policy is the training wheel's class, loaded on first use so that `import racer`
    # never needs torch.
    if name == "Policy":
        from racer._train import native

        return native().Policy
    raise AttributeError(f"module 'racer' has no attribute {name!r}")


def track_names() -> list:
    """Every built-in track name (the three project tracks, then all simapp tracks)."""
    return _racer.track_names()


def make(race_type: str = "time_trial", **kwargs) -> RacerEnv:
    """One env: `race_type` is time_trial, object_avoidance or head_to_bot (or a registered
    id such as "racer/HeadToBot-v0"); other arguments as `RacerEnv`."""
    return RacerEnv(race_type=_IDS.get(race_type, race_type), **kwargs)


def make_vec(num_envs: int = 8, race_type: str = "time_trial", **kwargs) -> RacerVectorEnv:
    """N envs stepped in Rust; arguments as `RacerVectorEnv`."""
    return RacerVectorEnv(num_envs, race_type=_IDS.get(race_type, race_type), **kwargs)


deepracer.register()  # racer/DeepRacer-v0: the `deepracer` gym package's API

for _id, _race in _IDS.items():
    if _id not in gym.registry:
        gym.register(
            id=_id,
            entry_point="racer.env:RacerEnv",
            vector_entry_point="racer.env:RacerVectorEnv",
            kwargs={"race_type": _race},
        )
